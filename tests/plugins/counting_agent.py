"""GatedAgent (good_agent.py) that also prints "reset <seed>" at every reset, to its episode's log
(test plugin): the log is appended to, so its lines count how often the agent saw the episode."""

from __future__ import annotations

from good_agent import GatedAgent


class CountingAgent(GatedAgent):
    name = "counting"

    def reset(self, observation, info):
        print(f"reset {info['seed']}", flush=True)
        super().reset(observation, info)
