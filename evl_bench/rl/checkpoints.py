"""Checkpoint I/O of the RL agent: the files of a ``train-rl`` run folder and of an exported policy,
finding a checkpoint, reading its policy, the learning-curve file, and ``export_policy``.

Shared by ``train`` (which writes runs), ``agent`` (which loads them) and ``commands`` (export-rl),
so that none of them imports another. A run folder holds ``rl_meta.json`` (config and variant),
``latest.zip`` and ``checkpoints/step_*.zip`` (sb3 checkpoints), ``curves.csv`` (one row per
training episode) and, for variants with F_t, ``backbone.pt``; an export holds ``policy.zip``
(policy only, float16 by default) with the same metadata, backbone and curves.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path
from typing import Any, cast

from evl_bench.agents.base import valid_name


class RunSetupError(ValueError):
    """A training run that cannot start as asked (another variant, reward or movement policy than its
    folder's or export's): ``evl-bench train-rl`` prints it as one line."""


META_FILE = "rl_meta.json"
LATEST = "latest.zip"
BEST = "best.zip"  # a cloning run's epoch with the lowest held-out NLL (``evl_bench.rl.imitation``)
CURVES = "curves.csv"
BC_CURVES = "bc_curves.csv"  # a behaviour-cloning run's epochs (``evl_bench.rl.imitation``)
BACKBONE_FILE = "backbone.pt"
MOVER_DIR = "movement"  # a learnt_perception run's pretrained movement policy (``evl_bench.rl.mover``)
POLICY_FILE = "policy.zip"  # an exported, policy-only checkpoint (``export_policy``)


CHECKPOINT_ENV = "EVL_RL_CHECKPOINT"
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


def default_export_name(meta: dict, steps: int, run: Path | None = None) -> str:
    """``rl-<variant>-<k steps>k``; a ``learnt_perception`` policy also names the path it learnt on
    (``rl-learnt-perception-space-filler-51k``), as one trained on bounce's path is another agent, and
    one fine-tuned from a movement pretraining names that pretraining's steps (``rl-full-explore60k-20k``:
    its own step count starts at 0, so it must not share ``rl-full-20k`` with the original run); one on
    a movement pretraining's path (kept in ``run/movement``) ``rl-learnt-perception-explore33k-<k>k``. A
    behaviour-cloned pretraining is ``rl-bc-<expert>-<k demonstration steps>k-<epochs>ep`` and its
    fine-tunings ``rl-full-bc<expert><k>k<epochs>ep-<k>k``. Its own training settings apart from the
    paper's follow (``training_tag``: ``rl-full-explore33k-eps5e-3-40k``)."""
    variant = meta["variant"]["name"].replace("_", "-")
    if meta["variant"].get("explore_pretrain"):
        tag = explore_tag(meta["config"])  # another reward than eq. 4 or another step size: another policy
        variant += tag.replace("exploreref", "-refseen").replace("explore", "")
    ref = meta["config"].get("movement_policy") if meta["variant"].get("fixed_movement") else None
    if ref:
        from evl_bench.rl.mover import movement_name

        variant += "-" + movement_name(ref, run)
    bc = meta.get("imitation")
    if bc:  # a behaviour-cloned movement pretraining (``evl_bench.rl.imitation``): expert, steps, epochs
        return f"rl-bc-{bc['expert_name']}-{steps // 1000}k" + epochs_tag(bc, "-")
    init = meta.get("initialised_from") or {}
    while init.get("source_initialised_from"):  # continued from an export: that run's start counts
        init = init["source_initialised_from"]
    if str(init.get("how", "")).startswith(TRANSFER) and not ref:  # fine-tuned from a movement pretraining
        start = init.get("imitation")
        how = f"bc{start['expert_name']}" if start else init.get("explore_tag", "explore")
        variant += f"-{steps_tag(how, int(init['num_timesteps']))}" + (epochs_tag(start, "") if start else "")
    if not meta["variant"].get("explore_pretrain"):
        variant += training_tag(meta["config"])
    return f"rl-{variant}-{steps // 1000}k"


#: PPO's Adam step size unless a run says otherwise (``TrainConfig.learning_rate``, ``--learning-rate``).
DEFAULT_LEARNING_RATE = 1e-4


def lr_text(lr: float) -> str:
    """A learning rate as a name part: ``3e-4``, ``1.5e-4``."""
    mantissa, exponent = f"{lr:.3e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def explore_tag(config: dict) -> str:
    """How an agent name calls a movement pretraining by its reward: ``explore`` (eq. 4) or
    ``exploreref`` (the explore env's ``reference_seen``); ``-lr3e-4`` after it if it was trained at
    another learning rate than ``DEFAULT_LEARNING_RATE`` (another branch of the same pretraining)."""
    reward = (config.get("env_overrides") or {}).get("reward", "exploration")
    return ("explore" if reward == "exploration" else "exploreref") + _lr_part(config)


def _lr_part(config: dict) -> str:
    """``-lr3e-4`` for a run at another step size than ``DEFAULT_LEARNING_RATE``, else nothing."""
    lr = float(config.get("learning_rate", DEFAULT_LEARNING_RATE))
    return "" if lr == DEFAULT_LEARNING_RATE else f"-lr{lr_text(lr)}"


def training_tag(config: dict) -> str:
    """A run's own training settings apart from the paper's, as a name part before its steps:
    ``-lr3e-4`` (PPO's step size), ``-eps5e-3`` (Annotate's training cost, ``--eps-ann``). A movement
    pretraining's step size is in its ``explore_tag`` instead (it names the pretraining wherever used)."""
    eps = config.get("eps_ann")
    return _lr_part(config) + ("" if eps is None else f"-eps{lr_text(float(eps))}")


def steps_tag(tag: str, steps: int) -> str:
    """A pretraining's tag and its steps: ``exploreref87k``, ``exploreref-lr3e-4-137k``."""
    return f"{tag}{'-' if tag[-1].isdigit() else ''}{int(steps) // 1000}k"


#: How ``init_from_export`` records a movement pretraining's transfer into another variant.
TRANSFER = "explore_pretrain transfer"


def epochs_tag(bc: dict, sep: str) -> str:
    """``-8ep`` for a cloning of 8 epochs (two clonings of one demonstration set differ by it)."""
    return f"{sep}{int(bc['epochs_done'])}ep" if bc.get("epochs_done") is not None else ""


def export_policy(
    checkpoint: str | Path, out_dir: str | Path, half: bool = True, name: str | None = None
) -> Path:
    """Write a run's policy alone (no optimizer state; float16 by default, computed in float32 after
    loading) with its metadata, backbone and learning curves: what ``RLAgent`` needs, small enough
    to commit. Training cannot resume from it (no Adam state); it resumes from the run folder.

    ``name`` is the agent name that results of this policy are filed under (default
    ``rl-<variant>-<thousands of training steps>k``, see ``default_export_name``), so that two
    checkpoints never share a results file."""
    from stable_baselines3.common.save_util import save_to_zip_file

    zip_path, run = locate_checkpoint(checkpoint)
    data, state = read_policy_checkpoint(zip_path)
    keep = {"policy_class", "observation_space", "action_space", "policy_kwargs", "num_timesteps", "seed"}
    policy: dict[str, Any] = {}
    halves: dict[Any, Any] = {}  # the shared feature extractor's tensors stay shared (stored once)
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
    bc = meta.get("imitation")
    if bc and zip_path.name == BEST:  # a cloning's best epoch, not its last: named by its own epochs
        meta["imitation"] = {**bc, "epochs_done": int(bc["best_epoch"]) + 1, "exported": BEST}
    steps = int(data.get("num_timesteps", 0))
    meta["exported_from"] = {"checkpoint": zip_path.name, "num_timesteps": steps}
    meta["name"] = name or default_export_name(meta, steps, run)
    if not valid_name(meta["name"]):
        raise ValueError(f"agent name {meta['name']!r}: use letters, digits, '.', '_' or '-'")
    (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    for file in (BACKBONE_FILE, CURVES, BC_CURVES):
        if (run / file).is_file():
            (out / file).write_bytes((run / file).read_bytes())
    truncate_curves(out / CURVES, steps)  # only the episodes this policy was trained on
    mover = run / MOVER_DIR  # a learnt_perception agent's pretrained movements go with it
    if (mover / POLICY_FILE).is_file() and mover.resolve() != (out / MOVER_DIR).resolve():
        shutil.copytree(mover, out / MOVER_DIR, dirs_exist_ok=True)
    return out / POLICY_FILE


def count_episodes(path: Path) -> int:
    if not path.exists():
        return 0
    with path.open() as f:
        return max(sum(1 for _ in f) - 1, 0)


def truncate_curves(path: Path, timesteps: int) -> int:
    """Drop the curve rows logged after ``timesteps`` (episodes of a rollout that an interruption
    lost before its update was checkpointed: resuming runs them again); returns the rows dropped."""
    if not path.exists():
        return 0
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames or [], list(reader)
    keep = [r for r in rows if int(r["timesteps"]) <= timesteps]
    if len(keep) < len(rows):
        tmp = path.with_suffix(".tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(keep)
        tmp.replace(path)
    return len(rows) - len(keep)


def last_wall_s(path: Path) -> float:
    """The cumulative training wall time at the last logged episode (0 for a new run): ``wall_s``
    in curves.csv counts across resumed segments (the time between a segment's last logged episode
    and its interruption is not counted)."""
    if not path.exists():
        return 0.0
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["wall_s"]) if rows else 0.0


def read_policy_checkpoint(
    zip_path: str | Path, device: str = "cpu"
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(sb3 data, policy state dict) of a training checkpoint or an exported policy."""
    from stable_baselines3.common.save_util import load_from_zip_file

    data, params, _ = load_from_zip_file(zip_path, device=device)
    if data is None or "policy" not in params:
        raise ValueError(f"{zip_path} is not an sb3 checkpoint with a policy")
    state = cast(dict[str, Any], params["policy"])  # a state dict; sb3 annotates params' values as Tensor
    return data, state
