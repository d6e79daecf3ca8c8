"""Carry a label map from one view to the next through optical flow (paper, section 3.2)."""

from __future__ import annotations

import numpy as np

from evl_bench.perception.flow import FB_THRESHOLD_PX, fb_consistent, inside_image
from evl_bench.taxonomy import UNKNOWN


def propagate(labels_a: np.ndarray, flow_b_to_a: np.ndarray, valid_b: np.ndarray) -> np.ndarray:
    """Backward warp: pixel p of B takes A's label nearest to ``p + flow_b_to_a(p)``.

    Pixels where ``valid_b`` is False, whose source lies outside A, or whose source is unknown become
    ``UNKNOWN`` (255), so unknown accumulates over successive moves.
    """
    labels_a = np.asarray(labels_a)
    flow = np.asarray(flow_b_to_a, dtype=np.float64)
    valid_b = np.asarray(valid_b, dtype=bool)
    if labels_a.ndim != 2 or flow.shape != labels_a.shape + (2,) or valid_b.shape != labels_a.shape:
        raise ValueError(
            f"need labels_a (H, W), flow (H, W, 2), valid (H, W) of one size; got "
            f"{labels_a.shape}, {flow.shape}, {valid_b.shape}"
        )
    h, w = labels_a.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    x, y = u + flow[..., 0], v + flow[..., 1]
    ok = valid_b & inside_image(x, y, h, w)
    xi = np.where(ok, np.floor(np.where(ok, x, 0.0) + 0.5), 0).astype(np.int64)
    yi = np.where(ok, np.floor(np.where(ok, y, 0.0) + 0.5), 0).astype(np.int64)
    out = np.full((h, w), UNKNOWN, dtype=np.uint8)
    out[ok] = labels_a[yi[ok], xi[ok]]
    return out


def propagate_step(
    labels_a: np.ndarray, flow_ab: np.ndarray, flow_ba: np.ndarray, threshold: float = FB_THRESHOLD_PX
) -> np.ndarray:
    """One move: B's consistency mask (flow_ba checked against flow_ab), then :func:`propagate`."""
    valid_b = fb_consistent(flow_ba, flow_ab, threshold)
    return propagate(labels_a, flow_ba, valid_b)


def unknown_fraction(labels: np.ndarray) -> float:
    """Fraction of pixels labelled ``UNKNOWN`` (the baselines Collect at 0.30, Annotate at 0.85)."""
    labels = np.asarray(labels)
    if labels.size == 0:
        raise ValueError("unknown_fraction of an empty label map")
    return float(np.count_nonzero(labels == UNKNOWN)) / labels.size
