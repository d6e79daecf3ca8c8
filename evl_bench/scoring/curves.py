"""mIoU and accuracy curves against steps and against annotations (the paper's figures 4 and 5).

Each episode's ``curve`` points are read as a step function onto a common integer grid (the value
at step s is the last measurement at or before s; likewise over ``n_ann``), held at its last value
after the episode ended (as the leaderboard's AUC holds it). An agent's line is the mean over its
scored episodes with a 95 % bootstrap band that resamples houses, as the leaderboard's intervals
do; it is drawn only where every episode has been measured at least once, so the line is always a
mean over the same episodes, solid up to where the agent's last episode ended and dotted after.

One PNG per (task, split) and x axis, ``<task slug>__<split>__vs_steps.png`` and
``..._vs_annotations.png``, with two panels (mIoU above, pixel accuracy below); each agent keeps
its colour, line style and marker in every figure (:mod:`evl_bench.scoring.palette`), its final
value and short name are written right of the axes at its line's end (nudged apart, never on the
data), and the legend lies below the panels, outside the data, in as many columns as its longest
entry allows. The PNG is cut to what the figure draws (nothing clipped, whatever the names) and its
bytes depend on the records only (fixed dpi, no metadata), so committed figures regenerate byte for
byte.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.backends.backend_agg import RendererAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.font_manager import FontProperties  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from PIL import Image  # noqa: E402

from evl_bench.env.tasks import task_slug  # noqa: E402
from evl_bench.runner.records import SCORED  # noqa: E402
from evl_bench.scoring import checks, stats  # noqa: E402
from evl_bench.scoring.leaderboard import MAP_KEYS  # noqa: E402
from evl_bench.scoring.palette import agent_colour, agent_linestyle, agent_marker, short_name  # noqa: E402
from evl_bench.scoring.tables import by_agent, house_of, sections  # noqa: E402

__all__ = [
    "agent_colour",
    "agent_curves",
    "agent_linestyle",
    "curve_figure",
    "draw_curves",
    "figure_name",
    "render_curves",
    "spread_labels",
    "write_curves",
]

#: x field -> the file name's word for it.
X_AXES = {"step": "steps", "n_ann": "annotations"}
X_LABELS = {"step": "actions taken (steps)", "n_ann": "annotations"}
Y_LABELS = {"acc": "pixel accuracy", "miou": "mIoU"}
#: The panels of a figure, top to bottom.
PANELS = ("miou", "acc")
DPI = 100
WIDTH_IN = 9.6
PANEL_IN = 3.1  # height of one panel
LABEL_PT = 7.5  # end-of-line labels
LEGEND_COLUMNS = 3  # at most
LEGEND_PT = 8.33  # matplotlib's "small" at the default 10 pt
MARKERS_PER_LINE = 8
PAD_IN = 0.12  # white space kept around what the figure draws
PNG_COLOURS = 256


def episode_curve(record: dict[str, Any], x: str, y: str, grid: np.ndarray) -> np.ndarray:
    """The record's ``y`` as a step function of ``x`` on ``grid`` (NaN before its first measurement)."""
    if x not in X_AXES or y not in Y_LABELS:
        raise ValueError(f"x must be one of {list(X_AXES)} and y one of {list(Y_LABELS)}, got {x!r}, {y!r}")
    pts = sorted(record["curve"], key=lambda p: p["step"])
    return stats.step_values([p[x] for p in pts], [p[y] for p in pts], grid, fill=np.nan)


def grid_for(records: list[dict[str, Any]], x: str) -> np.ndarray:
    """Integer grid 0..(largest ``x`` of any curve point)."""
    top = max((p[x] for r in records for p in r["curve"]), default=0)
    return np.arange(0, int(top) + 1)


def _scored(recs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in recs if r["status"] in SCORED and r["curve"]]


def agent_curves(
    records: list[dict[str, Any]],
    x: str,
    y: str,
    grid: np.ndarray,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per agent with scored episodes: (mean, lo, hi) on ``grid``, the band resampling houses
    (:func:`stats.bootstrap_band`); NaN where some episode is not yet measured."""
    out = {}
    for agent, recs in by_agent(records).items():
        ok = _scored(recs)
        if not ok:
            continue
        values = np.stack([episode_curve(r, x, y, grid) for r in ok])
        defined = ~np.isnan(values).any(axis=0)
        m = np.full(grid.shape, np.nan)
        lo, hi = m.copy(), m.copy()
        if defined.any():
            houses = [house_of(r) for r in ok]
            m[defined], lo[defined], hi[defined] = stats.bootstrap_band(
                values[:, defined], n_boot, seed, clusters=houses
            )
        out[agent] = (m, lo, hi)
    return out


def agent_extent(records: list[dict[str, Any]], x: str) -> dict[str, float]:
    """Per agent with scored episodes: the largest ``x`` any of its curves reaches (where its last
    episode ended); its line is held, dotted, after that."""
    return {
        agent: max(p[x] for r in _scored(recs) for p in r["curve"])
        for agent, recs in by_agent(records).items()
        if _scored(recs)
    }


def spread_labels(ys: list[float] | np.ndarray, gap: float, lo: float, hi: float) -> np.ndarray:
    """Label heights as close as possible (least squares) to ``ys`` with at least ``gap`` between any two,
    kept in [lo, hi] where they fit (the gap shrinks where they do not); the order of ``ys`` is kept.

    With the labels sorted, ``p[i] - i * gap`` must be non-decreasing: the isotonic (pool adjacent
    violators) fit of ``ys[i] - i * gap`` gives the closest such heights.
    """
    ys = np.asarray(ys, dtype=float)
    n = ys.size
    if n == 0:
        return ys.copy()
    if n > 1:
        gap = min(gap, (hi - lo) / (n - 1))
    order = np.argsort(ys, kind="stable")
    z = np.clip(ys[order], lo, hi) - gap * np.arange(n)
    blocks: list[list[float]] = []  # [mean, size] of pooled runs
    for v in z:
        blocks.append([float(v), 1.0])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, n2 = blocks.pop()
            m1, n1 = blocks.pop()
            blocks.append([(m1 * n1 + m2 * n2) / (n1 + n2), n1 + n2])
    fitted = np.concatenate([np.full(int(size), mean) for mean, size in blocks]) + gap * np.arange(n)
    fitted += max(0.0, lo - fitted[0]) - max(0.0, fitted[-1] - hi)  # shift a run that left [lo, hi]
    out = np.empty(n)
    out[order] = fitted
    return out


def _label_gap(ax: Axes) -> float:
    """One label's height (with some air) as a fraction of the axes' height."""
    fig = ax.get_figure(root=True)
    if fig is None:
        raise ValueError("the axes belong to no figure")
    return LABEL_PT * 1.25 / 72 * fig.dpi / ax.bbox.height


def draw_curves(
    ax: Axes,
    records: list[dict[str, Any]],
    x: str,
    y: str,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    titles: dict[str, str] | None = None,
) -> dict[str, float]:
    """Draw one line per agent (with its band) of ``y`` against ``x`` on ``ax``, in the agent's colour
    and style, labelled ``"<final value> <agent>"`` just right of the axes; ``titles`` (agent -> legend
    text, default the name) label the lines. Returns each agent's final value.

    Set the axes' position before calling: the labels are spaced by the axes' height.
    """
    grid = grid_for(records, x)
    end = agent_extent(records, x)
    finals: dict[str, float] = {}
    for agent, (m, lo, hi) in agent_curves(records, x, y, grid, n_boot, seed).items():
        colour, style = agent_colour(agent), agent_linestyle(agent)
        own = grid <= end[agent]
        label = (titles or {}).get(agent, agent)
        every = max(1, int(own.sum()) // MARKERS_PER_LINE)
        ax.plot(grid[own], m[own], drawstyle="steps-post", color=colour, linestyle=style, lw=1.4, label=label,
                marker=agent_marker(agent), markersize=4.5, markevery=(_marker_offset(agent, every), every))  # fmt: skip
        ax.fill_between(grid[own], lo[own], hi[own], step="post", alpha=0.15, color=colour, linewidth=0)
        held = grid >= end[agent]
        if held.sum() > 1:
            ax.plot(
                grid[held], m[held], color=colour, linestyle=":", lw=1.0, alpha=0.7, label=f"_{label} held"
            )
        if not np.isnan(m[-1]):
            finals[agent] = float(m[-1])
    ax.set_xlim(0, max(int(grid[-1]), 1))
    ax.set_xlabel(X_LABELS[x])
    ax.set_ylabel(Y_LABELS[y])
    ax.grid(alpha=0.3)
    _label_ends(ax, finals)
    return finals


def _marker_offset(agent: str, every: int) -> int:
    """Where an agent's markers start (a function of its name), so that lines of one recipe do not
    stack their markers at the same steps."""
    return int.from_bytes(hashlib.sha256(agent.encode()).digest()[:4], "big") % every


def _label_ends(ax: Axes, finals: dict[str, float]) -> None:
    """Write each final value and agent's short name right of the axes at its line's end, nudged apart."""
    if not finals:
        return
    y0, y1 = ax.get_ylim()
    frac = [(v - y0) / (y1 - y0) for v in finals.values()]
    heights = spread_labels(frac, _label_gap(ax), -0.04, 1.04)
    for (agent, value), f, h in zip(finals.items(), frac, heights, strict=True):
        ax.annotate(
            plain(f"{value:.3f} {short_name(agent)}"),
            xy=(1.0, f),
            xycoords="axes fraction",
            xytext=(1.035, h),
            textcoords="axes fraction",
            va="center_baseline",
            fontsize=LABEL_PT,
            color=agent_colour(agent),
            arrowprops={
                "arrowstyle": "-",
                "color": agent_colour(agent),
                "lw": 0.6,
                "shrinkA": 0,
                "shrinkB": 1,
            },
            annotation_clip=False,
        )


def _reference_views(task_id: str, task_hash: str) -> str:
    task = checks.registered_task(task_id, task_hash)
    return f"the {task.n_reference} reference views" if task is not None else "the reference views"


def legend_title(agent: str, records: list[dict[str, Any]], scored: int, n: int) -> str:
    """The agent's legend entry: its name, ``(floor plan)`` if it used the floor plan (the
    leaderboard ranks it apart) and ``(only k of n episodes)`` if its records miss episodes."""
    notes = ["floor plan"] if any(MAP_KEYS & set(r["privileged"]) for r in records) else []
    notes += [f"only {scored} of {n} episodes"] if scored < n else []
    return plain(agent + (f" ({'; '.join(notes)})" if notes else ""))


def plain(text: str) -> str:
    """``text`` as matplotlib shows it literally: an agent's name is never read as mathtext (``$``)."""
    return text.replace("$", r"\$")


def figure_name(task_id: str, split: str, x: str) -> str:
    """``evl__FixedSteps-v0__test__vs_steps.png`` (a challenge split ``challenge:r1`` as ``challenge-r1``)."""
    return f"{task_slug(task_id)}__{split.replace(':', '-')}__vs_{X_AXES[x]}.png"


def curve_figure(
    records: list[dict[str, Any]], x: str, n_boot: int = stats.N_BOOT, seed: int = stats.SEED
) -> Figure:
    """The figure of one (task, split)'s records against ``x``: mIoU above, pixel accuracy below."""
    r0 = records[0]
    task_id, split, task_hash = r0["task_id"], r0["split"], r0["task_hash"]
    n = checks.episode_count(task_id, task_hash, split)
    agents = by_agent(records)
    counts = {a: checks.completeness(recs, n) for a, recs in agents.items() if _scored(recs)}
    n_shown = n if n is not None else max((c.scored for c in counts.values()), default=0)
    titles = {a: legend_title(a, agents[a], c.scored, n_shown) for a, c in counts.items()}
    houses = {house_of(r) for recs in agents.values() for r in _scored(recs)}
    extent = agent_extent(records, x)
    any_held = any(e < max(extent.values()) for e in extent.values())  # False for no scored episode
    ncol = legend_columns([*titles.values(), BAND_TEXT, *([HELD_TEXT] if any_held else [])])
    n_rows = math.ceil((len(counts) + 1 + any_held) / ncol)
    top_in, gap_in, bottom_in = 0.75, 0.25, 0.65 + 0.2 * n_rows
    height = top_in + 2 * PANEL_IN + gap_in + bottom_in
    fig = plt.figure(figsize=(WIDTH_IN, height), dpi=DPI)
    left, width = 0.75 / WIDTH_IN, 1 - (0.75 + 2.55) / WIDTH_IN
    axes = []
    for i in range(2):
        bottom = bottom_in + (1 - i) * (PANEL_IN + gap_in)
        axes.append(fig.add_axes((left, bottom / height, width, PANEL_IN / height)))
    axes[0].sharex(axes[1])
    finals = {}
    for ax, y in zip(axes, PANELS, strict=True):
        ax.set_ylabel(Y_LABELS[y])
        finals[y] = draw_curves(ax, records, x, y, n_boot, seed, titles)
    axes[0].set_ylabel(f"mIoU on {_reference_views(task_id, task_hash)}")
    axes[0].tick_params(labelbottom=False)
    axes[0].set_xlabel("")
    fig.suptitle(
        f"{task_id} · {split} split ({n_shown} episodes, {len(houses)} houses)",
        x=left + width / 2,
        y=1 - 0.18 / height,
        fontsize="large",
    )
    fig.text(
        left + width / 2,
        1 - 0.48 / height,
        "mean over episodes; shaded: 95 % bootstrap band over houses; labels: value at the right edge",
        ha="center",
        fontsize="small",
        color="#444444",
    )
    _legend(fig, axes[0], finals["miou"], titles, any_held, ncol)
    return fig


def legend_columns(texts: list[str], width_in: float = WIDTH_IN) -> int:
    """How many legend columns (at most :data:`LEGEND_COLUMNS`) fit the figure's width with the widest
    of ``texts`` in each: a column is a handle, its pad, the text and the spacing to the next."""
    prop = FontProperties(size=LEGEND_PT)
    renderer = RendererAgg(1, 1, DPI)
    widest = max(renderer.get_text_width_height_descent(t, prop, ismath=False)[0] for t in texts)
    em = LEGEND_PT * DPI / 72
    column = widest + (2.0 + 0.8 + 2.0) * em  # matplotlib's handlelength, handletextpad, columnspacing
    return max(1, min(LEGEND_COLUMNS, int((width_in - 0.2) * DPI // column)))


BAND_TEXT = "95 % band (houses resampled)"
HELD_TEXT = "after the agent's last episode ended: held"


def _legend(
    fig: Figure, ax: Axes, finals: dict[str, float], titles: dict[str, str], any_held: bool, ncol: int
) -> None:
    """One legend for both panels, below them: the agents by final mIoU (best first), the band and,
    where some line ends early, the held part."""
    lines = {line.get_label(): line for line in ax.get_lines()}
    order = sorted(titles, key=lambda a: (-finals.get(a, -math.inf), a))
    handles: list[Any] = [lines[titles[a]] for a in order if titles[a] in lines]
    handles.append(Patch(color="#999999", alpha=0.3, label=BAND_TEXT))
    if any_held:
        handles.append(Line2D([], [], color="#666666", linestyle=":", label=HELD_TEXT))
    fig.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0.01, 0.01),
        ncol=ncol,
        fontsize=LEGEND_PT,
        frameon=False,
    )


def _png(fig: Figure) -> bytes:
    """The figure as PNG bytes, cut to what it draws with :data:`PAD_IN` around (so that no label or
    legend entry is clipped, however long), its colours reduced to a 256-colour palette (a third of the
    size; the lines, bands and text use far fewer colours), without metadata."""
    drawn = io.BytesIO()
    fig.savefig(drawn, format="png", dpi=DPI, bbox_inches="tight", pad_inches=PAD_IN, facecolor="white")
    plt.close(fig)
    image = (
        Image.open(drawn)
        .convert("RGB")
        .quantize(PNG_COLOURS, Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    )
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def render_curves(
    records: list[dict[str, Any]], n_boot: int = stats.N_BOOT, seed: int = stats.SEED
) -> dict[str, bytes]:
    """File name (:func:`figure_name`) -> PNG bytes, for each (task, split) and x axis, in sorted
    section order (steps before annotations)."""
    return {
        figure_name(task_id, split, x): _png(curve_figure(recs, x, n_boot, seed))
        for (task_id, split), recs in sections(records).items()
        for x in X_AXES
    }


def write_curves(
    records: list[dict[str, Any]],
    out_dir: str | os.PathLike,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    check: bool = False,
) -> list[Path]:
    """Write :func:`render_curves` into ``out_dir``; returns the paths written, in order. With ``check``,
    write nothing and return the paths whose file is missing or differs (stale figures)."""
    out_dir = Path(out_dir)
    if not check:
        out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in render_curves(records, n_boot, seed).items():
        path = out_dir / name
        same = path.is_file() and path.read_bytes() == data
        if check and not same:
            paths.append(path)
        elif not check:
            if not same:
                path.write_bytes(data)
            paths.append(path)
    return paths
