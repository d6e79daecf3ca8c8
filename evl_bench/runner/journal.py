"""The run journal: one line per episode start, written before the agent sees the episode.

An episode counts from the moment its first observation reaches the agent. Before the runner hands
an episode to a worker (and so before the agent's ``reset`` gets the first observation), the
calling process appends a start line for it to the journal beside the results file,
``<split>.journal`` next to ``<split>.jsonl`` (not ``.jsonl``: whatever reads a results folder
takes every ``.jsonl`` file for a results file), and fsyncs it (and, when the file is new, its
folder). A runner that ends during the episode (killed, out of memory, a power cut) leaves a start
line without a record; ``--resume`` then records the episode as an agent failure scored as it
stood at its first observation, instead of running it again, so that no crash can re-roll an
episode whose agent has seen it. Only the host re-runs such an episode, explicitly and with a reason
(``--rerun``), and the reason stays in the new start line and in the record.

Only the calling process appends to the journal, as only it appends records: each start line is
written by one ``write`` and fsynced before the episode is dispatched, so lines never interleave and
the only line a crash can tear is the last one, whose episode was never dispatched. Reading skips a
torn last line; appending cuts it off first (as ``records.append`` does).

Line fields: ``journal`` (the format, 1), ``task_id``, ``task_hash``, ``split``, ``episode``,
``agent``, ``agent_identity`` (name, version, sha256, source), ``created`` (UTC, microseconds) and,
for a host's re-run, ``rerun_reason``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections import Counter
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evl_bench.runner.records import RecordError

JOURNAL_FORMAT = 1
SUFFIX = ".journal"
KEYS = ("journal", "task_id", "task_hash", "split", "episode", "agent", "agent_identity", "created")


def journal_path(results_file: str | os.PathLike) -> Path:
    """The journal beside a results file: ``<split>.journal`` for ``<split>.jsonl``."""
    return Path(results_file).with_suffix(SUFFIX)


def start_line(
    task_id: str,
    task_hash: str,
    split: str,
    episode: int,
    agent: str,
    identity: dict[str, str],
    rerun_reason: str | None = None,
) -> dict[str, Any]:
    """The journal line of one episode start (``rerun_reason``: the host's, for a re-run)."""
    d: dict[str, Any] = {
        "journal": JOURNAL_FORMAT, "task_id": task_id, "task_hash": task_hash, "split": split,
        "episode": episode, "agent": agent, "agent_identity": dict(identity),
        "created": datetime.now(UTC).isoformat(timespec="microseconds"),
    }  # fmt: skip
    if rerun_reason is not None:
        d["rerun_reason"] = rerun_reason
    return d


def validate(d: Any, where: str) -> None:
    """RecordError unless ``d`` is a well-formed journal line."""
    if not isinstance(d, dict) or any(k not in d for k in KEYS):
        raise RecordError(
            f"{where}: not a journal line (needs fields {', '.join(KEYS)}); fix or delete this line"
        )
    if d["journal"] != JOURNAL_FORMAT:
        raise RecordError(f"{where}: journal format {d['journal']!r}, this evl-bench reads {JOURNAL_FORMAT}")
    if not isinstance(d["episode"], int) or isinstance(d["episode"], bool) or d["episode"] < 0:
        raise RecordError(f"{where}: episode must be a non-negative integer; fix or delete this line")
    if not all(isinstance(d[k], str) for k in ("task_id", "task_hash", "split", "agent", "created")):
        raise RecordError(f"{where}: task_id, task_hash, split, agent and created must be strings")
    if "rerun_reason" in d and not isinstance(d["rerun_reason"], str):
        raise RecordError(f"{where}: rerun_reason must be a string")


def append(path: str | os.PathLike, line: dict[str, Any]) -> None:
    """Append one start line: one ``write``, then fsync of the file and, where this call made the
    file (or its folders), of the folders that hold them, so that the line survives a power cut. A
    torn last line is cut off first."""
    validate(line, "journal line")
    data = (json.dumps(line, sort_keys=True, separators=(",", ":")) + "\n").encode()
    path = Path(path)
    new = [p for p in (path, *path.parents) if not p.exists()]  # the file and the folders this call makes
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        if size > 0 and os.pread(fd, 1, size - 1) != b"\n":
            tail = os.pread(fd, size, 0).rsplit(b"\n", 1)[-1]
            os.ftruncate(fd, size - len(tail))  # never a start line: its episode was not dispatched
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    for made in new:  # each new entry is durable once the folder holding it is fsynced
        dir_fd = os.open(made.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def read(path: str | os.PathLike, task_hash: str | None = None) -> list[dict[str, Any]]:
    """The start lines of a journal ([] where there is none). A torn last line (no newline after it)
    is skipped with a warning; any other bad line, or (with ``task_hash``) a line of another task
    version, is a RecordError naming the file and line."""
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_bytes().split(b"\n")
    out = []
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        where = f"{path}:{i + 1}"
        try:
            d = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            if i == len(lines) - 1:
                warnings.warn(f"{where}: ignoring a torn last line (interrupted write)", stacklevel=2)
                continue
            raise RecordError(f"{where}: corrupt journal line; fix or delete this line") from None
        validate(d, where)
        if task_hash is not None and d["task_hash"] != task_hash:
            raise RecordError(
                f"{where}: an episode start of task hash {d['task_hash']}, but the task now hashes to "
                f"{task_hash}; move the journal and its results file away or run under a new task version"
            )
        out.append(d)
    return out


def interrupted(starts: Iterable[dict[str, Any]], recs: Iterable[dict[str, Any]]) -> list[tuple[str, int]]:
    """The (split, episode) pairs whose last start has no record: the runner ended during them.

    Every start ends in one record, unless its runner ended first; a host's re-run (a start with a
    ``rerun_reason``) takes the place of one such start. So an episode was interrupted when its
    starts outnumber its records plus its re-runs. A benchmark error while scoring such an episode
    at its first observation (``status="error"``, ``status_reason``) leaves it interrupted. Sorted."""
    lines = list(starts)
    n_starts = Counter((d["split"], d["episode"]) for d in lines)
    n_reruns = Counter((d["split"], d["episode"]) for d in lines if "rerun_reason" in d)
    n_records = Counter(
        (d["split"], d["episode"]) for d in recs if not (d["status"] == "error" and "status_reason" in d)
    )
    return sorted(k for k, n in n_starts.items() if n > n_records[k] + n_reruns[k])
