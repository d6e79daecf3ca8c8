"""An agent that never answers its second act() (test plugin; see _fail_switch for which episodes)."""

import time

from _fail_switch import misbehaves


class HangingAgent:
    name = "hanger"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0
        self.fail = misbehaves(info)

    def act(self, observation):
        self.t += 1
        while self.fail and self.t == 2:
            time.sleep(1)
        return self.t % 7
