"""``evl-bench export`` (the results as a table, one row per episode, for other tools) and
``evl-bench trajectory`` (one episode's trajectory map)."""

from __future__ import annotations

import argparse
import sys

from evl_bench.runner.records import RecordError

SUMMARIES = {
    "export": "write the results as a table, one row per episode (CSV)",
    "trajectory": "draw one episode's path, annotated and collected views on its floor plan (PNG)",
}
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


def cmd_trajectory(args: argparse.Namespace) -> int:
    from evl_bench.results.frame import load_records
    from evl_bench.results.trajectory import draw_trajectory, find_record

    if args.thumb < 8:
        print("error: --thumb must be at least 8 pixels", file=sys.stderr)
        return 2
    try:
        record = find_record(load_records(args.results), args.agent, args.task, args.split, args.episode)
        path = draw_trajectory(record, args.out, thumb=args.thumb)
    except RecordError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``export`` and ``trajectory`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("export", help=SUMMARIES["export"], description=SUMMARIES["export"] + (
        ": agent, task, split, house, start, episode, status, metrics, counts, collisions, schema "
        "version and agent version (docs/results-as-data.md)."))  # fmt: skip
    p.add_argument("--results", default="results",
                   help="a results folder, one .jsonl results file or a bundle (default: results)")  # fmt: skip
    p.add_argument("--format", choices=FORMATS, default="csv", help="output format (default: %(default)s)")
    p.add_argument("--out", metavar="FILE", help="write here (default: standard output)")
    p.set_defaults(func=cmd_export)

    p = subparsers.add_parser("trajectory", help=SUMMARIES["trajectory"], description=SUMMARIES["trajectory"] + (
        ", with the start, the reference views, the collisions and a strip of the annotated views' RGB "
        "thumbnails; needs a schema-2 record (it holds the path) and the render device"))  # fmt: skip
    p.add_argument("--results", default="results",
                   help="a results folder, one .jsonl results file or a bundle (default: results)")  # fmt: skip
    p.add_argument("--agent", required=True, help="the agent name the results were recorded under")
    p.add_argument("--task", required=True, help="task id, e.g. evl/FixedSteps-v0")
    p.add_argument("--split", required=True, help="split, e.g. val or test")
    p.add_argument("--episode", type=int, required=True, help="episode index in the split")
    p.add_argument("--out", required=True, help="the PNG to write")
    p.add_argument("--thumb", type=int, default=96, help="thumbnail size in pixels (default: %(default)s)")
    p.set_defaults(func=cmd_trajectory)
