"""Running a hostile test plugin through the real runner on the fake task (``fake_env``): the
records it left and the JSON lines it printed into its episode logs. Shared by the sandbox tests."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from evl_bench.agents import sandbox
from evl_bench.runner import records
from evl_bench.runner import run as run_module
from evl_bench.runner.episode import episode_seed
from evl_bench.runner.run import RunConfig, run

TASK = "fake/Tiny-v0"
#: The variables the plugins read (which episodes to misbehave in, what to aim at, a token).
PASSED = ("EVL_TEST_FAIL_SEEDS", "EVL_TEST_TARGET", "EVL_TEST_TOKEN")


def run_plugin(
    tmp_path: Path, monkeypatch: Any, agent: str, episodes: str = "0-1", fail: tuple[int, ...] = (1,),
    target: str = "", token: str = "", budget: int | None = None, **kw: Any,
) -> tuple[dict[int, dict], list[dict]]:  # fmt: skip
    """Run the plugin ``agent`` (``file.py:Class``; misbehaving in episodes ``fail``; with a memory
    budget of ``budget`` bytes where given): (records by episode, the JSON lines it printed)."""
    monkeypatch.setenv("EVL_TEST_FAIL_SEEDS", ",".join(str(episode_seed(TASK, "val", e)) for e in fail))
    monkeypatch.setenv("EVL_TEST_TARGET", target)
    monkeypatch.setenv("EVL_TEST_TOKEN", token)
    if budget is not None:
        made = run_module.sandbox_config
        limits = dataclasses.replace(sandbox.Limits(), memory_budget_bytes=budget)
        monkeypatch.setattr(
            run_module, "sandbox_config", lambda c: dataclasses.replace(made(c), limits=limits)
        )
    config = RunConfig(agent=agent, task_id=TASK, split="val", episodes=episodes,
                       results_dir=tmp_path / "results", progress=False, env_module="fake_env",
                       agent_env=PASSED, **kw)  # fmt: skip
    summary = run(config)
    recs = {d["episode"]: d for d in records.iter_records(summary.path)}
    lines = []
    for log in sorted((summary.path.parent / "logs").glob("*.log")):
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("{"):
                lines.append(json.loads(line))
    return recs, lines
