"""The EVAL environment: task registry, single-agent Gymnasium env, multi-agent PettingZoo env.

    import evl_bench.env as evl
    env = evl.make("evl/FixedSteps-v0")
    obs, info = env.reset(options={"split": "val", "episode": 0})

Tasks are also registered with Gymnasium by ``import evl_bench`` (which imports neither torch nor
SAPIEN): ``gymnasium.make("evl_bench:evl/FixedSteps-v0")`` imports and makes in one call. They are
exposed PettingZoo-style as ``evl_bench.env.fixed_steps_v0`` / ``fixed_budget_v0`` with ``env()``
(AEC), ``raw_env`` and ``parallel_env()``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium

from evl_bench.env.actions import ACTIONS, ANNOTATE, COLLECT, NUM_MOVES, PRIVILEGED
from evl_bench.env.summary import EpisodeSummary
from evl_bench.env.tasks import TaskSpec, get_task, list_tasks

__all__ = [
    "ACTIONS", "ANNOTATE", "COLLECT", "NUM_MOVES", "PRIVILEGED", "EpisodeSummary", "TaskSpec", "get_task",
    "list_tasks", "make", "make_parallel",
]  # fmt: skip


def make(task_id: str, privileged: frozenset[str] | set[str] | tuple[str, ...] = frozenset(), **kwargs: Any):
    """The single-agent env of a registered task (unknown ids raise KeyError listing the known ones),
    unwrapped, with its Gymnasium ``spec`` (the registered one with these arguments; its
    ``max_episode_steps`` is the env's ``max_steps``, a ``max_steps`` override included)."""
    from evl_bench.env.core import EVALEnv

    env = EVALEnv(get_task(task_id), privileged=frozenset(privileged), **kwargs)
    spec = gymnasium.spec(task_id)
    public = {k: v for k, v in kwargs.items() if k != "challenge"}  # a round's secret stays out of the spec
    env.spec = dataclasses.replace(
        spec,
        kwargs={**spec.kwargs, **({"privileged": sorted(privileged)} if privileged else {}), **public},
        max_episode_steps=env.task.max_steps,
    )
    return env


def make_parallel(task_id: str, num_agents: int = 2, **kwargs: Any):
    """The multi-agent (cooperative) env of a registered task."""
    from evl_bench.env.multi import EVALParallelEnv

    return EVALParallelEnv(get_task(task_id), num_agents=num_agents, **kwargs)


def _register_all() -> None:
    """Every task, with its ``max_steps`` as ``max_episode_steps``: the step at which the env truncates
    its episodes itself (a fixed_steps episode's end, a fixed_budget episode's action cap), where
    ``gymnasium.make``'s ``TimeLimit`` truncates too."""
    for task_id in list_tasks():
        if task_id not in gymnasium.registry:
            gymnasium.register(
                id=task_id,
                entry_point="evl_bench.env.core:EVALEnv",
                kwargs={"task": task_id},
                max_episode_steps=get_task(task_id).max_steps,
            )


_register_all()


def protocol_module_api(task_id: str, name: str):
    """``(metadata, env, raw_env, parallel_env)`` of a PettingZoo task module such as
    ``fixed_steps_v0``: ``env()`` is the AEC env (order enforced), ``raw_env()`` the AEC env without
    wrappers and ``parallel_env()`` the ParallelEnv; each takes ``num_agents``, ``render_mode`` and
    the env's keyword arguments."""
    from evl_bench.env.multi import EVALParallelEnv

    metadata = {**EVALParallelEnv.metadata, "name": name, "is_parallelizable": True, "task_id": task_id}

    def parallel_env(num_agents: int = 2, **kwargs: Any):
        """N cooperating agents in one house (PettingZoo ParallelEnv)."""
        penv = make_parallel(task_id, num_agents=num_agents, **kwargs)
        penv.metadata = metadata
        return penv

    def raw_env(num_agents: int = 2, **kwargs: Any):
        """The AEC env without wrappers."""
        from pettingzoo.utils.conversions import parallel_to_aec_wrapper

        return parallel_to_aec_wrapper(parallel_env(num_agents, **kwargs))

    def env(num_agents: int = 2, **kwargs: Any):
        """The AEC env (PettingZoo's default API), order enforced."""
        from pettingzoo.utils.wrappers import OrderEnforcingWrapper

        return OrderEnforcingWrapper(raw_env(num_agents, **kwargs))

    return metadata, env, raw_env, parallel_env
