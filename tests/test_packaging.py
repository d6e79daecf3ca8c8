"""A built package carries what a non-editable ``pip install`` needs: the task registry (kept at the repository's
top level, copied in by setup.py) and the shipped RL policy (package data in pyproject.toml)."""

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_built_package_contains_the_task_registry_and_the_shipped_policy(tmp_path):
    lib = tmp_path / "lib"  # a fresh build dir: nothing left over from an earlier build can pass the test
    cmd = [sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(lib)]
    subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)
    tasks = sorted(p.name for p in (ROOT / "tasks").glob("*.json"))
    assert tasks and sorted(p.name for p in (lib / "evl_bench" / "tasks").glob("*.json")) == tasks
    rounds = sorted(p.name for p in (ROOT / "tasks" / "challenges").glob("*.json"))
    assert (
        rounds
        and sorted(p.name for p in (lib / "evl_bench" / "tasks" / "challenges").glob("*.json")) == rounds
    )
    shipped = lib / "evl_bench" / "rl" / "weights"
    for f in ("rl-agent/policy.zip", "rl-agent/rl_meta.json", "rl-agent/backbone.pt", "backbone-train.pt"):
        assert (shipped / f).is_file(), f
    assert (lib / "baselines" / "frontier.py").is_file()


def test_project_files_and_the_changelog_names_each_task_by_its_current_hash():
    from evl_bench.env.tasks import get_task, list_tasks

    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    citation = (ROOT / "CITATION.cff").read_text()
    assert (
        "cff-version: 1.2.0" in citation
        and "Embodied Visual Active Learning for Semantic Segmentation" in citation
    )
    assert all(name in citation for name in ("Nilsson", "Pirinen", "Gärtner", "Sminchisescu"))
    changelog = (ROOT / "CHANGELOG.md").read_text()
    for task_id in list_tasks():
        row = next(
            (line for line in changelog.splitlines() if f"`{task_id}`" in line and "sha256:" in line), ""
        )
        assert get_task(task_id).spec_hash() in row, f"CHANGELOG.md: give {task_id} its current hash"


@pytest.mark.slow  # minutes (the lock's ~1 GB into a new venv, from pip's cache); .ci/run runs it
def test_the_built_wheel_in_a_fresh_venv_runs_a_tiny_episode(tmp_path):
    dist = tmp_path / "dist"
    build = [
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "-w",
        str(dist),
        ".",
    ]
    subprocess.run(build, check=True, cwd=ROOT, capture_output=True)
    (wheel,) = dist.glob("evl_bench-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}

    def pip(*args: str) -> None:
        subprocess.run([str(py), "-m", "pip", "-q", *args], check=True, cwd=tmp_path, env=env)

    pip("install", "--require-hashes", "-r", str(ROOT / "requirements.lock"))
    pip("install", "--no-index", str(wheel))  # its dependencies are all in the lock: nothing more to fetch
    pip("check")
    run = [str(env_dir / "bin" / "evl-bench"), "run", "--agent", "rotate", "--task", "evl/TinyFixedSteps-v0"]
    run += ["--split", "val", "--episodes", "0", "--results", str(tmp_path / "results")]
    subprocess.run(run, check=True, cwd=tmp_path, env=env, capture_output=True, timeout=600)
    where = "import evl_bench, baselines; print(evl_bench.__file__, baselines.__file__)"
    files = subprocess.run(
        [str(py), "-c", where], check=True, cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert all(str(env_dir) in f for f in files.stdout.split()), (
        files.stdout
    )  # the wheel's, not the checkout's
    (record,) = (tmp_path / "results").rglob("val.jsonl")
    line = json.loads(record.read_text().splitlines()[0])
    assert (line["episode"], line["agent"], line["status"], line["error"]) == (0, "rotate", "ok", None)
