"""Train the RL agent of section 3.3 with recurrent PPO (sb3-contrib ``RecurrentPPO``).

Reads top to bottom like the paper:
1. hyper-parameters (one dataclass; the paper's values are the defaults: Adam lr 1e-4, batch 512 =
   n_steps * n_envs, discount 0.99, 256-step episodes on the train houses, simulator flow);
2. vectorised environments, each the env of a task wrapped for a variant (ablation);
3. the policy: phi_img + phi_res -> LSTM(256) -> FC + 7-way softmax (``evl_bench.rl.policy``);
4. the PPO loop, with learning curves (episode reward, mIoU, #Annotate, #Collect) to CSV and a
   checkpoint every ``checkpoint_every`` updates; ``resume=True`` continues from the last one.

The env is built by ``env_factory`` ("module:function" with ``evl_bench.env.make``'s signature,
default the real ``evl_bench.env:make``), so tests can also use a fake env. Training episodes are
random train-split episodes: the vectorised env seeds each env once (``reset(seed=seed + i)``) and
every later ``reset()`` draws a new train house and start from the env's own generator.
"""

from __future__ import annotations

import csv
import functools
import json
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from gymnasium.wrappers import FilterObservation
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, Logger
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from evl_bench.actions import ANNOTATE, COLLECT
from evl_bench.loader import load_ref
from evl_bench.rl.checkpoints import (
    BACKBONE_FILE,
    CURVES,
    DEFAULT_LEARNING_RATE,
    LATEST,
    META_FILE,
    MOVER_DIR,
    TRANSFER,
    RunSetupError,
    count_episodes,
    explore_tag,
    last_wall_s,
    locate_checkpoint,
    read_policy_checkpoint,
    training_tag,
    truncate_curves,
)
from evl_bench.rl.features import FeatureExtractor, default_backbone_path
from evl_bench.rl.mover import is_pretrained_ref, keep_mover, load_movement_policy, policy_digest
from evl_bench.rl.policy import policy_kwargs, policy_observation_keys
from evl_bench.rl.transfer import BOUNCE_VAL_RATES, load_pretrained, load_pretrained_perception
from evl_bench.rl.variants import (
    ActionAdapter,
    AdaptedActions,
    Variant,
    get_variant,
    movement_privileged,
    pretraining_mismatch,
)


# 1. Hyper-parameters -----------------------------------------------------------------------------
@dataclass
class TrainConfig:
    variant: str = "full"  # a name of evl_bench.rl.variants.VARIANTS
    task_id: str = "evl/FixedSteps-v0"
    env_factory: str | None = None  # "module:function"; None: the variant's (``env_factory_ref``)
    env_preset: str | None = None  # the env's perception/render preset ("paper", "cpu", "tiny")
    flow: str = "geometric"  # simulator flow in training (the paper); estimated flow at evaluation
    max_steps: int = 256  # episode length in training
    total_timesteps: int = 1_024_000  # the paper: 4k episodes of 256 steps
    #: Also stop after the PPO update that completes this many training episodes (None: steps only).
    #: A policy step is an env step but for ``exploration_only``, whose threshold follow-ups are env
    #: steps inside a policy step: its 256-step episodes have fewer policy steps.
    total_episodes: int | None = None
    n_envs: int = 2
    n_steps: int = 256  # rollout per env; n_steps * n_envs = 512 = the paper's batch
    minibatch_size: int = 128
    n_epochs: int = 4
    learning_rate: float = DEFAULT_LEARNING_RATE  # Adam (the paper's 1e-4)
    eps_ann: float | None = None  # training only: what an Annotate costs in eq. 2 (None: the task's, 0.01)
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    label_encoding: str = "colour"  # how S_t and P_t enter phi_img ("colour" | "onehot")
    backbone_weights: str | None = None  # F_t backbone; None = the default train-split backbone
    movement_policy: str | None = None  # "module:Class" followed by the learnt_perception variant
    vec_env: str = "subproc"  # "subproc" | "dummy"
    checkpoint_every: int = 10  # PPO updates
    seed: int = 0
    device: str = "auto"
    out_dir: str = "runs/rl/full"
    env_overrides: dict[str, Any] = field(default_factory=dict)
    verbose: bool = True  # PPO statistics to stdout after each update
    torch_threads: int = 1  # per process; more threads than free cores makes torch crawl on shared CPUs

    @property
    def batch_size(self) -> int:
        return self.n_steps * self.n_envs


# Compute presets. "paper" is the paper's run; "cpu" is what 2 CPU cores can afford (see
# docs/rl-agent.md for the cost estimate); "tiny" is for tests and smoke runs.
SCALES: dict[str, TrainConfig] = {
    "paper": TrainConfig(env_preset="paper", n_envs=4, n_steps=128),
    "cpu": TrainConfig(env_preset="cpu", total_timesteps=51_200, n_envs=2, n_steps=256, checkpoint_every=5),
    # A cheaper reward model in training only (the cpu preset's network with refinements capped at 20
    # iterations, 16 reference views; one env process, a checkpoint every update): 2.8x cheaper but
    # measured unfaithful to the evaluation task's rewards (benchmarks/costs/rl_reward_model.py,
    # docs/rl-agent.md "A cheaper reward model?"), so not the project's training route.
    "cpu-fast": TrainConfig(
        env_preset="rl-train", env_overrides={"n_reference": 16}, total_timesteps=51_200, n_envs=1, n_steps=512,
        vec_env="dummy", checkpoint_every=1, out_dir="runs/rl/full-cpu-fast",
    ),
    "tiny": TrainConfig(
        task_id="evl/TinyFixedSteps-v0", env_preset="tiny", max_steps=32, total_timesteps=256, n_envs=2, n_steps=32, minibatch_size=32,
        n_epochs=1, checkpoint_every=1, vec_env="dummy", out_dir="runs/rl/tiny", verbose=False,
    ),
}  # fmt: skip


def make_config(scale: str = "cpu", **changes: Any) -> TrainConfig:
    """A ``SCALES`` preset with ``changes`` applied (None values are ignored)."""
    if scale not in SCALES:
        raise KeyError(f"unknown scale {scale!r}; valid: {', '.join(SCALES)}")
    cfg = replace(SCALES[scale], **{k: v for k, v in changes.items() if v is not None})
    get_variant(cfg.variant)
    if cfg.n_steps * cfg.n_envs % cfg.minibatch_size:
        raise ValueError(
            f"minibatch_size {cfg.minibatch_size} must divide n_steps * n_envs = {cfg.batch_size}"
        )
    return cfg


# 2. Environments ---------------------------------------------------------------------------------
class EpisodeStats(gym.Wrapper):
    """Counts what the env really did; on the last step puts ``info["episode_stats"]``."""

    def reset(self, **kwargs):
        self._stats = {"reward": 0.0, "length": 0, "n_annotate": 0, "n_collect": 0}
        self._terms: dict[str, float] = {}
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        s = self._stats
        s["reward"] += float(reward)
        s["length"] += 1
        s["n_annotate"] += int(action == ANNOTATE)
        s["n_collect"] += int(action == COLLECT)
        for k, v in info.get("reward_terms", {}).items():
            self._terms[k] = self._terms.get(k, 0.0) + float(v)
        if terminated or truncated:
            miou = info.get("miou", float("nan"))
            info = {
                **info,
                "episode_stats": {**s, "miou": float(miou), **{f"r_{k}": v for k, v in self._terms.items()}},
            }
        return obs, reward, terminated, truncated, info


class HorizonEnds(gym.Wrapper):
    """Training only: the task's step limit ends a training episode as a terminal state, with no value
    bootstrapped past it. The task's score is taken at that step and nothing follows it, and every
    exported policy here was trained so; the task env itself reports the same step as Gymnasium's
    truncation (a time limit), which SB3 would bootstrap on."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, bool(terminated or truncated), False, info


class AnnotationCost(gym.Wrapper):
    """Training only: each Annotate costs ``eps`` in place of the task's ``eps_ann`` (eq. 2's penalty).
    The reward and ``info["reward_terms"]["annotation_penalty"]`` say so; every other term is the env's
    (an Annotate that did nothing, as past a budget, has no penalty to replace)."""

    def __init__(self, env: gym.Env, eps: float):
        super().__init__(env)
        self.eps = eps

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        terms = info.get("reward_terms") or {}
        was = float(terms.get("annotation_penalty", 0.0))
        if was:
            reward = float(reward) - was - self.eps
            info = {**info, "reward_terms": {**terms, "annotation_penalty": -self.eps}}
        return obs, reward, terminated, truncated, info


def env_overrides(cfg: TrainConfig, variant: Variant) -> dict[str, Any]:
    """The keyword overrides passed to the env factory for a config and variant."""
    out: dict[str, Any] = {
        "features": variant.use_phi_res,
        "exploration_reward": variant.exploration_reward,
        "max_steps": cfg.max_steps,
        "flow": cfg.flow,
    }
    if cfg.env_preset is not None:
        out["preset"] = cfg.env_preset
    return out | cfg.env_overrides


TASK_ENV_FACTORY = "evl_bench.env:make"
EXPLORE_ENV_FACTORY = "evl_bench.env.explore:make"  # movements and R^exp only (training only)


def env_factory_ref(cfg: TrainConfig) -> str:
    """The env factory of a run: ``cfg.env_factory`` if given, else the explore env for the
    ``explore_pretrain`` variant and the task's own env (``evl_bench.env.make``) for every other."""
    if cfg.env_factory:
        return cfg.env_factory
    return EXPLORE_ENV_FACTORY if get_variant(cfg.variant).explore_pretrain else TASK_ENV_FACTORY


def backbone_path(cfg: TrainConfig) -> Path:
    """The F_t backbone file of a run: ``backbone_weights`` or the default train-split backbone."""
    return Path(cfg.backbone_weights) if cfg.backbone_weights else default_backbone_path()


def build_env(cfg: TrainConfig) -> gym.Env:
    """One training env: task env (with F_t when the variant has phi_res) -> its step limit as the
    episode's end -> Annotate's training cost
    (``eps_ann``, if set) -> episode stats -> variant's actions -> the policy's observation keys."""
    torch.set_num_threads(cfg.torch_threads)  # also in SubprocVecEnv workers (their perception uses torch)
    variant = get_variant(cfg.variant)
    overrides = env_overrides(cfg, variant)
    if variant.use_phi_res:
        overrides["feature_extractor"] = FeatureExtractor(
            backbone_path(cfg), device=str(get_device(cfg.device))
        )
    movement = (
        load_movement_policy(cfg.movement_policy, Path(cfg.out_dir)) if variant.fixed_movement else None
    )
    privileged = movement_privileged(movement)
    if privileged:  # the movement policy's (the space filler's floor plan); the policy never sees it
        overrides["privileged"] = privileged
    env: gym.Env = HorizonEnds(load_ref(env_factory_ref(cfg), "the env factory")(cfg.task_id, **overrides))
    if cfg.eps_ann is not None:
        env = AnnotationCost(env, cfg.eps_ann)
    env = EpisodeStats(env)
    env = AdaptedActions(env, ActionAdapter(variant, movement))
    keys = policy_observation_keys(variant.use_phi_img, variant.use_phi_res, variant.use_propagated)
    return FilterObservation(env, list(keys))  # drops pose / depth: the policy sees none of them


def make_vec_env(cfg: TrainConfig) -> VecEnv:
    fns: list[Callable[[], gym.Env]] = [functools.partial(build_env, cfg) for _ in range(cfg.n_envs)]
    venv = SubprocVecEnv(fns) if cfg.vec_env == "subproc" and cfg.n_envs > 1 else DummyVecEnv(fns)
    venv.seed(cfg.seed)
    return venv


# 3. The policy (the paper's network) -------------------------------------------------------------
def make_model(cfg: TrainConfig, venv: VecEnv) -> RecurrentPPO:
    v = get_variant(cfg.variant)
    return RecurrentPPO(
        "MultiInputLstmPolicy",
        venv,
        learning_rate=cfg.learning_rate,
        n_steps=cfg.n_steps,
        batch_size=cfg.minibatch_size,
        n_epochs=cfg.n_epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef,
        vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs=policy_kwargs(v.use_phi_img, v.use_phi_res, v.use_propagated, cfg.label_encoding),
        seed=cfg.seed,
        device=cfg.device,
        verbose=0,
    )


# 4. Logging and checkpoints ----------------------------------------------------------------------
def rollout_size(model: BaseAlgorithm) -> int:
    """Environment steps per PPO update (``n_steps * n_envs``)."""
    if not isinstance(model, OnPolicyAlgorithm):
        raise TypeError(f"expected an on-policy algorithm such as RecurrentPPO, got {type(model).__name__}")
    return model.n_steps * model.n_envs


class CurveLogger(BaseCallback):
    """One CSV row per finished training episode (the learning curves)."""

    FIELDS = (
        "timesteps",
        "update",
        "episode",
        "reward",
        "length",
        "miou",
        "n_annotate",
        "n_collect",
        "wall_s",
    )

    def __init__(self, path: Path, start_time: float, episodes_before: int, wall_before: float = 0.0):
        super().__init__()
        self.path, self.t0, self.episode = path, start_time - wall_before, episodes_before

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            stats = info.get("episode_stats")
            if stats is None:
                continue
            new = not self.path.exists()
            row = {
                "timesteps": self.num_timesteps,
                "update": self.num_timesteps // rollout_size(self.model),
                "episode": self.episode,
                "wall_s": round(time.perf_counter() - self.t0, 3),
                **stats,
            }
            with self.path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(self.FIELDS) + sorted(set(row) - set(self.FIELDS)))
                if new:
                    writer.writeheader()
                writer.writerow(row)
            self.episode += 1
        return True


class Checkpointer(BaseCallback):
    """Saves after every ``every``-th PPO update (at the start of the next rollout) and at the end."""

    def __init__(self, out: Path, every: int):
        super().__init__()
        self.out, self.every = out, every

    def save(self) -> Path:
        path = self.out / "checkpoints" / f"step_{self.num_timesteps:09d}.zip"
        path.parent.mkdir(parents=True, exist_ok=True)
        self.model.save(path)
        shutil.copyfile(path, self.out / LATEST)
        return path

    def _on_rollout_start(self) -> None:
        updates = self.num_timesteps // rollout_size(self.model)
        if updates and updates % self.every == 0:
            self.save()

    def _on_training_end(self) -> None:
        self.save()

    def _on_step(self) -> bool:
        return True


class EpisodesDone(Exception):
    """Raised by ``EpisodeBudget`` to end ``learn`` at an update boundary."""


class EpisodeBudget(BaseCallback):
    """Ends training at the start of the first rollout after ``episodes`` training episodes are done
    (they were all in the PPO update just made), after saving that update's checkpoint."""

    def __init__(self, curves: CurveLogger, checkpointer: Checkpointer, episodes: int):
        super().__init__()
        self.curves, self.checkpointer, self.episodes = curves, checkpointer, episodes

    def _on_rollout_start(self) -> None:
        if self.curves.episode >= self.episodes:
            path = self.checkpointer.out / "checkpoints" / f"step_{self.num_timesteps:09d}.zip"
            if not path.is_file():  # ``Checkpointer`` saves every ``checkpoint_every`` updates only
                self.checkpointer.save()
            raise EpisodesDone

    def _on_step(self) -> bool:
        return True


def write_meta(cfg: TrainConfig, out: Path) -> dict:
    """The run's metadata (what ``RLAgent`` needs to act as trained); copies the F_t backbone in."""
    variant = get_variant(cfg.variant)
    meta: dict[str, Any] = {"config": asdict(cfg), "variant": variant.to_dict()}
    if variant.use_phi_res:
        shutil.copyfile(backbone_path(cfg), out / BACKBONE_FILE)
        meta["backbone"] = BACKBONE_FILE
    (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    return meta


def init_from_export(
    model: RecurrentPPO,
    export_dir: Path,
    cfg: TrainConfig,
    out: Path,
    rates: Mapping[int, float] = BOUNCE_VAL_RATES,
) -> dict[str, Any]:
    """Start ``model`` from an exported policy (``evl-bench export-rl``) or a run folder; returns what
    was done (recorded in the run's ``rl_meta.json``).

    Of the same variant: its weights, step count and learning curves (Adam starts afresh, as an export
    has no optimizer state). Of ``explore_pretrain`` (the movement-only first phase) into another
    variant: the whole network and the movement rows of the head, perception rows set so that the
    policy takes them at ``rates`` on the reference observation (``evl_bench.rl.transfer``); the step
    count and the curves start at 0, as a new run."""
    zip_path, run = locate_checkpoint(export_dir)
    meta = json.loads((run / META_FILE).read_text())
    source = meta["config"]["variant"]
    data, state = read_policy_checkpoint(zip_path, device=cfg.device)
    done: dict[str, Any] = {
        "path": str(export_dir),
        "variant": source,
        "num_timesteps": int(data["num_timesteps"]),
    }
    if source == cfg.variant and meta.get("imitation"):
        raise RunSetupError(
            f"{export_dir} is a behaviour cloning (train-bc): continue it with train-bc --resume, or "
            "start another variant from it (e.g. --variant full --init-from it)"
        )
    if source == cfg.variant:
        check_same_reward(meta["config"], cfg, export_dir)
        theirs, ours = training_tag(meta["config"]), training_tag(asdict(cfg))
        if theirs and theirs != ours:  # a branch goes on as it was: its name could not tell the two apart
            raise RunSetupError(
                f"{export_dir} was trained at other settings than the paper's ({theirs[1:]} in its name): "
                "continue it with the same --learning-rate and --eps-ann"
            )
        if (run / MOVER_DIR / META_FILE).is_file():  # a learnt_perception export: on the same path only
            theirs = json.loads((run / MOVER_DIR / META_FILE).read_text()).get("kept_digest")
            ours = json.loads((out / MOVER_DIR / META_FILE).read_text()).get("kept_digest")
            if theirs != ours:
                raise RunSetupError(
                    f"{export_dir} learnt on another path than --movement-policy {cfg.movement_policy}"
                )
        model.policy.load_state_dict({k: v.float() for k, v in state.items()})
        model.num_timesteps = int(data["num_timesteps"])
        if (run / CURVES).is_file():
            shutil.copyfile(run / CURVES, out / CURVES)
        if meta.get("initialised_from"):  # the source's own start (a pretraining) stays on record
            done["source_initialised_from"] = meta["initialised_from"]
        return done | {"how": "same variant: weights, step count and curves"}
    if not get_variant(source).explore_pretrain:
        raise RunSetupError(
            f"{export_dir} holds variant {source!r}, not {cfg.variant!r} (nor explore_pretrain)"
        )
    target = get_variant(cfg.variant)
    if target.fixed_movement:  # perception decisions on the pretraining's own path (``evl_bench.rl.mover``)
        if not is_pretrained_ref(cfg.movement_policy):
            raise RunSetupError(
                f"variant {cfg.variant!r} starts from a movement pretraining only on its path: "
                f"add --movement-policy {export_dir}"
            )
        kept = json.loads((out / MOVER_DIR / META_FILE).read_text()).get("kept_digest")
        if kept != policy_digest(zip_path):
            raise RunSetupError(f"--init-from {export_dir} is not the pretraining whose path it follows")
        biases = load_pretrained_perception(model.policy, state, rates)
    else:
        biases = load_pretrained(model.policy, state, rates)
    if meta.get("imitation"):  # behaviour-cloned (route (b)), not PPO on R^exp
        done["imitation"] = {
            k: meta["imitation"].get(k)
            for k in ("expert", "expert_name", "demo_steps", "episodes", "epochs_done")
        }
    return done | {
        "how": f"{TRANSFER}: network and movement logits copied, perception rows zero weight",
        "explore_tag": explore_tag(meta["config"]),
        "perception_rates": {str(k): rates[k] for k in biases},
        "perception_biases": {str(k): round(b, 6) for k, b in biases.items()},
    }


def check_run_setup(cfg: TrainConfig, out: Path, resuming: bool, init_from: str | Path | None) -> None:
    """Before anything is written or built: a resumed run keeps its variant, reward, learning rate,
    annotation cost and movement policy; a ``learnt_perception`` run has a movement policy, and one on a pretraining's path starts
    from that pretraining (``--init-from`` it), so that its name says what it is; a run starts from a
    movement pretraining of its own network only (``check_init_source``)."""
    variant = get_variant(cfg.variant)
    if variant.fixed_movement and not cfg.movement_policy:
        raise RunSetupError(
            f"variant {cfg.variant!r} needs --movement-policy (a baseline's 'module:Class' or a pretraining)"
        )
    if resuming:
        old = json.loads((out / META_FILE).read_text())["config"]
        if old["variant"] != cfg.variant:
            raise RunSetupError(f"{out} holds variant {old['variant']!r}, asked to resume {cfg.variant!r}")
        check_same_reward(old, cfg, out)
        lr = float(old.get("learning_rate", DEFAULT_LEARNING_RATE))
        if lr != cfg.learning_rate:  # the checkpoint would go on at its own rate whatever was asked
            raise RunSetupError(
                f"{out} trains at --learning-rate {lr:g}: resume it with that, or start another run "
                f"from its export with --init-from at {cfg.learning_rate:g}"
            )
        if old.get("eps_ann") != cfg.eps_ann:
            asked = "the task's" if cfg.eps_ann is None else f"{cfg.eps_ann:g}"
            raise RunSetupError(
                f"{out} trains with {_eps_flag(old.get('eps_ann'))}: resume it with that, or start another "
                f"run from its export with --init-from at {asked}"
            )
        was, now = old.get("movement_policy"), cfg.movement_policy
        if variant.fixed_movement and (is_pretrained_ref(was) != is_pretrained_ref(now) or (
            not is_pretrained_ref(now) and was != now
        )):  # fmt: skip
            raise RunSetupError(f"{out} learnt on the path of {was}, not {now}: resume it with the same")
    elif variant.fixed_movement and is_pretrained_ref(cfg.movement_policy) and init_from is None:
        raise RunSetupError(
            f"a {cfg.variant} run on a pretraining's path starts from it: add --init-from {cfg.movement_policy}"
        )
    if not resuming and init_from is not None:
        check_init_source(variant, Path(init_from))


def check_init_source(variant: Variant, init_from: Path) -> None:
    """A run starts from a movement pretraining only if that is its own network's and it keeps the
    exploration reward (``variants.pretraining_mismatch``)."""
    _, run = locate_checkpoint(init_from)
    source = get_variant(json.loads((run / META_FILE).read_text())["config"]["variant"])
    why = pretraining_mismatch(source, variant) if source.explore_pretrain and source != variant else None
    if why:
        raise RunSetupError(f"--init-from {init_from}: {why}")


def _eps_flag(eps: float | None) -> str:
    return "the task's eps_ann (no --eps-ann)" if eps is None else f"--eps-ann {eps:g}"


def check_same_reward(old: Mapping[str, Any], cfg: TrainConfig, where: str | Path) -> None:
    """A run continues on the reward it was trained on (the explore env's ``reward``, if any)."""
    was = (old.get("env_overrides") or {}).get("reward", "exploration")
    now = cfg.env_overrides.get("reward", "exploration")
    if was != now:
        raise RunSetupError(
            f"{where} was trained with --explore-reward {was}; continue it with the same, not {now}"
        )


def reseed(model: RecurrentPPO, venv: VecEnv, cfg: TrainConfig) -> None:
    """Seed a continued run by its step count, so that it draws new training episodes rather than
    replaying the first ones of the run it continues."""
    model.set_random_seed(cfg.seed + model.num_timesteps)
    venv.seed(cfg.seed + model.num_timesteps)


def train(
    cfg: TrainConfig,
    resume: bool = False,
    init_from: str | Path | None = None,
    init_rates: Mapping[int, float] = BOUNCE_VAL_RATES,
) -> dict[str, Any]:
    """Train (or resume) one agent; returns a summary (timesteps, wall time, env steps/s, paths).

    ``init_from``: an exported policy folder (or a run folder) to start from when the run folder has
    no checkpoint: a run whose folder was lost continues from its committed export, with a fresh Adam
    state; or a movement pretraining (``explore_pretrain``) initialises another variant, its
    perception actions taken at ``init_rates`` (action -> probability) at first (``init_from_export``)."""
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    latest = out / LATEST
    check_run_setup(cfg, out, resume and latest.exists(), init_from)
    if get_variant(cfg.variant).fixed_movement and is_pretrained_ref(cfg.movement_policy):
        keep_mover(str(cfg.movement_policy), out)  # the run (and its exports) carries its movements
    venv = make_vec_env(cfg)
    if resume and latest.exists():
        if "imitation" in json.loads((out / META_FILE).read_text()):
            raise RunSetupError(
                f"{out} is a behaviour cloning (train-bc): continue it with train-bc --resume, or start "
                "a run in another folder from it with --init-from"
            )
        model = RecurrentPPO.load(latest, env=venv, device=cfg.device)
    else:
        if resume:
            print(f"no checkpoint in {out}; starting afresh", file=sys.stderr)
        model = make_model(cfg, venv)
        meta = write_meta(cfg, out)
        if init_from is not None:
            meta["initialised_from"] = init_from_export(model, Path(init_from), cfg, out, init_rates)
            (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    start_steps = model.num_timesteps
    if start_steps:  # a continued run, from its checkpoint or from an export
        reseed(model, venv, cfg)
    if truncate_curves(out / CURVES, start_steps):
        print(
            f"{out / CURVES}: dropped the episodes after step {start_steps} (not in the checkpoint)",
            file=sys.stderr,
        )
    remaining = cfg.total_timesteps - start_steps
    episodes = count_episodes(out / CURVES)
    if cfg.total_episodes is not None and episodes >= cfg.total_episodes:
        remaining = 0
    formats = [CSVOutputFormat(str(out / f"progress_{start_steps:09d}.csv"))]
    model.set_logger(Logger(str(out), formats + ([HumanOutputFormat(sys.stdout)] if cfg.verbose else [])))
    t0 = time.perf_counter()
    if remaining > 0:
        curves = CurveLogger(out / CURVES, t0, episodes, last_wall_s(out / CURVES))
        checkpointer = Checkpointer(out, cfg.checkpoint_every)
        callbacks: list[BaseCallback] = [curves, checkpointer]
        if cfg.total_episodes is not None:
            callbacks.append(EpisodeBudget(curves, checkpointer, cfg.total_episodes))
        try:
            model.learn(remaining, callback=callbacks, reset_num_timesteps=start_steps == 0)
        except EpisodesDone:
            pass
    wall = time.perf_counter() - t0
    venv.close()
    done = model.num_timesteps - start_steps
    return {
        "timesteps": model.num_timesteps,
        "new_timesteps": done,
        "wall_s": wall,
        "env_steps_per_s": done / wall if wall > 0 else float("nan"),
        "episodes": count_episodes(out / CURVES),
        "checkpoint": str(latest),
        "curves": str(out / CURVES),
    }
