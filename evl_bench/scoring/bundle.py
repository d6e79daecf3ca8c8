"""Result bundles: one agent's results files plus a manifest, to submit to a leaderboard.

A bundle is a directory or a ``.tar.gz`` holding ``manifest.json`` and ``results/<task slug>/<agent>/
<split>.jsonl``. The manifest records the bundle format, the agent, the evl-bench version and, per
results file, its sha256, task id, task hash, split and number of episodes. ``verify_bundle``
recomputes all of it, and can check the task hashes against the current task registry.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import tarfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import evl_bench
from evl_bench.agents.base import id_problem
from evl_bench.challenge.submission import (
    MiB,
    SubmissionError,
    SubmissionLimits,
    check_archive_size,
    check_member_path,
    stream_archive,
)
from evl_bench.runner.records import RecordError, find_results_files, read_results_file
from evl_bench.scoring.checks import challenge_round_id, check_results_data

MANIFEST = "manifest.json"
_ENTRY_KEYS = frozenset({"path", "sha256", "task_id", "task_hash", "split", "episodes"})
BUNDLE_VERSION = 1


class BundleError(RecordError):
    """A bundle that cannot be trusted: missing or altered files, wrong manifest, stale task hash."""


@dataclass(frozen=True)
class Bundle:
    """A verified bundle: its manifest, its records and the sha256 of its manifest (its identity)."""

    agent: str
    manifest: dict[str, Any]
    records: list[dict[str, Any]]
    digest: str


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _canonical(records: list[dict[str, Any]]) -> bytes:
    """The records as the runner writes them: one sorted-key compact JSON object per line."""
    return b"".join((json.dumps(d, sort_keys=True, separators=(",", ":")) + "\n").encode() for d in records)


def make_bundle(results_dir: str | os.PathLike, agent: str, out: str | os.PathLike) -> Path:
    """Bundle every results file of ``agent`` under ``results_dir`` into ``out`` (a directory or ``.tar.gz``).

    Files are checked with ``read_results_file`` first and stored in canonical form (a torn last
    line left by an interrupted run is not carried over). ``out`` must not exist yet.
    """
    results_dir, out = Path(results_dir), Path(out)
    if out.exists():
        raise BundleError(f"{out}: already exists; choose a new bundle path")
    files: dict[str, bytes] = {}
    entries = []
    for p in find_results_files(results_dir):
        recs = read_results_file(p)
        if not recs or recs[0]["agent"] != agent or challenge_round_id(recs[0]["split"]) is not None:
            continue  # a challenge round's records are the host's: official, never bundled
        name = f"results/{p.relative_to(results_dir).as_posix()}"
        files[name] = _canonical(recs)
        r0 = recs[0]
        entries.append(
            {"path": name, "sha256": _sha256(files[name]), "task_id": r0["task_id"], "task_hash": r0["task_hash"],
             "split": r0["split"], "episodes": len(recs)}
        )  # fmt: skip
    if not files:
        raise BundleError(f"{results_dir}: no results files of agent {agent!r}")
    manifest = {
        "bundle_version": BUNDLE_VERSION,
        "agent": agent,
        "evl_bench": evl_bench.__version__,
        "files": entries,
    }
    files[MANIFEST] = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
    if out.name.endswith(".tar.gz"):
        _write_tar(out, files)
    else:
        for name, data in files.items():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            (out / name).write_bytes(data)
    return out


def _write_tar(out: Path, files: dict[str, bytes]) -> None:
    """A reproducible tar.gz: sorted members, zero times and owners."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f, gzip.GzipFile(filename="", fileobj=f, mode="wb", mtime=0) as gz:
        with tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as tar:
            for name in sorted(files):
                info = tarfile.TarInfo(name)
                info.size, info.mode, info.mtime = len(files[name]), 0o644, 0
                tar.addfile(info, io.BytesIO(files[name]))


#: What a bundle may hold, enforced while it is read (a directory or a streamed ``.tar.gz``), as
#: submissions are opened (``challenge.submission.stream_archive``): its members are held in memory.
BUNDLE_LIMITS = SubmissionLimits(
    archive_bytes=64 * MiB, members=256, member_bytes=32 * MiB, total_bytes=128 * MiB, manifest_bytes=1 * MiB
)
_REMAKE = "`evl-bench bundle`"


def _read_members(path: Path, limits: SubmissionLimits = BUNDLE_LIMITS) -> dict[str, bytes]:
    """name -> bytes of every regular file in the bundle directory or archive, read under ``limits``."""
    try:
        if path.is_dir():
            return _read_folder(path, limits)
        if not path.name.endswith(".tar.gz") or not path.is_file():
            raise BundleError(f"{path}: a bundle is a directory or a .tar.gz file")
        check_archive_size(path, limits, _REMAKE)
        out: dict[str, io.BytesIO] = {}

        def open_file(name: str) -> IO[bytes]:
            out[name] = _KeptBytes()
            return out[name]

        stream_archive(path, limits, open_file, special={MANIFEST: limits.manifest_bytes}, remake=_REMAKE)
    except SubmissionError as e:
        raise BundleError(f"{path}: {e}" if not str(e).startswith(str(path)) else str(e)) from None
    return {name: buf.getvalue() for name, buf in out.items()}


class _KeptBytes(io.BytesIO):
    """A member's bytes, kept after the archive reader closes it."""

    def close(self) -> None:
        pass


def _read_folder(path: Path, limits: SubmissionLimits) -> dict[str, bytes]:
    """A bundle directory's files under the same limits: no links, safe names, counted and capped."""
    out: dict[str, bytes] = {}
    total = 0
    for n, p in enumerate(sorted(path.rglob("*")), start=1):
        name = p.relative_to(path).as_posix()
        if p.is_symlink() or not (p.is_dir() or p.is_file()):
            raise SubmissionError(f"member {name!r} is not a plain file or folder; bundle only results files")
        check_member_path(name)
        if n > limits.members:
            raise SubmissionError(f"the bundle has more than {limits.members} files; bundle fewer")
        if p.is_dir():
            continue
        cap = limits.manifest_bytes if name == MANIFEST else limits.member_bytes
        with p.open("rb") as f:
            data = f.read(min(cap, limits.total_bytes - total) + 1)
        if len(data) > cap:
            raise SubmissionError(f"member {name!r} is larger than the {cap >> 20} MiB per-member cap")
        total += len(data)
        if total > limits.total_bytes:
            raise SubmissionError("the bundle's files add up to more than the total limit; bundle less")
        out[name] = data
    return out


def verify_bundle(path: str | os.PathLike, task_hash: Callable[[str], str] | None = None) -> Bundle:
    """Check a bundle and return its records; raise BundleError saying what is wrong.

    Checks: the manifest parses and has this format; the files present are exactly those listed;
    every file's sha256 matches; every file's records are valid, pass the cheap checks
    (``scoring.checks``: a recomputed manifest does not make an edited record consistent), belong to the manifest's agent and
    match the listed task id, task hash, split and episode count; and, when ``task_hash`` is given
    (task id -> the hash of the task as registered now), that every task hash is current.
    """
    path = Path(path)
    members = _read_members(path)
    if MANIFEST not in members:
        raise BundleError(f"{path}: no {MANIFEST}; make bundles with make_bundle / `evl-bench bundle`")
    try:
        manifest = json.loads(members.pop(MANIFEST))
        agent, entries = manifest["agent"], manifest["files"]
        version = manifest["bundle_version"]
        bad = [e for e in entries if not isinstance(e, dict) or not _ENTRY_KEYS <= set(e)]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as e:
        raise BundleError(
            f"{path}/{MANIFEST}: not a bundle manifest ({e!r}); remake it with `evl-bench bundle`"
        ) from None
    if bad:
        raise BundleError(
            f"{path}/{MANIFEST}: a file entry needs {', '.join(sorted(_ENTRY_KEYS))}, got {bad[0]!r}; "
            "remake the bundle with `evl-bench bundle`"
        )
    if version != BUNDLE_VERSION:
        raise BundleError(
            f"{path}: bundle_version {str(version)[:20]!r}, this evl-bench reads {BUNDLE_VERSION}"
        )
    problem = id_problem("name", agent, "agent")
    if problem is not None:
        raise BundleError(f"{path}/{MANIFEST}: {problem}; remake the bundle with `evl-bench bundle`")
    listed = {e["path"]: e for e in entries}
    if set(listed) != set(members):
        extra, missing = sorted(set(members) - set(listed)), sorted(set(listed) - set(members))
        raise BundleError(f"{path}: files do not match the manifest (unlisted: {extra}, missing: {missing})")
    records: list[dict[str, Any]] = []
    for name in sorted(listed):
        entry, data, where = listed[name], members[name], f"{path}/{name}"
        if _sha256(data) != entry["sha256"]:
            raise BundleError(
                f"{where}: sha256 {_sha256(data)[:12]}... does not match the manifest's {entry['sha256'][:12]}...; "
                "the file was changed after bundling"
            )
        recs = read_results_file(where, data=data)
        rounds = sorted({rid for r in recs if (rid := challenge_round_id(r["split"])) is not None})
        if rounds or challenge_round_id(entry["split"]) is not None:
            raise BundleError(
                f"{where}: records of challenge round {(rounds or [entry['split']])[0]}; official results "
                "come only from the host's results folder: leave them out of the bundle"
            )
        check_results_data(where, data)  # the cheap checks (scoring.checks), as for a results folder
        got = {
            "agent": agent,
            "task_id": entry["task_id"],
            "task_hash": entry["task_hash"],
            "split": entry["split"],
        }
        for k, v in got.items():
            bad = sorted({r[k] for r in recs if r[k] != v})
            if bad:
                raise BundleError(f"{where}: records have {k} {bad}, the manifest says {v!r}")
        if len(recs) != entry["episodes"]:
            raise BundleError(f"{where}: {len(recs)} episodes, the manifest lists {entry['episodes']}")
        if task_hash is not None:
            check_task_hash(entry["task_id"], entry["task_hash"], task_hash, where)
        records.extend(recs)
    return Bundle(
        agent=agent,
        manifest=manifest,
        records=records,
        digest=_sha256(json.dumps(manifest, sort_keys=True).encode()),
    )


def check_task_hash(task_id: str, recorded: str, task_hash: Callable[[str], str], where: str) -> None:
    """Raise BundleError unless ``task_hash(task_id)`` (the task as registered now) equals ``recorded``."""
    try:
        current = task_hash(task_id)
    except KeyError:
        raise BundleError(f"{where}: task {task_id!r} is not a registered task") from None
    if current != recorded:
        raise BundleError(
            f"{where}: made with task {task_id} hashing to {recorded}, but that task now hashes to {current}; "
            "rerun the agent on the current task version"
        )
