"""The report's pictures, drawn by the packages that own them and kept in a content-keyed cache.

An image's file name is its kind and 16 hex digits of the sha256 of what decides it: its inputs
(records, house seed and size), its drawing parameters, and the source of the modules that draw
that kind (``fingerprint``). A rebuild draws only the images whose name is new; images no page
names any more are removed at the end of a build (:meth:`ImageCache.prune`).

SAPIEN renders the trajectory maps' thumbnails and the houses' views (the render device; one
renderer per process); the figures and floor plans are matplotlib only.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Per kind of image, the modules whose source decides how it looks (with this one): a change to one
#: draws the images of that kind again, and only those.
_CURVES = ("evl_bench.scoring.curves", "evl_bench.scoring.palette", "evl_bench.scoring.stats")
DRAWING_MODULES = {
    "trajectory": ("evl_bench.results.trajectory", "evl_bench.world.draw"),
    "figures": _CURVES,
    "agent-curves": _CURVES,
    "plan": ("evl_bench.world.draw",),
    "house": ("evl_bench.world.draw",),
}
IMG_DIR = "img"
VIEW_SIZE = 128  # house views, pixels
N_VIEWS = 3
THUMB = 72  # trajectory maps' thumbnails, pixels


def fingerprint(kind: str) -> str:
    """sha256 over the source of the modules that draw ``kind`` (:data:`DRAWING_MODULES`, and this
    module) and the world's version."""
    import importlib

    from evl_bench.world.version import WORLD_VERSION

    h = hashlib.sha256(str(WORLD_VERSION).encode())
    for name in (*DRAWING_MODULES[kind], __name__):
        h.update(Path(importlib.import_module(name).__file__ or "").read_bytes())
    return h.hexdigest()


def content_key(*parts: Any) -> str:
    """16 hex digits of the sha256 of ``parts`` as canonical JSON."""
    data = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str).encode()
    return hashlib.sha256(data).hexdigest()[:16]


class ImageCache:
    """Images under ``<out>/img``, named ``<kind>-<key>.png``."""

    def __init__(self, out: Path) -> None:
        self.dir = out / IMG_DIR
        self.dir.mkdir(parents=True, exist_ok=True)
        self.code = {kind: fingerprint(kind) for kind in DRAWING_MODULES}
        self.used: set[str] = set()
        self.drawn = 0
        self.reused = 0

    def get(self, kind: str, inputs: Any, draw: Callable[[Path], None]) -> str:
        """The file name (under ``img/``) of the image of ``kind`` and ``inputs``; ``draw(path)`` writes
        it when the cache has none."""
        name = f"{kind}-{content_key(kind, inputs, self.code[kind])}.png"
        self.used.add(name)
        path = self.dir / name
        if path.is_file():
            self.reused += 1
            return name
        tmp = path.with_suffix(".tmp.png")
        draw(tmp)
        tmp.replace(path)  # never a half-written image under the final name
        self.drawn += 1
        return name

    def get_many(self, kind: str, inputs: Any, draw: Callable[[Path], list[Path]]) -> list[str]:
        """Like :meth:`get` for a drawing that writes several images into a folder (``draw(folder)``
        returns their paths); a manifest ``<kind>-<key>.json`` lists them."""
        stem = f"{kind}-{content_key(kind, inputs, self.code[kind])}"
        manifest = self.dir / f"{stem}.json"
        names = json.loads(manifest.read_text()) if manifest.is_file() else None
        if names is not None and all((self.dir / n).is_file() for n in names):
            self.used.update([manifest.name, *names])
            self.reused += len(names)
            return list(names)
        with tempfile.TemporaryDirectory(prefix="evl-report-") as tmp:
            names = []
            for src in draw(Path(tmp)):
                names.append(f"{stem}-{src.name}")
                shutil.move(src, self.dir / names[-1])
        manifest.write_text(json.dumps(names))
        self.used.update([manifest.name, *names])
        self.drawn += len(names)
        return names

    def prune(self) -> int:
        """Remove the cached files this build did not use; returns how many."""
        stale = [p for p in self.dir.iterdir() if p.is_file() and p.name not in self.used]
        for p in stale:
            p.unlink()
        return len(stale)


def _figure(width: float, height: float, ncols: int = 1) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(1, ncols, figsize=(width, height), constrained_layout=True)


def _save(fig: Any, path: Path, dpi: int = 90) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)


def curve_figures(records: list[dict[str, Any]], n_boot: int) -> Callable[[Path], list[Path]]:
    """A ``draw`` of the leaderboard's curve figures (``scoring.curves.write_curves``: mIoU and accuracy
    against steps and against annotations) of ``records``: a task split's, or one agent's in it."""
    from evl_bench.scoring.curves import write_curves

    def draw(folder: Path) -> list[Path]:
        return write_curves(records, folder, n_boot=n_boot)

    return draw


def draw_plan(spec: Any, path: Path) -> None:
    """A house's floor plan coloured by class, with its navigable cells (``world.draw.plot_plan``)."""
    from evl_bench.world.draw import plot_plan
    from evl_bench.world.navigation import NavGrid

    fig, ax = _figure(8, 8 * spec.depth / spec.width + 0.4)
    plot_plan(ax, spec, NavGrid.from_house(spec))
    _save(fig, path, dpi=100)


def draw_house_sheet(spec: Any, path: Path) -> None:
    """A house's floor plan with a few numbered first-person views beside it, each a row RGB | class |
    depth (``world.draw.draw_house``'s ``house.png``; renders)."""
    from evl_bench.world.draw import draw_house

    with tempfile.TemporaryDirectory(prefix="evl-report-") as tmp:
        sheet = draw_house(spec, tmp, n_views=N_VIEWS, size=VIEW_SIZE)["house"]
        shutil.move(sheet, path)


def draw_trajectory_map(record: dict[str, Any], path: Path) -> None:
    """The episode's trajectory map (``results.trajectory.draw_trajectory``)."""
    from evl_bench.results.trajectory import draw_trajectory

    draw_trajectory(record, path, thumb=THUMB)
