"""An agent that never answers its second act() (test plugin)."""

import time


class HangingAgent:
    name = "hanger"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0

    def act(self, observation):
        self.t += 1
        while self.t == 2:
            time.sleep(1)
        return 0
