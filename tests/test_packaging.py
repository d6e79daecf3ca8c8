"""A built package carries what a non-editable ``pip install`` needs: the task registry (kept at the repository's
top level, copied in by setup.py) and the shipped RL policy (package data in pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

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
