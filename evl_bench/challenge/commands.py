"""The ``evl-bench challenge`` subcommand (the host's side: make, list, show and reveal challenge rounds)
and ``evl-bench submit`` (the participant's side: pack an agent for a round)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

EXIT_ERROR = 2

SUMMARIES = {
    "challenge": "challenge rounds (host): new makes a round with a hidden secret, reveal closes it, list/show",
    "submit": "pack an agent plugin (its file, or its project as a wheel) into a submission archive",
}


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "challenge",
        help=SUMMARIES["challenge"],
        description="Hidden test episodes: a round's houses and starts derive from a secret the host keeps "
        "outside the repository; its public commitment goes into tasks/challenges/<round>.json. "
        "Run it with `evl-bench run --split challenge:<round> --secret-file FILE` (or `evl-bench evaluate`), "
        "then reveal it.",
    )
    sub = p.add_subparsers(dest="challenge_command", required=True, help="what to do")
    n = sub.add_parser("new", help="make a round: draw its secret, write the secret file and the round file")
    n.add_argument("round", help="round id: lower-case letters, digits and '-', e.g. fs-2026-12")
    n.add_argument("--task", required=True, help="task id, e.g. evl/FixedSteps-v0")
    n.add_argument("--houses", type=int, required=True, help="number of hidden houses")
    n.add_argument("--starts", type=int, required=True, help="starts per house")
    n.add_argument(
        "--secret-file", help="where to write the secret (default ~/.evl-bench/secrets/<round>.secret)"
    )
    n.add_argument("--submission-limit", type=int, default=3, help="evaluations per agent name (default 3)")
    n.set_defaults(func=cmd_new)
    r = sub.add_parser("reveal", help="close a round: write its secret into the round file")
    r.add_argument("round", help="round id")
    r.add_argument("--secret-file", help="the round's secret (default ~/.evl-bench/secrets/<round>.secret)")
    r.set_defaults(func=cmd_reveal)
    s = sub.add_parser("show", help="print a round file's public content")
    s.add_argument("round", help="round id")
    s.set_defaults(func=cmd_show)
    ls = sub.add_parser("list", help="list the rounds")
    ls.set_defaults(func=cmd_list)
    register_submit(subparsers)


def register_submit(subparsers: Any) -> None:
    """Add the ``submit`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "submit",
        help=SUMMARIES["submit"],
        description="Pack an agent for a challenge round: a plugin file (path/to/agent.py[:Class]) with the "
        "files it needs beside it (--include), or a project folder with a pyproject.toml, built into a "
        "wheel. The archive lists every file with its sha256; the host runs it with `evl-bench evaluate`.",
    )
    p.add_argument(
        "source", metavar="SOURCE", help="path/to/agent.py[:Class] or a project folder (pyproject.toml)"
    )
    p.add_argument("--name", required=True, help="the agent's name (its results folder)")
    p.add_argument("--version", required=True, help="the agent's version (PEP 440, e.g. 1.0)")
    p.add_argument(
        "--requires", action="append", default=[], metavar="REQ",
        help="a package the agent needs, PEP 508 (repeatable; installed from the package index unless "
        "the host already has it)",
    )  # fmt: skip
    p.add_argument(
        "--include", action="append", default=[], metavar="FILE",
        help="a file or folder beside the plugin file that it needs, e.g. its weights (repeatable)",
    )  # fmt: skip
    p.add_argument(
        "--entry",
        metavar="MODULE:CLASS",
        help="the agent class of a project (default: its one evl_bench.agents entry point)",
    )
    p.add_argument("-o", "--out", required=True, metavar="OUT.tar.gz", help="the archive to write")
    p.set_defaults(func=cmd_submit)


def _fail(e: Exception) -> int:
    print(f"error: {e}")
    return EXIT_ERROR


def cmd_new(args: argparse.Namespace) -> int:
    from evl_bench.challenge.power import round_summary
    from evl_bench.challenge.rounds import RoundError, new_round, round_path, round_task

    try:
        rnd, secret_path = new_round(
            args.round, args.task, args.houses, args.starts, args.secret_file, args.submission_limit
        )
    except RoundError as e:
        return _fail(e)
    print(
        f"round {rnd.round_id}: {rnd.task_id}, {rnd.houses} houses x {rnd.starts} starts = {rnd.num_episodes()} episodes"
    )
    print(f"  round file  {round_path(rnd.round_id)} (commit it; it holds the commitment {rnd.commitment})")
    print(f"  secret file {secret_path} (mode 0600; never commit it before the round is revealed)")
    print(f"  power:      {round_summary(round_task(rnd).protocol, rnd.houses, rnd.starts)}")
    print(
        f"  run it:     evl-bench run --split {rnd.split} --task {rnd.task_id} --secret-file {secret_path} ..."
    )
    return 0


def cmd_reveal(args: argparse.Namespace) -> int:
    from evl_bench.challenge.rounds import RoundError, reveal_round, round_path

    try:
        rnd = reveal_round(args.round, args.secret_file)
    except RoundError as e:
        return _fail(e)
    print(f"round {rnd.round_id} revealed {rnd.revealed}: its secret is in {round_path(rnd.round_id)}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from evl_bench.challenge.rounds import RoundError, load_round

    try:
        rnd = load_round(args.round)
    except RoundError as e:
        return _fail(e)
    print(json.dumps(rnd.public_dict(), indent=2))
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    from evl_bench.challenge.rounds import RoundError, list_rounds

    try:
        rounds = list_rounds()
    except RoundError as e:
        return _fail(e)
    for r in rounds:
        state = f"revealed {r.revealed}" if r.revealed else "open"
        print(f"{r.round_id}  {r.task_id}  {r.houses}x{r.starts}  {state}")
    if not rounds:
        print("no challenge rounds; make one with `evl-bench challenge new`")
    return 0


def cmd_submit(args: argparse.Namespace) -> int:
    from evl_bench.challenge.submission import SubmissionError, pack

    try:
        out = pack(
            args.source,
            args.out,
            args.name,
            args.version,
            tuple(args.requires),
            tuple(args.include),
            args.entry,
        )
    except SubmissionError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_ERROR
    print(f"{out}: submission {args.name} {args.version}, {out.stat().st_size} bytes")
    return 0
