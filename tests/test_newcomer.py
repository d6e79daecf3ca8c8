"""A newcomer's first hour, as the README and docs/first-agent.md write it, on the tiny task: the
README's Python snippet, the page's agent file through ``check_agent``, then the page's own
``evl-bench`` commands (run, with the scored table it ends with; score; submit) in a fresh folder,
and ``evl-bench verify``'s progress on that run's file."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.render

ROOT = Path(__file__).resolve().parents[1]
TINY = "evl/TinyFixedSteps-v0"


def blocks(path: Path, lang: str) -> list[str]:
    """The fenced code blocks of a markdown file in ``lang``, in order."""
    return re.findall(rf"^```{lang}\n(.*?)^```", path.read_text(), flags=re.M | re.S)


def commands(path: Path) -> list[str]:
    """The ``evl-bench ...`` and ``python -c ...`` lines of a markdown file's bash blocks."""
    return [
        line
        for b in blocks(path, "bash")
        for line in b.splitlines()
        if line.startswith(("evl-bench ", "python "))
    ]


def shell(line: str, cwd: Path) -> subprocess.CompletedProcess:
    """A documented command line, run with this interpreter (``evl-bench`` as ``python -m evl_bench.cli``)."""
    program, rest = line.split(" ", 1)
    line = (
        f"{sys.executable} -m evl_bench.cli {rest}" if program == "evl-bench" else f"{sys.executable} {rest}"
    )
    return subprocess.run(
        line, shell=True, cwd=cwd, capture_output=True, text=True, timeout=600, env=dict(os.environ)
    )


def test_the_readme_python_snippet_runs_on_the_tiny_task(tmp_path):
    (snippet,) = blocks(ROOT / "README.md", "python")
    assert 'gymnasium.make("evl_bench:evl/FixedSteps-v0"' in snippet
    code = (
        snippet.replace("evl/FixedSteps-v0", TINY)
        + "\nprint(type(frame).__name__, frame.ndim, frame.dtype, reward)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    assert re.search(r"^ndarray 3 uint8 -?\d", out.stdout, flags=re.M), out.stdout


def test_the_readme_run_line_writes_to_a_fresh_folder():
    """In a clone, results/ already holds the committed episodes: the quick start's run must not use it."""
    (quick,) = [b for b in blocks(ROOT / "README.md", "bash") if "evl-bench run" in b]
    run = quick[quick.index("evl-bench run") :].split("#", 1)[0].replace("\\\n", " ")
    assert "--results my-results" in " ".join(run.split())


@pytest.fixture(scope="module")
def first_agent(tmp_path_factory) -> tuple[Path, list[str]]:
    """A fresh folder holding docs/first-agent.md's agent file as my_agent.py, and the page's commands."""
    page = ROOT / "docs" / "first-agent.md"
    folder = tmp_path_factory.mktemp("newcomer")
    (agent,) = blocks(page, "python")
    (folder / "my_agent.py").write_text(agent)
    return folder, commands(page)


def test_the_first_agent_page_walks_from_check_to_submission(first_agent):
    folder, lines = first_agent
    check, run, submit = (
        next(c for c in lines if word in c) for word in ("check_agent", "evl-bench run", "evl-bench submit")
    )
    assert "'my_agent.py'" in check and f"--task {TINY}" in run and "--results my-results" in run

    out = shell(check, folder)
    assert out.returncode == 0 and out.stdout.startswith("agent passed on "), out.stdout + out.stderr

    out = shell(run, folder)
    assert out.returncode == 0, out.stderr
    results = folder / "my-results" / "evl__TinyFixedSteps-v0" / "my-agent" / "val.jsonl"
    assert "2 episodes in" in out.stderr and "2 ok, 0 failed" in out.stderr
    table = out.stdout.splitlines()
    header = next(i for i, line in enumerate(table) if line.split()[:3] == ["Method", "mIoU", "Acc"])
    assert table[header - 1].startswith(f"{TINY} val (fixed_steps; AUC@20")
    assert re.match(r"my-agent +0\.\d{3} \[0\.\d{3}, 0\.\d{3}\] ", table[header + 1]), table[header + 1]
    assert "next:" in table and any("evl-bench submit my_agent.py --name my-agent" in line for line in table)

    from evl_bench.scoring.commands import score_results_file

    assert score_results_file(results) in out.stdout  # the table `evl-bench score` prints for the file

    out = shell(next(c for c in lines if c.startswith("evl-bench score")), folder)
    assert out.returncode == 0 and table[header + 1] in out.stdout, out.stdout + out.stderr

    out = shell(submit, folder)
    assert out.returncode == 0 and "my-agent.tar.gz: submission my-agent 1.0" in out.stdout, (
        out.stdout + out.stderr
    )
    from evl_bench.challenge.submission import open_submission

    manifest = open_submission(folder / "my-agent.tar.gz", folder / "opened")
    assert (manifest.name, manifest.version, manifest.kind) == ("my-agent", "1.0", "file")

    from evl_bench.scoring.verify import verify_path

    seen: list[tuple[str, int, int]] = []
    (report,) = verify_path(results, on_replay=lambda where, done, total: seen.append((where, done, total)))
    assert report.ok and len(report.exact) == 2
    assert seen == [(str(results), 1, 2), (str(results), 2, 2)]
