"""The paper's rewards (section 3.3, equations 1-4) as pure functions.

All mIoU values here are the reward's mIoU: over the ``top_k`` (10) classes with most ground-truth
pixels in the episode's reference set.
"""

from __future__ import annotations

import numpy as np


def final_reward(miou_final: float, miou_initial: float) -> float:
    """Eq. 1: R_T = mIoU(S_T, R) - mIoU(S_0, R)."""
    return float(miou_final - miou_initial)


def perception_reward(miou_now: float, miou_before: float, annotate: bool, eps_ann: float) -> float:
    """Eq. 2 (Annotate, with the -eps_ann penalty) and eq. 3 (Collect, no penalty)."""
    return float(miou_now - miou_before - (eps_ann if annotate else 0.0))


def visit_density(position: np.ndarray, visited: np.ndarray, bandwidth_m: float) -> float:
    """p_t(x_t) = 1/(t-1) sum_i k(x_t, x_i) over the previously visited positions.

    k is the Gaussian kernel exp(-|x - x_i|^2 / (2 h^2)) with k(x, x) = 1, so the density lies in
    [0, 1] and a = b makes the reward vanish on a spot visited at every step so far. No visits: 0.
    """
    visited = np.asarray(visited, dtype=np.float64).reshape(-1, 2)
    if len(visited) == 0:
        return 0.0
    d2 = np.sum((visited - np.asarray(position, dtype=np.float64)) ** 2, axis=1)
    return float(np.mean(np.exp(-d2 / (2.0 * bandwidth_m**2))))


def exploration_reward(
    position: np.ndarray, visited: np.ndarray, a: float, b: float, bandwidth_m: float
) -> float:
    """Eq. 4: R^exp_t = a - b p_t(x_t); given for movement actions only (the caller's job)."""
    return float(a - b * visit_density(position, visited, bandwidth_m))
