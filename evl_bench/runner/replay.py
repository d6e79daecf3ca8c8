"""Replay a records-schema-v2 record: run its episode again with its recorded actions and compare.

The episode runs in this process through the runner's own loop (``episode.run_episode``), with a
replay agent in place of the agent process: it answers the recorded action of every step and, when
the actions run out before the episode ends, fails as the original agent did (so an ``agent_error``
record ends where it ended and is scored as it stood). Nothing of the agent runs, so no sandbox is
needed. It computes with the record's torch thread count, as the runner fixes it. The replayed record must equal the original on every field about the episode
(``compare``): what differs only with the run (timing, creation time, isolation, package versions,
the agent's identity and how it was loaded, the tag, an agent failure's message and reason, a
re-run's reason) is left out. A record of an episode whose runner ended during it (``status_reason``
``runner_ended``: no actions, scored at step 0) replays as an agent that fails at its first step.

A challenge record replays with its round's secret (``challenge=``: a Round loaded with its secret
file, or revealed), which rebuilds its hidden house and start. v1 records hold no actions: they are
not replayable (``records.replayable``), which is not an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from evl_bench.agents.isolation import AgentError
from evl_bench.agents.plugins import AgentRef
from evl_bench.runner.episode import EPISODE_THREADS, Job, run_episode
from evl_bench.runner.local import limited_threads
from evl_bench.runner.records import identity_view, replayable

#: Fields about the run rather than the episode: never compared.
RUN_FIELDS = frozenset(
    {
        "wall_time_s",
        "timing",
        "created",
        "isolation",
        "versions",
        "agent_identity",
        "agent_ref",
        "tag",
        "error",
        "status_reason",
        "rerun_reason",
    }
)
#: Observation keys a replay asks the env for: the cheapest (the agent's answers are already known).
REPLAY_KEYS = frozenset({"collided"})


class ReplayAgent:
    """Stands in for an ``AgentProcess``: answers the recorded actions, then fails."""

    def __init__(self, actions: list[int]) -> None:
        self.actions = list(actions)
        self.info: Any = "replay"  # already "started": run_episode does not start it
        self.used_s = 0.0
        self._next = 0

    def reset(self, observation: Any, info: Any, seed: int, space: Any = None) -> None:
        self._next = 0

    def act(self, observation: Any, space: Any = None) -> int:
        if self._next >= len(self.actions):
            raise AgentError(f"the record's {len(self.actions)} actions end here")
        self._next += 1
        return self.actions[self._next - 1]

    def close(self) -> None:
        pass


def replay_job(d: dict[str, Any], env_module: str | None = None, challenge: Any = None) -> Job:
    """The Job that runs a record's episode again under its task, privileged set and protocol
    (``challenge``: the record's round, with its secret, for a challenge split)."""
    ref = AgentRef(kind="module", spec=d.get("agent_ref") or d["agent"], target="replay")
    extra: dict[str, Any] = {} if env_module is None else {"env_module": env_module}
    if challenge is not None:
        extra["challenge"] = challenge
    return Job(agent=ref, agent_name=d["agent"], task_id=d["task_id"], task_hash=d["task_hash"],
               privileged=frozenset(d["privileged"]), protocol=d.get("protocol"),
               observation_keys=REPLAY_KEYS, **extra)  # fmt: skip


def replay(d: dict[str, Any], env_module: str | None = None, challenge: Any = None) -> dict[str, Any]:
    """The record that the episode of ``d`` gives with ``d``'s actions (ValueError if not replayable);
    ``challenge``: the round (with its secret) of a challenge record."""
    if not replayable(d):
        raise ValueError(f"{d['agent']} {d['split']} episode {d['episode']}: a v1 record holds no actions")
    job = replay_job(d, env_module, challenge)
    agent = ReplayAgent(d["actions"])
    with limited_threads(record_threads(d)):  # the network's floats depend on the thread count
        return run_episode(job, d["split"], d["episode"], agent=agent).to_dict()  # type: ignore[arg-type]


def record_threads(d: dict[str, Any]) -> int:
    """The torch threads the record's episode computed with (``versions.torch_threads``), else the runner's."""
    threads = str((d.get("versions") or {}).get("torch_threads", ""))
    return int(threads) if threads.isdigit() and int(threads) > 0 else EPISODE_THREADS


@dataclass(frozen=True)
class Mismatch:
    """One field on which the replay differs; ``at``: the first differing index of a list field."""

    field: str
    recorded: Any
    replayed: Any
    at: int | None = None

    def __str__(self) -> str:
        where = f"[{self.at}]" if self.at is not None else ""
        return f"{self.field}{where}: recorded {_short(self.recorded)}, replayed {_short(self.replayed)}"


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 120 else text[:117] + "..."


def compare(recorded: dict[str, Any], replayed: dict[str, Any]) -> list[Mismatch]:
    """The fields of the episode on which two records differ (``RUN_FIELDS`` left out); for lists
    (the curve, actions, poses, steps) the first differing element."""
    a = {k: v for k, v in identity_view(recorded).items() if k not in RUN_FIELDS}
    b = {k: v for k, v in identity_view(replayed).items() if k not in RUN_FIELDS}
    out = []
    for k in sorted(set(a) | set(b)):
        x, y = a.get(k), b.get(k)
        if x == y:
            continue
        if isinstance(x, list) and isinstance(y, list):
            i = next((i for i, (p, q) in enumerate(zip(x, y, strict=False)) if p != q), min(len(x), len(y)))
            out.append(Mismatch(k, x[i] if i < len(x) else "(end)", y[i] if i < len(y) else "(end)", i))
        else:
            out.append(Mismatch(k, x, y))
    if replayed.get("status") == "error" and recorded.get("status") != "error":
        out.append(Mismatch("error", recorded.get("error"), replayed.get("error")))  # why the replay failed
    return out


@dataclass(frozen=True)
class ReplayResult:
    """One record's replay: ``mismatches`` empty when it replayed exactly."""

    episode: int
    mismatches: list[Mismatch] = field(default_factory=list)

    @property
    def exact(self) -> bool:
        return not self.mismatches


def verify_record(d: dict[str, Any], env_module: str | None = None, challenge: Any = None) -> ReplayResult:
    """Replay ``d`` and compare (see ``compare``)."""
    return ReplayResult(d["episode"], compare(d, replay(d, env_module, challenge)))
