"""The ``evl-bench`` command line. Thin: each package registers its own subcommands."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any

# Packages that contribute subcommands through a ``commands.register(subparsers)`` function.
COMMAND_MODULES = (
    "evl_bench.world.commands",  # doctor, draw-house
    "evl_bench.env.commands",  # tasks
    "evl_bench.challenge.commands",  # challenge, submit
    "evl_bench.runner.commands",  # run, evaluate, agents
    "evl_bench.scoring.commands",  # leaderboard, score, bundle, verify
    "evl_bench.results.commands",  # export, trajectory
    "evl_bench.report.commands",  # report
    "evl_bench.rl.commands",  # train-rl, pretrain-backbone
    "evl_bench.quickstart",  # quick (the README main job)
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI's parser. Each command module lists its subcommands in ``SUMMARIES`` (imported cheaply)
    and adds their options in ``register`` (which may import what they need). Given ``command``, only
    that subcommand's module registers; the others appear by their one-line summary, so that
    ``evl-bench --help`` and ``evl-bench tasks`` import neither torch nor the scorer."""
    from evl_bench import __version__

    parser = argparse.ArgumentParser(
        prog="evl-bench",
        description="Embodied visual active learning benchmark (Nilsson et al., AAAI 2021) on procedural houses.",
    )
    parser.add_argument("--version", action="version", version=f"evl-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if not name.startswith(str(e.name)):
                raise
            continue  # a package without commands in this install
        if command is None or command in module.SUMMARIES:
            register(module, sub)
        else:
            for cmd, summary in module.SUMMARIES.items():
                sub.add_parser(cmd, help=summary, description=summary + ".")
    return parser


def register(module: Any, sub: Any) -> None:
    """Let ``module`` add its subcommands, handing it what it takes from packages downstream of it
    (``run`` ends with the scores of what it ran: the runner does not import the scorer itself)."""
    if module.__name__ == "evl_bench.runner.commands":
        from evl_bench.scoring.commands import score_results_file

        module.register(sub, score_file=score_results_file)
    else:
        module.register(sub)


def all_commands() -> set[str]:
    """Every subcommand name (from the modules' ``SUMMARIES``, without registering them)."""
    names: set[str] = set()
    for name in COMMAND_MODULES:
        try:
            names |= set(importlib.import_module(name).SUMMARIES)
        except ModuleNotFoundError as e:
            if not name.startswith(str(e.name)):
                raise
    return names


def command_of(argv: list[str]) -> str | None:
    """The subcommand named on a command line (its first word that is not an option), if any."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = command_of(argv)
    parser = build_parser(command if command in all_commands() else "")
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; finished episodes are kept (rerun with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
