"""A challenge round's episodes are drawn like the public splits': house, start and reference-view
statistics of val + test against round 1's and a made-up round's (benchmarks/analyses/round_distribution.py)."""

from __future__ import annotations

from evl_bench.challenge.rounds import load_round
from evl_bench.env.tasks import get_task

#: Ten statistics are tested: each must pass at 0.05 / 10 (Bonferroni).
LEVEL = 0.005


def test_round_episodes_share_the_public_splits_distribution(load_script):
    script = load_script("benchmarks/analyses/round_distribution.py")
    task = get_task("evl/FixedSteps-v0")
    hidden = script.probe_episodes(29, 4) + script.round_episodes(load_round("round-1"))
    pub_h, pub_e = script.collect(task, script.public_episodes(task))
    hid_h, hid_e = script.collect(task, hidden)
    assert (len(pub_h), len(pub_e), len(hid_h), len(hid_e)) == (29, 105, 35, 128)
    result = {
        **script.compare(pub_h, hid_h, script.HOUSE_STATS),
        **script.compare(pub_e, hid_e, script.EPISODE_STATS),
    }
    assert set(result) == set(script.HOUSE_STATS) | set(script.EPISODE_STATS)
    failing = {k: v for k, v in result.items() if v[2] < LEVEL}
    assert not failing, failing
    # the test tells a shifted sample: houses half as large again
    shifted = [{**h, "footprint_m2": h["footprint_m2"] * 1.5} for h in pub_h]
    assert script.compare(pub_h, shifted, ["footprint_m2"])["footprint_m2"][2] < LEVEL
