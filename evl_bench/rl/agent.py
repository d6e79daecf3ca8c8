"""The trained RL agent as an evl-bench agent plugin (``rl-agent``).

``RLAgent(checkpoint)`` loads a ``train-rl`` run (its folder, or one of its ``.zip`` checkpoints) or
a policy exported from one (``evl-bench export-rl``: ``policy.zip`` alone, float16, no optimizer).
Without a checkpoint it takes ``$EVL_RL_CHECKPOINT``, else the policy shipped with the package
(``evl_bench/rl/weights/rl-agent``); this is how the ``rl-agent`` entry point, constructed without
arguments, finds one (``EVL_RL_CHECKPOINT=runs/rl/full-cpu evl-bench run --agent rl-agent ...``).
An exported policy carries the name its results are filed under (e.g. ``rl-full-20k``).
The agent keeps the LSTM state across ``act`` calls within an episode and maps the policy's action
to an env action exactly as in training (``ActionAdapter``). It computes F_t itself with the run's
frozen backbone, so the features always match the training ones.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from stable_baselines3.common.save_util import save_to_zip_file

from evl_bench.agents.base import valid_name
from evl_bench.rl.features import FeatureExtractor
from evl_bench.rl.policy import as_numpy_action
from evl_bench.rl.train import (
    BACKBONE_FILE,
    CURVES,
    LATEST,
    META_FILE,
    POLICY_FILE,
    read_policy_checkpoint,
    resolve,
    truncate_curves,
)
from evl_bench.rl.variants import ActionAdapter, MovementPolicy, Variant, movement_privileged

CHECKPOINT_ENV = "EVL_RL_CHECKPOINT"
SAMPLED_SUFFIX = "-sampled"
# The trained policy shipped with the package (exported from this project's training run), used when
# no checkpoint is given and $EVL_RL_CHECKPOINT is unset.
SHIPPED_AGENT = Path(__file__).parent / "weights" / "rl-agent"


def locate_checkpoint(path: str | Path | None) -> tuple[Path, Path]:
    """(checkpoint .zip, run folder) for a run folder, a checkpoint file, or ``$EVL_RL_CHECKPOINT``."""
    if path is None:
        path = os.environ.get(CHECKPOINT_ENV) or (
            SHIPPED_AGENT if (SHIPPED_AGENT / POLICY_FILE).is_file() else None
        )
        if not path:
            raise ValueError(
                f"no RL checkpoint given and none shipped: pass checkpoint=... or set ${CHECKPOINT_ENV}"
            )
    path = Path(path)
    zip_path = (
        (path / POLICY_FILE if (path / POLICY_FILE).is_file() else path / LATEST) if path.is_dir() else path
    )
    if not zip_path.is_file():
        raise FileNotFoundError(f"RL checkpoint {zip_path} not found")
    for run in (zip_path.parent, zip_path.parent.parent):
        if (run / META_FILE).is_file():
            return zip_path, run
    raise FileNotFoundError(f"no {META_FILE} next to {zip_path} or in its parent folder")


def load_policy(zip_path: str | Path, device: str = "cpu"):
    """The trained sb3 recurrent policy (network only, eval mode) of a training or exported checkpoint."""
    data, state = read_policy_checkpoint(zip_path, device=device)
    policy = data["policy_class"](
        data["observation_space"], data["action_space"], lambda _: 0.0, **data["policy_kwargs"]
    )
    policy.load_state_dict({k: v.float() for k, v in state.items()})
    policy.to(device)
    policy.set_training_mode(False)
    return policy


def default_export_name(meta: dict, steps: int) -> str:
    """``rl-<variant>-<k steps>k``; a ``learnt_perception`` policy also names the path it learnt on
    (``rl-learnt-perception-space-filler-51k``), as one trained on bounce's path is another agent."""
    variant = meta["variant"]["name"].replace("_", "-")
    ref = meta["config"].get("movement_policy") if meta["variant"].get("fixed_movement") else None
    if ref:
        mover = resolve(ref)
        variant += "-" + str(
            getattr(mover, "base_name", None) or getattr(mover, "name", None) or mover.__name__
        )
    return f"rl-{variant}-{steps // 1000}k"


def export_policy(
    checkpoint: str | Path, out_dir: str | Path, half: bool = True, name: str | None = None
) -> Path:
    """Write a run's policy alone (no optimizer state; float16 by default, computed in float32 after
    loading) with its metadata, backbone and learning curves: what ``RLAgent`` needs, small enough
    to commit. Training cannot resume from it (no Adam state); it resumes from the run folder.

    ``name`` is the agent name that results of this policy are filed under (default
    ``rl-<variant>-<thousands of training steps>k``, see ``default_export_name``), so that two
    checkpoints never share a results file."""
    zip_path, run = locate_checkpoint(checkpoint)
    data, state = read_policy_checkpoint(zip_path)
    keep = {"policy_class", "observation_space", "action_space", "policy_kwargs", "num_timesteps", "seed"}
    policy, halves = {}, {}  # the shared feature extractor's tensors stay shared (stored once)
    for k, v in state.items():
        if half and v.is_floating_point():
            key = (v.data_ptr(), v.shape)
            v = halves[key] if key in halves else halves.setdefault(key, v.half())
        policy[k] = v
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_to_zip_file(
        out / POLICY_FILE, data={k: v for k, v in data.items() if k in keep}, params={"policy": policy}
    )
    meta = json.loads((run / META_FILE).read_text())
    steps = int(data.get("num_timesteps", 0))
    meta["exported_from"] = {"checkpoint": zip_path.name, "num_timesteps": steps}
    meta["name"] = name or default_export_name(meta, steps)
    if not valid_name(meta["name"]):
        raise ValueError(f"agent name {meta['name']!r}: use letters, digits, '.', '_' or '-'")
    (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    for file in (BACKBONE_FILE, CURVES):
        if (run / file).is_file():
            (out / file).write_bytes((run / file).read_bytes())
    truncate_curves(out / CURVES, steps)  # only the episodes this policy was trained on
    return out / POLICY_FILE


class RLAgent:
    """The paper's RL agent, loaded from a checkpoint. It uses no privileged information, except that a
    ``learnt_perception`` agent declares what its movement policy uses (the space filler: the floor plan)."""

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
        self.name = meta.get("name", RLAgent.name)  # an exported policy names its results
        if not deterministic:  # sampled actions are another agent: their results are filed apart
            self.name += SAMPLED_SUFFIX
        self.deterministic = deterministic
        self.policy = load_policy(zip_path, device=device)
        self.keys = tuple(self.policy.observation_space.spaces)
        if movement_policy is None and self.variant.fixed_movement:
            ref = meta["config"].get("movement_policy")
            movement_policy = resolve(ref)() if ref else None
        self.adapter = ActionAdapter(self.variant, movement_policy)
        self.privileged = movement_privileged(movement_policy)  # learnt_perception on a privileged path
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
        action, self._state = self.policy.predict(
            self.policy_observation(observation),
            state=self._state,
            episode_start=np.array([self._start]),
            deterministic=self.deterministic,
        )
        self._start = False
        self._last_env_action = self.adapter.env_action(as_numpy_action(action), observation)
        return self._last_env_action


class SampledRLAgent(RLAgent):
    """The RL agent sampling its actions from the policy's distribution, as during training
    (``rl-agent-sampled``; results filed as ``<name>-sampled``).

    A policy that perceives on a few percent of its steps (a sampled Annotate probability of ~0.03
    per step) never Annotates under argmax, so the deterministic agent is a different, degenerate
    one. Sampling uses ``torch``'s global generator, which the runner seeds with the episode's seed
    before ``reset``: the same episode gives the same actions.
    """

    name = "rl-agent-sampled"
    deterministic = False

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        movement_policy: MovementPolicy | None = None,
    ):
        super().__init__(checkpoint, device=device, deterministic=False, movement_policy=movement_policy)
