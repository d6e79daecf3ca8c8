"""Scorer, curves, bundles and leaderboard against hand-computed numbers."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from evl_bench.env.tasks import PROTOCOLS as TASK_PROTOCOLS  # noqa: E402
from evl_bench.runner.records import EpisodeRecord, RecordError, append, results_path  # noqa: E402
from evl_bench.scoring import stats, tables  # noqa: E402
from evl_bench.scoring.bundle import BundleError, make_bundle, verify_bundle  # noqa: E402
from evl_bench.scoring.commands import register  # noqa: E402
from evl_bench.scoring.curves import agent_curves, draw_curves, write_curves  # noqa: E402
from evl_bench.scoring.leaderboard import load_results, render_leaderboard, write_leaderboard  # noqa: E402
from evl_bench.scoring.tables import PROTOCOLS, format_table, paired_table, protocol_of, summarize  # noqa: E402

FS, FB = "evl/FixedSteps-v0", "evl/FixedBudget-v0"
V2_RESULTS = Path(__file__).parent / "data" / "results-v2"  # committed v2 records of the tiny task


def rec(agent: str, episode: int, miou: float = 0.5, acc: float = 0.5, *, task_id: str = FS, split: str = "val",
        n_ann: int = 4, n_coll: int = 2, n_steps: int = 256, curve: list[tuple] | None = None,
        status: str = "ok", privileged: tuple[str, ...] = (), task_hash: str = "h1",
        house: int | None = None) -> dict:  # fmt: skip
    """A record; ``curve`` as (step, n_ann, miou, acc) tuples, by default (0, 0, 0, 0) then the final point
    (its n_coll is the record's, as the cheap checks require of the last point). ``house``: its
    house_seed, by default 100 + episode (each episode a house of its own: house-level intervals are
    then the episode-level ones)."""
    house = 100 + episode if house is None else house
    if status == "error":
        return EpisodeRecord(task_id, task_hash, split, episode, agent, status="error", error="boom",
                             privileged=list(privileged), agent_identity=identity(agent),
                             house_seed=house).to_dict()  # fmt: skip
    pts = curve if curve is not None else [(0, 0, 0.0, 0.0), (n_steps, n_ann, miou, acc)]
    return EpisodeRecord(
        task_id, task_hash, split, episode, agent, metrics={"miou": miou, "acc": acc, "miou_top10": miou},
        n_annotations=n_ann, n_collects=n_coll, n_steps=n_steps, privileged=list(privileged), house_seed=house,
        curve=[{"step": s, "n_ann": a, "n_coll": n_coll if i == len(pts) - 1 else 0, "miou": m, "acc": c}
               for i, (s, a, m, c) in enumerate(pts)],
        agent_identity=identity(agent), schema_version=1,  # no trajectory: a v1 record
    ).to_dict()  # fmt: skip


def identity(agent: str) -> dict[str, str]:
    return {"name": agent, "version": "1", "sha256": "sha256:" + agent.encode().hex(), "source": "file"}


def table_records() -> list[dict]:
    return [
        rec("a", 0, miou=0.2, acc=0.5, n_ann=4, n_coll=2),
        rec("a", 1, miou=0.4, acc=0.7, n_ann=6, n_coll=2),
        rec("a", 2, status="error"),
        rec("sf", 0, miou=0.5, acc=0.8, n_ann=5, n_coll=3, privileged=("floor_plan",)),
        rec("sf", 1, miou=0.5, acc=0.8, n_ann=5, n_coll=3, privileged=("floor_plan",)),
        rec("b", 0, miou=0.3, acc=0.6, privileged=("depth", "pose")),
        rec("b", 1, miou=0.3, acc=0.6, privileged=("depth", "pose")),
    ]


def write_results(root, records) -> None:
    for r in records:
        append(results_path(root, r["task_id"], r["agent"], r["split"]), r)


def cli(argv: list[str], task_hash=None) -> int:
    parser = argparse.ArgumentParser(prog="evl-bench")
    register(parser.add_subparsers(dest="command", required=True), task_hash)
    args = parser.parse_args(argv)
    return args.func(args)


# ---- stats -----------------------------------------------------------------------------------


def test_constant_sample_gives_a_point_interval_and_empty_gives_nan():
    assert stats.bootstrap_ci([0.25, 0.25, 0.25]) == stats.Estimate(0.25, 0.25, 0.25, 3)
    assert stats.mean([0.2, 0.4, 0.9]) == pytest.approx(0.5) and np.isnan(stats.mean([]))
    e = stats.bootstrap_ci([])
    assert e.n == 0 and np.isnan(e.value) and np.isnan(e.lo)


def test_bootstrap_interval_is_deterministic_and_brackets_the_mean():
    x = [0.1, 0.5, 0.2, 0.9, 0.4]
    a, b = stats.bootstrap_ci(x, seed=3), stats.bootstrap_ci(x, seed=3)
    assert a == b and a.lo < a.value < a.hi and a.value == pytest.approx(0.42)
    assert stats.bootstrap_ci(x, seed=4) != a
    # Two values: resampled means are 0.2, 0.3 or 0.4, with P(0.2) = P(0.4) = 1/4 > 2.5 %.
    assert stats.bootstrap_ci([0.2, 0.4]) == stats.Estimate(pytest.approx(0.3), 0.2, 0.4, 2)


def test_stratified_bootstrap_keeps_each_stratum_size():
    x, strata = [0.0, 0.0, 1.0, 1.0], ["h0", "h0", "h1", "h1"]
    assert stats.bootstrap_ci(x, strata=strata) == stats.Estimate(0.5, 0.5, 0.5, 4)
    plain = stats.bootstrap_ci(x)
    assert plain.lo < 0.5 < plain.hi
    with pytest.raises(ValueError, match="one label per episode"):
        stats.bootstrap_ci(x, strata=["h0"])


def test_cluster_bootstrap_resamples_whole_houses():
    # Two houses, all variation between them: the house-level interval spans both house means,
    # the episode-level one over 8 "independent" episodes is narrower.
    x, houses = [0.0] * 4 + [1.0] * 4, [7] * 4 + [9] * 4
    assert stats.cluster_bootstrap_ci(x, houses) == stats.Estimate(0.5, 0.0, 1.0, 8)
    plain = stats.bootstrap_ci(x)
    assert 0.0 < plain.lo < 0.5 < plain.hi < 1.0
    # One episode per house: the same draws as the episode bootstrap.
    y = [0.1, 0.5, 0.2, 0.9, 0.4]
    assert stats.cluster_bootstrap_ci(y, [0, 1, 2, 3, 4], seed=3) == stats.bootstrap_ci(y, seed=3)
    # Unequal houses weigh by size: the point is the plain mean over episodes.
    assert stats.cluster_bootstrap_ci([0.0, 0.0, 0.0, 1.0], ["a", "a", "a", "b"]).value == 0.25
    one = stats.cluster_bootstrap_ci([0.2, 0.4], [5, 5])  # one house: no interval, not a narrow one
    assert one.value == pytest.approx(0.3) and np.isnan(one.lo) and np.isnan(one.hi)
    assert np.isnan(stats.cluster_bootstrap_ci([], []).value)
    with pytest.raises(ValueError, match="one label per episode"):
        stats.cluster_bootstrap_ci(x, [1, 2])


def test_paired_difference_by_house_needs_every_label():
    scores, ref = {0: 0.5, 1: 0.5, 2: 1.0, 3: 1.0}, {0: 0.5, 1: 0.5, 2: 0.5, 3: 0.5}
    d = stats.paired_difference(scores, ref, clusters={0: 0, 1: 0, 2: 1, 3: 1}).diff
    assert (d.value, d.lo, d.hi) == pytest.approx((0.25, 0.0, 0.5))
    with pytest.raises(ValueError, match=r"no cluster label for episode\(s\) \[3\]"):
        stats.paired_difference(scores, ref, clusters={0: 0, 1: 0, 2: 1})


def test_iqm_is_the_mean_of_the_middle_half():
    assert stats.iqm([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)
    assert stats.iqm([1, 2, 3, 100]) == pytest.approx(2.5)


def test_paired_difference_uses_shared_episodes_only():
    scores = {0: 0.5, 1: 0.6, 2: 0.7}
    ref = {1: 0.4, 2: 0.5, 3: 0.9}
    pd_ = stats.paired_difference(scores, ref)
    assert pd_.n_pairs == 2 and pd_.n_dropped == 2
    assert (pd_.diff.value, pd_.diff.lo, pd_.diff.hi) == pytest.approx((0.2, 0.2, 0.2))


def test_step_values_hold_the_last_measurement_at_or_before_each_point():
    got = stats.step_values([0, 2, 2, 5], [0.1, 0.2, 0.3, 0.4], np.arange(7), fill=np.nan)
    assert got.tolist() == pytest.approx([0.1, 0.1, 0.3, 0.3, 0.3, 0.4, 0.4])
    got = stats.step_values([2], [0.5], np.arange(4), fill=-1.0)
    assert got.tolist() == [-1.0, -1.0, 0.5, 0.5]
    with pytest.raises(ValueError, match="non-decreasing"):
        stats.step_values([2, 1], [0.1, 0.2], np.arange(3), fill=0.0)


def test_auc_of_a_known_step_curve():
    # 0.1 on [0, 2), 0.3 on [2, 5), 0.5 on [5, 10): (0.2 + 0.9 + 2.5) / 10.
    assert stats.step_auc([0, 2, 5], [0.1, 0.3, 0.5], 10) == pytest.approx(0.36)
    # fill 0 on [0, 1), 0.4 on [1, 3), 0.8 on [3, 4); a point at x_max adds no area.
    assert stats.step_auc([1, 3, 4], [0.4, 0.8, 1.0], 4) == pytest.approx(0.4)
    with pytest.raises(ValueError, match="x_max must be positive"):
        stats.step_auc([0], [0.1], 0)


# ---- tables ----------------------------------------------------------------------------------


def test_protocol_comes_from_the_record_else_the_task_registry_never_the_name():
    assert protocol_of("my/task", "fixed_budget") == "fixed_budget"
    assert protocol_of(FS, "fixed_budget") == "fixed_budget"  # the record's field wins over the registry
    assert protocol_of(FS) == "fixed_steps" and protocol_of("evl/TinyFixedBudget-v0") == "fixed_budget"
    with pytest.raises(ValueError, match="cannot tell the protocol .* not a registered task"):
        protocol_of("evl/FixedBudget-Tiny-v0")  # an unregistered id that names a protocol: no guess
    with pytest.raises(ValueError, match="unknown protocol"):
        protocol_of(FS, "fixed_time")
    assert set(PROTOCOLS) == set(TASK_PROTOCOLS)  # a table format for every protocol a task may name


def test_old_records_without_protocol_score_with_new_ones():
    old = [{k: v for k, v in r.items() if k != "protocol"} for r in table_records() if r["agent"] != "sf"]
    new = [{**r, "protocol": "fixed_steps"} for r in table_records() if r["agent"] == "sf"]
    assert "protocol" not in old[0] and summarize(old + new).attrs["protocol"] == "fixed_steps"
    with pytest.raises(RecordError, match="disagree on the protocol"):
        summarize(old + [{**r, "protocol": "fixed_budget"} for r in new])


def test_table1_means_intervals_counts_and_order():
    df = summarize(table_records())
    assert list(df["Method"]) == ["sf", "a", "b"]  # mIoU 0.5, 0.3 (a before b by name), 0.3
    a = df.set_index("Method").loc["a"]
    assert (a["mIoU"], a["mIoU_lo"], a["mIoU_hi"]) == pytest.approx((0.3, 0.2, 0.4))
    assert (a["Acc"], a["#Annotate"], a["#Collect"]) == pytest.approx((0.6, 5.0, 2.0))
    assert np.isnan(a["#Collisions"])  # v1 records hold no path
    assert (a["ok"], a["errors"]) == (2, 1)  # the error episode is counted, not averaged
    sf = df.set_index("Method").loc["sf"]
    assert (sf["mIoU"], sf["mIoU_lo"], sf["mIoU_hi"]) == (0.5, 0.5, 0.5)
    assert sf["privileged"] == ("floor_plan",) and df.set_index("Method").loc["b", "privileged"] == (
        "depth",
        "pose",
    )
    assert "#Steps" not in df.columns and df.attrs["protocol"] == "fixed_steps" and df.attrs["auc_n"] == 20
    assert df.attrs["resample"] == "house" and df.attrs["n_houses"] == 2
    shown = format_table(df).set_index("Method")
    assert shown.loc["a", "mIoU"] == "0.300 [0.200, 0.400]"
    assert shown.loc["a", "#Annotate"] == "5.0 [4.0, 6.0]" and shown.loc["a", "#Collisions"] == "-"
    assert shown.loc["sf", "privileged"] == "floor_plan" and shown.loc["a", "privileged"] == "none"


def test_table2_has_steps_and_the_auc_over_annotations():
    curve0 = [(0, 0, 0.0, 0.0), (10, 1, 0.2, 0.5), (30, 3, 0.6, 0.7)]  # AUC@100 = (0.2*2 + 0.6*97) / 100
    curve1 = [(0, 0, 0.0, 0.0), (10, 2, 0.4, 0.6), (40, 4, 0.8, 0.9)]  # AUC@100 = (0.4*2 + 0.8*96) / 100
    df = summarize([
        rec("a", 0, miou=0.6, n_ann=3, n_steps=30, task_id=FB, curve=curve0),
        rec("a", 1, miou=0.8, n_ann=4, n_steps=40, task_id=FB, curve=curve1),
    ])  # fmt: skip
    row = df.iloc[0]
    assert "#Annotate" not in df.columns and (row["#Steps"], row["#Collect"]) == pytest.approx((35.0, 2.0))
    assert df.attrs["auc_n"] == 100 and row["AUC@100"] == pytest.approx((0.586 + 0.776) / 2)


def test_a_section_mixing_task_versions_is_rejected():
    with pytest.raises(RecordError, match=r"different task specs \{'h1': \['a'\], 'h2': \['b'\]\}"):
        summarize([rec("a", 0), rec("b", 0, task_hash="h2")])


def test_paired_table_drops_unmatched_and_failed_episodes():
    records = [rec("a", e, miou=m) for e, m in ((0, 0.5), (1, 0.6), (2, 0.7))]
    records += [
        rec("ref", 1, miou=0.4),
        rec("ref", 2, miou=0.5),
        rec("ref", 3, miou=0.9),
        rec("ref", 0, status="error"),
    ]
    df = paired_table(records, "ref")
    assert list(df["Method"]) == ["a"]
    row = df.iloc[0]
    assert (row["d_mIoU"], row["d_mIoU_lo"], row["d_mIoU_hi"]) == pytest.approx((0.2, 0.2, 0.2))
    assert (row["pairs"], row["dropped"]) == (2, 2)
    assert format_table(df).iloc[0]["d_mIoU"] == "0.200 [0.200, 0.200]"
    with pytest.raises(ValueError, match="reference agent 'x' has no results here; agents: a, ref"):
        paired_table(records, "x")


# ---- curves ----------------------------------------------------------------------------------


def test_agent_curves_average_step_functions_where_all_episodes_are_measured():
    recs = [
        rec("a", 0, curve=[(0, 0, 0.0, 0.0), (2, 1, 0.4, 0.5)]),
        rec("a", 1, curve=[(1, 0, 0.2, 0.3), (3, 1, 0.6, 0.7)]),
    ]
    m, lo, hi = agent_curves(recs, "step", "miou", np.arange(5), n_boot=200)["a"]
    assert np.isnan(m[0]) and m[1:].tolist() == pytest.approx([0.1, 0.3, 0.5, 0.5])
    assert np.all(lo[1:] <= m[1:]) and np.all(m[1:] <= hi[1:])
    m_ann, _, _ = agent_curves(recs, "n_ann", "acc", np.arange(2), n_boot=200)["a"]
    assert m_ann.tolist() == pytest.approx([0.15, 0.6])


def test_curves_png_written_with_one_line_per_agent(tmp_path):
    records = table_records()
    fig, ax = plt.subplots()
    draw_curves(ax, records, "n_ann", "miou", n_boot=50)
    labels = [line.get_label() for line in ax.get_lines()]
    assert [x for x in labels if not x.startswith("_")] == ["a", "b", "sf"]
    assert set(labels) - {"a", "b", "sf"} == {
        "_b held",
        "_sf held",
    }  # b and sf end at 4 and 5 of 6 annotations
    plt.close(fig)
    paths = write_curves(records + [rec("a", 0, task_id=FB)], tmp_path, n_boot=50)
    assert [p.name for p in paths] == [
        "evl__FixedBudget-v0__val__vs_steps.png", "evl__FixedBudget-v0__val__vs_annotations.png",
        "evl__FixedSteps-v0__val__vs_steps.png", "evl__FixedSteps-v0__val__vs_annotations.png",
    ]  # fmt: skip
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 1000


# ---- leaderboard -----------------------------------------------------------------------------


def test_leaderboard_is_byte_for_byte_reproducible_and_separates_the_floor_plan(tmp_path):
    write_results(tmp_path / "r1", table_records())
    write_results(tmp_path / "r2", list(reversed(table_records())))  # other line order, same files
    out1, out2 = tmp_path / "L1.md", tmp_path / "L2.md"
    assert write_leaderboard(tmp_path / "r1", out1, n_boot=200) == (out1, False)
    first = out1.read_bytes()
    assert write_leaderboard(tmp_path / "r1", out1, n_boot=200) == (out1, True)
    assert out1.read_bytes() == first
    write_leaderboard(tmp_path / "r2", out2, n_boot=200)
    assert out2.read_bytes() == first
    text = first.decode()
    assert "## evl/FixedSteps-v0 · val" in text and "do not edit by hand" in text
    assert "excluded from every mean" in text
    comparable, with_map = text.split("### Agents with the floor plan")
    # a - b is -0.1 in one house and +0.1 in the other: a statistical tie
    assert (
        "| 1= | a | 0.300 [0.200, 0.400] |" in comparable
        and "| 2 / 1 | no sandbox | none | 1 (61), – | – |" in comparable
    )
    assert "| 1= | b | 0.300 [0.300, 0.300] |" in comparable and "depth, pose" in comparable
    assert "| 1 | sf | 0.500 [0.500, 0.500] |" in with_map and "sf" not in comparable
    assert (
        "| Rank | Method | mIoU | Acc | mIoU@10 | #Annotate | #Collect | #Collisions | AUC@20 | Episodes (ok / errors) "
        "| Isolation | Privileged | Agent version (code) | Records date |" in text
    )
    assert "resamples houses, not episodes" in text and "2 houses." in text


def test_leaderboard_command_check_and_curves(tmp_path, capsys):
    root = tmp_path / "results"
    write_results(root, table_records())
    assert cli(["leaderboard", "--results", str(root), "--n-boot", "100", "--check"]) == 1
    assert "differs from what the result files give" in capsys.readouterr().err
    assert (
        cli(["leaderboard", "--results", str(root), "--n-boot", "100", "--curves", str(tmp_path / "png")])
        == 0
    )
    md = (root / "LEADERBOARD.md").read_text()
    assert f"`evl-bench leaderboard --results {root}`" in md
    assert len(list((tmp_path / "png").glob("*.png"))) == 2
    assert cli(["leaderboard", "--results", str(root), "--n-boot", "100", "--check"]) == 0
    append(results_path(root, FS, "a", "val"), rec("a", 3, miou=0.9))
    assert cli(["leaderboard", "--results", str(root), "--n-boot", "100", "--check"]) == 1
    assert "+| 1= | a | " in capsys.readouterr().err  # the diff shows the new row


def test_corrupt_results_file_gives_a_clear_error(tmp_path, capsys):
    root = tmp_path / "results"
    write_results(root, table_records())
    path = results_path(root, FS, "b", "val")
    path.write_bytes(path.read_bytes() + b"not json\n" + path.read_bytes())
    with pytest.raises(RecordError, match=r"b/val\.jsonl:3: corrupt line"):
        load_results(root)
    assert cli(["leaderboard", "--results", str(root)]) == 2
    assert "b/val.jsonl:3: corrupt line" in capsys.readouterr().err
    assert not (root / "LEADERBOARD.md").exists()


def test_score_command_prints_tables_and_paired_differences(tmp_path, capsys):
    root = tmp_path / "results"
    write_results(root, table_records())
    assert (
        cli(
            [
                "score",
                "--results",
                str(root),
                "--task",
                FS,
                "--split",
                "val",
                "--reference",
                "b",
                "--n-boot",
                "100",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "0.300 [0.200, 0.400]" in out and "paired differences vs b" in out
    write_results(root, [rec("a", 0, task_id=FB)])
    assert cli(["score", "--results", str(root), "--reference", "b", "--n-boot", "10"]) == 0
    assert "no paired differences: b has no results on evl/FixedBudget-v0 val" in capsys.readouterr().out
    assert cli(["score", "--results", str(root), "--task", "evl/Nope-v0"]) == 2
    assert "no results for task evl/Nope-v0" in capsys.readouterr().err


def test_score_command_keeps_only_the_episodes_asked_for(tmp_path, capsys):
    root = tmp_path / "results"
    write_results(root, table_records())
    base = ["score", "--results", str(root), "--task", FS, "--split", "val", "--n-boot", "10"]
    assert cli(base + ["--episodes", "1", "--reference", "b"]) == 0
    out = capsys.readouterr().out
    assert "0.400 [-]" in out and "0.300 [0.200, 0.400]" not in out  # a: episode 1 only (one house)
    assert cli(base + ["--episodes", "5-1"]) == 2
    assert "bad episode range '5-1'" in capsys.readouterr().err
    assert cli(base + ["--episodes", "7"]) == 2  # nothing left to score
    assert "split val under" in (err := capsys.readouterr().err) and "among episodes 7" in err


def test_score_command_can_resample_houses(tmp_path, capsys):
    def housed(agent: str, episode: int, miou: float, house: int | None) -> dict:
        return {**rec(agent, episode, miou=miou, acc=miou), "house_seed": house}

    records = [housed("a", e, float(e >= 4), 10 + e // 4) for e in range(8)]  # house 10: 0, house 11: 1
    records += [housed("b", e, 0.5, 10 + e // 4) for e in range(8)]
    root = tmp_path / "results"
    write_results(root, records)
    base = ["score", "--results", str(root), "--task", FS, "--split", "val", "--reference", "b"]
    assert cli(base) == 0  # houses (the default)
    out = capsys.readouterr().out
    assert "intervals resample whole houses, 2 here" in out
    assert "0.500 [0.000, 1.000]" in out  # a's mIoU: either house alone
    assert "0.000 [-0.500, 0.500]" in out  # a - b
    assert cli(base + ["--resample", "episode"]) == 0  # episodes: narrower
    out = capsys.readouterr().out
    assert "intervals resample episodes" in out and "0.500 [0.000, 1.000]" not in out
    assert cli(base + ["--resample", "house", "--episodes", "0-1"]) == 0  # one house: no interval
    assert "0.000 [-]" in capsys.readouterr().out
    write_results(root, [housed("c", 0, 0.5, None)])
    assert cli(base + ["--resample", "house"]) == 2
    assert "c episode 0 has no house_seed" in capsys.readouterr().err


# ---- bundles ---------------------------------------------------------------------------------


@pytest.fixture
def submission(tmp_path):
    root = tmp_path / "mine"
    write_results(root, [rec("mine", e, miou=0.1 * (e + 1)) for e in range(3)] + [rec("other", 0)])
    write_results(root, [rec("mine", 0, task_id=FB, task_hash="hb")])
    return root


@pytest.mark.parametrize("name", ["bundle", "bundle.tar.gz"])
def test_bundle_round_trip_and_task_hash_check(tmp_path, submission, name):
    out = make_bundle(submission, "mine", tmp_path / name)
    b = verify_bundle(out, task_hash={FS: "h1", FB: "hb"}.__getitem__)
    assert b.agent == "mine" and len(b.records) == 4 and {r["agent"] for r in b.records} == {"mine"}
    assert [f["path"] for f in b.manifest["files"]] == [
        "results/evl__FixedBudget-v0/mine/val.jsonl", "results/evl__FixedSteps-v0/mine/val.jsonl"
    ]  # fmt: skip
    with pytest.raises(
        BundleError, match="made with task evl/FixedSteps-v0 hashing to h1, but that task now hashes to h9"
    ):
        verify_bundle(out, task_hash={FS: "h9", FB: "hb"}.__getitem__)
    with pytest.raises(BundleError, match="'evl/FixedSteps-v0' is not a registered task"):
        verify_bundle(out, task_hash={FB: "hb"}.__getitem__)
    with pytest.raises(BundleError, match="already exists"):
        make_bundle(submission, "mine", out)


def test_tar_bundle_is_reproducible(tmp_path, submission):
    a = make_bundle(submission, "mine", tmp_path / "a.tar.gz").read_bytes()
    assert make_bundle(submission, "mine", tmp_path / "b.tar.gz").read_bytes() == a


def test_altered_or_incomplete_bundle_is_rejected(tmp_path, submission):
    out = make_bundle(submission, "mine", tmp_path / "bundle")
    f = out / "results/evl__FixedSteps-v0/mine/val.jsonl"
    good = f.read_bytes()
    f.write_bytes(good.replace(b'"miou":0.1', b'"miou":0.9'))
    with pytest.raises(BundleError, match="does not match the manifest's .* changed after bundling"):
        verify_bundle(out)
    f.write_bytes(good)
    (out / "results/extra.jsonl").write_bytes(good)
    with pytest.raises(BundleError, match=r"unlisted: \['results/extra.jsonl'\], missing: \[\]"):
        verify_bundle(out)
    (out / "results/extra.jsonl").unlink()
    (out / "manifest.json").write_text("{")
    with pytest.raises(BundleError, match="not a bundle manifest"):
        verify_bundle(out)
    with pytest.raises(BundleError, match="a directory or a .tar.gz file"):
        verify_bundle(tmp_path / "nothing.zip")


def test_manifest_must_agree_with_the_records(tmp_path, submission):
    out = make_bundle(submission, "mine", tmp_path / "bundle")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["files"][1]["episodes"] = 5
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match="3 episodes, the manifest lists 5"):
        verify_bundle(out)
    manifest["files"][1]["episodes"], manifest["agent"] = 3, "someone"
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match=r"records have agent \['mine'\], the manifest says 'someone'"):
        verify_bundle(out)


def test_leaderboard_includes_verified_bundles_and_rejects_duplicates(tmp_path, submission):
    bundle = make_bundle(submission, "mine", tmp_path / "mine.tar.gz")
    root = tmp_path / "results"
    write_results(root, table_records())
    records, verified = load_results(root, [bundle])
    text = render_leaderboard(records, verified, n_boot=50)
    assert "## evl/FixedBudget-v0 · val" in text and "| mine |" in text
    assert "## Verified submitted bundles" in text and f"`{verified[0].digest[:16]}`" in text
    assert render_leaderboard(*load_results(root, [bundle]), n_boot=50) == text
    shutil.copytree(submission / "evl__FixedSteps-v0" / "mine", root / "evl__FixedSteps-v0" / "mine")
    with pytest.raises(RecordError, match="results of agent 'mine' on evl/FixedSteps-v0 val also come from"):
        load_results(root, [bundle])
    # An unpacked bundle inside the results directory is not read as plain results.
    shutil.rmtree(root / "evl__FixedSteps-v0" / "mine")
    make_bundle(submission, "mine", root / "submissions" / "mine")
    assert load_results(root)[0] == load_results(tmp_path / "results")[0]
    assert all(r["agent"] != "mine" for r in load_results(root)[0])
    assert cli(["leaderboard", "--results", str(root), "--bundle", str(bundle), "--n-boot", "50"]) == 0


def test_leaderboard_auc_does_not_depend_on_the_other_agents():
    from evl_bench.scoring.leaderboard import section_markdown

    def auc_cell(text: str, agent: str) -> str:
        row = next(line for line in text.splitlines() if line.startswith("| ") and f"| {agent} |" in line)
        return row.split(" | ")[7]

    alone = [rec("a", 0, n_ann=3), rec("a", 1, n_ann=4)]
    crowded = alone + [rec("heavy", 0, n_ann=60), rec("heavy", 1, n_ann=70)]
    assert auc_cell(section_markdown(alone, n_boot=50), "a") == auc_cell(
        section_markdown(crowded, n_boot=50), "a"
    )


# ---- ranks with statistical ties, collisions, versions ---------------------------------------


def test_dominance_ranks_count_the_agents_clearly_better():
    # three houses, one episode each. A - B = +0.2 everywhere: A is clearly better than B. A - C =
    # (0.1, 0.3, 0.05) > 0 everywhere: A is clearly better than C. C - B = (+0.2, -0.2, 0.0): every
    # house drawn three times (probability 1/27 each, 3.7 % > 2.5 %) puts the interval at [-0.2, 0.2].
    scores = {
        "A": {0: 0.5, 1: 0.5, 2: 0.5},
        "B": {0: 0.3, 1: 0.3, 2: 0.3},
        "C": {0: 0.4, 1: 0.2, 2: 0.45},
    }
    houses = {0: 10, 1: 11, 2: 12}
    assert stats.dominance_ranks(scores, clusters=houses) == {"A": 1, "B": 2, "C": 2}
    assert stats.rank_labels([1, 2, 2]) == ["1", "2=", "2="]
    assert stats.rank_labels([1, 1, 2]) == ["1=", "1=", "2"]
    # the same episodes in one house: no house-level interval, so no agent is clearly better
    one_house = dict.fromkeys(houses, 10)
    assert stats.dominance_ranks(scores, clusters=one_house) == {"A": 1, "B": 1, "C": 1}
    # a difference of exactly 0 is not above 0
    assert stats.dominance_ranks({"x": {0: 0.3, 1: 0.3}, "y": {0: 0.3, 1: 0.3}}, clusters={0: 1, 1: 2}) == {
        "x": 1,
        "y": 1,
    }


def test_leaderboard_ranks_show_ties_and_pair_by_house():
    from evl_bench.scoring.leaderboard import section_markdown

    def agent(name: str, mious: list[float]) -> list[dict]:
        return [rec(name, e, miou=m, acc=m, house=e // 2) for e, m in enumerate(mious)]

    records = agent("A", [0.5] * 6) + agent("B", [0.3] * 6) + agent("C", [0.4, 0.4, 0.2, 0.2, 0.45, 0.45])
    rows = [line for line in section_markdown(records, n_boot=2000).splitlines() if line.startswith("| ")]
    assert [row.split(" | ")[:2] for row in rows[2:]] == [["| 1", "A"], ["| 2=", "C"], ["| 2=", "B"]]
    assert "3 houses." in section_markdown(records, n_boot=50)


def test_collisions_are_moves_that_left_the_pose_unchanged(make_record):
    start = [0.0, 0.0, 0.0]
    poses = [[0.25, 0.0, 0.0], [0.25, 0.0, 0.0], [0.25, 0.0, 0.26], [0.25, 0.0, 0.26], [0.25, 0.0, 0.26]]
    d = make_record(actions=[0, 0, 3, 5, 1], poses=poses, start_pose=start).to_dict()
    # move (moved), move (blocked), turn, annotate (in place: not a move), strafe (blocked)
    assert tables.n_collisions(d) == 2
    assert tables.n_collisions({**d, "schema_version": 1}) is None


def test_leaderboard_of_v2_records_shows_collisions_version_and_date():
    from evl_bench.scoring.leaderboard import section_markdown

    records, _ = load_results(V2_RESULTS)
    # bounce moves forward until it collides, then turns: one collision in each of the two episodes
    assert [tables.n_collisions(r) for r in records] == [1, 1]
    row = next(line for line in section_markdown(records, n_boot=50).splitlines() if "| bounce |" in line)
    cells = row.split(" | ")
    assert cells[7] == "1.0 [1.0, 1.0]"  # #Collisions, over houses 2000 and 2001
    assert cells[-2:] == ["0.1.0 (34ad4bb2442e)", "2026-12-18 |"]


def test_records_date_gives_the_range_of_a_rows_dates():
    from evl_bench.scoring.leaderboard import records_date

    assert (
        records_date([{"created": "2026-12-18T10:00:00Z"}, {"created": "2026-12-18T11:00:00Z"}])
        == "2026-12-18"
    )
    mixed = [{"created": "2026-12-18T10:00:00Z"}, {"created": "2026-12-14T09:00:00Z"}, {}]
    assert records_date(mixed) == "2026-12-14 – 2026-12-18"
    assert records_date([{}]) == "–"
