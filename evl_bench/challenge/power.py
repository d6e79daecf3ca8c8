"""How large a challenge round must be to resolve a difference of mIoU between two agents.

Two agents run on the same episodes, so a comparison is a *paired* difference: per episode, agent A's
final mIoU minus agent B's. Its spread has two parts, estimated from the committed test records by a
one-way random-effects analysis of variance over houses (``variance_components``):

- ``between_houses``: how much the true difference varies from house to house;
- ``within_house``: how much it varies between starts in one house.

A round of ``houses`` x ``starts`` gives the mean difference with the standard error
``sqrt((between**2 + within**2 / starts) / houses)`` (``mean_difference_se``); its test is a paired
t-test on the house means (``houses - 1`` degrees of freedom), the normal-theory counterpart of the
leaderboard's house-resampled bootstrap. ``power`` is the chance that it resolves a true difference
``delta`` (two-sided, level ``alpha``), ``houses_needed`` the smallest round that reaches a power, and
``resolvable_difference`` the smallest difference a round resolves with that power.

``SPREADS`` holds the spread of each protocol, measured on its test split (18 houses x 4 starts):
the median over every pair of agents that ran all 72 episodes. ``benchmarks/analyses/power.py``
recomputes them from the committed records (and a test checks the numbers here against it).
docs/rounds.md has the analysis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import optimize, stats

from evl_bench.env.tasks import FIXED_BUDGET, FIXED_STEPS

#: The level and the power a round is sized for (two-sided test).
ALPHA = 0.05
TARGET_POWER = 0.8
#: The differences people cite, in mIoU, that ``evl-bench challenge new`` reports on.
CITED_DIFFERENCES = (0.02, 0.03)


@dataclass(frozen=True)
class Spread:
    """Standard deviations of a paired difference of final mIoU (see the module docstring)."""

    between_houses: float
    within_house: float

    def __post_init__(self) -> None:
        if not (self.between_houses >= 0 and self.within_house >= 0):
            raise ValueError(f"standard deviations must be >= 0, got {self}")
        if self.between_houses == 0 and self.within_house == 0:
            raise ValueError("a spread of zero resolves every difference; give a measured spread")


#: Measured on each protocol's test split (benchmarks/analyses/power.py; docs/rounds.md).
SPREADS: dict[str, Spread] = {
    FIXED_STEPS: Spread(between_houses=0.0, within_house=0.079),
    FIXED_BUDGET: Spread(between_houses=0.0, within_house=0.105),
}


def variance_components(groups: Sequence[Sequence[float]]) -> tuple[float, float]:
    """(between-group variance, within-group variance) of values in groups (e.g. paired differences
    by house), by the one-way random-effects ANOVA's method of moments, groups of unequal size
    allowed; the between part is clipped at 0. ValueError with fewer than two groups or no group of
    two values."""
    sizes = [len(g) for g in groups]
    if len(groups) < 2 or any(n == 0 for n in sizes):
        raise ValueError("need at least two non-empty groups")
    total = sum(sizes)
    if total == len(groups):
        raise ValueError("need a group of at least two values to tell the within-group spread")
    means = [sum(g) / len(g) for g in groups]
    grand = sum(sum(g) for g in groups) / total
    ss_within = sum(sum((x - m) ** 2 for x in g) for g, m in zip(groups, means, strict=True))
    ss_between = sum(n * (m - grand) ** 2 for n, m in zip(sizes, means, strict=True))
    ms_within = ss_within / (total - len(groups))
    ms_between = ss_between / (len(groups) - 1)
    n0 = (total - sum(n * n for n in sizes) / total) / (len(groups) - 1)
    return max((ms_between - ms_within) / n0, 0.0), ms_within


def mean_difference_se(spread: Spread, houses: int, starts: int) -> float:
    """Standard error of a round's mean paired difference (``houses`` x ``starts`` episodes)."""
    _check_size(houses, starts)
    return math.sqrt((spread.between_houses**2 + spread.within_house**2 / starts) / houses)


def power(delta: float, spread: Spread, houses: int, starts: int, alpha: float = ALPHA) -> float:
    """The chance that a round's two-sided paired t-test (on house means) at level ``alpha`` resolves
    a true difference ``delta``: the noncentral t distribution's mass beyond the critical values."""
    se = mean_difference_se(spread, houses, starts)
    df = houses - 1
    crit = float(stats.t.ppf(1 - alpha / 2, df))
    ncp = abs(delta) / se
    upper = float(stats.nct.sf(crit, df, ncp))
    lower = float(stats.nct.cdf(-crit, df, ncp))  # the wrong-sign tail, below 1e-9 once ncp > 5
    if not math.isfinite(upper):  # where scipy's noncentral t gives up: normal theory
        upper = float(stats.norm.sf(crit - ncp))
    return min(upper + (lower if math.isfinite(lower) else 0.0), 1.0)


def houses_needed(
    delta: float,
    spread: Spread,
    starts: int,
    alpha: float = ALPHA,
    target: float = TARGET_POWER,
    limit: int = 100_000,
) -> int:
    """The fewest houses (of ``starts`` starts each) whose round resolves ``delta`` with power
    ``target``; ValueError past ``limit``."""
    if delta == 0:
        raise ValueError("a difference of 0 cannot be resolved")
    lo, hi = 2, 2
    while power(delta, spread, hi, starts, alpha) < target:
        lo, hi = hi + 1, hi * 2
        if hi > limit:
            raise ValueError(f"more than {limit} houses would be needed to resolve {delta}")
    while lo < hi:  # power grows with the number of houses
        mid = (lo + hi) // 2
        if power(delta, spread, mid, starts, alpha) >= target:
            hi = mid
        else:
            lo = mid + 1
    return lo


def resolvable_difference(
    spread: Spread, houses: int, starts: int, alpha: float = ALPHA, target: float = TARGET_POWER
) -> float:
    """The smallest true difference that a round of ``houses`` x ``starts`` resolves with power
    ``target`` (the minimum detectable difference)."""
    hi = mean_difference_se(spread, houses, starts)
    while power(hi, spread, houses, starts, alpha) < target:
        hi *= 2
    return float(optimize.brentq(lambda d: power(d, spread, houses, starts, alpha) - target, 0.0, hi))


def _check_size(houses: int, starts: int) -> None:
    if houses < 2 or starts < 1:
        raise ValueError(f"a round needs at least 2 houses and 1 start each, got {houses} x {starts}")


def round_summary(protocol: str, houses: int, starts: int) -> str:
    """One line on what a round of ``houses`` x ``starts`` on a task of ``protocol`` resolves (what
    ``evl-bench challenge new`` prints), from the protocol's measured spread."""
    spread = SPREADS.get(protocol)
    if spread is None:
        return f"no measured spread for the protocol {protocol!r}: the round's power is unknown"
    if houses < 2:
        return "a round of one house has no house-level interval; give it at least 2 houses"
    d = resolvable_difference(spread, houses, starts)
    need = "; ".join(
        f"{c:.2f} needs {houses_needed(c, spread, starts)} houses x {starts}" for c in CITED_DIFFERENCES
    )
    return (
        f"resolves a difference of {d:.3f} mIoU between two agents ({TARGET_POWER:.0%} power, "
        f"alpha {ALPHA:g}, the {protocol} test split's spread); {need} (docs/rounds.md)"
    )
