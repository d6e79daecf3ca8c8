"""The ``evl-bench run``, ``evl-bench evaluate`` and ``evl-bench agents`` subcommands.

``register(subparsers)`` adds them to the CLI's parser; each sets ``func(args) -> int`` (the exit
status). ``python -m evl_bench.runner.commands run ...`` runs them without the full CLI.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

EXIT_ERROR = 2

#: One line per subcommand (``evl-bench --help`` shows them without importing the runner).
SUMMARIES = {
    "run": "run an agent on a task's episodes; one record per episode under --results",
    "evaluate": "host: install a submission in a fresh venv and run it, sandboxed, on a challenge round",
    "agents": "list the installed agents with what they declare (privileged, deterministic)",
}


def _positive(kind: type) -> Any:
    def parse(text: str) -> Any:
        value = kind(text)
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


#: Scores a results file for the end of ``evl-bench run``: the text ``evl-bench score`` prints for it.
#: Scoring sits downstream of the runner, so the CLI passes it in (``register(..., score_file=...)``).
ScoreFile = Callable[[Path], str]


def register(subparsers: Any, score_file: ScoreFile | None = None) -> None:
    """Add the ``run``, ``evaluate`` and ``agents`` subcommands to an ``argparse`` subparsers object;
    with ``score_file``, ``run`` ends with the scored table of its results file and the next commands."""
    from evl_bench.agents.sandbox import DEFAULT_EPISODE_BUDGET_S
    from evl_bench.runner.backends import BACKENDS
    from evl_bench.runner.episode import DEFAULT_ENV_MODULE

    p = subparsers.add_parser(
        "run",
        help=SUMMARIES["run"],
        description="Run an agent on episodes of a task and append one record per finished episode to "
        "<results>/<task>/<agent>/<split>.jsonl. The agent runs in a sandbox of its own (bubblewrap), "
        "one per episode; its output goes to <results>/<task>/<agent>/logs/<split>-<episode>.log.",
    )
    p.add_argument(
        "--agent",
        required=True,
        help="an installed agent (see `evl-bench agents`), package.module:Class, or path/to/agent.py[:Class]",
    )
    p.add_argument("--task", required=True, help="task id, e.g. evl/FixedSteps-v0")
    p.add_argument("--split", required=True, help="val, test, or challenge:<round> (with --secret-file)")
    p.add_argument(
        "--secret-file",
        metavar="FILE",
        help="the secret of the challenge round of --split challenge:<round> (the host's; not needed once revealed)",
    )
    p.add_argument("--episodes", help="episodes to run, e.g. 0-3,7 (default: all of the split)")
    p.add_argument("--workers", type=_positive(int), default=1, help="episodes run in parallel (default 1)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local process pool or Ray actors")
    p.add_argument("--address", help="join this Ray cluster (ray backend), e.g. auto or ray://head:10001")
    p.add_argument(
        "--resume",
        action="store_true",
        help="skip episodes already in the results file; an episode whose run ended during it (it started, "
        "no record) is recorded as an agent failure, scored as it stood at its first observation",
    )
    _add_rerun(p)
    p.add_argument("--results", default="results", help="results folder (default: results)")
    p.add_argument(
        "--step-timeout",
        type=_positive(float),
        default=60.0,
        metavar="S",
        help="seconds the agent may take per reset()/act() (default 60)",
    )
    p.add_argument(
        "--episode-budget",
        type=_positive(float),
        default=DEFAULT_EPISODE_BUDGET_S,
        metavar="S",
        help=f"seconds of agent time (reset + all act calls) per episode (default {DEFAULT_EPISODE_BUDGET_S:g})",
    )
    p.add_argument(
        "--no-sandbox",
        action="store_true",
        help="run the agent as a plain child process, without the bubblewrap sandbox (for debugging; "
        "records say isolation: process)",
    )
    p.add_argument(
        "--agent-env",
        action="append",
        default=[],
        metavar="NAME",
        help="pass this environment variable to the agent (repeatable; a path in it becomes readable)",
    )
    p.add_argument(
        "--agent-path",
        action="append",
        default=[],
        metavar="PATH",
        help="let the agent read this file or folder (repeatable; e.g. its weights outside its folder)",
    )
    p.add_argument("--name", help="file the records under this name instead of the agent's own")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    p.add_argument("--ray-temp-dir", help="Ray's temporary folder when Ray is started here (default: Ray's)")
    # Hidden: a module with make() and get_task() standing in for evl_bench.env (tests use a fake).
    p.add_argument("--env-module", default=DEFAULT_ENV_MODULE, help=argparse.SUPPRESS)
    p.set_defaults(func=lambda args: cmd_run(args, score_file))
    register_evaluate(subparsers)
    a = subparsers.add_parser(
        "agents",
        help=SUMMARIES["agents"],
        description=SUMMARIES["agents"]
        + ", then the agent and setting that reproduce each row of the results "
        "under --results (read from its records).",
    )
    a.add_argument("--results", default="results", help="results folder whose rows to map (default: results)")
    a.set_defaults(func=cmd_agents)


def _add_rerun(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rerun",
        metavar="EPISODES",
        help="run these episodes again although their run ended during them (e.g. 3,5; with --reason); "
        "their earlier start stays in the journal and the leaderboard shows the reason",
    )
    p.add_argument(
        "--reason", metavar="TEXT", help="the host's reason for --rerun (one line), e.g. 'power cut'"
    )


def cmd_run(args: argparse.Namespace, score_file: ScoreFile | None = None) -> int:
    from rich.console import Console
    from rich.markup import escape

    from evl_bench.runner.run import RunConfig, RunError, run

    console = Console(stderr=True)  # the progress display
    config = RunConfig(
        agent=args.agent, task_id=args.task, split=args.split, episodes=args.episodes, workers=args.workers,
        backend=args.backend, address=args.address, resume=args.resume, results_dir=args.results,
        step_timeout=args.step_timeout, name=args.name, progress=not args.no_progress,
        ray_temp_dir=args.ray_temp_dir, env_module=args.env_module, sandbox=not args.no_sandbox,
        episode_budget=args.episode_budget, agent_env=tuple(args.agent_env), agent_paths=tuple(args.agent_path),
        secret_file=args.secret_file, rerun=args.rerun, reason=args.reason,
    )  # fmt: skip
    try:
        summary = run(config, console=console)
    except RunError as e:
        console.print(f"[red]error:[/red] {escape(str(e))}", highlight=False, soft_wrap=True)
        return EXIT_ERROR
    except KeyboardInterrupt:
        console.print(
            "interrupted; finished episodes are saved, rerun with --resume to continue (the episodes that "
            'were running are then recorded as agent failures, unless you --rerun them with --reason "why")'
        )
        return 130
    skipped = f", {summary.n_skipped} already done" if summary.n_skipped else ""
    ended = f" ({summary.n_ended} of them: the run ended during them)" if summary.n_ended else ""
    console.print(
        f"{summary.n_run} episodes in {summary.seconds:.1f} s: {summary.n_ok} ok, {summary.n_error} failed{ended}{skipped} -> {summary.path}",
        highlight=False,
    )
    for line in summary.errors:  # an agent's error text is not markup
        console.print(f"  [red]failed[/red] {escape(line)}", highlight=False)
    if score_file is not None and summary.path.is_file():
        print_scores(summary.path, score_file, console)
        print("\n".join(next_commands(args, summary.agent)), flush=True)
    return 1 if summary.n_error else 0


def print_scores(path: Path, score_file: ScoreFile, console: Any) -> None:
    """The scored table of a results file on stdout, or one line on ``console`` saying why there is none."""
    from rich.markup import escape

    from evl_bench.runner.records import RecordError

    try:
        text = score_file(path)
    except (RecordError, KeyError, ValueError) as e:
        message = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
        line = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message.splitlines()[0])
        console.print(
            f"no scores: {escape(line)}", highlight=False, soft_wrap=True
        )  # records are anyone's data
        return
    if text:
        print(f"\n{path} (every episode in it):\n{text}\n", flush=True)


def next_commands(args: argparse.Namespace, agent: str) -> list[str]:
    """What to run after ``evl-bench run``: compare on this split, regenerate the leaderboard, pack a submission."""
    import shlex

    results = ["--results", args.results] if args.results != "results" else []
    source = args.agent if args.agent.endswith(".py") or ".py:" in args.agent else "path/to/your/project"
    lines = [
        ("compare with the other agents here", ["evl-bench", "score", *results, "--task", args.task, "--split", args.split]),
        ("the leaderboard of these results", ["evl-bench", "leaderboard", *results]),
        ("pack it for a challenge round", ["evl-bench", "submit", source, "--name", agent, "--version", "1.0", "-o", f"{agent}.tar.gz"]),
    ]  # fmt: skip
    width = min(max(len(shlex.join(cmd)) for _, cmd in lines), 80)
    return ["next:"] + [f"  {shlex.join(cmd):<{width}}  # {what}" for what, cmd in lines]


def register_evaluate(subparsers: Any) -> None:
    from evl_bench.challenge.submission import SubmissionLimits

    limits = SubmissionLimits()
    e = subparsers.add_parser(
        "evaluate",
        help=SUMMARIES["evaluate"],
        description="The host's side of a challenge round: open the submission archive (at most "
        f"{limits.archive_bytes >> 20} MiB, {limits.members} members, {limits.member_bytes >> 20} MiB a member and "
        f"{limits.total_bytes >> 20} MiB uncompressed, regular files and folders only), check every file against "
        "its manifest, count it against the round's submissions per agent, install it into a fresh venv "
        "(its requirements from the package index) and run it sandboxed on the round's hidden episodes. "
        "Tagged records go to <results>/<task>/<name>/challenge-<round>.jsonl, the submission count to "
        "<results>/challenges/<round>/submissions.jsonl.",
    )
    e.add_argument("submission", metavar="SUBMISSION", help="the archive made by `evl-bench submit`")
    e.add_argument("--round", required=True, help="the round id (tasks/challenges/<round>.json)")
    e.add_argument(
        "--secret-file",
        required=True,
        metavar="F",
        help="the round's secret (made by `evl-bench challenge new`)",
    )
    e.add_argument("--results", default="results", help="results folder (default: results)")
    e.add_argument("--workers", type=_positive(int), default=1, help="episodes run in parallel (default 1)")
    e.add_argument("--no-progress", action="store_true", help="no progress display")
    e.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted evaluation of this same submission (it does not count again); an "
        "episode whose run ended during it is recorded as an agent failure at its first observation",
    )
    _add_rerun(e)
    e.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.markup import escape

    from evl_bench.challenge.rounds import RoundError
    from evl_bench.challenge.submission import SubmissionError
    from evl_bench.runner.evaluate import evaluate
    from evl_bench.runner.run import RunError

    console = Console(stderr=True)
    try:
        done = evaluate(
            args.submission, args.round, args.secret_file, args.results, args.workers,
            progress=not args.no_progress, console=console, resume=args.resume, rerun=args.rerun,
            reason=args.reason,
        )  # fmt: skip
    except (SubmissionError, RoundError, RunError, OSError) as e:
        console.print(f"[red]error:[/red] {escape(str(e))}", highlight=False, soft_wrap=True)
        return EXIT_ERROR
    s = done.summary
    console.print(
        f"{done.manifest.name} {done.manifest.version} (submission {done.ledger_entry['n']}, "
        f"{done.agent.identity['sha256']}): {s.n_run} episodes in {s.seconds:.1f} s, {s.n_ok} ok, "
        f"{s.n_error} failed -> {s.path}",
        highlight=False,
    )
    for line in s.errors:
        console.print(f"  [red]failed[/red] {escape(line)}", highlight=False)
    return 1 if s.n_error else 0


def describe_agents(factories: dict[str, tuple[Any, str | None]] | None = None) -> list[dict[str, str]]:
    """One row per installed agent: name, target, distribution, privileged, deterministic, status
    ("ok" or "broken", with the loading error under "error"). ``factories``, if given, receives each
    loadable agent's factory and the name it files results under by default."""
    from evl_bench.agents.plugins import PluginError, list_agents, load_factory

    rows = []
    for entry in list_agents():
        row = {
            "name": entry.name,
            "target": entry.value,
            "distribution": entry.distribution or "",
            "privileged": "?",
            "deterministic": "?",
            "status": "ok",
        }
        try:
            factory = load_factory(entry.name)
            declared = factory if _declares(factory) else factory()  # baselines decide in __init__
        except Exception as e:  # a broken plugin is listed, not fatal
            row["status"] = "broken"
            row["error"] = str(e) if isinstance(e, PluginError) else f"{type(e).__name__}: {e}"
        else:
            if factories is not None:
                factories[entry.name] = (factory, getattr(declared, "name", None))
            priv = getattr(declared, "privileged", None)
            if isinstance(priv, (frozenset, set, tuple, list)):
                row["privileged"] = ", ".join(sorted(priv)) or "-"
            if isinstance(getattr(declared, "deterministic", None), bool):
                row["deterministic"] = "yes" if declared.deterministic else "no"
        rows.append(row)
    return rows


def result_rows(results_dir: str | Path) -> dict[str, list[str]]:
    """Each agent name that files results under ``results_dir`` (a leaderboard row) -> the sorted
    ``agent_ref`` values of its files' records (what ``--agent`` named), read from each file's first
    record; {} where there is no such folder. Names that cannot be a results folder are left out, and
    a reference that is not printable text reads "?" (records are data anyone can write)."""
    import json

    from evl_bench.agents.base import valid_name
    from evl_bench.runner.records import RecordError, find_results_files

    try:
        files = find_results_files(results_dir)
    except RecordError:
        return {}
    refs: dict[str, set[str]] = {}
    for path in files:
        with open(path, encoding="utf-8") as f:
            try:
                first = json.loads(f.readline() or "null")
            except json.JSONDecodeError:
                continue  # not a results file; `evl-bench verify` says what is wrong with it
        if isinstance(first, dict) and valid_name(first.get("agent")):
            ref = first.get("agent_ref")
            shown = ref if isinstance(ref, str) and ref.isprintable() and len(ref) <= 300 else "?"
            refs.setdefault(first["agent"], set()).add(shown)
    return {row: sorted(r) for row, r in sorted(refs.items())}


def reproduce_rows(
    results_dir: str | Path, factories: dict[str, tuple[Any, str | None]]
) -> list[tuple[str, str, str]]:
    """(row, agent, setting) for each row of :func:`result_rows`: the installed agent that made its
    records and how to run it so that it files them under that name. ``setting`` is "default" when
    the agent's own name is the row, what the agent's factory says (its optional
    ``setting_for(row, results_dir)``, e.g. which weights), else ``--name ROW``; an agent that is
    not installed here (a file, a challenge submission) is shown as the records name it."""
    out = []
    for row, refs in result_rows(results_dir).items():
        installed = [r for r in refs if r in factories]
        if not installed:
            where = "a challenge submission" if any(Path(r).is_absolute() for r in refs) else ", ".join(refs)
            out.append((row, where or "?", ""))
            continue
        for ref in installed:
            factory, default = factories[ref]
            setting_for = getattr(factory, "setting_for", None)
            setting = setting_for(row, Path(results_dir)) if callable(setting_for) else None
            if setting is None:
                setting = "default" if row == default else f"--name {row}"
            out.append((row, ref, setting))
    return out


def _declares(factory: Any) -> bool:
    """True when a class or factory states privileged and deterministic itself (no need to build it)."""
    return isinstance(getattr(factory, "privileged", None), (frozenset, set)) and isinstance(
        getattr(factory, "deterministic", None), bool
    )


def cmd_agents(args: argparse.Namespace) -> int:
    from rich.table import Table
    from rich.text import Text

    from evl_bench.runner.progress import output_console

    factories: dict[str, tuple[Any, str | None]] = {}
    rows = describe_agents(factories)
    table = Table(title="installed agents (entry-point group evl_bench.agents)")
    for col in ("name", "target", "distribution", "privileged", "deterministic", "status"):
        table.add_column(col, overflow="fold")
    for row in rows:
        table.add_row(
            *(row[c] for c in ("name", "target", "distribution", "privileged", "deterministic", "status"))
        )
    console = output_console()
    console.print(table)
    for row in rows:
        if "error" in row:
            console.print(f"[red]{row['name']}[/red]: {row['error']}", highlight=False)
    if not rows:
        print("no agents installed; run one from a file with --agent path/to/agent.py")
    reproduce = reproduce_rows(args.results, factories)
    if reproduce:
        rows_table = Table(title=f"the rows of {args.results}: the agent and setting that reproduce each")
        for col in ("row", "agent", "setting"):
            rows_table.add_column(col, overflow="fold")
        for row_name, agent, setting in reproduce:  # names from records: plain text, never markup
            rows_table.add_row(Text(row_name), Text(agent), Text(setting))
        console.print(rows_table)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="evl-bench")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
