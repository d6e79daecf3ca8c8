"""Recorded replays: ``evl-bench verify --write`` leaves ``verified-<split>.json`` next to a results file.

The file names the evl-bench version that replayed and, per episode, the sha256 of the record that
replayed exactly (over the record's line as the runner writes it: sorted-key compact JSON). The
leaderboard marks a row "verified by replay" only if every current record of that agent, task and
split is listed with its current hash: a record changed or added after the replay unmarks the row.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import evl_bench
from evl_bench.runner.records import replayable, results_path

VERIFIED_FORMAT = 1


def record_hash(d: dict[str, Any]) -> str:
    """``sha256:<hex>`` of the record's canonical line."""
    line = json.dumps(d, sort_keys=True, separators=(",", ":")).encode()
    return "sha256:" + hashlib.sha256(line).hexdigest()


def verified_path(results_file: str | os.PathLike) -> Path:
    """``<dir>/verified-<stem>.json`` for ``<dir>/<stem>.jsonl``."""
    p = Path(results_file)
    return p.with_name(f"verified-{p.stem}.json")


def write_verified(results_file: str | os.PathLike, exact: Iterable[dict[str, Any]]) -> Path:
    """Record that the records ``exact`` (of ``results_file``) replayed exactly; returns the file written."""
    body = {
        "format": VERIFIED_FORMAT,
        "evl_bench": evl_bench.__version__,
        "records": {str(d["episode"]): record_hash(d) for d in sorted(exact, key=lambda d: d["episode"])},
    }
    path = verified_path(results_file)
    path.write_text(json.dumps(body, indent=2, sort_keys=True) + "\n")
    return path


def _listed(path: Path) -> dict[str, str]:
    try:
        body = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return {}
    recs = body.get("records") if isinstance(body, dict) and body.get("format") == VERIFIED_FORMAT else None
    return recs if isinstance(recs, dict) else {}


def verified_rows(
    results_dir: str | os.PathLike, records: Iterable[dict[str, Any]]
) -> frozenset[tuple[str, str, str]]:
    """The (task, split, agent) under ``results_dir`` whose every record is replayable (v2) and listed,
    with its current hash, in its ``verified-<split>.json`` (a hand-written file cannot mark v1 records)."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for d in records:
        groups.setdefault((d["task_id"], d["split"], d["agent"]), []).append(d)
    out = set()
    for (task_id, split, agent), recs in groups.items():
        listed = _listed(verified_path(results_path(results_dir, task_id, agent, split)))
        if listed and all(replayable(d) and listed.get(str(d["episode"])) == record_hash(d) for d in recs):
            out.add((task_id, split, agent))
    return frozenset(out)
