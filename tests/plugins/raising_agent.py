"""An agent that raises on its third step (test plugin)."""


class RaisingAgent:
    name = "raiser"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0

    def act(self, observation):
        self.t += 1
        if self.t == 3:
            raise ValueError("boom at the third step")
        return 0
