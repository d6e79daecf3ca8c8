"""Trajectory maps (the paper's Fig. 3 and 6): where an agent went in one episode and what it chose to
annotate, drawn from a schema-2 record's path with no retraining.

The floor plan coloured by class (``world.draw.plot_plan``), the path coloured by time, the start,
the annotated views (numbered markers with their view cone), the collected views, the collisions and
the episode's reference views; under it a strip of the annotated views' RGB thumbnails, rendered at
the recorded poses. Schema-1 records hold no path: :class:`NoPath`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evl_bench.actions import MOVEMENT_ACTIONS
from evl_bench.runner.records import RecordError
from evl_bench.world.geometry import CameraConfig, Pose2D

#: Thumbnails in the strip at most (evenly spaced over the annotations, the first and last kept).
MAX_THUMBS = 12
CONE_M = 0.8  # drawn length of a view cone


class NoPath(RecordError):
    """A record that holds no path (schema 1, or a benchmark error)."""


@dataclass(frozen=True)
class Trajectory:
    """One episode's path: the start, the pose after every step, and the 1-based steps of its
    Annotate and Collect actions and of its collisions (movement actions that left the pose)."""

    start: Pose2D
    poses: list[Pose2D]
    annotated: list[int]
    collected: list[int]
    collisions: list[int]

    def pose_at(self, step: int) -> Pose2D:
        """The pose after ``step`` (0: the start)."""
        return self.start if step == 0 else self.poses[step - 1]


def trajectory_of(record: dict[str, Any]) -> Trajectory:
    """The path of a schema-2 record; NoPath (one line) for a record that holds none."""
    if record.get("schema_version", 1) < 2 or not record.get("start_pose"):
        raise NoPath(
            f"{record['agent']} {record['task_id']} {record['split']} episode {record['episode']}: records "
            "of schema 1 hold no path (no actions or poses); run the episode again with this evl-bench to map it"
        )
    start = Pose2D(*record["start_pose"])
    poses = [Pose2D(*p) for p in record["poses"]]
    before = [start, *poses[:-1]]
    collisions = [
        i + 1
        for i, (a, p, q) in enumerate(zip(record["actions"], poses, before, strict=True))
        if a in MOVEMENT_ACTIONS and p == q
    ]
    return Trajectory(
        start, poses, list(record["annotated_steps"]), list(record["collected_steps"]), collisions
    )


def find_record(
    records: Iterable[dict[str, Any]], agent: str, task_id: str, split: str, episode: int
) -> dict[str, Any]:
    """The one record of that agent, task, split and episode; RecordError listing what there is."""
    records = list(records)
    for d in records:
        if (d["agent"], d["task_id"], d["split"], d["episode"]) == (agent, task_id, split, episode):
            return d
    have = sorted({(d["agent"], d["task_id"], d["split"]) for d in records})
    raise RecordError(
        f"no record of agent {agent!r} on {task_id} {split} episode {episode}; the results hold "
        + (", ".join(f"{a} {t} {s}" for a, t, s in have[:8]) + (" ..." if len(have) > 8 else "") or "none")
    )


def reference_poses(record: dict[str, Any], nav: Any) -> list[Pose2D]:
    """The episode's reference views, drawn as the environment draws them (``env.reference``) for the
    task version the record names; RecordError if that version is not the registered one, or if the
    start it gives is not the record's (the map would show another episode's references)."""
    from evl_bench.env.reference import episode_views
    from evl_bench.scoring.checks import registered_task

    task = registered_task(record["task_id"], record["task_hash"])
    if task is None:
        raise RecordError(
            f"{record['task_id']} {record['task_hash']} is not the registered task version: cannot draw its "
            "reference views (use the evl-bench version that made the record)"
        )
    start, refs = episode_views(
        task.episode_seed, record["split"], record["house_seed"], record["start_index"], nav,
        task.reference_radius_m, task.n_reference,
    )  # fmt: skip
    if [start.x, start.y, start.yaw] != list(record["start_pose"]):
        raise RecordError(
            f"the task gives start {start}, the record {record['start_pose']}: not this episode"
        )
    return refs


def thumb_steps(annotated: list[int], n: int = MAX_THUMBS) -> list[int]:
    """At most ``n`` of the annotated steps, evenly spaced, the first and the last kept."""
    if len(annotated) <= n:
        return list(annotated)
    idx = np.unique(np.round(np.linspace(0, len(annotated) - 1, n)).astype(int))
    return [annotated[i] for i in idx]


def _cone(ax: Any, pose: Pose2D, fov_deg: float, colour: Any) -> None:
    from matplotlib.patches import Wedge

    yaw = math.degrees(pose.yaw)
    ax.add_patch(Wedge((pose.x, pose.y), CONE_M, yaw - fov_deg / 2, yaw + fov_deg / 2, fc=colour,
                       ec="k", lw=0.4, alpha=0.35, zorder=7))  # fmt: skip


def draw_trajectory(record: dict[str, Any], out: str | os.PathLike, thumb: int = 96) -> Path:
    """Write the episode's trajectory map as a PNG at ``out`` (see the module docstring); returns it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from evl_bench.env.tasks import get_task
    from evl_bench.world.draw import plot_plan
    from evl_bench.world.house import generate_house
    from evl_bench.world.navigation import NavGrid
    from evl_bench.world.render import get_renderer

    traj = trajectory_of(record)
    spec = generate_house(record["house_seed"], size=get_task(record["task_id"]).house_size)
    nav = NavGrid.from_house(spec)
    refs = reference_poses(record, nav)
    camera = CameraConfig(width=thumb, height=thumb)
    shown = thumb_steps(traj.annotated)
    scene = get_renderer().load(spec, camera)
    thumbs = [scene.render(traj.pose_at(s)).rgb for s in shown]

    fig = plt.figure(figsize=(9, 9 * spec.depth / spec.width + (2.2 if thumbs else 0.6)))
    rows = (spec.depth / spec.width * 4, 1.0) if thumbs else (1.0,)
    gs = fig.add_gridspec(len(rows), 1, height_ratios=rows)
    ax = fig.add_subplot(gs[0])
    plot_plan(ax, spec)
    xy = np.array([[p.x, p.y] for p in [traj.start, *traj.poses]])
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    line = LineCollection(list(segments), cmap="viridis", lw=2.0, zorder=6)
    line.set_array(np.arange(1, len(xy)))
    ax.add_collection(line)
    fig.colorbar(line, ax=ax, orientation="horizontal", fraction=0.04, pad=0.06, label="step")
    ax.scatter(
        [p.x for p in refs], [p.y for p in refs], marker="^", s=14, c="0.3", zorder=6, label="reference views"
    )
    if traj.collected:
        c = [traj.pose_at(s) for s in traj.collected]
        ax.scatter([p.x for p in c], [p.y for p in c], marker="s", s=70, fc="none", ec="tab:blue", lw=1.2, zorder=10,
                   label="Collect")  # fmt: skip
    if traj.collisions:
        c = [traj.pose_at(s) for s in traj.collisions]
        ax.scatter(
            [p.x for p in c], [p.y for p in c], marker="x", s=40, c="tab:red", zorder=12, label="collision"
        )
    for k, s in enumerate(traj.annotated):
        p = traj.pose_at(s)
        _cone(ax, p, camera.fovy_deg, "tab:orange")
        ax.scatter([p.x], [p.y], marker="o", s=30, c="tab:orange", ec="k", lw=0.5, zorder=9,
                   label="Annotate (view cone)" if k == 0 else None)  # fmt: skip
        if s in shown:
            ax.annotate(str(shown.index(s) + 1), (p.x, p.y), xytext=(3, 3), textcoords="offset points",
                        fontsize=7, weight="bold", zorder=10)  # fmt: skip
    ax.scatter([traj.start.x], [traj.start.y], marker="*", s=160, c="gold", ec="k", zorder=11, label="start")
    m = record["metrics"]
    ax.set_title(
        f"{record['agent']} · {record['task_id']} {record['split']} episode {record['episode']} "
        f"(house {record['house_seed']}, start {record['start_index']}): {record['n_steps']} steps, "
        f"{record['n_annotations']} Annotate, {record['n_collects']} Collect, {len(traj.collisions)} "
        f"collision{'' if len(traj.collisions) == 1 else 's'}; final mIoU {m.get('miou', float('nan')):.3f}",
        fontsize=8,
        pad=16,
    )
    classes = ax.get_legend()  # plot_plan's, of the classes (upper right, outside the plan)
    handles, labels = ax.get_legend_handles_labels()
    # the markers' legend in one row between the title and the plan: the classes' fill the right side
    ax.legend(handles, labels, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(labels),
              frameon=False, handletextpad=0.3, columnspacing=1.2)  # fmt: skip
    if classes is not None:
        ax.add_artist(classes)
    if thumbs:
        strip = fig.add_subplot(gs[1])
        gap = np.full((thumb, max(2, thumb // 16), 3), 255, np.uint8)
        strip.imshow(np.concatenate([x for t in thumbs for x in (t, gap)][:-1], axis=1))
        strip.set_xticks([(k + 0.5) * (thumb + gap.shape[1]) for k in range(len(thumbs))])
        strip.set_xticklabels([f"{k + 1}: step {s}" for k, s in enumerate(shown)], fontsize=6)
        strip.set_yticks([])
        more = (
            f" ({len(shown)} of {len(traj.annotated)}, evenly spaced)"
            if len(shown) < len(traj.annotated)
            else ""
        )
        strip.set_title(f"annotated views{more}, RGB", fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
