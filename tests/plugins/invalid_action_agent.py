"""An agent that returns an invalid action, 7, on its second step (test plugin; see _fail_switch
for which episodes)."""

from _fail_switch import misbehaves


class InvalidActionAgent:
    name = "invalid"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0
        self.fail = misbehaves(info)

    def act(self, observation):
        self.t += 1
        return 7 if self.fail and self.t == 2 else self.t % 7


class StringActionAgent(InvalidActionAgent):
    name = "string-action"

    def act(self, observation):
        return "left"
