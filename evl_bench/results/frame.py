"""One row per episode record, and the score matrices built from it (see the package docstring)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evl_bench.runner.records import SCORED, RecordError, read_results_file
from evl_bench.scoring import checks
from evl_bench.scoring.bundle import MANIFEST, verify_bundle
from evl_bench.scoring.leaderboard import load_results
from evl_bench.scoring.tables import auc_horizon, episode_auc, isolation_words, n_collisions, protocol_of

#: The frame's columns, in order. Metrics, ``auc`` and ``n_collisions`` are missing (NaN / <NA>) where
#: the record has none: an episode the benchmark failed (status ``error``), a schema-1 record's
#: collisions. ``agent_version`` and ``agent_sha256`` come from schema-2 ``agent_identity`` (missing in
#: schema 1); ``privileged`` is comma-separated (empty: none); ``isolation`` is ``"sandbox"`` (the record's
#: ``isolation.mode`` ``"bwrap"``) or ``"no sandbox"`` (``"process"``), the leaderboard's words; ``auc`` is the AUC@``auc_n`` of
#: ``evl_bench.scoring.tables.episode_auc``, the leaderboard's.
COLUMNS = (
    "agent", "task_id", "task_hash", "protocol", "split", "episode", "house_seed", "start_index",
    "status", "miou", "acc", "miou_top10", "auc", "auc_n", "n_annotations", "n_collects", "n_steps",
    "n_collisions", "privileged", "isolation", "schema_version", "agent_version", "agent_sha256",
    "created", "wall_time_s",
)  # fmt: skip


def _row(d: dict[str, Any]) -> dict[str, Any]:
    protocol = protocol_of(d["task_id"], d.get("protocol"))
    scored = d["status"] in SCORED
    metrics = d.get("metrics") or {}
    ident = d.get("agent_identity") if d.get("schema_version", 1) >= 2 else None
    ident = ident if isinstance(ident, dict) else {}
    return {
        "agent": d["agent"], "task_id": d["task_id"], "task_hash": d["task_hash"], "protocol": protocol,
        "split": d["split"], "episode": d["episode"], "house_seed": d.get("house_seed"),
        "start_index": d.get("start_index"), "status": d["status"],
        **{m: metrics.get(m, np.nan) if scored else np.nan for m in ("miou", "acc", "miou_top10")},
        "auc": episode_auc(d, protocol) if scored else np.nan, "auc_n": auc_horizon(protocol),
        "n_annotations": d["n_annotations"], "n_collects": d["n_collects"], "n_steps": d["n_steps"],
        "n_collisions": n_collisions(d) if scored else None, "privileged": ",".join(sorted(d["privileged"])),
        "isolation": isolation_words([d]), "schema_version": d["schema_version"],
        "agent_version": ident.get("version"), "agent_sha256": ident.get("sha256"),
        "created": d.get("created") or None, "wall_time_s": d.get("wall_time_s"),
    }  # fmt: skip


def records_frame(records: Iterable[dict[str, Any]]) -> pd.DataFrame:
    """The frame of already loaded records (:data:`COLUMNS`), sorted by task, split, agent, episode."""
    df = pd.DataFrame([_row(d) for d in records], columns=list(COLUMNS))
    for col in ("house_seed", "start_index", "n_collisions"):
        df[col] = df[col].astype("Int64")  # integers with missing values
    df = df.sort_values(["task_id", "split", "agent", "episode"], kind="mergesort")
    return df.reset_index(drop=True)


def load(path: str | os.PathLike) -> pd.DataFrame:
    """One row per episode of a results folder, one results file (``.jsonl``) or a bundle (a folder
    with a ``manifest.json``, or a ``.tar.gz``); :data:`COLUMNS`.

    Every record passes the leaderboard's cheap checks first, and a bundle its manifest checks:
    RecordError names what is wrong. Task versions are not checked against the registry (the frame
    carries ``task_hash``: filter on it before comparing rows).
    """
    return records_frame(load_records(path))


def load_records(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The checked records of a results folder, one results file or a bundle (see :func:`load`)."""
    p = Path(path)
    if not p.exists():
        raise RecordError(f"{p}: no such results folder, results file or bundle")
    if p.is_file() and p.suffix == ".jsonl":
        data = p.read_bytes()
        records = read_results_file(p, data=data)
        checks.check_results_data(str(p), data)
    elif p.name.endswith(".tar.gz") or (p / MANIFEST).is_file():
        records = verify_bundle(p).records
    elif p.is_dir():
        records, _ = load_results(p)
    else:
        raise RecordError(f"{p}: not a results folder, a .jsonl results file or a bundle")
    return records


def score_matrix(df: pd.DataFrame, metric: str = "miou") -> pd.DataFrame:
    """Episodes x agents: ``metric`` of every scored episode (rows: episode index, columns: agents,
    both sorted), NaN where an agent has no scored record of that episode.

    ``df`` must hold one task version and split (filter it first); ValueError names those it holds.
    """
    if metric not in df.columns:
        raise ValueError(f"no column {metric!r}; columns: {', '.join(df.columns)}")
    keys = sorted({(t, h, s) for t, h, s in zip(df["task_id"], df["task_hash"], df["split"], strict=True)})
    if len(keys) != 1:
        raise ValueError(
            f"a score matrix is of one task version and split; this frame holds {keys}: filter it, "
            "e.g. df[(df.task_id == 'evl/FixedSteps-v0') & (df.split == 'test')]"
        )
    scored = df[df["status"].isin(SCORED)]
    m = scored.pivot(index="episode", columns="agent", values=metric).astype(float)
    return m.sort_index().sort_index(axis=1)


def rliable_scores(matrix: pd.DataFrame) -> dict[str, np.ndarray]:
    """``{agent: (n_episodes, 1) array}``, rliable's ``score_dict`` form (runs x tasks; here every
    episode a run of the one task), over the episodes every agent scored (rows with a NaN dropped)."""
    full = matrix.dropna()
    return {str(a): full[a].to_numpy(dtype=float).reshape(-1, 1) for a in full.columns}
