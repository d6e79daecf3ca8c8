"""The `evl-bench` command line: a description for every subcommand and help for every option, a
light `--help`, and user errors as one line with the fix and exit status 2 (never a traceback)."""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from evl_bench.cli import all_commands, build_parser

TESTS = Path(__file__).parent
GOOD = str(TESTS / "plugins" / "good_agent.py") + ":GoodAgent"


def _subparser(command: str) -> argparse.ArgumentParser:
    parser = build_parser(command)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


@pytest.mark.parametrize("command", sorted(all_commands()))
def test_every_subcommand_has_a_description_and_every_option_help(command):
    p = _subparser(command)
    assert p.description and "\n" not in p.description.strip()
    undocumented = [a.dest for a in p._actions if a.help is None and not isinstance(a, argparse._HelpAction)]
    assert undocumented == []


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "evl_bench.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=300)


def test_top_level_help_imports_no_heavy_dependency():
    code = (
        "import sys\nfrom evl_bench.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('torch', 'sapien', 'scipy', 'matplotlib', 'pandas') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip().endswith("[]"), out.stdout + out.stderr
    assert "leaderboard" in out.stdout and "train-rl" in out.stdout  # every subcommand is listed


def _one_line_error(out: subprocess.CompletedProcess, *fragments: str) -> None:
    assert out.returncode == 2, out.stdout + out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), out.stderr
    assert "Traceback" not in out.stderr and all(f in lines[0] for f in fragments), lines[0]


def test_unknown_task_in_tasks():
    _one_line_error(
        _cli("tasks", "evl/Nope-v0"), "unknown task 'evl/Nope-v0'", "known tasks: evl/FixedBudget-v0"
    )


def test_run_on_a_split_without_numbered_episodes():
    out = _cli("run", "--agent", GOOD, "--task", "evl/TinyFixedSteps-v0", "--split", "train", "--no-progress")
    _one_line_error(out, "random starts", "--split val")


def test_run_with_unknown_task():
    out = _cli("run", "--agent", GOOD, "--task", "evl/Nope-v0", "--split", "val", "--no-progress")
    _one_line_error(out, "unknown task 'evl/Nope-v0'")


def test_run_into_results_that_is_a_file_fails_before_any_episode(tmp_path):
    results = tmp_path / "results.txt"
    results.write_text("not a folder")
    args = ("run", "--agent", GOOD, "--task", "fake/Tiny-v0", "--split", "val", "--env-module", "fake_env")
    out = _cli(*args, "--no-progress", "--results", str(results))
    _one_line_error(out, f"--results {results}", "is a file, not a folder")


def test_draw_house_into_a_file(tmp_path):
    target = tmp_path / "plan.png"
    target.write_text("")
    _one_line_error(_cli("draw-house", "--seed", "5", "--size", "tiny", "--out", str(target)), "is a file")


@pytest.mark.parametrize(
    "manifest",
    [
        {"bundle_version": 1, "agent": "a", "files": [{"path": "results/x.jsonl"}]},
        {"bundle_version": 1, "agent": "a", "files": "results/x.jsonl"},
        ["not", "a", "manifest"],
    ],
)
def test_malformed_bundle_manifest(tmp_path, manifest):
    bundle = tmp_path / "bundle"
    bundle.mkdir()
    (bundle / "manifest.json").write_text(json.dumps(manifest))
    results = tmp_path / "results"
    results.mkdir()
    out = _cli(
        "leaderboard", "--results", str(results), "--bundle", str(bundle), "--out", str(tmp_path / "lb.md")
    )
    _one_line_error(out, "manifest.json", "evl-bench bundle")


def test_agents_table_keeps_its_width_when_piped_and_says_what_each_agent_declares():
    out = _cli("agents")
    assert out.returncode == 0, out.stderr
    rows = {line.split("│")[1].strip(): line for line in out.stdout.splitlines() if line.count("│") > 5}
    assert "baselines.space_filler:SpaceFillerAgent" in rows["space-filler"]  # not cut at 80 columns
    for name in ("random", "rotate", "bounce", "frontier", "space-filler"):
        cells = [c.strip() for c in rows[name].split("│")]
        assert cells[4] != "?" and cells[5] in ("yes", "no"), rows[name]


#: Development history that must not reach a user: issue numbers, a plan's routes, working sessions.
HISTORY = re.compile(r"issue \d|route \(|session", re.IGNORECASE)


def _all_parsers(parser: argparse.ArgumentParser, prefix: str = "evl-bench"):
    """(command line, parser) for ``parser`` and every subcommand under it, nested ones included."""
    yield prefix, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _all_parsers(sub, f"{prefix} {name}")


def test_no_development_history_in_any_help_text():
    """Every subcommand's --help (its description, its options, nested subcommands), the top-level
    help and the installed agents' listing say what the product does, not how it came about."""
    texts = {"evl-bench --help": build_parser("").format_help()}
    for command in sorted(all_commands()):
        for line, parser in _all_parsers(build_parser(command)):
            if line == "evl-bench" or line.startswith(f"evl-bench {command}"):
                texts[f"{line} --help"] = parser.format_help()
    from evl_bench.runner.commands import describe_agents

    texts["evl-bench agents"] = json.dumps(describe_agents())
    assert len(texts) > len(all_commands())  # the walk reached every subcommand
    found = {where: HISTORY.findall(text) for where, text in texts.items() if HISTORY.search(text)}
    assert found == {}


def test_a_mistyped_task_id_gets_one_did_you_mean():
    from evl_bench.env.tasks import get_task

    with pytest.raises(KeyError) as err:
        get_task("evl/FixedStep-v0")
    assert "unknown task 'evl/FixedStep-v0' (did you mean 'evl/FixedSteps-v0'?); known tasks: " in str(
        err.value
    )
    with pytest.raises(KeyError) as err:  # nothing close: no guess
        get_task("completely/Different-v0")
    assert "did you mean" not in str(err.value)
    out = _cli("run", "--agent", GOOD, "--task", "evl/TinyFixedStep-v0", "--split", "val", "--no-progress")
    _one_line_error(out, "did you mean 'evl/TinyFixedSteps-v0'?")


def test_a_mistyped_agent_name_gets_one_did_you_mean():
    from evl_bench.agents.plugins import PluginError, load_factory

    with pytest.raises(
        PluginError, match=r"no installed agent named 'bouce' \(installed: .*\); did you mean 'bounce'\?"
    ):
        load_factory("bouce")
    out = _cli(
        "run", "--agent", "fronteir", "--task", "evl/TinyFixedSteps-v0", "--split", "val", "--no-progress"
    )
    _one_line_error(out, "did you mean 'frontier'?")


@pytest.mark.parametrize("command", ["leaderboard", "score"])
def test_results_that_is_a_file_is_one_line_with_the_folder_to_give(tmp_path, command):
    results = tmp_path / "results" / "evl__FixedSteps-v0" / "a" / "val.jsonl"
    results.parent.mkdir(parents=True)
    results.write_text("")
    out = _cli(command, "--results", str(results))
    _one_line_error(
        out, f"--results {results} is a file, not a results folder", f"--results {tmp_path / 'results'}"
    )


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def test_progress_lines_go_to_a_terminal_only_and_not_with_quiet():
    from evl_bench.scoring.commands import progress_log

    for tty, quiet, shown in ((True, False, True), (True, True, False), (False, False, False)):
        stream = _Stream(tty)
        progress_log(quiet, stream)("  results/x.jsonl: 1 / 2 replayed")
        assert stream.getvalue() == ("  results/x.jsonl: 1 / 2 replayed\n" if shown else ""), (tty, quiet)


def test_verify_and_report_take_quiet():
    for command in ("verify", "report"):
        assert "--quiet" in _subparser(command)._option_string_actions


def test_bundle_says_it_is_self_reported_not_a_submission():
    p = _subparser("bundle")
    assert "self-reported" in p.description and "not a submission" in p.description
    assert "submit" in p.description


def _records_file(root: Path, task: str, row: str, ref: str) -> None:
    path = root / task / row / "val.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"agent": row, "agent_ref": ref, "episode": 0}) + "\n")


def test_agents_maps_each_results_row_to_the_agent_and_setting_that_reproduce_it(tmp_path):
    from evl_bench.rl.agent import RLAgent, SampledRLAgent
    from evl_bench.rl.checkpoints import META_FILE, SHIPPED_AGENT
    from evl_bench.runner.commands import reproduce_rows

    shipped = json.loads((SHIPPED_AGENT / META_FILE).read_text())["name"]
    root = tmp_path / "results"
    export = root / "rl-training" / "rl-old-1k"
    export.mkdir(parents=True)
    (export / META_FILE).write_text(json.dumps({"name": "rl-old-1k"}))
    _records_file(root, "evl__FixedSteps-v0", "bounce", "bounce")
    _records_file(root, "evl__FixedSteps-v0", "bounce-fast", "bounce")
    _records_file(root, "evl__FixedSteps-v0", f"{shipped}-sampled", "rl-agent-sampled")
    _records_file(root, "evl__FixedSteps-v0", "rl-old-1k-sampled", "rl-agent-sampled")
    _records_file(root, "evl__FixedBudget-v0", "rl-old-1k-sampled", "rl-agent-sampled")  # one row, two tasks
    _records_file(root, "evl__FixedSteps-v0", "mine", "/tmp/evl-evaluate-x/venv/agent/mine.py")
    _records_file(root, "evl__FixedSteps-v0", "odd", "\x1b]0;pwned\x07mine.py")  # never shown as written
    _records_file(root, "evl__FixedSteps-v0", "x", "bounce")
    (root / "evl__FixedSteps-v0" / "x" / "val.jsonl").write_text(
        json.dumps({"agent": "\x1b[2J", "agent_ref": "bounce"})
    )
    factories = {
        "bounce": (object, "bounce"),
        "rl-agent": (RLAgent, None),
        "rl-agent-sampled": (SampledRLAgent, None),
    }
    assert reproduce_rows(root, factories) == [
        ("bounce", "bounce", "default"),
        ("bounce-fast", "bounce", "--name bounce-fast"),
        ("mine", "a challenge submission", ""),
        ("odd", "?", ""),
        (f"{shipped}-sampled", "rl-agent-sampled", "default weights"),
        ("rl-old-1k-sampled", "rl-agent-sampled", f"EVL_RL_CHECKPOINT={export}"),
    ]
    assert reproduce_rows(tmp_path / "nothing", factories) == []
    assert RLAgent.setting_for(f"{shipped}-sampled", root) is None  # a sampled row is not the argmax agent's
    assert RLAgent.setting_for(shipped, root) == "default weights"


def test_run_without_scores_says_why_in_one_printable_line(tmp_path):
    """A results file that cannot be scored (here: an earlier line of another, hostile agent name)
    leaves the run's status alone and prints one line, its control characters shown escaped."""
    from rich.console import Console

    from evl_bench.runner.commands import print_scores
    from evl_bench.runner.records import RecordError

    def score_file(path: Path) -> str:
        raise RecordError(f"{path}: line 2: agent '\x1b[2Jevil' differs from 'good'\nsecond line")

    out = io.StringIO()
    print_scores(tmp_path / "val.jsonl", score_file, Console(file=out, width=200))
    assert out.getvalue().count("\n") == 1 and "\x1b" not in out.getvalue()
    assert out.getvalue().startswith("no scores: ") and "\\x1b[2Jevil" in out.getvalue()
