"""Perception strategies of the pre-specified baselines and the base class that composes them with movement.

Every baseline is a movement policy (which of the five movement actions to take) wrapped by a perception
strategy (whether to take a perception action instead), as in the paper's section 3.1 and 4.5:

- ``threshold``: Annotate when >= 85 % of the propagated labels are unknown; Collect when >= 30 % are
  unknown and no Collect happened since the last Annotate (``evl_bench.agents.threshold``, one
  implementation shared with the RL agent's ``exploration_only`` ablation). One Collect per Annotate is
  what the paper's counts show (Table 1: bounce 29.6 annotations / 26.0 collects, space filler 24.7 /
  23.9, frontier 24.2 / 21.6; fewer collects because the mask can jump from below 30 % to above 85 % in
  one move).
- ``random``: each step, follow the movement policy with probability 0.8, Annotate with 0.1, Collect 0.1.
- ``entropy``, ``least-confidence``, ``margin``, ``bald``, ``coreset``: Annotate when an acquisition
  function's score of the current view reaches a threshold chosen on train houses, Collect by the
  threshold rule's Collect (``baselines.acquisition``).

The movement policy is queried only on steps where a movement is executed, and it is told whether its own
previous movement collided (the flag is carried across perception steps).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from baselines.acquisition import ACQUISITION_STRATEGIES, AcquisitionPerception
from evl_bench.actions import ANNOTATE, COLLECT, MOVEMENT_ACTIONS
from evl_bench.agents.threshold import ThresholdPerception
from evl_bench.world.geometry import Pose2D


def as_pose(value: Any) -> Pose2D:
    """Pose2D from a (x, y, yaw) array or list (the ``pose`` observation, the ``start_pose`` info)."""
    flat = np.asarray(value, dtype=np.float64).ravel()
    if flat.size != 3:
        raise ValueError(f"a pose is (x, y, yaw), got {flat.size} values")
    return Pose2D(float(flat[0]), float(flat[1]), float(flat[2]))


class RandomPerception:
    """Annotate with probability ``p_annotate``, Collect with ``p_collect``, otherwise move."""

    name = "random"
    deterministic = False

    def __init__(self, p_annotate: float = 0.1, p_collect: float = 0.1) -> None:
        if p_annotate < 0 or p_collect < 0 or p_annotate + p_collect > 1:
            raise ValueError(f"bad probabilities p_annotate={p_annotate}, p_collect={p_collect}")
        self.p_annotate, self.p_collect = p_annotate, p_collect
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def choose(self, observation: dict[str, Any]) -> int | None:
        u = self._rng.random()
        if u < self.p_annotate:
            return ANNOTATE
        if u < self.p_annotate + self.p_collect:
            return COLLECT
        return None


PerceptionStrategy = ThresholdPerception | RandomPerception | AcquisitionPerception

PERCEPTION_STRATEGIES: dict[str, type[PerceptionStrategy]] = {
    "threshold": ThresholdPerception,
    "random": RandomPerception,
    **ACQUISITION_STRATEGIES,
}


def make_perception(name: str) -> PerceptionStrategy:
    """Strategy by name with its settings ("threshold", "random": the paper's; the acquisition
    strategies: their thresholds chosen on train houses)."""
    try:
        return PERCEPTION_STRATEGIES[name]()
    except KeyError:
        raise ValueError(
            f"unknown perception strategy {name!r}; choose one of {sorted(PERCEPTION_STRATEGIES)}"
        ) from None


class BaselineAgent(ABC):
    """Agent protocol implementation shared by the baselines: perception strategy + movement policy.

    Subclasses set ``base_name``, ``privileged`` and ``movement_deterministic`` and implement
    ``_reset_movement(observation, info)`` and ``_move(observation, collided) -> int`` (0-4); they may
    override ``_observe(observation)``, which sees every observation (reset and each step).
    The name is ``base_name`` for the threshold strategy, ``base_name-<strategy>`` for an acquisition
    strategy (``bounce-entropy``) and ``base_name-random-perception`` for the random one. The agent reads
    its own ``observation_keys`` and those its strategy names.
    Random streams restart at every reset from ``seed`` and the episode seed the runner passes in
    ``info["seed"]``, so an episode depends on neither the episodes before it nor the process.
    """

    base_name = "baseline"
    privileged: frozenset[str] = frozenset()
    movement_deterministic = True
    #: What the strategies and the movement policies read: never the image or S_t, so the env skips
    #: S_t's forward pass (the same results, docs/writing-an-agent.md).
    observation_keys: frozenset[str] = frozenset({"propagated", "collided", "pose", "depth"})

    def __init__(self, perception: str = "threshold", seed: int = 0) -> None:
        self.perception = make_perception(perception)
        self.seed = int(seed)
        suffix = getattr(self.perception, "agent_suffix", f"{perception}-perception")
        self.name = self.base_name if perception == "threshold" else f"{self.base_name}-{suffix}"
        self.observation_keys = type(self).observation_keys | getattr(
            self.perception, "observation_keys", frozenset()
        )
        self.deterministic = self.movement_deterministic and self.perception.deterministic
        self.rng = np.random.default_rng(self.seed)
        self._awaiting_outcome = False
        self._collided = False

    def reset(self, observation: dict[str, Any], info: dict[str, Any]) -> None:
        entropy = [self.seed] if "seed" not in info else [self.seed, int(info["seed"])]
        move_seq, perception_seq = np.random.SeedSequence(entropy).spawn(2)
        self.rng = np.random.default_rng(move_seq)
        self.perception.reset(np.random.default_rng(perception_seq))
        if isinstance(self.perception, AcquisitionPerception):
            self.perception.observe_start(observation)
        self._awaiting_outcome = False
        self._collided = False
        self._reset_movement(observation, info)
        self._observe(observation)

    def act(self, observation: dict[str, Any]) -> int:
        self._note_outcome(observation)
        self._observe(observation)
        action = self.perception.choose(observation)
        return self._next_move(observation) if action is None else action

    def next_move(self, observation: dict[str, Any]) -> int:
        """The movement policy's action alone (for agents that learn perception on top of a baseline)."""
        self._note_outcome(observation)
        self._observe(observation)
        return self._next_move(observation)

    def _note_outcome(self, observation: dict[str, Any]) -> None:
        if self._awaiting_outcome:
            self._collided = bool(observation.get("collided", 0))
            self._awaiting_outcome = False

    def _next_move(self, observation: dict[str, Any]) -> int:
        collided, self._collided = self._collided, False
        action = int(self._move(observation, collided))
        if action not in MOVEMENT_ACTIONS:
            raise RuntimeError(f"{type(self).__name__} returned {action}, not a movement action")
        self._awaiting_outcome = True
        return action

    # ---------------------------------------------------------------- movement policy hooks
    def _reset_movement(self, observation: dict[str, Any], info: dict[str, Any]) -> None:  # noqa: B027 (optional hook)
        """Reset the movement policy's state at the start of an episode."""

    def _observe(self, observation: dict[str, Any]) -> None:  # noqa: B027 (optional hook)
        """See an observation (called at reset and on every step, perception steps included)."""

    @abstractmethod
    def _move(self, observation: dict[str, Any], collided: bool) -> int:
        """Next movement action (0-4); ``collided`` tells whether the previous movement was blocked."""
