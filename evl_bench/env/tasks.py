"""The task registry: versioned, serialisable task specs loaded from the JSON files in ``tasks/``.

A task is data: protocol, episode length / annotation budget, perception preset, flow source,
reference views and the splits with their starts per house. An episode is addressed by
``(task, split, episode index)`` and fully determined by it (see ``episode_address``).
Every result record carries ``TaskSpec.spec_hash()`` so that results of different task versions, presets
or world versions are never mixed.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

from evl_bench.world.splits import split_seeds
from evl_bench.world.textures import TEXTURE_VERSION
from evl_bench.world.version import WORLD_VERSION

FIXED_STEPS, FIXED_BUDGET = "fixed_steps", "fixed_budget"
#: The protocols (Table 1 and Table 2 of the paper): a task spec names one, and every record carries it.
PROTOCOLS = (FIXED_STEPS, FIXED_BUDGET)


def tasks_dir() -> Path:
    """``$EVL_TASKS_DIR`` if set, else the repository's ``tasks/`` (shipped inside the package as ``evl_bench/tasks``)."""
    env = os.environ.get("EVL_TASKS_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent.parent
    for cand in (here.parent / "tasks", here / "tasks"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("no tasks/ directory found; set EVL_TASKS_DIR")


class EpisodeTable(Protocol):
    """Episodes of a split that the task spec does not list: a challenge round's hidden episodes
    (``evl_bench.challenge.rounds.Round`` with its secret). The env resolves ``split`` through it."""

    @property
    def split(self) -> str: ...

    def num_episodes(self) -> int: ...

    def episode_address(self, episode: int) -> tuple[int, int]: ...


@dataclass(frozen=True)
class Rewards:
    """Reward hyper-parameters of the paper's equations 1-4."""

    eps_ann: float = 0.01
    a: float = 0.003
    b: float = 0.003
    bandwidth_m: float = 0.3
    top_k_classes: int = 10


@dataclass(frozen=True)
class SplitSpec:
    starts_per_house: int | None  # None: random starts (training)
    houses: int | None = None  # None: every house of the split


@dataclass(frozen=True)
class TaskSpec:
    task_id: str
    version: int
    description: str
    protocol: str
    max_steps: int
    max_annotations: int | None
    preset: str
    flow: str
    house_size: str
    n_reference: int
    reference_radius_m: float
    checkpoint_every: int
    episode_seed: str
    rewards: Rewards = field(default_factory=Rewards)
    splits: dict[str, SplitSpec] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"{self.task_id}: protocol must be one of {PROTOCOLS}, got {self.protocol!r}")
        from evl_bench.perception.flow import FLOW_SOURCES

        if self.flow not in FLOW_SOURCES:
            raise ValueError(f"{self.task_id}: flow must be one of {FLOW_SOURCES}, got {self.flow!r}")
        if self.protocol == FIXED_BUDGET and not self.max_annotations:
            raise ValueError(f"{self.task_id}: a fixed_budget task needs max_annotations")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskSpec:
        d = dict(d)
        d["rewards"] = Rewards(**d.get("rewards", {}))
        d["splits"] = {k: SplitSpec(**v) for k, v in d.get("splits", {}).items()}
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def spec_hash(self) -> str:
        """``sha256:`` and 16 hex digits of ``hash_payload()``: results of one hash are comparable."""
        return hash_of(self.hash_payload())

    def hash_payload(self) -> dict[str, Any]:
        """What the hash covers: the spec (the description excluded), the perception preset's parameters
        and the propagation settings it names, and the world (``WORLD_VERSION``, the texture generator's
        ``TEXTURE_VERSION`` and the house seeds of each split), so that editing a preset, the flow check or the houses can never mix old and new
        results under one hash."""
        from evl_bench.perception.flow import flow_settings
        from evl_bench.perception.presets import get_preset

        d = self.to_dict()
        d.pop("description")
        d["perception_preset"] = get_preset(self.preset).to_dict()
        d["propagation"] = flow_settings()
        d["world"] = {
            "version": WORLD_VERSION,
            "textures": TEXTURE_VERSION,
            "split_seeds": {name: self.split_houses(name) for name in sorted(self.splits)},
        }
        return d

    def replace(self, **changes: Any) -> TaskSpec:
        """A modified copy (e.g. a lower max_steps); its hash differs, so its results are kept apart."""
        if "rewards" in changes and isinstance(changes["rewards"], dict):
            changes["rewards"] = dataclasses.replace(self.rewards, **changes["rewards"])
        return dataclasses.replace(self, **changes)

    @property
    def slug(self) -> str:
        """The task id as a folder name (results files live under it)."""
        return task_slug(self.task_id)

    def split_houses(self, split: str) -> list[int]:
        spec = self._split(split)
        seeds = split_seeds(split)
        return list(seeds if spec.houses is None else seeds[: spec.houses])

    def num_episodes(self, split: str) -> int:
        spec = self._split(split)
        if spec.starts_per_house is None:
            raise ValueError(f"{self.task_id}: split {split!r} has random starts (reset with a seed instead)")
        return len(self.split_houses(split)) * spec.starts_per_house

    def episode_address(self, split: str, episode: int) -> tuple[int, int]:
        """(house seed, start index) of an evaluation episode."""
        n = self.num_episodes(split)
        if not 0 <= episode < n:
            raise IndexError(f"{self.task_id} {split}: episode {episode} out of range 0..{n - 1}")
        starts = self._split(split).starts_per_house
        assert starts is not None
        return self.split_houses(split)[episode // starts], episode % starts

    def _split(self, split: str) -> SplitSpec:
        if split not in self.splits:
            raise KeyError(f"{self.task_id} has no split {split!r}; it has {sorted(self.splits)}")
        return self.splits[split]


def hash_of(payload: dict[str, Any]) -> str:
    """The task hash of a payload: sha256 of its sorted-key JSON, first 16 hex digits."""
    return "sha256:" + hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def task_slug(task_id: str) -> str:
    """``evl/FixedSteps-v0`` -> ``evl__FixedSteps-v0``: the results folder of a task."""
    return task_id.replace("/", "__")


@lru_cache(maxsize=1)
def _load_all(directory: str) -> dict[str, TaskSpec]:
    out: dict[str, TaskSpec] = {}
    for p in sorted(Path(directory).glob("*.json")):
        try:
            spec = TaskSpec.from_dict(json.loads(p.read_text()))
        except (json.JSONDecodeError, TypeError, ValueError) as e:
            raise ValueError(f"invalid task file {p}: {e}") from None
        if spec.task_id in out:
            raise ValueError(f"task id {spec.task_id} defined twice (second in {p})")
        out[spec.task_id] = spec
    return out


def list_tasks() -> list[str]:
    return sorted(_load_all(str(tasks_dir())))


def registry_task_hash(task_id: str) -> str:
    """The current spec hash of a registered task (KeyError for an unknown id): what results of the
    task must carry to be scored with it."""
    return get_task(task_id).spec_hash()


def get_task(task_id: str) -> TaskSpec:
    """The registered task; an unknown id raises KeyError naming the known ones (and a newer version if any)."""
    tasks = _load_all(str(tasks_dir()))
    if task_id in tasks:
        return tasks[task_id]
    base = task_id.rsplit("-v", 1)[0]
    versions = [t for t in tasks if t.rsplit("-v", 1)[0] == base]
    hint = f" (versions that exist: {', '.join(versions)})" if versions else ""
    close = difflib.get_close_matches(task_id, tasks, n=1)
    guess = f" (did you mean {close[0]!r}?)" if close and not versions else ""
    raise KeyError(f"unknown task {task_id!r}{hint}{guess}; known tasks: {', '.join(sorted(tasks))}")
