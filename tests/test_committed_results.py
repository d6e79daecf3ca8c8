"""The committed leaderboard is generated from the committed result files, byte for byte."""

from pathlib import Path

import pytest

from evl_bench.env.tasks import registry_task_hash
from evl_bench.scoring.leaderboard import write_leaderboard

RESULTS = Path(__file__).resolve().parent.parent / "results"


@pytest.mark.skipif(not (RESULTS / "LEADERBOARD.md").exists(), reason="no committed leaderboard yet")
def test_committed_leaderboard_matches_the_result_files():
    path, up_to_date = write_leaderboard(
        RESULTS,
        out=RESULTS / "LEADERBOARD.md",
        task_hash=registry_task_hash,
        check=True,
        command="evl-bench leaderboard --results results",
    )
    assert up_to_date, "results/LEADERBOARD.md is stale: run `evl-bench leaderboard --results results`"


def test_shipped_rl_policy_is_a_committed_evaluated_export(monkeypatch):
    """The package's default ``rl-agent`` policy is, byte for byte, one of the committed training exports
    (results/rl-training/<name>), and that export has committed results, so what a user gets without a
    checkpoint is the policy whose leaderboard rows they can read and reproduce."""
    from evl_bench.rl.agent import RLAgent
    from evl_bench.rl.checkpoints import SHIPPED_AGENT, locate_checkpoint

    monkeypatch.delenv("EVL_RL_CHECKPOINT", raising=False)
    assert locate_checkpoint(None) == (SHIPPED_AGENT / "policy.zip", SHIPPED_AGENT)
    name = RLAgent().name
    export = RESULTS / "rl-training" / name
    for f in ("policy.zip", "rl_meta.json", "backbone.pt", "curves.csv"):
        assert (SHIPPED_AGENT / f).read_bytes() == (export / f).read_bytes(), f"{f} differs from {export}"
    assert list(RESULTS.glob(f"*/{name}-sampled/*.jsonl")), f"no committed results for {name}-sampled"


@pytest.mark.slow
@pytest.mark.skipif(not (RESULTS / "curves").is_dir(), reason="no committed figures yet")
def test_committed_figures_match_the_result_files():
    """results/curves holds exactly the figures the result files give, byte for byte (what
    `evl-bench leaderboard --results results --curves results/curves --check` checks; ~30 s)."""
    from evl_bench.scoring.curves import render_curves
    from evl_bench.scoring.leaderboard import load_results

    records, _ = load_results(RESULTS, task_hash=registry_task_hash)
    figures = render_curves(records)
    assert sorted(p.name for p in (RESULTS / "curves").glob("*.png")) == sorted(figures)
    stale = [name for name, data in figures.items() if (RESULTS / "curves" / name).read_bytes() != data]
    assert not stale, f"stale: {stale}; run `evl-bench leaderboard --results results --curves results/curves`"
