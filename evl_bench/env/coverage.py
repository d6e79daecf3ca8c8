"""What a view shows of a house, as 10 cm voxels: the geometry behind the ``reference_seen`` training
reward of the explore env and the coverage analyses (``benchmarks/analyses/coverage.py``).

Pure numpy on a frame's depth, intrinsics ``K`` and camera-to-world pose (OpenCV convention).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

import numpy as np

VOXEL_M = 0.1


def points(frame: Any, mask: np.ndarray | None = None) -> np.ndarray:
    """World points (N, 3) of a frame's pixels with depth (optionally only those in ``mask``)."""
    h, w = frame.depth.shape
    v, u = np.mgrid[0:h, 0:w]
    keep = frame.depth > 0 if mask is None else (frame.depth > 0) & mask
    z = frame.depth[keep]
    cam = np.linalg.inv(frame.K) @ np.stack([u[keep] + 0.5, v[keep] + 0.5, np.ones_like(z)]) * z
    return (frame.cam_to_world[:3, :3] @ cam + frame.cam_to_world[:3, 3:4]).T


def voxel_ids(frame: Any, mask: np.ndarray | None = None) -> np.ndarray:
    """The voxel (integer x, y, z) of each pixel with depth, (N, 3) int64."""
    return np.floor(points(frame, mask) / VOXEL_M).astype(np.int64)


def voxels(frame: Any, mask: np.ndarray | None = None) -> set[tuple[int, int, int]]:
    """The 10 cm voxels that a frame's pixels (optionally only ``mask``) show."""
    return set(map(tuple, voxel_ids(frame, mask).tolist()))


class ReferenceCoverage:
    """The share of some views' pixels (the reference views) whose voxel has been seen so far.

    ``see(frame)`` adds a view and returns the share it newly covered, so that the gains of an
    episode sum to its final share minus the share of the first view."""

    def __init__(self, references: Iterable[Any]):
        counts: Counter[tuple[int, int, int]] = Counter()
        for frame in references:
            counts.update(map(tuple, voxel_ids(frame).tolist()))
        self._pixels = counts
        self._total = max(sum(counts.values()), 1)
        self._seen: set[tuple[int, int, int]] = set()
        self.share = 0.0

    def see(self, frame: Any) -> float:
        new = voxels(frame) - self._seen
        self._seen |= new
        gain = sum(self._pixels.get(v, 0) for v in new) / self._total
        self.share += gain
        return gain
