"""An agent that returns invalid actions (test plugin): 7 on its second step, then a string."""


class InvalidActionAgent:
    name = "invalid"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0

    def act(self, observation):
        self.t += 1
        return {1: 0, 2: 7}.get(self.t, "left")
