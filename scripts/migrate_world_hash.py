"""Migration to world version 1: re-hash the result records made before the world entered the task hash.

    PYTHONPATH=. .venv/bin/python scripts/migrate_world_hash.py results          # rewrite in place
    PYTHONPATH=. .venv/bin/python scripts/migrate_world_hash.py results --check  # exit 1 if any is left

Until world version 1 the task hash (``TaskSpec.spec_hash``) covered the task file, the perception
preset and the propagation settings, not the houses. World version 1 is the houses as they were then:
``tests/test_world_digests.py`` pins every val and test house to the digests taken from that code, so
a record made under the old hash ran on exactly the houses of version 1. This script gives such a
record the hash its task has at world version 1 and changes nothing else: the text
``"task_hash":"<old>"`` of the line is replaced, every other byte stays. Records that already carry
the version-1 hash are left alone, so running it twice changes nothing; a record with any other hash
is reported and the run stops (exit 2) before any file is written.

Records of a later world version never come from this script: it always targets version 1.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from evl_bench.env.tasks import TaskSpec, get_task, hash_of
from evl_bench.runner.records import find_results_files

TARGET_WORLD_VERSION = 1
TARGET_TEXTURE_VERSION = 1


def legacy_hash(task: TaskSpec) -> str:
    """The task's hash before the world entered it."""
    payload = task.hash_payload()
    payload.pop("world")
    return hash_of(payload)


def world_v1_hash(task: TaskSpec) -> str:
    """The task's hash at world version 1 (the current hash while WORLD_VERSION is 1)."""
    payload = task.hash_payload()
    payload["world"]["version"] = TARGET_WORLD_VERSION
    payload["world"]["textures"] = TARGET_TEXTURE_VERSION
    return hash_of(payload)


class MigrationError(ValueError):
    pass


def migrate_line(line: str, hashes: dict[str, tuple[str, str]]) -> str:
    """The line with its legacy task hash replaced; ``hashes``: task id -> (legacy, version-1 hash)."""
    d: dict[str, Any] = json.loads(line)
    old, new = hashes[d["task_id"]]
    if d["task_hash"] == new:
        return line
    if d["task_hash"] != old:
        raise MigrationError(f"task hash {d['task_hash']} is neither {old} (legacy) nor {new} (world v1)")
    needle = f'"task_hash":"{old}"'
    if line.count(needle) != 1:
        raise MigrationError(f"expected one {needle} in the line")
    out = line.replace(needle, f'"task_hash":"{new}"')
    if json.loads(out) != {**d, "task_hash": new}:  # pragma: no cover - guards the text replacement
        raise MigrationError("the replacement changed more than the task hash")
    return out


def migrate_file(path: Path, hashes: dict[str, tuple[str, str]]) -> tuple[str, int]:
    """(new text, number of records changed) of one results file; raises MigrationError."""
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    out, changed = [], 0
    for k, line in enumerate(lines, 1):
        body = line.rstrip("\n")
        if not body.strip():
            out.append(line)
            continue
        task_id = json.loads(body)["task_id"]
        if task_id not in hashes:
            task = get_task(task_id)
            hashes[task_id] = (legacy_hash(task), world_v1_hash(task))
        try:
            new = migrate_line(body, hashes)
        except MigrationError as e:
            raise MigrationError(f"{path}:{k}: {e}") from None
        changed += new != body
        out.append(new + line[len(body) :])
    return "".join(out), changed


def migrate(root: Path, check: bool = False) -> dict[Path, int]:
    """Migrate every ``*.jsonl`` under ``root`` (all files are read before any is written)."""
    hashes: dict[str, tuple[str, str]] = {}
    plan = {p: migrate_file(p, hashes) for p in find_results_files(root)}  # not the submission ledgers
    if not check:
        for p, (text, n) in plan.items():
            if n:
                tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
                tmp.write_text(text)
                os.replace(tmp, p)
    return {p: n for p, (_, n) in plan.items() if n}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("results", type=Path, help="results folder (e.g. results)")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a record needs migrating")
    args = ap.parse_args(argv)
    if not args.results.is_dir():
        print(
            f"error: {args.results} is not a folder; pass the results folder, e.g. results", file=sys.stderr
        )
        return 2
    try:
        changed = migrate(args.results, check=args.check)
    except (MigrationError, KeyError, json.JSONDecodeError) as e:
        print(f"error: {e}; nothing was written", file=sys.stderr)
        return 2
    for p, n in changed.items():
        print(f"{p}: {n} records {'to migrate' if args.check else 'migrated'}")
    print(
        f"{sum(changed.values())} records in {len(changed)} files {'to migrate' if args.check else 'migrated'}"
    )
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
