"""PettingZoo-style module of the task ``evl/FixedSteps-v0``: ``env()`` and ``parallel_env()``."""

from evl_bench.env import protocol_module_api

TASK_ID = "evl/FixedSteps-v0"
metadata, env, parallel_env = protocol_module_api(TASK_ID, "fixed_steps_v0")
