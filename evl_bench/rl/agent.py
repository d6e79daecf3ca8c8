"""The trained RL agent as an evl-bench agent plugin (``rl-agent``).

``RLAgent(checkpoint)`` loads a ``train-rl`` run (its folder, or one of its ``.zip`` checkpoints;
default ``$EVL_RL_CHECKPOINT``, which is how the ``rl-agent`` entry point, constructed without
arguments, finds it: ``EVL_RL_CHECKPOINT=runs/rl/full-cpu evl-bench run rl-agent ...``), keeps the LSTM state across ``act`` calls within an episode and
maps the policy's action to an env action exactly as in training (``ActionAdapter``). It computes
F_t itself with the run's frozen backbone, so the features always match the training ones.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from sb3_contrib import RecurrentPPO

from evl_bench.rl.features import FeatureExtractor
from evl_bench.rl.policy import as_numpy_action
from evl_bench.rl.train import LATEST, META_FILE, resolve
from evl_bench.rl.variants import ActionAdapter, MovementPolicy, Variant

CHECKPOINT_ENV = "EVL_RL_CHECKPOINT"


def locate_checkpoint(path: str | Path | None) -> tuple[Path, Path]:
    """(checkpoint .zip, run folder) for a run folder, a checkpoint file, or ``$EVL_RL_CHECKPOINT``."""
    if path is None:
        path = os.environ.get(CHECKPOINT_ENV)
        if not path:
            raise ValueError(f"no RL checkpoint given: pass checkpoint=... or set ${CHECKPOINT_ENV}")
    path = Path(path)
    zip_path = path / LATEST if path.is_dir() else path
    if not zip_path.is_file():
        raise FileNotFoundError(f"RL checkpoint {zip_path} not found")
    for run in (zip_path.parent, zip_path.parent.parent):
        if (run / META_FILE).is_file():
            return zip_path, run
    raise FileNotFoundError(f"no {META_FILE} next to {zip_path} or in its parent folder")


class RLAgent:
    """The paper's RL agent, loaded from a checkpoint; no privileged information."""

    name = "rl-agent"
    privileged: frozenset[str] = frozenset()
    deterministic = True

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        deterministic: bool = True,
        movement_policy: MovementPolicy | None = None,
    ):
        zip_path, run = locate_checkpoint(checkpoint)
        meta = json.loads((run / META_FILE).read_text())
        self.variant = Variant(**meta["variant"])
        self.deterministic = deterministic
        self.model = RecurrentPPO.load(zip_path, device=device)
        self.keys = tuple(self.model.observation_space.spaces)
        if movement_policy is None and self.variant.fixed_movement:
            ref = meta["config"].get("movement_policy")
            movement_policy = resolve(ref)() if ref else None
        self.adapter = ActionAdapter(self.variant, movement_policy)
        self.features: FeatureExtractor | None = None
        if "features" in self.keys:
            self.features = FeatureExtractor(run / meta["backbone"], device=device)
        self._state: tuple[np.ndarray, ...] | None = None
        self._start = True
        self._last_env_action: int | None = None

    def reset(self, observation: dict, info: dict) -> None:
        self._state, self._start, self._last_env_action = None, True, None
        self.adapter.reset(observation, info)

    def policy_observation(self, observation: dict) -> dict[str, np.ndarray]:
        """The observation keys the policy was trained on; F_t computed from the image with the run's
        backbone (an env's own ``features``, if any, are not used)."""
        obs = {k: np.asarray(observation[k]) for k in self.keys if k != "features"}
        if self.features is not None:
            obs["features"] = self.features(np.asarray(observation["image"]))
        return obs

    def act(self, observation: dict) -> int:
        if self._last_env_action is not None:
            follow = self.adapter.follow_up(self._last_env_action, observation)
            if follow is not None:
                self._last_env_action = follow
                return follow
        action, self._state = self.model.predict(
            self.policy_observation(observation),
            state=self._state,
            episode_start=np.array([self._start]),
            deterministic=self.deterministic,
        )
        self._start = False
        self._last_env_action = self.adapter.env_action(as_numpy_action(action), observation)
        return self._last_env_action
