"""The typed seam from the environment to the runner: what an ended episode hands over.

The env puts one ``EpisodeSummary`` into the info of the episode's last step
(``info["episode_summary"]``); the runner copies it into its record
(``evl_bench.runner.records.EpisodeRecord``) and adds what only the runner knows (the agent's name and
how it was loaded, the package versions and the CPU, wall time). The field names are the record's field
names, so the mapping is one to one (``RECORD_FIELDS``).

Records schema v2 serialises this class: what the env alone observes belongs here, including the
per-episode trajectory (the start pose, the action of every step, the pose after it, the steps at
which views were annotated and collected), from which a replay rebuilds the episode; the runner's own
fields (agent identity, isolation mode, torch threads, status, a challenge round's tag) stay in the runner.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, TypedDict


class CurvePoint(TypedDict):
    """One measurement of the network on the reference views: after ``step`` steps, with ``n_ann``
    annotations and ``n_coll`` collects so far, its mIoU and pixel accuracy."""

    step: int
    n_ann: int
    n_coll: int
    miou: float
    acc: float


class Metrics(TypedDict):
    """The network's final scores on the reference views (``miou_top10``: over the 10 largest classes)."""

    miou: float
    acc: float
    miou_top10: float


@dataclass(frozen=True)
class EpisodeSummary:
    """One ended episode as the environment saw it.

    ``task_hash`` is ``TaskSpec.spec_hash()`` and ``protocol`` the task spec's protocol, so that a record
    never has to guess either from a name. ``episode`` is None for a training episode (random house and
    start). ``curve`` has a point after every perception action and at the task's step checkpoints.
    ``total_reward`` is the sum of the rewards of every step (the mean over agents in the multi-agent
    env); ``timing`` holds seconds (and counts of refinements) per component.
    """

    task_id: str
    task_hash: str
    protocol: str
    split: str
    episode: int | None
    house_seed: int
    start_index: int
    metrics: Metrics
    n_annotations: int
    n_collects: int
    n_steps: int
    curve: list[CurvePoint]
    privileged: list[str]
    total_reward: float = 0.0
    timing: dict[str, float] = field(default_factory=dict)
    #: The first body's trajectory: [x, y, yaw] at the start and after every step, the action of
    #: every step, and the 1-based steps whose Annotate / Collect took effect.
    start_pose: list[float] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    poses: list[list[float]] = field(default_factory=list)
    annotated_steps: list[int] = field(default_factory=list)
    collected_steps: list[int] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (plain dicts and lists)."""
        return dataclasses.asdict(self)


#: The summary fields that a record stores under the same name (the rest are the runner's own or, like
#: ``total_reward``, not recorded).
RECORD_FIELDS = (
    "house_seed", "start_index", "protocol", "metrics", "n_annotations", "n_collects", "n_steps", "curve",
    "privileged", "timing", "start_pose", "actions", "poses", "annotated_steps", "collected_steps",
)  # fmt: skip
