"""The scoring subcommands of ``evl-bench``: ``leaderboard``, ``score``, ``bundle`` and ``verify``.

``register(subparsers, task_hash)`` adds them to the CLI's ``argparse`` subparsers; each sets
``func`` to a callable taking the parsed namespace and returning the exit status. ``task_hash``
(task id -> hash of the task as registered now) lets them reject results of stale task versions.
"""

from __future__ import annotations

import argparse
import difflib
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from evl_bench.env.tasks import registry_task_hash
from evl_bench.runner.records import RecordError
from evl_bench.scoring.text import terminal

#: One line per subcommand (``evl-bench --help`` shows them without importing the scorer).
SUMMARIES = {
    "leaderboard": "write results/LEADERBOARD.md from the result files (or --check it)",
    "score": "print the result tables of a task and split, with bootstrap intervals",
    "bundle": "package one agent's self-reported results (for leaderboard --bundle; a challenge round takes `submit`)",
    "verify": "check records and replay the v2 ones exactly (a results folder, file or bundle)",
}


def _say(text: str, file: TextIO | None = None, flush: bool = False) -> None:
    """Print ``text`` as the terminal must see it: a record's strings may hold escapes (``text.terminal``)."""
    print(terminal(text), file=file, flush=flush)


def _leaderboard_command(args: argparse.Namespace) -> str:
    """The command line that regenerates the leaderboard, as written into it."""
    parts = ["evl-bench", "leaderboard", "--results", args.results]
    for b in args.bundle:
        parts += ["--bundle", b]
    return shlex.join(parts)


def results_file_error(results: str) -> str | None:
    """The one-line error for a ``--results`` that names a file instead of a results folder, else None."""
    path = Path(results)
    if not path.is_file():
        return None
    folder = path.parents[2] if path.suffix == ".jsonl" and len(path.parts) > 3 else path.parent
    if folder == Path("."):
        folder = Path("results")
    return (
        f"--results {results} is a file, not a results folder; give the folder that holds "
        f"<task>/<agent>/<split>.jsonl (e.g. --results {shlex.quote(str(folder))}), "
        f"or check this one file with `evl-bench verify {shlex.quote(results)}`"
    )


def cmd_leaderboard(args: argparse.Namespace, task_hash: Callable[[str], str] | None = None) -> int:
    from evl_bench.scoring.curves import write_curves
    from evl_bench.scoring.leaderboard import load_results, render_leaderboard, sync_file
    from evl_bench.scoring.verified import verified_rows

    if problem := results_file_error(args.results):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    path = Path(args.out) if args.out else Path(args.results) / "LEADERBOARD.md"
    command = _leaderboard_command(args)
    if args.curves and Path(args.curves).exists() and not Path(args.curves).is_dir():
        _say(f"error: --curves {args.curves} is a file; give a folder for the PNG figures", file=sys.stderr)
        return 2
    try:
        records, verified = load_results(args.results, args.bundle, task_hash)
        rows = verified_rows(args.results, records)
        text = render_leaderboard(records, verified, command, n_boot=args.n_boot, verified=rows)
        same = sync_file(path, text, args.check)
        figures = (
            write_curves(records, args.curves, n_boot=args.n_boot, check=args.check) if args.curves else []
        )
    except RecordError as e:
        _say(f"error: {e}", file=sys.stderr)
        return 2
    if not args.check:
        for p in figures:
            _say(f"wrote {p}")
        _say(f"{path} {'is up to date' if same else 'written'}")
        return 0
    if not same:
        old = path.read_text().splitlines(keepends=True) if path.is_file() else []
        sys.stderr.writelines(
            terminal(line)
            for line in difflib.unified_diff(old, text.splitlines(keepends=True), str(path), "regenerated")
        )
        _say(f"error: {path} differs from what the result files give; run `{command}`", file=sys.stderr)
    if figures:  # with --check: the stale ones
        _say(
            f"error: figures under {args.curves} differ from what the result files give "
            f"({', '.join(p.name for p in figures)}); run `{command} --curves {shlex.quote(args.curves)}`",
            file=sys.stderr,
        )
    if not same or figures:
        return 1
    _say(f"{path} is up to date" + (f", and the figures under {args.curves}" if args.curves else ""))
    return 0


def cmd_score(args: argparse.Namespace, task_hash: Callable[[str], str] | None = None) -> int:
    from evl_bench.scoring.leaderboard import load_results
    from evl_bench.scoring.tables import format_table, keep_episodes, paired_table, sections

    if problem := results_file_error(args.results):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        records, _ = load_results(args.results, args.bundle, task_hash)
        records = keep_episodes(records, args.episodes)
        chosen = {
            k: v
            for k, v in sections(records).items()
            if (args.task in (None, k[0])) and args.split in (None, k[1])
        }
        if not chosen:
            _say(
                f"error: no results for task {args.task or '*'} split {args.split or '*'} under {args.results}"
                + (f" among episodes {args.episodes}" if args.episodes else ""),
                file=sys.stderr,
            )
            return 2
        for (task_id, split), recs in chosen.items():
            by_house = "; intervals resample whole houses" if args.resample == "house" else ""
            _say("\n" + score_section(recs, args.n_boot, args.resample))
            if args.reference and args.reference not in {r["agent"] for r in recs}:
                _say(f"\nno paired differences: {args.reference} has no results on {task_id} {split}")
            elif args.reference:
                _say(
                    f"\npaired differences vs {args.reference} (agent - reference, shared ok episodes{by_house})"
                )
                _say(
                    format_table(
                        paired_table(recs, args.reference, n_boot=args.n_boot, resample=args.resample)
                    ).to_string(index=False)
                )
    except (RecordError, ValueError) as e:
        _say(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def score_section(
    records: list[dict[str, Any]], n_boot: int | None = None, resample: str | None = None
) -> str:
    """What ``evl-bench score`` prints for the records of one task and split: a line naming them, the
    protocol and what the intervals resample, then the table (means with bootstrap intervals)."""
    from evl_bench.scoring import stats
    from evl_bench.scoring.tables import DEFAULT_RESAMPLE, format_table, summarize

    resample = resample or DEFAULT_RESAMPLE
    df = summarize(records, n_boot=n_boot or stats.N_BOOT, resample=resample)
    how = (
        f"; intervals resample whole houses, {df.attrs['n_houses']} here"
        if resample == "house"
        else "; intervals resample episodes"
    )
    head = (
        f"{df.attrs['task_id']} {df.attrs['split']} ({df.attrs['protocol']}; AUC@{df.attrs['auc_n']}: mean "
        f"mIoU over the first {df.attrs['auc_n']} annotations{how})"
    )
    return head + "\n" + format_table(df).to_string(index=False)


def score_results_file(path: str | Path) -> str:
    """``evl-bench score``'s section for every record of one results file (what one ``evl-bench run``
    appends to), after the cheap checks; "" for an empty file; RecordError for a file that fails them."""
    from evl_bench.runner.records import read_results_file
    from evl_bench.scoring import checks

    data = Path(path).read_bytes()
    records = read_results_file(path, data=data)
    checks.check_results_data(str(path), data)
    return terminal(score_section(records)) if records else ""  # a record's strings may hold escapes


def cmd_bundle(args: argparse.Namespace) -> int:
    from evl_bench.scoring.bundle import make_bundle

    try:
        path = make_bundle(args.results, args.agent, args.out)
    except RecordError as e:
        _say(f"error: {e}", file=sys.stderr)
        return 2
    _say(
        f"wrote bundle {path}: self-reported results, checked and shown with `evl-bench leaderboard "
        f"--bundle {path}` (not a challenge submission: a round runs an agent packed by `evl-bench submit`)"
    )
    return 0


def progress_log(quiet: bool = False, stream: Any = None) -> Callable[[str], None]:
    """Where a long command's progress lines go: ``stream`` (default stderr) when it is a terminal and
    not ``quiet``, else nowhere (piped or redirected output stays the command's result alone)."""
    stream = sys.stderr if stream is None else stream
    if quiet or not stream.isatty():
        return lambda message: None
    return lambda message: print(message, file=stream, flush=True)


def cmd_verify(args: argparse.Namespace, task_hash: Callable[[str], str] | None = None) -> int:
    from evl_bench.scoring.verified import write_verified
    from evl_bench.scoring.verify import FileReport, verify_path

    if args.limit is not None and args.limit < 1 or args.workers < 1:
        _say("error: --limit and --workers must be at least 1", file=sys.stderr)
        return 2
    if not Path(args.path).exists():
        _say(f"error: {args.path}: no such results folder, file or bundle", file=sys.stderr)
        return 2

    def show(report: FileReport) -> None:
        _say("\n".join(report.lines()), flush=True)
        if args.write and report.ok and report.exact and report.path is not None:
            _say(
                f"  wrote {write_verified(report.path, [d for d in report.records if d['episode'] in {r.episode for r in report.exact}])}"
            )

    log = progress_log(args.quiet)

    def progress(where: str, done: int, total: int) -> None:
        log(f"  {where}: {done} / {total} replayed")

    try:
        reports = verify_path(
            args.path, args.episodes, args.limit, args.secret_file, args.workers, task_hash, show, progress
        )
    except RecordError as e:  # a file or bundle that cannot be trusted: the verification failed
        _say(f"FAILED: {e}", file=sys.stderr)
        return 1
    except ValueError as e:  # bad input: a round, a secret file, an episode list
        _say(f"error: {e}", file=sys.stderr)
        return 2
    if not reports:
        _say(f"error: {args.path}: no results files", file=sys.stderr)
        return 2
    failed = [r.where for r in reports if not r.ok]
    replayed = sum(len(r.results) for r in reports)
    _say(f"{len(reports)} files, {replayed} records replayed, {len(failed)} files with problems")
    return 1 if failed else 0


def register(
    subparsers: argparse._SubParsersAction, task_hash: Callable[[str], str] | None = registry_task_hash
) -> None:
    """Add ``leaderboard``, ``score`` and ``bundle`` to an ``argparse`` subparsers object."""
    from evl_bench.scoring import stats
    from evl_bench.scoring.tables import DEFAULT_RESAMPLE, RESAMPLE

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--results", default="results", help="results directory (default: results)")
        p.add_argument("--bundle", action="append", default=[], metavar="PATH",
                       help="a submitted result bundle (directory or .tar.gz) to verify and include; repeatable")  # fmt: skip
        p.add_argument(
            "--n-boot", type=int, default=stats.N_BOOT, help="bootstrap resamples (default: %(default)s)"
        )

    p = subparsers.add_parser(
        "leaderboard", help=SUMMARIES["leaderboard"], description=SUMMARIES["leaderboard"] + "."
    )
    common(p)
    p.add_argument("--out", help="markdown file (default: <results>/LEADERBOARD.md)")
    p.add_argument(
        "--check", action="store_true", help="write nothing; fail if the file differs from the results"
    )
    p.add_argument(
        "--curves",
        metavar="DIR",
        help="also write the mIoU/accuracy curves as PNG into DIR (with --check: compare)",
    )
    p.set_defaults(func=lambda a: cmd_leaderboard(a, task_hash))

    p = subparsers.add_parser("score", help=SUMMARIES["score"], description=SUMMARIES["score"] + ".")
    common(p)
    p.add_argument("--task", help="task id, e.g. evl/FixedSteps-v0 (default: all)")
    p.add_argument("--split", help="val or test (default: all)")
    p.add_argument("--reference", metavar="AGENT", help="also print paired differences against this agent")
    p.add_argument(
        "--episodes",
        metavar="LIST",
        help="only these episode indices, e.g. 0-11 (to reproduce a comparison while a split is unfinished)",
    )
    p.add_argument(
        "--resample",
        choices=RESAMPLE,
        default=DEFAULT_RESAMPLE,
        help="what the 95 %% intervals resample: whole houses (default, the leaderboard's), which includes "
        "the variation between houses (needs 2 or more), or episodes",
    )
    p.set_defaults(func=lambda a: cmd_score(a, task_hash))

    p = subparsers.add_parser("bundle", help=SUMMARIES["bundle"], description=(
        "Package one agent's result files, with the task specs, the package versions "
        "and a hash, as a self-reported bundle that `evl-bench leaderboard --bundle` verifies and shows as "
        "self-reported rows. It is not a submission to a challenge round: a round's host runs your agent "
        "itself, packed with `evl-bench submit` (docs/submitting.md)."))  # fmt: skip
    p.add_argument("--results", default="results", help="results directory (default: results)")
    p.add_argument("--agent", required=True, help="the agent name the results were recorded under")
    p.add_argument("--out", required=True, help="bundle path: a new directory or a .tar.gz file")
    p.set_defaults(func=cmd_bundle)

    p = subparsers.add_parser("verify", help=SUMMARIES["verify"], description=SUMMARIES["verify"] + (
        ": the cheap checks, the tags of challenge records, then a replay of every selected v2 record, "
        "listing the fields that differ per episode; exit 1 on any mismatch or failed check."))  # fmt: skip
    p.add_argument(
        "path", metavar="RESULTS|BUNDLE", help="a results folder, one .jsonl results file, or a bundle"
    )
    p.add_argument("--episodes", metavar="LIST", help="replay only these episode indices, e.g. 0-3,7")
    p.add_argument("--limit", type=int, metavar="N", help="replay at most N records per file (a sample)")
    p.add_argument(
        "--secret-file", metavar="F", help="a challenge round's secret (else the revealed round file's)"
    )
    p.add_argument("--workers", type=int, default=1, help="replay in N processes (default: %(default)s)")
    p.add_argument("--write", action="store_true",
                   help="record exact replays in verified-<split>.json next to each results file (the leaderboard's mark)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress lines (they appear only on a terminal)")
    p.set_defaults(func=lambda a: cmd_verify(a, task_hash))
