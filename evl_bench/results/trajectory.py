"""Trajectory maps (the paper's Fig. 3 and 6): where an agent went in one episode and what it chose to
annotate, drawn from a schema-2 record's path with no retraining.

The floor plan coloured by class (``world.draw.plot_plan``), zoomed to where the episode happened
(:func:`zoom_box`: the path, its views and the reference views, with a margin), with the whole house
beside it as context (the zoomed part framed); on the plan the path coloured by time, the start, the
annotated views (numbered markers with their view cone; the numbers placed by :func:`place_labels`
so that they neither overlap nor leave the map), the collected views, the collisions and the
episode's reference views; under it a strip of the annotated views' RGB thumbnails, rendered at the
recorded poses. Schema-1 records hold no path: :class:`NoPath`.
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
ZOOM_MARGIN_M = CONE_M + 0.4  # around what the episode drew
ZOOM_MIN_M = 3.0  # the zoomed map spans at least this much each way
LABEL_PT = 7  # the annotations' numbers
#: Where a number may stand from its marker, in points, tried in this order (near first).
LABEL_OFFSETS = tuple(
    (round(r * math.cos(math.radians(a)), 2), round(r * math.sin(math.radians(a)), 2))
    for r in (7.0, 12.0, 18.0, 26.0)
    for a in (45, 135, -45, -135, 90, 0, 180, -90)
)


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


Box = tuple[float, float, float, float]  # x0, y0, x1, y1


def zoom_box(points: Iterable[tuple[float, float]], house: Box, margin: float = ZOOM_MARGIN_M,
             min_span: float = ZOOM_MIN_M) -> Box:  # fmt: skip
    """The part of the house a map shows: the bounding box of ``points`` with ``margin`` around, at least
    ``min_span`` wide and deep (grown about its centre), shifted into ``house`` and no larger than it."""
    xs, ys = zip(*points, strict=True)
    box = []
    for lo, hi, h0, h1 in ((min(xs), max(xs), house[0], house[2]), (min(ys), max(ys), house[1], house[3])):
        lo, hi = lo - margin, hi + margin
        if hi - lo < min_span:
            mid = (lo + hi) / 2
            lo, hi = mid - min_span / 2, mid + min_span / 2
        span = min(hi - lo, h1 - h0)
        lo = min(max(lo, h0), h1 - span)
        box.append((lo, lo + span))
    (x0, x1), (y0, y1) = box
    return (x0, y0, x1, y1)


def _overlaps(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def place_labels(
    anchors: list[tuple[float, float]],
    sizes: list[tuple[float, float]],
    bounds: Box,
    offsets: tuple[tuple[float, float], ...],
    keep_clear: list[Box] = (),  # type: ignore[assignment]
) -> list[tuple[float, float]]:
    """For each label (in order), the first of ``offsets`` from its anchor at which its box (``sizes``:
    width, height, centred there) lies inside ``bounds`` and overlaps no label placed before it nor a
    box of ``keep_clear`` (e.g. the markers); where none does, the offset whose box overlaps the fewest,
    moved inside ``bounds``. All in one unit (display pixels)."""
    placed: list[Box] = []
    out = []
    for (ax_, ay), (w, h) in zip(anchors, sizes, strict=True):

        def box(o: tuple[float, float], ax_: float = ax_, ay: float = ay, w: float = w, h: float = h) -> Box:
            return (ax_ + o[0] - w / 2, ay + o[1] - h / 2, ax_ + o[0] + w / 2, ay + o[1] + h / 2)

        def inside(b: Box) -> bool:
            return b[0] >= bounds[0] and b[1] >= bounds[1] and b[2] <= bounds[2] and b[3] <= bounds[3]

        def clashes(b: Box) -> int:
            return sum(_overlaps(b, o) for o in (*placed, *keep_clear))

        best = next((o for o in offsets if inside(box(o)) and not clashes(box(o))), None)
        if best is None:
            o = min(offsets, key=lambda o: (clashes(box(o)), not inside(box(o))))
            b = box(o)
            dx = max(bounds[0] - b[0], 0.0) - max(b[2] - bounds[2], 0.0)
            dy = max(bounds[1] - b[1], 0.0) - max(b[3] - bounds[3], 0.0)
            best = (o[0] + dx, o[1] + dy)
        placed.append(box(best))
        out.append(best)
    return out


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


def _number_annotations(fig: Any, ax: Any, numbered: list[Pose2D], annotated: list[Pose2D]) -> None:
    """Write 1..n next to the ``numbered`` views (the strip's), each where it overlaps no other number
    nor an annotated view's marker and stays inside the map (:func:`place_labels`), with a leader line
    when it had to stand off."""
    ax.apply_aspect()  # the map's final box (equal aspect), before positions are read
    to_px = ax.transData.transform
    px_per_pt = fig.dpi / 72
    anchors = [tuple(to_px((p.x, p.y))) for p in numbered]
    marker = 3.5 * px_per_pt
    clear = [
        (x - marker, y - marker, x + marker, y + marker) for x, y in (to_px((p.x, p.y)) for p in annotated)
    ]
    sizes = [((0.62 * len(str(k + 1)) + 1.0) * LABEL_PT * px_per_pt, 1.8 * LABEL_PT * px_per_pt)
             for k in range(len(numbered))]  # fmt: skip
    b = ax.bbox
    offsets = tuple((dx * px_per_pt, dy * px_per_pt) for dx, dy in LABEL_OFFSETS)
    placed = place_labels(anchors, sizes, (b.x0 + 2, b.y0 + 2, b.x1 - 2, b.y1 - 2), offsets, clear)
    for k, (p, (dx, dy)) in enumerate(zip(numbered, placed, strict=True)):
        far = math.hypot(dx, dy) > 8 * px_per_pt
        ax.annotate(str(k + 1), (p.x, p.y), xytext=(dx / px_per_pt, dy / px_per_pt), textcoords="offset points",
                    ha="center", va="center", fontsize=LABEL_PT, weight="bold", zorder=13,
                    arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "k", "shrinkA": 0, "shrinkB": 2} if far else None,
                    bbox={"fc": "w", "ec": "none", "alpha": 0.7, "pad": 0.4})  # fmt: skip


def draw_trajectory(record: dict[str, Any], out: str | os.PathLike, thumb: int = 96) -> Path:
    """Write the episode's trajectory map as a PNG at ``out`` (see the module docstring); returns it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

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

    xy = np.array([[p.x, p.y] for p in [traj.start, *traj.poses]])
    box = zoom_box(
        [*map(tuple, xy), *((p.x, p.y) for p in refs)], (-0.3, -0.3, spec.width + 0.3, spec.depth + 0.3)
    )
    map_w = 6.2  # inches: the zoomed map's column
    map_h = float(np.clip(map_w * (box[3] - box[1]) / (box[2] - box[0]), 3.2, 7.5))
    strip_h = min(1.25, 8.3 / max(len(thumbs), 1) / 1.07)  # the strip's images, 8.3 in wide
    fig = plt.figure(figsize=(9, map_h + (strip_h + 0.9 if thumbs else 0.3) + 0.9))
    rows = (map_h, strip_h) if thumbs else (map_h,)
    gs = fig.add_gridspec(len(rows), 1, height_ratios=rows, hspace=0.12, top=1 - 0.85 / fig.get_figheight(),
                          bottom=0.45 / fig.get_figheight(), left=0.07, right=0.98)  # fmt: skip
    top = gs[0].subgridspec(1, 2, width_ratios=(map_w, 9 - map_w), wspace=0.08)
    side = top[1].subgridspec(3, 1, height_ratios=(1.0, 0.07, 1.6), hspace=0.35)
    ax = fig.add_subplot(top[0])
    plot_plan(ax, spec)
    plan_legend = ax.get_legend()  # the classes: moved beside the map, under the context
    classes = []
    if plan_legend is not None:
        pairs = zip(plan_legend.legend_handles, plan_legend.get_texts(), strict=True)
        classes = [(h, t.get_text()) for h, t in pairs if h is not None]
        plan_legend.remove()
    ax.set_xlim(box[0], box[2])
    ax.set_ylim(box[1], box[3])
    inset = 0.08 * (box[2] - box[0])  # about half a room name's width: no name cut at the edge
    for t in list(ax.texts):  # room names: those not well inside the map go
        x, y = t.get_position()
        if box[0] + inset <= x <= box[2] - inset and box[1] + 0.2 <= y <= box[3] - 0.2:
            t.set_clip_on(True)
        else:
            t.remove()
    ctx = fig.add_subplot(side[0])
    plot_plan(ctx, spec)
    ctx_legend = ctx.get_legend()
    if ctx_legend is not None:
        ctx_legend.remove()
    for t in list(ctx.texts):  # too small to read there
        t.remove()
    ctx.plot(xy[:, 0], xy[:, 1], color="k", lw=0.8, zorder=6)
    ctx.add_patch(Rectangle((box[0], box[1]), box[2] - box[0], box[3] - box[1], fill=False, ec="k", lw=1.2,
                            ls="--", zorder=7))  # fmt: skip
    ctx.set_title("the whole house (dashed: the map)", fontsize=7)
    ctx.tick_params(labelsize=6)
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    line = LineCollection(list(segments), cmap="viridis", lw=2.0, zorder=6)
    line.set_array(np.arange(1, len(xy)))
    ax.add_collection(line)
    cax = fig.add_subplot(side[1])
    fig.colorbar(line, cax=cax, orientation="horizontal")
    cax.set_title("step", fontsize=7)
    cax.tick_params(labelsize=6)
    leg_ax = fig.add_subplot(side[2])
    leg_ax.set_axis_off()
    leg_ax.legend([h for h, _ in classes], [t for _, t in classes], fontsize=6, loc="upper left", ncol=2, frameon=False,
                  handlelength=1.2, columnspacing=0.8, borderaxespad=0.0)  # fmt: skip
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
    _number_annotations(fig, ax, [traj.pose_at(s) for s in shown], [traj.pose_at(s) for s in traj.annotated])
    ax.scatter([traj.start.x], [traj.start.y], marker="*", s=160, c="gold", ec="k", zorder=11, label="start")
    m = record["metrics"]
    agent = str(record["agent"]).replace("$", r"\$")  # shown as typed, never as mathtext
    ax.set_title(
        f"{agent} · {record['task_id']} {record['split']} episode {record['episode']}\n"
        f"house {record['house_seed']}, start {record['start_index']}: {record['n_steps']} steps, "
        f"{record['n_annotations']} Annotate, {record['n_collects']} Collect, {len(traj.collisions)} "
        f"collision{'' if len(traj.collisions) == 1 else 's'}; final mIoU {m.get('miou', float('nan')):.3f}",
        fontsize=8,
        pad=16,
    )
    handles, labels = ax.get_legend_handles_labels()
    # the markers' legend in one row between the title and the plan
    ax.legend(handles, labels, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(labels),
              frameon=False, handletextpad=0.3, columnspacing=1.2)  # fmt: skip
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
