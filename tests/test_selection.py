"""RL exports are chosen on val: results/rl-training/selection.json against the committed records."""

from __future__ import annotations

import json
from pathlib import Path

from evl_bench.env.tasks import registry_task_hash
from evl_bench.scoring.leaderboard import load_results

SELECTION = Path("results/rl-training/selection.json")


def _records() -> list[dict]:
    return load_results("results", task_hash=registry_task_hash)[0]


def test_the_current_export_was_chosen_on_val_among_its_candidates_before_any_test_run():
    current = next(s for s in json.loads(SELECTION.read_text())["selections"] if "superseded_by" not in s)
    assert current["split"] == "val" and current["chosen"] in current["candidates"]
    records = _records()
    val = [r for r in records if r["task_id"] == current["task"] and r["split"] == "val"]
    first_test = min(r["created"] for r in records if r["agent"] == current["chosen"] and r["split"] != "val")
    for agent in current["candidates"]:
        mine = [r for r in val if r["agent"] == agent]
        assert len(mine) == 33, agent  # every val episode
        assert min(r["created"] for r in mine) < first_test, agent  # compared before test was run


def test_only_chosen_exports_have_test_or_round_records():
    chosen = {s["chosen"] for s in json.loads(SELECTION.read_text())["selections"]}
    beyond_val = {r["agent"] for r in _records() if r["agent"].startswith("rl-") and r["split"] != "val"}
    assert beyond_val <= chosen, beyond_val - chosen


def test_docs_state_how_many_exports_the_current_one_was_chosen_among():
    current = next(s for s in json.loads(SELECTION.read_text())["selections"] if "superseded_by" not in s)
    n = len(current["candidates"])
    assert f"chosen on FixedSteps-v0 val among {n} exports" in Path("docs/rl-agent.md").read_text()
