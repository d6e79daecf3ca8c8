"""Replace committed records by re-runs of the same episodes, keeping the old records in an archive.

    PYTHONPATH=. .venv/bin/python scripts/replace_records.py RERUNS --results results --reason two-threads
    PYTHONPATH=. .venv/bin/python scripts/replace_records.py RERUNS --results results --reason two-threads --check

``RERUNS`` is a results directory made by ``evl-bench run --results RERUNS`` on episodes that
``results`` already holds. For every re-run record, the line of the same task, agent, split and
episode in ``results`` is replaced by the re-run's line (every other line keeps its bytes and place)
and the old line is appended to ``results/archive/<reason>/<the same relative path>``, which the
leaderboard does not read (``evl_bench.runner.records.NOT_RESULTS``) and which is a results
directory of its own. The new record must have the old one's task hash, status ``ok`` and one torch
thread (the determinism contract of docs/task.md); anything else stops the run (exit 2) before any
file is written. ``--check`` prints the plan and writes nothing.

Used for issue #39: the baseline records made with two torch threads (or with an undetermined
count) before the runner fixed one thread per episode (docs/submitting.md lists them).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from evl_bench.runner.records import RecordError, find_results_files, read_results_file


class ReplaceError(ValueError):
    pass


@dataclass(frozen=True)
class Replacement:
    rel: str  # results file, relative to the results directory
    episode: int
    old_line: str
    new_line: str


def record_lines(path: Path) -> dict[int, str]:
    """Episode -> its line (without the newline) of a results file whose episodes are unique."""
    out: dict[int, str] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            out[int(json.loads(line)["episode"])] = line
    return out


def check_pair(old: dict, new: dict, where: str) -> None:
    """Raise ReplaceError unless ``new`` may replace ``old``."""
    for key in ("task_id", "task_hash", "split", "agent", "episode"):
        if old[key] != new[key]:
            raise ReplaceError(
                f"{where}: the re-run's {key} is {new[key]!r}, the committed record's {old[key]!r}"
            )
    if new["status"] != "ok":
        raise ReplaceError(f"{where}: the re-run ended with status {new['status']!r}; run it again")
    threads = str((new.get("versions") or {}).get("torch_threads", ""))
    if threads != "1":
        raise ReplaceError(f"{where}: the re-run computed with torch_threads={threads or '?'}; it must be 1")


def plan(reruns: Path, results: Path) -> list[Replacement]:
    """Every replacement the re-runs ask for, checked; nothing is written."""
    out: list[Replacement] = []
    for path in find_results_files(reruns):
        rel = path.relative_to(reruns).as_posix()
        target = results / rel
        if not target.is_file():
            raise ReplaceError(f"{rel}: no such committed results file under {results}")
        committed = {int(d["episode"]): d for d in read_results_file(target)}
        lines = record_lines(target)
        new_lines = record_lines(path)
        for new in read_results_file(path):
            ep = int(new["episode"])
            if ep not in committed:
                raise ReplaceError(f"{rel}: episode {ep} is not in the committed file (nothing to replace)")
            check_pair(committed[ep], new, f"{rel} episode {ep}")
            out.append(Replacement(rel, ep, lines[ep], new_lines[ep]))
    return out


def apply(replacements: list[Replacement], results: Path, reason: str) -> None:
    """Write the replacements: committed files rewritten line for line, old lines archived."""
    by_file: dict[str, list[Replacement]] = {}
    for r in replacements:
        by_file.setdefault(r.rel, []).append(r)
    for rel, reps in by_file.items():
        target = results / rel
        swap = {r.old_line: r.new_line for r in reps}
        text = target.read_text()
        lines = [swap.get(line, line) for line in text.splitlines()]
        archive = results / "archive" / reason / rel
        archive.parent.mkdir(parents=True, exist_ok=True)
        with archive.open("a") as f:
            f.writelines(r.old_line + "\n" for r in reps)
        target.write_text("\n".join(lines) + ("\n" if text.endswith("\n") else ""))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reruns", type=Path, help="results directory of the re-runs")
    ap.add_argument("--results", type=Path, default=Path("results"), help="the committed results directory")
    ap.add_argument("--reason", required=True, help="archive folder name, e.g. two-threads")
    ap.add_argument("--check", action="store_true", help="print the plan, write nothing")
    args = ap.parse_args(argv)
    try:
        reps = plan(args.reruns, args.results)
    except (ReplaceError, RecordError) as e:
        print(f"replace_records: {e}", file=sys.stderr)
        return 2
    for r in reps:
        old, new = json.loads(r.old_line), json.loads(r.new_line)
        print(
            f"{r.rel} episode {r.episode}: mIoU {old['metrics']['miou']:.4f} -> {new['metrics']['miou']:.4f}"
        )
    if not args.check:
        apply(reps, args.results, args.reason)
        print(
            f"replaced {len(reps)} records; the old ones are under {args.results / 'archive' / args.reason}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
