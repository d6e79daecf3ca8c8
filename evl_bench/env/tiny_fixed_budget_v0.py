"""PettingZoo-style module of the test task ``evl/TinyFixedBudget-v0`` (tiny houses, 32x32 images):
``env()`` (AEC), ``raw_env()`` and ``parallel_env()``, each with ``num_agents``, ``render_mode`` and the
env's keyword arguments."""

from evl_bench.env import protocol_module_api

TASK_ID = "evl/TinyFixedBudget-v0"
metadata, env, raw_env, parallel_env = protocol_module_api(TASK_ID, "tiny_fixed_budget_v0")
