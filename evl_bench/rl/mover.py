"""A movement pretraining (``explore_pretrain``) as the movement policy of ``learnt_perception``.

Route (a) of issue 40 with a frozen path (docs/rl-agent.md, Variants, "On a learnt path"): phase 1
learns the movements (``train-rl --variant explore_pretrain``, on eq. 4 or ``--explore-reward
reference_seen``, or ``train-bc``); phase 2 learns only the
perception decisions (move on / Annotate / Collect) with the full reward, while the phase-1 policy,
frozen, chooses every movement. Both policies see only the agent's own observations, so the agent
uses no privileged information.

``PretrainedMover`` reads what the pretraining was trained on: the image, P_t, F_t with its own
backbone, and S_t all ``UNKNOWN`` (the explore env has no segmentation network; the task env's S_t is
masked). It steps its LSTM on movement steps only (the perception steps in between do not move the
camera) and samples its action as in its training (under argmax the pilot only turns on the spot),
from torch's global generator, which the runner seeds by the episode before ``reset``.

A ``learnt_perception`` run or export keeps its pretrained mover in its ``movement/`` folder (a copy of
the export it was given), so that an export is a whole agent wherever it is moved.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from evl_bench.loader import load_ref
from evl_bench.rl.checkpoints import (
    META_FILE,
    MOVER_DIR,
    POLICY_FILE,
    RunSetupError,
    epochs_tag,
    explore_tag,
    export_policy,
    load_policy,
    locate_checkpoint,
    read_policy_checkpoint,
    steps_tag,
)
from evl_bench.rl.features import FeatureExtractor
from evl_bench.rl.policy import predict_step
from evl_bench.taxonomy import UNKNOWN


class PretrainedMover:
    """An ``explore_pretrain`` run or export as a movement policy (``next_move``: movements 0..4)."""

    privileged: frozenset[str] = frozenset()

    def __init__(self, path: str | Path, device: str = "cpu", deterministic: bool = False):
        zip_path, run, meta = pretraining_meta(path)
        self.policy = load_policy(zip_path, device=device)
        self.keys = tuple(self.policy.observation_space.spaces)
        self.features = (
            FeatureExtractor(run / meta["backbone"], device=device) if "features" in self.keys else None
        )
        self.deterministic = deterministic
        self.base_name = pretraining_name(meta, zip_path)  # the agent's name gives its movements' training
        self._state: tuple[np.ndarray, ...] | None = None
        self._start = True

    def reset(self, observation: dict, info: dict) -> None:
        self._state, self._start = None, True

    def policy_observation(self, observation: dict) -> dict[str, np.ndarray]:
        """What the pretraining saw: S_t all unknown, F_t from the image with its own backbone."""
        obs = {k: np.asarray(observation[k]) for k in self.keys if k not in ("features", "segmentation")}
        if "segmentation" in self.keys:
            obs["segmentation"] = np.full_like(np.asarray(observation["segmentation"]), UNKNOWN)
        if self.features is not None:
            obs["features"] = self.features(np.asarray(observation["image"]))
        return obs

    def next_move(self, observation: dict) -> int:
        move, self._state = predict_step(
            self.policy, self.policy_observation(observation), self._state, self._start, self.deterministic
        )
        self._start = False
        return move

    act = next_move


def pretraining_meta(path: str | Path) -> tuple[Path, Path, dict]:
    """(checkpoint, run folder, metadata) of a movement pretraining; RunSetupError if it is none."""
    zip_path, run = locate_checkpoint(path)
    meta = json.loads((run / META_FILE).read_text())
    if not meta["variant"].get("explore_pretrain"):
        raise RunSetupError(
            f"{path} is a {meta['variant']['name']!r} policy, not a movement pretraining "
            "(train-rl --variant explore_pretrain)"
        )
    return zip_path, run, meta


def pretraining_name(meta: dict, zip_path: Path) -> str:
    """A pretraining's part of an agent name: ``explore<k>k`` / ``exploreref<k>k`` (by its reward; with
    ``-lr3e-4-`` before the steps at another learning rate, ``checkpoints.explore_tag``), or
    ``bc<expert><k>k<epochs>ep`` for a behaviour cloning."""
    bc = meta.get("imitation")
    if bc:
        return f"bc{bc['expert_name']}{int(bc['demo_steps']) // 1000}k" + epochs_tag(bc, "")
    steps = meta.get("exported_from", {}).get("num_timesteps")
    return steps_tag(explore_tag(meta["config"]), int(steps if steps is not None else _steps(zip_path)))


def is_pretrained_ref(ref: str | None) -> bool:
    """Whether a ``movement_policy`` setting names a folder (a pretraining) rather than ``module:Class``."""
    return bool(ref) and (Path(str(ref)).is_dir() or ":" not in str(ref))


def keep_mover(ref: str | Path, run: Path) -> None:
    """Export the pretraining ``ref`` names into ``run/movement`` (``export_policy``: float16 policy,
    metadata, backbone), once; a resumed run keeps it, and one given another pretraining (other
    weights, wherever they lie) is refused."""
    dst = run / MOVER_DIR
    digest = policy_digest(locate_checkpoint(ref)[0])
    if (dst / POLICY_FILE).is_file():
        kept = json.loads((dst / META_FILE).read_text())
        if kept.get("kept_digest") != digest:
            raise RunSetupError(
                f"{run} follows the movement pretraining {kept.get('kept_from')}, not {ref}: use another --out"
            )
        return
    pretraining_meta(ref)  # checks that it is one
    tmp = run / (MOVER_DIR + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    export_policy(ref, tmp)
    meta = json.loads((tmp / META_FILE).read_text())
    meta |= {"kept_from": str(Path(ref).resolve()), "kept_digest": digest}
    (tmp / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    tmp.replace(dst)


def policy_digest(zip_path: Path) -> str:
    """sha256 of a policy's weights in float16 (the same for a run's checkpoint and its exports)."""
    state = read_policy_checkpoint(zip_path)[1]
    h = hashlib.sha256()
    for key in sorted(state):
        v = state[key]
        h.update(key.encode())
        h.update((v.half() if v.is_floating_point() else v).cpu().numpy().tobytes())
    return h.hexdigest()


def _steps(zip_path: Path) -> int:
    return int(read_policy_checkpoint(zip_path)[0].get("num_timesteps", 0))


def load_movement_policy(ref: str | None, run: Path | None = None, device: str = "cpu") -> Any:
    """The movement policy of a ``learnt_perception`` run: the pretraining kept in ``run/movement``, a
    pretraining folder ``ref``, or a ``module:Class`` constructed without arguments; None if no ref."""
    if not ref:
        return None
    if run is not None and (run / MOVER_DIR / POLICY_FILE).is_file():
        return PretrainedMover(run / MOVER_DIR, device=device)
    if is_pretrained_ref(ref):
        if run is not None:  # never the folder the training once read: it may have trained on since
            raise RunSetupError(f"{run} learnt on the path of {ref} but lacks its copy, {run / MOVER_DIR}")
        return PretrainedMover(ref, device=device)
    return load_ref(ref, f"the movement policy {ref!r}")()


def movement_name(ref: str, run: Path | None = None) -> str:
    """The path's part of an agent name: ``explore<k>k`` for a pretraining, else the class's
    ``base_name``, ``name`` or class name (``space-filler``)."""
    folder = run / MOVER_DIR if run is not None and (run / MOVER_DIR / META_FILE).is_file() else None
    if folder is not None or is_pretrained_ref(ref):
        zip_path, _, meta = pretraining_meta(folder or ref)
        return pretraining_name(meta, zip_path)
    mover = load_ref(ref, f"the movement policy {ref!r}")
    return str(getattr(mover, "base_name", None) or getattr(mover, "name", None) or mover.__name__)
