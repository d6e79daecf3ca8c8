"""Pictures of a house: a top-down floor plan coloured by class, and first-person RGB / class / depth views."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from evl_bench.taxonomy import CLASS_ID, MPCAT40, UNKNOWN, palette
from evl_bench.world.geometry import CameraConfig, Pose2D
from evl_bench.world.house import HouseSpec


def label_colors(labels: np.ndarray) -> np.ndarray:
    """(H, W) class ids -> (H, W, 3) uint8 colours (UNKNOWN black)."""
    lut = np.zeros((256, 3), np.uint8)
    lut[: len(MPCAT40)] = palette()
    return lut[labels]


def depth_colors(depth: np.ndarray, max_m: float = 8.0) -> np.ndarray:
    """Depth in metres -> grey uint8 image (near dark, far bright)."""
    g = (np.clip(depth / max_m, 0.0, 1.0) * 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


def clearance(spec: HouseSpec, x: float, y: float) -> float:
    """Distance from (x, y) to the nearest blocking footprint or the edge of the floor (0 outside)."""
    if not any(x0 <= x <= x1 and y0 <= y <= y1 for x0, y0, x1, y1 in spec.floor_rects()):
        return 0.0
    best = math.inf
    for cx, cy, hx, hy, yaw in spec.footprints():
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * (x - cx) + s * (y - cy), -s * (x - cx) + c * (y - cy)
        best = min(best, math.hypot(max(abs(lx) - hx, 0.0), max(abs(ly) - hy, 0.0)))
    return best


def view_poses(spec: HouseSpec, n: int = 4, min_clearance: float = 0.25) -> list[Pose2D]:
    """Up to n free poses, one per room (largest rooms first), each looking across its room."""
    order = sorted(range(len(spec.rooms)), key=lambda i: -spec.rooms[i].area)
    out = []
    for i in order:
        x0, y0, x1, y1 = spec.rooms[i].rect
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        best = None
        for fx, fy in [
            (0.2, 0.2),
            (0.8, 0.8),
            (0.2, 0.8),
            (0.8, 0.2),
            (0.5, 0.2),
            (0.2, 0.5),
            (0.5, 0.8),
            (0.8, 0.5),
            (0.5, 0.5),
        ]:
            px, py = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
            if clearance(spec, px, py) >= min_clearance:
                best = (px, py)
                break
        if best is None:
            continue
        far = (x0 if best[0] > cx else x1, y0 if best[1] > cy else y1)
        yaw = math.atan2(far[1] - best[1], far[0] - best[0]) if (best[0], best[1]) != (cx, cy) else 0.0
        out.append(Pose2D(round(best[0], 3), round(best[1], 3), round(yaw, 4)))
        if len(out) == n:
            break
    return out


def _nav_grid(spec: HouseSpec):
    try:
        from evl_bench.world.navigation import NavGrid
    except ImportError:
        return None
    return NavGrid.from_house(spec)


def plot_plan(ax, spec: HouseSpec, nav=None, legend: str = "right") -> None:
    """Draw the floor plan on a matplotlib axis: floor, walls, furniture by class, navigable cells; the
    classes' legend outside the plan, right of it (``legend="right"``) or under it (``"below"``, where
    something else stands to its right)."""
    from matplotlib.patches import Patch, Polygon, Rectangle

    pal = np.array(palette()) / 255.0
    for x0, y0, x1, y1 in spec.floor_rects():
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=pal[CLASS_ID["floor"]] * 0.4 + 0.6, lw=0))
    if nav is not None:
        h, w = nav.free.shape
        rgba = np.zeros((h, w, 4))
        rgba[nav.free] = (0.2, 0.8, 0.3, 0.35)
        ox, oy = nav.origin
        ax.imshow(
            rgba,
            origin="lower",
            extent=(ox, ox + w * nav.cell, oy, oy + h * nav.cell),
            interpolation="nearest",
            zorder=1,
        )
    for x0, y0, x1, y1 in spec.wall_rects():
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=pal[CLASS_ID["wall"]], lw=0, zorder=3))
    seen = {"floor", "wall"}
    for g in sorted(spec.groups, key=lambda g: g.height):
        cls = g.parts[0].cls
        seen.add(cls)
        c, s = math.cos(g.yaw), math.sin(g.yaw)
        corners = [
            (g.x + c * a - s * b, g.y + s * a + c * b)
            for a, b in ((-g.hx, -g.hy), (g.hx, -g.hy), (g.hx, g.hy), (-g.hx, g.hy))
        ]
        ax.add_patch(
            Polygon(
                corners,
                closed=True,
                fc=pal[CLASS_ID[cls]],
                ec="k",
                lw=0.3,
                alpha=1.0 if g.blocks else 0.6,
                zorder=4,
            )
        )
    for r in spec.rooms:
        x0, y0, x1, y1 = r.rect
        ax.text(
            (x0 + x1) / 2,
            (y0 + y1) / 2,
            r.type.replace("_", " "),
            ha="center",
            va="center",
            fontsize=7,
            zorder=5,
            bbox={"fc": "w", "alpha": 0.6, "lw": 0},
        )
    ax.set_xlim(-0.3, spec.width + 0.3)
    ax.set_ylim(-0.3, spec.depth + 0.3)
    ax.set_aspect("equal")
    ax.set_title(
        f"house {spec.seed} ({spec.size}): {spec.width * spec.depth:.0f} m2, {len(spec.rooms)} rooms",
        fontsize=9,
    )
    handles = [Patch(color=pal[CLASS_ID[c]], label=c) for c in sorted(seen, key=CLASS_ID.__getitem__)]
    if nav is not None:
        handles.append(Patch(color=(0.2, 0.8, 0.3, 0.35), label="navigable"))
    if legend == "below":
        ax.legend(handles=handles, fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=5,
                  frameon=False, handlelength=1.2, columnspacing=1.0)  # fmt: skip
    else:
        ax.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)


def render_views(spec: HouseSpec, poses: list[Pose2D], size: int = 256) -> list[np.ndarray]:
    """For each pose an image row [RGB | class colours | depth]."""
    from evl_bench.world.render import get_renderer

    scene = get_renderer().load(spec, CameraConfig(width=size, height=size))
    rows = []
    for p in poses:
        f = scene.render(p)
        if (f.labels == UNKNOWN).any():
            raise RuntimeError(f"background visible from {p}")
        rows.append(np.concatenate([f.rgb, label_colors(f.labels), depth_colors(f.depth)], axis=1))
    return rows


def draw_house(spec: HouseSpec, out_dir: str | Path, n_views: int = 4, size: int = 256) -> dict[str, Path]:
    """Write plan.png, views.png and house.png (plan + views) for a house; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    nav = _nav_grid(spec)
    fig, ax = plt.subplots(figsize=(7, 7 * spec.depth / spec.width + 0.6))
    plot_plan(ax, spec, nav)
    paths = {"plan": out / "plan.png", "views": out / "views.png", "house": out / "house.png"}
    fig.savefig(paths["plan"], dpi=120, bbox_inches="tight")
    plt.close(fig)
    poses = view_poses(spec, n_views)
    rows = render_views(spec, poses, size)
    views = np.concatenate(rows, axis=0)
    Image.fromarray(views).save(paths["views"])
    fig = plt.figure(figsize=(14, 8))
    gs = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.1))
    ax = fig.add_subplot(gs[0])
    plot_plan(ax, spec, nav, legend="below")  # the views stand right of the plan
    for k, p in enumerate(poses):
        ax.annotate(
            "",
            xy=(p.x + 0.8 * math.cos(p.yaw), p.y + 0.8 * math.sin(p.yaw)),
            xytext=(p.x, p.y),
            arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.5},
            zorder=6,
        )
        ax.text(p.x, p.y, str(k + 1), fontsize=9, zorder=7, color="k", weight="bold")
    ax2 = fig.add_subplot(gs[1])
    ax2.imshow(views)
    ax2.set_axis_off()
    ax2.set_title("views 1..n: RGB | mpcat40 class | depth (0-8 m)", fontsize=9)
    fig.savefig(paths["house"], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths
