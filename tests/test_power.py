"""Round sizing: variance components, power of a paired test on house means, and the spreads measured
on the committed records."""

from __future__ import annotations

import math

import pytest
from scipy import stats

from evl_bench.challenge import power as P
from evl_bench.cli import main as cli_main
from evl_bench.env.tasks import FIXED_BUDGET, FIXED_STEPS, registry_task_hash
from evl_bench.scoring.leaderboard import load_results

SPREAD = P.Spread(between_houses=0.03, within_house=0.08)


def test_variance_components_are_the_random_effects_anova_estimates():
    # means 2 and 6, grand mean 4: MS_within = 4 / 2 = 2, MS_between = 16 / 1 = 16, n0 = 2
    assert P.variance_components([[1.0, 3.0], [5.0, 7.0]]) == (7.0, 2.0)
    # groups of unequal size: n0 = (5 - (4 + 9) / 5) / 1 = 2.4
    between, within = P.variance_components([[0.0, 2.0], [4.0, 5.0, 6.0]])
    ms_within = (2.0 + 2.0) / 3
    ms_between = 2 * (1 - 3.4) ** 2 + 3 * (5 - 3.4) ** 2
    assert within == pytest.approx(ms_within, abs=1e-12)
    assert between == pytest.approx((ms_between - ms_within) / 2.4, abs=1e-12)
    assert P.variance_components([[0.0, 4.0], [1.0, 3.0]])[0] == 0.0  # clipped: houses alike
    with pytest.raises(ValueError):
        P.variance_components([[1.0], [2.0]])  # no within-house spread to tell
    with pytest.raises(ValueError):
        P.variance_components([[1.0, 2.0]])


def test_the_standard_error_counts_houses_and_starts():
    assert P.mean_difference_se(SPREAD, 10, 4) == pytest.approx(math.sqrt((0.03**2 + 0.08**2 / 4) / 10))
    assert P.mean_difference_se(SPREAD, 10, 1) > P.mean_difference_se(SPREAD, 10, 4)
    with pytest.raises(ValueError):
        P.mean_difference_se(SPREAD, 1, 4)


def test_power_is_alpha_at_no_difference_and_the_t_test_power_elsewhere():
    assert P.power(0.0, SPREAD, 12, 2) == pytest.approx(P.ALPHA, abs=1e-12)
    se, df = P.mean_difference_se(SPREAD, 12, 2), 11
    crit = stats.t.ppf(0.975, df)
    expected = stats.nct.sf(crit, df, 0.02 / se) + stats.nct.cdf(-crit, df, 0.02 / se)
    assert P.power(0.02, SPREAD, 12, 2) == pytest.approx(expected, abs=1e-12)
    assert P.power(-0.02, SPREAD, 12, 2) == P.power(0.02, SPREAD, 12, 2)
    assert P.power(5.0, SPREAD, 2, 1) == pytest.approx(1.0)  # far in the tail: no NaN


def test_houses_needed_is_the_smallest_round_that_reaches_the_power():
    for delta, starts in ((0.02, 1), (0.03, 4), (0.05, 2)):
        n = P.houses_needed(delta, SPREAD, starts)
        assert P.power(delta, SPREAD, n, starts) >= P.TARGET_POWER > P.power(delta, SPREAD, n - 1, starts)
    with pytest.raises(ValueError):
        P.houses_needed(0.0, SPREAD, 1)


def test_the_resolvable_difference_is_where_the_power_reaches_its_target():
    for houses, starts in ((2, 1), (8, 1), (20, 4)):
        d = P.resolvable_difference(SPREAD, houses, starts)
        assert P.power(d, SPREAD, houses, starts) == pytest.approx(P.TARGET_POWER, abs=1e-9)
    assert P.resolvable_difference(SPREAD, 20, 4) < P.resolvable_difference(SPREAD, 8, 4)


def test_round_summary_names_the_resolvable_difference_and_the_houses_needed():
    line = P.round_summary(FIXED_STEPS, 16, 4)
    d = P.resolvable_difference(P.SPREADS[FIXED_STEPS], 16, 4)
    assert f"resolves a difference of {d:.3f} mIoU" in line
    assert f"0.03 needs {P.houses_needed(0.03, P.SPREADS[FIXED_STEPS], 4)} houses x 4" in line
    assert "at least 2 houses" in P.round_summary(FIXED_STEPS, 1, 4)
    assert "unknown" in P.round_summary("other", 10, 1)


def test_the_spreads_are_the_ones_the_committed_test_records_give(load_script):
    script = load_script("benchmarks/analyses/power.py")
    records, _ = load_results("results", task_hash=registry_task_hash)
    for protocol in (FIXED_STEPS, FIXED_BUDGET):
        task = script.TASKS[protocol]
        recs = [
            r for r in records if r["task_id"] == task and r["split"] == "test" and r["status"] != "error"
        ]
        measured = script.median_spread(script.pair_components(recs))
        assert round(measured.between_houses, 3) == P.SPREADS[protocol].between_houses
        assert round(measured.within_house, 3) == P.SPREADS[protocol].within_house


def test_challenge_new_prints_what_the_round_resolves(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(tmp_path / "rounds"))
    code = cli_main(
        ["challenge", "new", "p1", "--task", "evl/TinyFixedSteps-v0", "--houses", "3", "--starts", "2",
         "--secret-file", str(tmp_path / "p1.secret")]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert P.round_summary(FIXED_STEPS, 3, 2) in out


def _table_rows(text: str, first_cell: str) -> list[list[str]]:
    return [
        [c.strip() for c in line.strip("|").split("|")]
        for line in text.splitlines()
        if line.startswith(f"| {first_cell}")
    ]


def test_the_round_size_tables_in_docs_rounds_md_are_what_the_module_computes():
    text = open("docs/rounds.md").read()
    protocols = {"FixedSteps-v0": FIXED_STEPS, "FixedBudget-v0": FIXED_BUDGET}
    needed = [r for r in _table_rows(text, "Fixed") if len(r) == 5]
    resolved = [r for r in _table_rows(text, "Fixed") if len(r) == 6]
    assert len(needed) == 4 and len(resolved) == 4
    for name, delta, *cells in needed:
        spread = P.SPREADS[protocols[name]]
        houses = [int(c.split()[0]) for c in cells]
        assert houses == [P.houses_needed(float(delta), spread, s) for s in (1, 2, 4)]
    for name, starts, *cells in resolved:
        spread = P.SPREADS[protocols[name]]
        got = [f"{P.resolvable_difference(spread, h, int(starts)):.3f}" for h in (8, 12, 20, 24)]
        assert cells == got
