"""Acquisition-function perception strategies: Annotate the views the network is least sure about, or
the views least like any annotated so far.

Each strategy scores the current view and decides, before the movement policy acts:

- **Annotate** when the score is at least the strategy's ``threshold`` and the body has moved to a
  new view since its last Annotate (a blocked move keeps the view: the same view is never annotated
  twice in a row);
- **Collect** by the threshold rule's Collect (``evl_bench.agents.threshold``): at >= 30 % unknown
  propagated labels, once per annotation cycle;
- otherwise the movement policy acts.

Scores (the observation keys each reads are named in ``observation_keys``; docs/task.md):

- ``entropy``: the mean over pixels of the softmax's entropy (nats) of S_t (Settles 2009, "entropy");
- ``least-confidence``: the mean over pixels of 1 - the largest class probability (Settles 2009);
- ``margin``: the mean over pixels of 1 - (p1 - p2), the two largest probabilities (Settles 2009,
  "margin", negated so that larger is more uncertain);
- ``bald``: the mean over pixels of the Monte-Carlo-dropout mutual information (Houlsby et al. 2011;
  Gal, Islam & Ghahramani 2017), test-time dropout in the env (evl_bench.perception.uncertainty);
- ``coreset``: the distance of the view's descriptor to the nearest annotated view's (the first view,
  which comes with its ground truth, counts as annotated): the greedy k-center step of Sener & Savarese
  2018. The descriptor is the image's 8 x 8 block means (192 values in [0, 1]); the distance is their
  root-mean-square difference. A fixed descriptor, not the network's features: those change at every
  refinement, so distances to views annotated earlier would mix feature spaces.

The thresholds (``THRESHOLDS``) were chosen on train houses only by
benchmarks/analyses/acquisition_thresholds.py: the quantile of each score over bounce's steps that
gives bounce's annotation rate on FixedSteps-v0 val (852 Annotates in 33 x 256 steps), a matched budget.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from evl_bench.actions import ANNOTATE, COLLECT
from evl_bench.perception.propagation import unknown_fraction

#: Annotate at a score >= this: chosen by benchmarks/analyses/acquisition_thresholds.py on FixedSteps-v0
#: train seeds 0 and 2 (512 steps of bounce; the logs: benchmarks/analyses/logs/), each the candidate
#: closest to 0.1009 Annotates per step among the distinct logged values (464, 464, 464, 512, 359).
THRESHOLDS: dict[str, float] = {
    "entropy": 0.3925650920294146,
    "least-confidence": 0.1441961089076358,
    "margin": 0.25517123822282883,
    "bald": 0.5517397817254235,
    "coreset": 0.15219936975415174,
}
#: Collect at >= this unknown fraction of P_t, once per annotation cycle (the threshold rule's).
COLLECT_AT = 0.30
#: Side of the block grid of the coreset descriptor.
DESCRIPTOR_GRID = 8


def mean_entropy(observation: dict[str, Any]) -> float:
    """Mean per-pixel softmax entropy (nats) of the ``uncertainty`` observation."""
    return float(np.mean(np.asarray(observation["uncertainty"], np.float64)[0]))


def least_confidence(observation: dict[str, Any]) -> float:
    """Mean per-pixel 1 - max probability of the ``uncertainty`` observation."""
    return float(1.0 - np.mean(np.asarray(observation["uncertainty"], np.float64)[1]))


def margin_score(observation: dict[str, Any]) -> float:
    """Mean per-pixel 1 - (p1 - p2) of the ``uncertainty`` observation (1: a tie, 0: certain)."""
    return float(1.0 - np.mean(np.asarray(observation["uncertainty"], np.float64)[2]))


def mean_bald(observation: dict[str, Any]) -> float:
    """Mean per-pixel Monte-Carlo-dropout mutual information (nats) of the ``bald`` observation."""
    return float(np.mean(np.asarray(observation["bald"], np.float64)))


def descriptor(image: np.ndarray, grid: int = DESCRIPTOR_GRID) -> np.ndarray:
    """uint8 (H, W, 3) -> float64 (grid * grid * 3,): the means of a grid x grid partition of the
    image (rows and columns split as evenly as they go), scaled to [0, 1]."""
    img = np.asarray(image, np.float64) / 255.0
    if img.ndim != 3 or img.shape[0] < grid or img.shape[1] < grid:
        raise ValueError(f"need an (H, W, 3) image of at least {grid} x {grid} pixels, got {img.shape}")
    rows = np.array_split(np.arange(img.shape[0]), grid)
    cols = np.array_split(np.arange(img.shape[1]), grid)
    return np.array(
        [img[r[0] : r[-1] + 1, c[0] : c[-1] + 1].mean((0, 1)) for r in rows for c in cols]
    ).ravel()


def nearest_distance(x: np.ndarray, annotated: list[np.ndarray]) -> float:
    """Root-mean-square difference of ``x`` to its nearest vector in ``annotated`` (inf if empty)."""
    if not annotated:
        return float("inf")
    d = np.sqrt(np.mean((np.stack(annotated) - x[None]) ** 2, axis=1))
    return float(d.min())


class AcquisitionPerception(ABC):
    """Annotate at ``score >= threshold`` on a new view; Collect by the threshold rule's Collect."""

    name = "acquisition"
    deterministic = True
    observation_keys: frozenset[str] = frozenset({"propagated", "collided"})

    def __init__(self, threshold: float | None = None, collect_at: float = COLLECT_AT) -> None:
        value = THRESHOLDS.get(self.name) if threshold is None else threshold
        if value is None or not np.isfinite(value):
            raise ValueError(f"{self.name}: no threshold chosen; pass threshold=")
        self.threshold, self.collect_at = float(value), float(collect_at)
        self.agent_suffix = self.name
        self.reset()

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start a new episode (``rng`` is unused: the rule is deterministic)."""
        self._collected = False
        self._annotated_here = False
        self._moving = False

    def choose(self, observation: dict[str, Any]) -> int | None:
        """ANNOTATE, COLLECT, or None to let the movement policy act."""
        if self._moving and not observation.get("collided", 0):
            self._annotated_here = False  # the last movement reached a new view
        self._moving = False
        if not self._annotated_here and self.score(observation) >= self.threshold:
            self._annotated_here, self._collected = True, False
            self.annotated(observation)
            return ANNOTATE
        if unknown_fraction(observation["propagated"]) >= self.collect_at and not self._collected:
            self._collected = True
            return COLLECT
        self._moving = True
        return None

    def annotated(self, observation: dict[str, Any]) -> None:  # noqa: B027 (optional hook)
        """The view of ``observation`` is being annotated."""

    def observe_start(self, observation: dict[str, Any]) -> None:  # noqa: B027 (optional hook)
        """The episode's first view (it comes with its ground truth)."""

    @abstractmethod
    def score(self, observation: dict[str, Any]) -> float:
        """The view's acquisition score (larger: more worth annotating)."""


class EntropyPerception(AcquisitionPerception):
    name = "entropy"
    observation_keys = AcquisitionPerception.observation_keys | {"uncertainty"}

    def score(self, observation: dict[str, Any]) -> float:
        return mean_entropy(observation)


class LeastConfidencePerception(AcquisitionPerception):
    name = "least-confidence"
    observation_keys = AcquisitionPerception.observation_keys | {"uncertainty"}

    def score(self, observation: dict[str, Any]) -> float:
        return least_confidence(observation)


class MarginPerception(AcquisitionPerception):
    name = "margin"
    observation_keys = AcquisitionPerception.observation_keys | {"uncertainty"}

    def score(self, observation: dict[str, Any]) -> float:
        return margin_score(observation)


class BaldPerception(AcquisitionPerception):
    name = "bald"
    observation_keys = AcquisitionPerception.observation_keys | {"bald"}

    def score(self, observation: dict[str, Any]) -> float:
        return mean_bald(observation)


class CoresetPerception(AcquisitionPerception):
    """Annotate a view far from every annotated one (the first view included)."""

    name = "coreset"
    observation_keys = AcquisitionPerception.observation_keys | {"image"}

    def reset(self, rng: np.random.Generator | None = None) -> None:
        super().reset(rng)
        self._annotated: list[np.ndarray] = []

    def observe_start(self, observation: dict[str, Any]) -> None:
        self._annotated = [descriptor(observation["image"])]

    def annotated(self, observation: dict[str, Any]) -> None:
        self._annotated.append(descriptor(observation["image"]))

    def score(self, observation: dict[str, Any]) -> float:
        return nearest_distance(descriptor(observation["image"]), self._annotated)


ACQUISITION_STRATEGIES: dict[str, type[AcquisitionPerception]] = {
    cls.name: cls
    for cls in (
        EntropyPerception,
        LeastConfidencePerception,
        MarginPerception,
        BaldPerception,
        CoresetPerception,
    )
}
