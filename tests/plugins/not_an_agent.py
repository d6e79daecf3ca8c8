"""Classes that do not satisfy the Agent protocol (test plugin)."""


class NoAct:
    name = "no-act"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        pass


class BadPrivileged:
    name = "bad privileged"
    privileged = frozenset({"ground_truth"})
    deterministic = "yes"

    def reset(self, observation, info):
        pass

    def act(self, observation):
        return 0
