"""The committed leaderboard is generated from the committed result files, byte for byte."""

from pathlib import Path

import pytest

from evl_bench.scoring.commands import registry_task_hash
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
