"""``evl-bench verify``: the cheap checks, the challenge tags, then replays of the v2 records.

Per results file (of a results folder, a single ``.jsonl`` or a bundle): the cheap checks of
``scoring.checks`` (a failing one fails the file; nothing is replayed), the tags of challenge
records against the round's secret (a secret file, or the round file once revealed), then a replay
of every selected v2 record (``runner.replay``), listing per episode the fields that differ. v1
records have no actions: counted as not replayable, never an error.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from evl_bench.runner.episode import cpu_fingerprint
from evl_bench.runner.records import SCORED, RecordError, find_results_files, read_results_file, replayable
from evl_bench.runner.replay import ReplayResult, verify_record
from evl_bench.runner.selection import parse_episodes
from evl_bench.scoring import checks
from evl_bench.scoring.bundle import MANIFEST, check_task_hash, verify_bundle


@dataclass
class FileReport:
    """What verify found in one results file."""

    where: str
    path: Path | None  # the results file on disk (None in a bundle): --write puts its verified file beside it
    records: list[dict[str, Any]]
    problems: list[str] = field(default_factory=list)  # failed cheap checks and tags
    results: list[ReplayResult] = field(default_factory=list)
    not_replayable: int = 0
    tags: str = ""  # what was found about challenge tags

    @property
    def exact(self) -> list[ReplayResult]:
        return [r for r in self.results if r.exact]

    @property
    def ok(self) -> bool:
        return not self.problems and all(r.exact for r in self.results)

    def lines(self) -> list[str]:
        out = [
            f"{self.where}: replayed {len(self.results)}, exact {len(self.exact)}, "
            f"not replayable {self.not_replayable} (v1){self.tags}"
        ]
        out += [f"  {p}" for p in self.problems]
        by_episode = {d["episode"]: d for d in self.records}
        for r in self.results:
            out += [f"  episode {r.episode}: {m}" for m in r.mismatches]
            cpu = (by_episode[r.episode].get("versions") or {}).get("cpu")
            if r.mismatches and cpu != cpu_fingerprint():
                out.append(f"  episode {r.episode}: recorded on another CPU ({cpu}); replays are bit-exact "
                           "only on the CPU model and thread count of the original run")  # fmt: skip
        return out


def results_files(
    path: Path, task_hash: Callable[[str], str] | None
) -> Iterator[tuple[str, Path | None, bytes]]:
    """``(where, path for --write or None, bytes)`` of every results file of a results folder, one
    ``.jsonl`` file or a bundle (checked by ``verify_bundle`` first; nothing is written into a bundle)."""
    if path.is_file() and path.name.endswith(".jsonl"):
        yield str(path), path, path.read_bytes()
        return
    if path.is_file() or (path / MANIFEST).is_file():
        bundle = verify_bundle(path, task_hash)
        for entry in sorted(bundle.manifest["files"], key=lambda e: e["path"]):
            on_disk = path / entry["path"] if path.is_dir() else None
            data = on_disk.read_bytes() if on_disk is not None else bundle_member(path, entry["path"])
            yield f"{path}/{entry['path']}", None, data  # never written into: the manifest lists its files
        return
    for p in find_results_files(path):
        if any((path / d / MANIFEST).is_file() for d in list(p.relative_to(path).parents)[:-1]):
            continue  # a bundle inside the folder: verify it on its own
        yield str(p), p, p.read_bytes()


def bundle_member(path: Path, name: str) -> bytes:
    import tarfile

    with tarfile.open(path, "r:gz") as tar:
        f = tar.extractfile(name)
        if f is None:
            raise RecordError(f"{path}: member {name} is not a file")
        return f.read()


def tag_problems(records: list[dict[str, Any]], secret_file: str | None) -> tuple[list[str], str, Any]:
    """Problems with the challenge tags of one file's records, a note on what was checked, and the round
    (with its secret) to replay them with, or None."""
    rid = checks.challenge_round_id(records[0]["split"]) if records else None
    if rid is None:
        return [], "", None
    from evl_bench.challenge.rounds import load_round
    from evl_bench.challenge.tags import check_tag

    rnd = load_round(rid, secret_file)
    if rnd.secret is None:
        return [], f"; tags not checked: round {rid} is not revealed (give --secret-file)", None
    bad = [f"episode {d['episode']}: check tag: the tag does not check with round {rid}'s secret"
           for d in records if not check_tag(rnd.secret, d)]  # fmt: skip
    return bad, f"; tags checked: {len(records) - len(bad)} of {len(records)} valid", rnd


def select(records: list[dict[str, Any]], episodes: str | None, limit: int | None) -> list[dict[str, Any]]:
    """The scored v2 records to replay: those in ``episodes`` (the runner's syntax; None: all), at most ``limit``."""
    keep = set(parse_episodes(episodes, sys.maxsize)) if episodes else None
    out = [
        d
        for d in records
        if replayable(d) and d["status"] in SCORED and (keep is None or d["episode"] in keep)
    ]
    return out if limit is None else out[:limit]


def _replay(args: tuple[dict[str, Any], Any]) -> ReplayResult:
    d, rnd = args
    return verify_record(d, challenge=rnd) if rnd is not None else verify_record(d)


def verify_path(
    path: str | os.PathLike,
    episodes: str | None = None,
    limit: int | None = None,
    secret_file: str | None = None,
    workers: int = 1,
    task_hash: Callable[[str], str] | None = None,
    on_file: Callable[[FileReport], None] | None = None,
    on_replay: Callable[[str, int, int], None] | None = None,
) -> list[FileReport]:
    """Verify every results file under ``path`` (see the module docstring); ``on_file`` is called with
    each file's report as soon as it is done, ``on_replay`` with (file, replays done, replays to do) after
    each replay."""
    reports = []
    pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn")) if workers > 1 else None
    try:
        for where, on_disk, data in results_files(Path(path), task_hash):
            recs = read_results_file(where, data=data)
            report = FileReport(where, on_disk, recs)
            if recs and task_hash is not None:
                check_task_hash(recs[0]["task_id"], recs[0]["task_hash"], task_hash, where)
            try:
                checks.check_results_data(where, data)
            except RecordError as e:
                report.problems.append(str(e))
            bad_tags, report.tags, rnd = tag_problems(recs, secret_file)
            report.problems += bad_tags
            report.not_replayable = sum(not replayable(d) for d in recs)
            secret_missing = (
                bool(recs) and checks.challenge_round_id(recs[0]["split"]) is not None and rnd is None
            )
            if not report.problems and not secret_missing:
                todo = [(d, rnd) for d in select(recs, episodes, limit)]
                for result in pool.map(_replay, todo) if pool is not None else map(_replay, todo):
                    report.results.append(result)
                    if on_replay is not None:
                        on_replay(where, len(report.results), len(todo))
            reports.append(report)
            if on_file is not None:
                on_file(report)
    finally:
        if pool is not None:
            pool.shutdown()
    return reports
