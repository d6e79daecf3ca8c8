"""Pure statistics over per-episode scores: means, bootstrap intervals, paired differences, IQM.

Every function takes plain arrays (one value per episode) and a fixed seed, so the same scores give
the same numbers on every run. Intervals are percentile bootstrap intervals over episodes
(optionally stratified, e.g. by house: resampling within each stratum keeps its size), or cluster
bootstrap intervals that resample whole houses, which include the variation between houses that an
episode-level interval over a few houses leaves out.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import trim_mean

N_BOOT = 2000
SEED = 0
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its bootstrap interval over ``n`` episodes (all NaN when n = 0)."""

    value: float
    lo: float
    hi: float
    n: int


@dataclass(frozen=True)
class PairedDifference:
    """Mean of (agent - reference) over episodes both ran, with its interval.

    ``n_dropped`` counts the episodes that only one of the two has (they are not compared).
    """

    diff: Estimate
    n_pairs: int
    n_dropped: int


def mean(x: np.ndarray | list[float]) -> float:
    """Mean of ``x``; NaN for an empty sample."""
    x = np.asarray(x, dtype=float)
    return float(x.mean()) if x.size else float("nan")


def iqm(x: np.ndarray | list[float]) -> float:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.asarray(x, dtype=float)
    return float(trim_mean(x, 0.25)) if x.size else float("nan")


def bootstrap_indices(
    n: int, n_boot: int = N_BOOT, seed: int = SEED, strata: np.ndarray | Sequence[Hashable] | None = None
) -> np.ndarray:
    """``(n_boot, n)`` resampled episode indices; with ``strata``, each stratum is resampled within itself."""
    rng = np.random.default_rng(seed)
    if strata is None:
        return rng.integers(0, n, size=(n_boot, n))
    strata = np.asarray(strata)
    if strata.shape != (n,):
        raise ValueError(f"strata must have one label per episode ({n}), got shape {strata.shape}")
    out = np.empty((n_boot, n), dtype=np.int64)
    for s in sorted(set(strata.tolist())):
        members = np.flatnonzero(strata == s)
        out[:, members] = members[rng.integers(0, members.size, size=(n_boot, members.size))]
    return out


def _sample(x: np.ndarray | list[float], level: float) -> np.ndarray:
    """``x`` as a 1-D float array, after checking it and the interval level."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"expected one score per episode (1-D), got shape {x.shape}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    return x


def _percentile_estimate(samples: np.ndarray, point: float, n: int, level: float) -> Estimate:
    """The percentile interval of the resampled ``samples`` around ``point``."""
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(samples, [alpha, 1.0 - alpha])
    # Rounding in the resampled means must not put a constant sample's point outside its interval.
    return Estimate(point, float(min(lo, point)), float(max(hi, point)), n)


def bootstrap_ci(
    x: np.ndarray | list[float],
    stat: Callable[[np.ndarray], np.ndarray] | None = None,
    n_boot: int = N_BOOT,
    seed: int = SEED,
    level: float = LEVEL,
    strata: np.ndarray | Sequence[Hashable] | None = None,
    clusters: np.ndarray | Sequence[Hashable] | None = None,
) -> Estimate:
    """Point estimate and percentile bootstrap interval of ``stat`` (default: the mean) over episodes.

    ``stat`` maps a ``(n_boot, n)`` array to ``n_boot`` values (it is applied along axis 1) and
    must also accept one ``(n,)`` sample. A constant sample gives the interval (c, c). With
    ``clusters`` (one label per episode, e.g. its house) the interval resamples whole clusters:
    :func:`cluster_bootstrap_ci`, for the mean only and without ``strata``.
    """
    if clusters is not None:
        if stat is not None or strata is not None:
            raise ValueError("a cluster bootstrap takes the mean only, without strata")
        return cluster_bootstrap_ci(x, clusters, n_boot=n_boot, seed=seed, level=level)
    x = _sample(x, level)
    if x.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    stat = stat or (lambda a: np.mean(a, axis=-1))
    samples = np.asarray(stat(x[bootstrap_indices(x.size, n_boot, seed, strata)]), dtype=float)
    return _percentile_estimate(samples, float(stat(x)), int(x.size), level)


def cluster_bootstrap_ci(
    x: np.ndarray | list[float],
    clusters: np.ndarray | Sequence[Hashable],
    n_boot: int = N_BOOT,
    seed: int = SEED,
    level: float = LEVEL,
) -> Estimate:
    """The mean over episodes with a percentile interval that resamples whole clusters (houses).

    Each resample draws as many clusters as there are, with replacement, and takes the mean over all
    episodes of the drawn clusters (clusters of unequal size weigh by their size, so the point is the
    plain mean over episodes). With one episode per cluster this is :func:`bootstrap_ci` exactly
    (the same draws for the same seed). Fewer than two clusters cannot show any variation between
    them: the interval is then (NaN, NaN), not a falsely narrow one.
    """
    x = _sample(x, level)
    clusters = np.asarray(clusters)
    if clusters.shape != x.shape:
        raise ValueError(f"clusters must have one label per episode ({x.size}), got shape {clusters.shape}")
    if x.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    point = float(x.mean())
    labels, member_of = np.unique(clusters, return_inverse=True)
    if labels.size < 2:
        return Estimate(point, float("nan"), float("nan"), int(x.size))
    sums = np.bincount(member_of, weights=x)
    counts = np.bincount(member_of).astype(float)
    idx = bootstrap_indices(labels.size, n_boot, seed)  # clusters drawn as episodes are
    return _percentile_estimate(sums[idx].sum(axis=1) / counts[idx].sum(axis=1), point, int(x.size), level)


def bootstrap_band(
    values: np.ndarray,
    n_boot: int = N_BOOT,
    seed: int = SEED,
    level: float = LEVEL,
    clusters: np.ndarray | Sequence[Hashable] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and pointwise bootstrap interval of an ``(n_episodes, n_points)`` array of curves.

    The same resamples are used at every point, so the band is that of whole curves. With
    ``clusters`` (one label per episode, e.g. its house) each resample draws whole clusters, as
    :func:`cluster_bootstrap_ci` does with the same draws, so the band at a curve's last point is that
    function's interval of the last values; fewer than two clusters give a NaN band.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[0] == 0:
        raise ValueError(
            f"expected an (episodes, points) array with at least one episode, got {values.shape}"
        )
    m = values.mean(axis=0)
    if clusters is None:
        member_of = np.arange(values.shape[0])
    else:
        clusters = np.asarray(clusters)
        if clusters.shape != (values.shape[0],):
            raise ValueError(
                f"clusters must have one label per episode ({values.shape[0]}), got shape {clusters.shape}"
            )
        member_of = np.unique(clusters, return_inverse=True)[1].reshape(-1)
        if member_of.max() < 1:
            nan = np.full(m.shape, np.nan)
            return m, nan, nan.copy()
    k = int(member_of.max()) + 1
    member = (member_of[None, :] == np.arange(k)[:, None]).astype(float)  # (k, n_episodes)
    idx = bootstrap_indices(k, n_boot, seed)
    draws = (idx[:, :, None] == np.arange(k)).sum(axis=1).astype(float)  # (n_boot, k): times drawn
    means = (draws @ (member @ values)) / (draws @ member.sum(axis=1))[:, None]  # (n_boot, n_points)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha], axis=0)
    return m, np.minimum(lo, m), np.maximum(hi, m)


def paired_difference(
    scores: Mapping[int, float],
    reference: Mapping[int, float],
    n_boot: int = N_BOOT,
    seed: int = SEED,
    level: float = LEVEL,
    clusters: Mapping[int, Hashable] | None = None,
) -> PairedDifference:
    """Bootstrap the mean of ``scores[k] - reference[k]`` over the episode keys both have.

    Keys present in only one mapping are dropped and counted in ``n_dropped``. With ``clusters``
    (episode key -> house), the interval resamples whole houses (:func:`cluster_bootstrap_ci`).
    """
    common = sorted(set(scores) & set(reference))
    dropped = len(set(scores) ^ set(reference))
    d = np.array([scores[k] - reference[k] for k in common], dtype=float)
    labels = None
    if clusters is not None:
        missing = [k for k in common if k not in clusters]
        if missing:
            raise ValueError(f"no cluster label for episode(s) {missing[:5]}")
        labels = [clusters[k] for k in common]
    est = bootstrap_ci(d, n_boot=n_boot, seed=seed, level=level, clusters=labels)
    return PairedDifference(est, len(common), dropped)


def dominance_ranks(
    scores: Mapping[str, Mapping[int, float]],
    n_boot: int = N_BOOT,
    seed: int = SEED,
    level: float = LEVEL,
    clusters: Mapping[int, Hashable] | None = None,
) -> dict[str, int]:
    """Ranks that show statistical ties: agent a's rank is 1 + the number of other agents b whose
    paired bootstrap interval of mean(b - a) (:func:`paired_difference` over the episodes both have,
    resampling ``clusters`` when given) lies entirely above 0 (its lower end > 0).

    Agents that no one is clearly better than share rank 1; the rank counts the agents clearly
    better, so it is not a position (three agents may rank 1, 1, 2). An interval that cannot be
    formed (no shared episodes, or fewer than two clusters) puts no agent above another.
    """
    return {
        a: 1
        + sum(
            paired_difference(scores[b], scores[a], n_boot, seed, level, clusters).diff.lo > 0
            for b in scores
            if b != a
        )
        for a in scores
    }


def rank_labels(ranks: Sequence[int]) -> list[str]:
    """``"2"``, or ``"2="`` where another agent has the same rank (a statistical tie)."""
    return [f"{r}=" if list(ranks).count(r) > 1 else str(r) for r in ranks]


def step_values(
    xs: np.ndarray | list[float], ys: np.ndarray | list[float], grid: np.ndarray, fill: float
) -> np.ndarray:
    """Read a step function on ``grid``: the value at g is the last ``ys[i]`` with ``xs[i] <= g``.

    ``xs`` must be non-decreasing (points in the order they were measured); among equal ``xs`` the
    last measurement counts. Grid points before the first measurement get ``fill``.
    """
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    if xs.shape != ys.shape or xs.ndim != 1:
        raise ValueError(f"xs and ys must be 1-D of equal length, got {xs.shape} and {ys.shape}")
    if np.any(np.diff(xs) < 0):
        raise ValueError("curve x values must be non-decreasing in measurement order")
    idx = np.searchsorted(xs, np.asarray(grid, dtype=float), side="right") - 1
    safe = np.clip(idx, 0, max(xs.size - 1, 0))
    vals = ys[safe] if xs.size else np.full(len(grid), fill)
    return np.where(idx >= 0, vals, fill)


def step_auc(
    xs: np.ndarray | list[float], ys: np.ndarray | list[float], x_max: float, fill: float = 0.0
) -> float:
    """Area under the step function of (xs, ys) on [0, x_max], divided by x_max.

    The value is held from each measurement to the next and after the last one up to ``x_max``;
    before the first measurement it is ``fill``. The result is the curve's mean height, so it has
    the units of ``ys`` (an mIoU for the mIoU-vs-annotations curve).
    """
    if x_max <= 0:
        raise ValueError(f"x_max must be positive, got {x_max}")
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    if np.any(np.diff(xs) < 0):
        raise ValueError("curve x values must be non-decreasing in measurement order")
    keep = xs < x_max
    # Breakpoints: 0, each measurement inside [0, x_max), then x_max; heights between them.
    starts = np.concatenate([[0.0], np.clip(xs[keep], 0.0, None)])
    heights = np.concatenate([[fill], ys[keep]])
    ends = np.concatenate([starts[1:], [x_max]])
    # A measurement at x <= 0 replaces the fill from 0 on.
    return float(np.sum((ends - starts) * heights) / x_max)
