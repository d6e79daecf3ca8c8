"""The agent interface that baselines and submitted agents implement.

An agent is any object with these members (a ``typing.Protocol``, so no base class is needed)::

    class MyAgent:
        name = "my-agent"                 # results go to results/<task>/<name>/
        privileged = frozenset({"pose"})  # what it needs beyond the image: pose, depth, floor_plan
        deterministic = True              # False if it samples; it is then seeded per episode
        observation_keys = frozenset({"propagated", "collided"})  # optional: what it reads (default all)

        def reset(self, observation, info): ...   # start of an episode
        def act(self, observation) -> int: ...    # 0..6, see evl_bench.actions

``observation_keys`` (optional) names the observation keys the agent reads; the environment then
sends only those and computes S_t (``segmentation``, a network forward pass per step) only when
asked for. Without it the agent gets every key but the opt-in ones (``uncertainty``, ``bald``: only
for agents that name them). The results are the same either way.

``reset`` must clear all state of the previous episode: episodes run in any order, on any worker.
``info["seed"]`` is the episode's seed (also applied to ``random``, ``numpy.random`` and ``torch``
before ``reset``); agents with their own generators seed them from it.
"""

from __future__ import annotations

import re
from typing import Any, Protocol, runtime_checkable

from evl_bench.actions import ACTIONS, NUM_ACTIONS, check_action
from evl_bench.env.actions import OBSERVATION_KEYS, PRIVILEGED

__all__ = [
    "ACTIONS", "NUM_ACTIONS", "OBSERVATION_KEYS", "PRIVILEGED", "Agent", "AgentSpecError", "agent_problems",
    "ID_KINDS", "check_action", "declared_observation_keys", "id_problem", "valid_id", "valid_name",
    "validate_agent",
]  # fmt: skip

#: Every name and id that the host writes into a path, a ledger, a table or a terminal, and how it
#: must look in full (``re.fullmatch``: nothing after it, not even a newline): a small ASCII character
#: set, no control characters, no spaces. An agent name and an agent version name results folders and
#: rows; a round id names a split; a task id is ``namespace/Name``.
ID_KINDS: dict[str, tuple[re.Pattern[str], str]] = {
    "name": (re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}"),
             "1-64 letters, digits, '.', '_' or '-', starting with a letter or digit"),
    "version": (re.compile(r"[A-Za-z0-9][A-Za-z0-9.+!_-]{0,63}"),
                "1-64 letters, digits, '.', '+', '!', '_' or '-', starting with a letter or digit"),
    "round": (re.compile(r"[a-z0-9][a-z0-9-]{0,39}"),
              "1-40 lower-case letters, digits and '-', starting with a letter or digit"),
    "task": (re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}/[A-Za-z0-9][A-Za-z0-9._-]{0,63}"),
             "namespace/Name, each part 1-64 letters, digits, '.', '_' or '-'"),
}  # fmt: skip


@runtime_checkable
class Agent(Protocol):
    name: str
    privileged: frozenset[str]
    deterministic: bool

    def reset(self, observation: dict[str, Any], info: dict[str, Any]) -> None: ...

    def act(self, observation: dict[str, Any]) -> int: ...


class AgentSpecError(TypeError):
    """An object that does not satisfy the Agent protocol; the message lists every problem."""


def declared_observation_keys(agent: Any) -> frozenset[str] | None:
    """The observation keys ``agent`` declared it reads, or None for all (no declaration)."""
    keys = getattr(agent, "observation_keys", None)
    return None if keys is None else frozenset(keys)


def valid_id(kind: str, value: Any) -> bool:
    """True for a ``value`` that is, in full, an id of ``kind`` (one of ``ID_KINDS``)."""
    return isinstance(value, str) and ID_KINDS[kind][0].fullmatch(value) is not None


def id_problem(kind: str, value: Any, what: str | None = None) -> str | None:
    """None for a valid id of ``kind``, else one line saying what ``value`` must look like."""
    if valid_id(kind, value):
        return None
    shown = repr(value) if not isinstance(value, str) or len(value) <= 80 else repr(value[:80]) + "..."
    return f"{what or kind} {shown}: use {ID_KINDS[kind][1]}"


def valid_name(name: Any) -> bool:
    """True for a name that can be a results folder: letters, digits, '.', '_', '-' (at most 64)."""
    return valid_id("name", name)


def agent_problems(agent: Any) -> list[str]:
    """Every way in which ``agent`` falls short of the Agent protocol (empty if it satisfies it)."""
    problems = []
    name = getattr(agent, "name", None)
    if not valid_name(name):
        problems.append(
            f"name must be a string of letters, digits, '.', '_' or '-' (at most 64, used as a folder name), got {name!r}"
        )
    priv = getattr(agent, "privileged", None)
    if not isinstance(priv, (frozenset, set, tuple, list)) or not all(isinstance(p, str) for p in priv):
        problems.append(f"privileged must be a frozenset of strings, got {priv!r}")
    elif set(priv) - PRIVILEGED:
        problems.append(
            f"privileged has unknown entries {sorted(set(priv) - PRIVILEGED)}; allowed: {sorted(PRIVILEGED)}"
        )
    keys = getattr(agent, "observation_keys", None)
    if keys is not None:
        if not isinstance(keys, (frozenset, set, tuple, list)) or not all(isinstance(k, str) for k in keys):
            problems.append(f"observation_keys must be a frozenset of strings (or absent), got {keys!r}")
        elif set(keys) - OBSERVATION_KEYS:
            problems.append(
                f"observation_keys has unknown entries {sorted(set(keys) - OBSERVATION_KEYS)}; allowed: {sorted(OBSERVATION_KEYS)}"
            )
    if not isinstance(getattr(agent, "deterministic", None), bool):
        problems.append(f"deterministic must be True or False, got {getattr(agent, 'deterministic', None)!r}")
    for method in ("reset", "act"):
        if not callable(getattr(agent, method, None)):
            problems.append(f"missing method {method}()")
    return problems


def validate_agent(agent: Any) -> None:
    """Raise AgentSpecError naming every problem unless ``agent`` satisfies the Agent protocol."""
    problems = agent_problems(agent)
    if problems:
        raise AgentSpecError(f"{type(agent).__name__} is not a valid evl-bench agent: " + "; ".join(problems))
