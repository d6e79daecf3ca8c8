"""The ``evl-bench`` command line. Thin: each package registers its own subcommands."""

from __future__ import annotations

import argparse
import importlib
import sys

# Packages that contribute subcommands through a ``commands.register(subparsers)`` function.
COMMAND_MODULES = (
    "evl_bench.world.commands",  # doctor, draw-house
    "evl_bench.env.commands",  # tasks
    "evl_bench.runner.commands",  # run, agents, quick
    "evl_bench.scoring.commands",  # leaderboard, score, bundle
    "evl_bench.rl.commands",  # train-rl, pretrain-backbone
    "evl_bench.quickstart",  # quick (the README main job)
)


def build_parser() -> argparse.ArgumentParser:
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
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
