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
from pathlib import Path

import numpy as np

from evl_bench.rl.checkpoints import META_FILE, SHIPPED_AGENT, load_policy, locate_checkpoint
from evl_bench.rl.features import FeatureExtractor
from evl_bench.rl.mover import load_movement_policy
from evl_bench.rl.policy import predict_step
from evl_bench.rl.variants import ActionAdapter, MovementPolicy, Variant, movement_privileged

SAMPLED_SUFFIX = "-sampled"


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
        if self.variant.explore_pretrain:
            raise ValueError(
                f"{zip_path} is a movement-only pretraining (explore_pretrain, trained without S_t): not an "
                "agent; fine-tune it first: evl-bench train-rl --variant full --init-from <it>"
            )
        self.name = meta.get("name", RLAgent.name)  # an exported policy names its results
        if not deterministic:  # sampled actions are another agent: their results are filed apart
            self.name += SAMPLED_SUFFIX
        self.deterministic = deterministic
        self.policy = load_policy(zip_path, device=device)
        self.keys = tuple(self.policy.observation_space.spaces)
        if movement_policy is None and self.variant.fixed_movement:  # the path it learnt on (its own copy)
            movement_policy = load_movement_policy(meta["config"].get("movement_policy"), run, device=device)
        self.adapter = ActionAdapter(self.variant, movement_policy)
        self.privileged = movement_privileged(movement_policy)  # learnt_perception on a privileged path
        self.features: FeatureExtractor | None = None
        if "features" in self.keys:
            self.features = FeatureExtractor(run / meta["backbone"], device=device)
        self._state: tuple[np.ndarray, ...] | None = None
        self._start = True
        self._last_env_action: int | None = None

    @classmethod
    def setting_for(cls, row: str, results_dir: Path) -> str | None:
        """How this agent files its results under ``row`` (``evl-bench agents``): "default weights" for
        the shipped policy's name, ``EVL_RL_CHECKPOINT=<results_dir>/rl-training/<name>`` for a
        committed export of that name, None for a name that is not one of its own."""
        if row.endswith(SAMPLED_SUFFIX) == cls.deterministic:
            return None
        name = row.removesuffix(SAMPLED_SUFFIX) if not cls.deterministic else row
        if _export_name(SHIPPED_AGENT) == name:
            return "default weights"
        export = Path(results_dir) / "rl-training" / name
        return f"EVL_RL_CHECKPOINT={export}" if _export_name(export) == name else None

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
        action, self._state = predict_step(
            self.policy, self.policy_observation(observation), self._state, self._start, self.deterministic
        )
        self._start = False
        self._last_env_action = self.adapter.env_action(action, observation)
        return self._last_env_action


def _export_name(folder: Path) -> str | None:
    """The name an exported policy files its results under (its ``rl_meta.json``), None if none."""
    try:
        name = json.loads((folder / META_FILE).read_text()).get("name")
    except (OSError, ValueError, AttributeError):
        return None
    return name if isinstance(name, str) else None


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
