"""PettingZoo-style module of the task ``evl/FixedBudget-v0``: ``env()`` and ``parallel_env()``."""

from evl_bench.env import protocol_module_api

TASK_ID = "evl/FixedBudget-v0"
metadata, env, parallel_env = protocol_module_api(TASK_ID, "fixed_budget_v0")
