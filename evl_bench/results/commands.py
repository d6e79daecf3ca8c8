"""``evl-bench export``: the results as a table (one row per episode) for other tools."""

from __future__ import annotations

import argparse
import sys

from evl_bench.runner.records import RecordError

SUMMARIES = {"export": "write the results as a table, one row per episode (CSV)"}
FORMATS = ("csv",)


def cmd_export(args: argparse.Namespace) -> int:
    from evl_bench.results.frame import load

    try:
        df = load(args.results)
    except RecordError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    text = df.to_csv(index=False, lineterminator="\n")
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        with open(args.out, "w", encoding="utf-8", newline="") as f:
            f.write(text)
    except OSError as e:
        print(f"error: cannot write {args.out}: {e.strerror}; choose another --out", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({len(df)} episodes)", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``export`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("export", help=SUMMARIES["export"], description=SUMMARIES["export"] + (
        ": agent, task, split, house, start, episode, status, metrics, counts, collisions, schema "
        "version and agent version (docs/results-as-data.md)."))  # fmt: skip
    p.add_argument("--results", default="results",
                   help="a results folder, one .jsonl results file or a bundle (default: results)")  # fmt: skip
    p.add_argument("--format", choices=FORMATS, default="csv", help="output format (default: %(default)s)")
    p.add_argument("--out", metavar="FILE", help="write here (default: standard output)")
    p.set_defaults(func=cmd_export)
