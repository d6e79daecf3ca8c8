"""``evl-bench report``: the results as a static site that opens from the file system (docs/report.md)."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

SUMMARIES = {
    "report": "write the results as a static HTML site (leaderboard, task splits, agents, episodes, houses)"
}


def cmd_report(args: argparse.Namespace) -> int:
    from evl_bench.env.tasks import registry_task_hash
    from evl_bench.report.site import ReportError, build_site
    from evl_bench.runner.records import RecordError
    from evl_bench.scoring.commands import progress_log
    from evl_bench.scoring.leaderboard import load_results
    from evl_bench.scoring.verified import verified_rows

    if args.n_boot < 1:
        print("error: --n-boot must be at least 1", file=sys.stderr)
        return 2
    command = report_command(args.results, args.bundle)
    log = progress_log(args.quiet)
    try:
        log(f"reading and checking the result files under {args.results}")
        records, bundles = load_results(args.results, args.bundle, registry_task_hash)
        log(f"{len(records)} records; scoring the leaderboard's tables ({args.n_boot} bootstrap resamples)")
        built = build_site(
            records, args.out, bundles=bundles, verified=verified_rows(args.results, records),
            command=command, render=not args.no_render, n_boot=args.n_boot, log=log,
        )  # fmt: skip
    except (RecordError, ReportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(
        f"wrote {built.out}/index.html: {built.pages} pages, {built.bytes / 1e6:.1f} MB; images drawn "
        f"{built.images_drawn}, cached {built.images_reused}, removed {built.images_pruned}; {built.seconds:.0f} s"
    )
    return 0


def shown_path(path: str, cwd: str | os.PathLike[str] | None = None) -> str:
    """``path`` as the report may show it: relative to ``cwd`` (default: the working directory) when it
    lies inside it, else its last part; never the absolute path of the machine that built it."""
    p = Path(path)
    if not p.is_absolute():
        return p.as_posix()
    base = Path(cwd if cwd is not None else Path.cwd()).resolve()
    try:
        return p.resolve().relative_to(base).as_posix() or "."
    except ValueError:
        return p.name or "."


def report_command(results: str, bundles: list[str], cwd: str | os.PathLike[str] | None = None) -> str:
    """The command that builds the report again, as its index names it (paths by :func:`shown_path`)."""
    parts = ["evl-bench", "report", "--results", shown_path(results, cwd)]
    for b in bundles:
        parts += ["--bundle", shown_path(b, cwd)]
    return shlex.join(parts)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``report`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("report", help=SUMMARIES["report"], description=SUMMARIES["report"] + (
        ", from the result files only; it opens from the file system (no server, nothing fetched). "
        "Trajectory maps and house views need the render device (--no-render leaves them out); every "
        "image is cached by content in OUT/img, so a rebuild draws only what changed."))  # fmt: skip
    p.add_argument("--results", default="results", help="results directory (default: results)")
    p.add_argument("--bundle", action="append", default=[], metavar="PATH",
                   help="a submitted result bundle (directory or .tar.gz) to verify and include; repeatable")  # fmt: skip
    p.add_argument("--out", default="report", help="output folder (default: %(default)s)")
    p.add_argument("--no-render", action="store_true",
                   help="leave out the pictures that need the render device (trajectory maps, house views)")  # fmt: skip
    p.add_argument("--n-boot", type=int, default=2000, help="bootstrap resamples (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress lines (they appear only on a terminal)")
    p.set_defaults(func=cmd_report)
