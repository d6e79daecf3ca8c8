"""A plugin whose import fails (test plugin)."""

import evl_bench_no_such_dependency  # noqa: F401


class BrokenAgent:
    name = "broken"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        pass

    def act(self, observation):
        return 0
