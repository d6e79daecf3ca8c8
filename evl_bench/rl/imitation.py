"""Behaviour cloning of a baseline's movement policy (route (b) of issue 40: docs/rl-agent.md,
"Training route for issue 40, route (b)").

A movement pretraining like ``explore_pretrain`` (the same network over the same observation keys,
with a 5-way head over the movements, on the explore env: no refinement), learnt by imitation instead
of PPO. An expert (a baseline, ``module:Class``, e.g. ``baselines.frontier:FrontierAgent``) walks
random train-split episodes with the privileged information it declares (frontier: pose and depth);
the student is trained on what the policy sees there (I_t, S_t all unknown, P_t, F_t) to take the
expert's movement (``next_move``: its movement policy alone, its perception rule never asked):
1. ``collect_demonstrations``: one ``.npz`` per episode under ``demos/`` (resumable; each keeps the
   wall seconds of its walk, so that ``rl_meta.json`` can state the route's compute);
2. ``clone``: epochs of full-episode sequences through the recurrent policy (its LSTM state carried
   over the 256 steps, as when it acts), loss = cross-entropy to the expert's movement + ``vf_coef``
   x the squared error of the value head to the episode's discounted exploration return (so that the
   critic starts, as route (a)'s, from a value of exploration returns); held-out episodes give the
   validation loss and accuracy of every epoch (``bc_curves.csv``).
The run folder is an ``explore_pretrain`` run (``latest.zip`` is an sb3 checkpoint, its step count the
demonstration steps), so ``train-rl --variant full --init-from RUN`` fine-tunes it exactly as it
fine-tunes route (a)'s pretraining, and ``rl_meta.json`` records the imitation (expert, episodes).

Plain behaviour cloning (the expert acts, the student never does): the student's own states are not
labelled (no DAgger), since a baseline's movement policy keeps its own map of the path it took.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.vec_env import DummyVecEnv

from evl_bench.loader import load_ref
from evl_bench.rl.checkpoints import BACKBONE_FILE, BC_CURVES, BEST, LATEST, META_FILE
from evl_bench.rl.features import FeatureExtractor
from evl_bench.rl.policy import policy_observation_keys
from evl_bench.rl.train import (
    TrainConfig,
    backbone_path,
    build_env,
    env_factory_ref,
    env_overrides,
    make_config,
    make_model,
    write_meta,
)
from evl_bench.rl.variants import get_variant, movement_privileged, next_movement

DEMOS = "demos"
MANIFEST = "manifest.json"  # what the demonstrations under demos/ were walked with
VARIANT = "explore_pretrain"


class CloningError(ValueError):
    """A cloning run that cannot start as asked; the message says what to do (the CLI prints it)."""


@dataclass
class ImitationConfig:
    expert: str = "baselines.frontier:FrontierAgent"  # "module:Class", a movement policy
    episodes: int = 64  # demonstrations, random train-split episodes
    held_out: int = 8  # of them, for the validation loss (never trained on)
    epochs: int = 20
    sequences: int = 2  # episodes per gradient step (each a whole sequence)
    learning_rate: float = 3e-4
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.held_out < self.episodes:
            raise CloningError(
                f"held_out must be in 1..episodes-1 (--held-out below --episodes), got {self.held_out} of {self.episodes}"
            )
        if self.epochs < 1 or self.sequences < 1:
            raise CloningError("--epochs and --sequences must be positive")


def demo_seed(seed: int, index: int) -> int:
    """The reset seed of demonstration ``index`` (a random train-split episode)."""
    return int(np.random.SeedSequence([seed, 40_000, index]).generate_state(1)[0])


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma G_{t+1}, with G after the last step 0 (float64)."""
    out = np.zeros(len(rewards), dtype=np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = float(rewards[t]) + gamma * acc
        out[t] = acc
    return out


def _demo_env(cfg: TrainConfig, expert: Any) -> Any:
    variant = get_variant(cfg.variant)
    overrides = env_overrides(cfg, variant)
    if variant.use_phi_res:
        overrides["feature_extractor"] = FeatureExtractor(backbone_path(cfg), device="cpu")
    privileged = movement_privileged(expert)
    if privileged:
        overrides["privileged"] = privileged
    return load_ref(env_factory_ref(cfg), "the env factory")(cfg.task_id, **overrides)


def collect_demonstrations(cfg: TrainConfig, icfg: ImitationConfig, out: Path) -> list[Path]:
    """Walk ``icfg.episodes`` random train episodes with the expert; one ``demos/ep_NNNN.npz`` each
    (the policy's observation keys, ``actions``, ``rewards``); episodes already on disk are kept."""
    variant = get_variant(cfg.variant)
    keys = policy_observation_keys(variant.use_phi_img, variant.use_phi_res, variant.use_propagated)
    folder = out / DEMOS
    folder.mkdir(parents=True, exist_ok=True)
    walked = demo_manifest(cfg, icfg)
    manifest = folder / MANIFEST
    if manifest.is_file():
        old = json.loads(manifest.read_text())
        if old != walked:
            diff = {k: (old.get(k), v) for k, v in walked.items() if old.get(k) != v}
            raise CloningError(
                f"{folder} holds demonstrations walked with other settings {diff} (old, new): "
                "use another --out, or the settings they were walked with"
            )
    else:
        manifest.write_text(json.dumps(walked, indent=2, sort_keys=True))
    paths = [folder / f"ep_{i:04d}.npz" for i in range(icfg.episodes)]
    missing = [i for i, p in enumerate(paths) if not p.is_file()]
    if not missing:
        return paths
    expert = load_ref(icfg.expert, "the expert")()
    env = _demo_env(cfg, expert)
    try:
        for i in missing:
            seed = demo_seed(icfg.seed, i)
            t0 = time.perf_counter()
            obs, info = env.reset(seed=seed)
            expert.reset(obs, {**info, "seed": seed})
            steps: dict[str, list[np.ndarray]] = {k: [] for k in keys}
            actions: list[int] = []
            rewards: list[float] = []
            done = False
            while not done:
                for k in keys:
                    steps[k].append(np.asarray(obs[k]))
                action = next_movement(expert, obs)
                obs, reward, terminated, truncated, _ = env.step(action)
                actions.append(action)
                rewards.append(float(reward))
                done = bool(terminated or truncated)
            tmp = paths[i].with_suffix(".tmp.npz")
            arrays: dict[str, Any] = {k: np.stack(v) for k, v in steps.items()}
            arrays["actions"] = np.asarray(actions, np.int64)
            arrays["rewards"] = np.asarray(rewards, np.float32)
            arrays["wall_s"] = np.float64(time.perf_counter() - t0)  # the expert's walk: the route's compute
            np.savez_compressed(tmp, **arrays)
            tmp.replace(paths[i])
    finally:
        env.close()
    return paths


def demo_manifest(cfg: TrainConfig, icfg: ImitationConfig) -> dict[str, Any]:
    """What decides a demonstration: expert, seed, task, env preset and overrides, episode length."""
    return {
        "expert": icfg.expert,
        "seed": icfg.seed,
        "task_id": cfg.task_id,
        "env_preset": cfg.env_preset,
        "env_overrides": cfg.env_overrides,
        "max_steps": cfg.max_steps,
        "backbone": str(backbone_path(cfg)),
    }


def load_demo(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def sequence_batch(
    policy: Any, demos: list[dict[str, np.ndarray]], gamma: float
) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, RNNStates]:
    """Whole episodes as one batch of sequences, sequence-major (what sb3's recurrent policy reads):
    observations, expert actions, discounted returns, episode starts, zero LSTM states.

    The episode starts are all 0: each sequence is one whole episode from zero LSTM states, so a
    reset at its first step would change nothing, and sb3-contrib runs all-zero starts through one
    fused LSTM call instead of a Python loop over the steps (tested equal to stepping the policy)."""
    lengths = {len(d["actions"]) for d in demos}
    if len(lengths) != 1:
        raise ValueError(f"episodes of one batch must have one length, got {sorted(lengths)}")
    keys = tuple(policy.observation_space.spaces)
    obs, _ = policy.obs_to_tensor({k: np.concatenate([d[k] for d in demos]) for k in keys})
    actions = torch.as_tensor(np.concatenate([d["actions"] for d in demos]), device=policy.device)
    returns = torch.as_tensor(
        np.concatenate([discounted_returns(d["rewards"], gamma) for d in demos]),
        dtype=torch.float32,
        device=policy.device,
    )
    (n_steps,) = lengths
    starts = torch.zeros(len(demos) * n_steps, device=policy.device)
    layers, _, hidden = policy.lstm_hidden_state_shape
    zeros = torch.zeros((layers, len(demos), hidden), device=policy.device)
    states = RNNStates((zeros, zeros.clone()), (zeros.clone(), zeros.clone()))
    return obs, actions, returns, starts, states


def bc_losses(
    policy: Any, demos: list[dict[str, np.ndarray]], gamma: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """(cross-entropy to the expert's actions, value MSE to the returns) on ``demos``."""
    obs, actions, returns, starts, states = sequence_batch(policy, demos, gamma)
    values, log_prob, _ = policy.evaluate_actions(obs, actions, states, starts)
    return -log_prob.mean(), torch.mean((values.flatten() - returns) ** 2)


def argmax_accuracy(policy: Any, demos: list[dict[str, np.ndarray]]) -> float:
    """How often the student's most likely movement is the expert's, along the expert's episodes."""
    obs, actions, _, starts, states = sequence_batch(policy, demos, 0.0)
    with torch.no_grad():
        dist, _ = policy.get_distribution(obs, states.pi, starts)
    return float((dist.distribution.probs.argmax(-1) == actions).float().mean())


def _append_row(path: Path, row: dict[str, Any]) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def clone(
    cfg: TrainConfig, icfg: ImitationConfig, resume: bool = False, verbose: bool = True
) -> dict[str, Any]:
    """Collect the demonstrations (what is missing) and train the student; returns a summary.

    ``resume``: keep the demonstrations on disk (always) and continue from ``latest.zip`` at the
    epoch ``bc_curves.csv`` reached (Adam afresh; ``wall_s`` goes on from its last row), else start
    the student afresh."""
    if not get_variant(cfg.variant).explore_pretrain:
        raise CloningError(f"behaviour cloning trains the {VARIANT} variant, not {cfg.variant!r}")
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out_dir)
    if (out / LATEST).is_file() and not (out / BC_CURVES).is_file():
        raise CloningError(
            f"{out} has a checkpoint but no {BC_CURVES}: not a train-bc run; use another --out"
        )
    _expert_name(icfg.expert)  # a bad reference fails here, before any walk
    out.mkdir(parents=True, exist_ok=True)
    paths = collect_demonstrations(cfg, icfg, out)
    demos = [load_demo(p) for p in paths]
    collect_s = sum(float(d.pop("wall_s", np.nan)) for d in demos)  # nan: a demo written without it
    held, train_demos = demos[: icfg.held_out], demos[icfg.held_out :]
    demo_steps = sum(len(d["actions"]) for d in demos)

    venv = DummyVecEnv([lambda: build_env(cfg)])  # the spaces train-rl's explore_pretrain policy has
    curves = out / BC_CURVES
    done_epochs, wall_before, rows = 0, 0.0, []
    if resume and (out / LATEST).is_file() and curves.is_file():
        model = RecurrentPPO.load(out / LATEST, env=venv, device=cfg.device)
        rows = _rows(curves)
        done_epochs, wall_before = len(rows), float(rows[-1]["wall_s"]) if rows else 0.0
    else:
        if resume:
            print(f"no cloning checkpoint in {out}; starting the student afresh", file=sys.stderr)
        curves.unlink(missing_ok=True)
        model = make_model(cfg, venv)
    venv.close()
    meta = write_meta(cfg, out)
    meta["imitation"] = {
        **asdict(icfg),
        "expert_name": _expert_name(icfg.expert),
        "demo_steps": demo_steps,
        "collect_s": round(collect_s, 1),
        "epochs_done": done_epochs,
        "best_epoch": int(min(rows, key=lambda r: float(r["val_nll"]))["epoch"]) if rows else None,
        "how": "behaviour cloning of the expert's movements (next_move) on the explore env, "
        "whole-episode sequences; value fitted to discounted exploration returns",
    }
    (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    policy = model.policy
    optimizer = torch.optim.Adam(policy.parameters(), lr=icfg.learning_rate)
    best = min((float(r["val_nll"]) for r in rows), default=np.inf)
    t1 = time.perf_counter() - wall_before  # wall_s counts across resumed segments
    for epoch in range(done_epochs, icfg.epochs):
        policy.set_training_mode(True)
        order = np.random.default_rng([icfg.seed, epoch]).permutation(len(train_demos))
        nll_sum = 0.0
        for b in range(0, len(order), icfg.sequences):
            nll, vf = bc_losses(policy, [train_demos[i] for i in order[b : b + icfg.sequences]], cfg.gamma)
            loss = nll + icfg.vf_coef * vf
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), icfg.max_grad_norm)
            optimizer.step()
            nll_sum += float(nll.detach()) * min(icfg.sequences, len(order) - b)
        policy.set_training_mode(False)
        with torch.no_grad():
            val_nll, val_vf = bc_losses(policy, held, cfg.gamma)
        val_acc = argmax_accuracy(policy, held)
        row = {
            "epoch": epoch,
            "train_nll": round(nll_sum / len(order), 5),
            "val_nll": round(float(val_nll), 5),
            "val_value_mse": round(float(val_vf), 6),
            "val_accuracy": round(val_acc, 4),
            "wall_s": round(time.perf_counter() - t1, 1),
        }
        model.num_timesteps = demo_steps
        save_atomic(model, out / LATEST)  # before the row: a row always has its checkpoint
        if row["val_nll"] < best:  # the epoch with the lowest held-out NLL
            best = row["val_nll"]
            save_atomic(model, out / BEST)
            meta["imitation"]["best_epoch"] = epoch
        _append_row(curves, row)
        meta["imitation"]["epochs_done"] = epoch + 1
        (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
        if verbose:
            print(json.dumps(row), flush=True)
    return {
        "demo_episodes": len(demos),
        "demo_steps": demo_steps,
        "collect_s": round(collect_s, 1),
        "train_s": round(time.perf_counter() - t1, 1),
        "checkpoint": str(out / LATEST),
        "curves": str(curves),
        "backbone": str(out / BACKBONE_FILE) if (out / BACKBONE_FILE).is_file() else None,
    }


def save_atomic(model: RecurrentPPO, path: Path) -> None:
    """``model.save(path)`` through a temporary file, so that a kill never leaves half a checkpoint."""
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    tmp.replace(path)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _expert_name(ref: str) -> str:
    """``baselines.frontier:FrontierAgent`` -> ``frontier`` (its ``base_name`` or ``name``)."""
    cls = load_ref(ref, f"the expert {ref!r}")
    return str(getattr(cls, "base_name", None) or getattr(cls, "name", None) or cls.__name__)


def imitation_config(scale: str = "cpu", **changes: Any) -> TrainConfig:
    """The train-rl config of a cloning run: ``explore_pretrain`` at a scale, with ``changes``."""
    return make_config(scale, variant=VARIANT, **changes)
