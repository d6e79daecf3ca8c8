"""An agent that raises on its third step (test plugin; see _fail_switch for which episodes)."""

from _fail_switch import misbehaves


class RaisingAgent:
    name = "raiser"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0
        self.fail = misbehaves(info)

    def act(self, observation):
        self.t += 1
        if self.fail and self.t == 3:
            raise ValueError("boom at the third step")
        return self.t % 7
