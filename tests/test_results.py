"""Results as data: ``evl_bench.results.load`` (one row per episode), score matrices, ``evl-bench export``."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from evl_bench.cli import main
from evl_bench.results import COLUMNS, load, rliable_scores, score_matrix
from evl_bench.runner.records import RecordError, append, results_path
from evl_bench.scoring.bundle import make_bundle

V2 = Path(__file__).parent / "data" / "results-v2"  # committed v2 records of the tiny task (bounce, val 0-1)
V2_FILE = V2 / "evl__TinyFixedSteps-v0" / "bounce" / "val.jsonl"


def write(root: Path, records) -> None:
    for r in records:
        append(results_path(root, r.task_id, r.agent, r.split), r)


def made_up(make_record) -> list:
    """a: episodes 0-2 (v2, house 100 + e // 2); b: 0 and 1 (v1) and a benchmark error in 2."""
    recs = [make_record(e, agent="a", house_seed=100 + e // 2, created=f"2026-12-1{e}T00:00:00+00:00")
            for e in range(3)]  # fmt: skip
    recs += [make_record(e, agent="b", schema_version=1, metrics={"miou": 0.2 + e / 10, "acc": 0.5,
             "miou_top10": 0.3}, curve=[{"step": 0, "n_ann": 0, "n_coll": 0, "miou": 0.1, "acc": 0.2},
             {"step": 10, "n_ann": 3, "n_coll": 0, "miou": 0.2 + e / 10, "acc": 0.5}]) for e in range(2)]  # fmt: skip
    recs.append(make_record(2, agent="b", status="error", error="boom", metrics={}, curve=[], n_annotations=0,
                            n_steps=0, actions=[], poses=[], annotated_steps=[]))  # fmt: skip
    return recs


def test_load_the_committed_v2_records_one_row_per_episode():
    df = load(V2)
    assert tuple(df.columns) == COLUMNS and len(df) == 2
    first = json.loads(V2_FILE.read_text().splitlines()[0])
    row = df.iloc[0]
    assert (row["agent"], row["task_id"], row["split"], row["episode"]) == (
        "bounce",
        first["task_id"],
        "val",
        0,
    )
    assert (row["house_seed"], row["start_index"], row["status"]) == (2000, 0, "ok")
    assert row["miou"] == first["metrics"]["miou"] and row["n_steps"] == first["n_steps"] == 12
    assert (row["n_collisions"], row["schema_version"], row["agent_version"]) == (1, 2, "0.1.0")
    assert row["agent_sha256"] == first["agent_identity"]["sha256"] and row["auc_n"] == 20
    assert row["isolation"] == "sandbox" and row["privileged"] == ""
    assert load(V2_FILE).equals(df)  # one results file reads as its folder does


def test_load_made_up_records_missing_values_and_a_bundle(tmp_path, make_record):
    write(tmp_path / "results", made_up(make_record))
    df = load(tmp_path / "results")
    assert list(zip(df["agent"], df["episode"], df["status"], strict=True)) == [
        ("a", 0, "ok"), ("a", 1, "ok"), ("a", 2, "ok"), ("b", 0, "ok"), ("b", 1, "ok"), ("b", 2, "error")
    ]  # fmt: skip
    b = df[df["agent"] == "b"].set_index("episode")
    assert np.isnan(b.loc[2, "miou"]) and np.isnan(b.loc[2, "auc"])  # a benchmark error has no scores
    assert b["n_collisions"].isna().all() and pd.isna(b.loc[0, "agent_version"])  # v1: no path, no identity
    a = df[df["agent"] == "a"]
    # make_record's path: three Annotates, then seven MoveForwards that all leave the pose at the start
    assert a["n_collisions"].tolist() == [7, 7, 7] and a["house_seed"].tolist() == [100, 100, 101]
    assert a["created"].tolist()[-1] == "2026-12-12T00:00:00+00:00"
    bundle = make_bundle(tmp_path / "results", "a", tmp_path / "a.tar.gz")
    assert load(bundle).equals(a.reset_index(drop=True))
    with pytest.raises(RecordError, match="no such results folder"):
        load(tmp_path / "nope")


def test_score_matrix_is_episodes_by_agents_and_rliable_keeps_shared_episodes(tmp_path, make_record):
    write(tmp_path / "results", made_up(make_record))
    m = score_matrix(load(tmp_path / "results"))
    assert list(m.columns) == ["a", "b"] and list(m.index) == [0, 1, 2]
    assert m["a"].tolist() == [0.5, 0.5, 0.5]
    assert m["b"].tolist()[:2] == pytest.approx([0.2, 0.3]) and np.isnan(m.loc[2, "b"])  # the error
    scores = rliable_scores(m)
    assert set(scores) == {"a", "b"} and scores["b"].shape == (2, 1)  # episode 2 dropped: b has none
    assert score_matrix(load(tmp_path / "results"), "n_steps").loc[0, "a"] == 10
    both = pd.concat([load(tmp_path / "results"), load(V2)])
    with pytest.raises(ValueError, match="one task version and split; this frame holds"):
        score_matrix(both)
    with pytest.raises(ValueError, match="no column 'mIoU'"):
        score_matrix(load(V2), "mIoU")


def test_export_writes_csv_that_reads_back(tmp_path, capsys):
    out = tmp_path / "episodes.csv"
    assert main(["export", "--results", str(V2), "--format", "csv", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().err
    back = pd.read_csv(
        out, float_precision="round_trip"
    )  # pandas < 3 parses floats to within 1 ulp by default
    assert list(back.columns) == list(COLUMNS) and back["miou"].tolist() == load(V2)["miou"].tolist()
    assert main(["export", "--results", str(V2)]) == 0  # standard output
    assert pd.read_csv(io.StringIO(capsys.readouterr().out), float_precision="round_trip").equals(back)
    assert main(["export", "--results", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "no such results folder" in err


# ---- isolation in the users' words ----------------------------------------------------------------


def test_isolation_is_shown_in_one_vocabulary_mapped_from_the_stored_mode():
    from evl_bench.scoring.tables import isolation_words

    sandboxed, plain, old = {"isolation": {"mode": "bwrap"}}, {"isolation": {"mode": "process"}}, {}
    assert isolation_words([sandboxed]) == "sandbox" and isolation_words([plain, old]) == "no sandbox"
    # a row whose records ran both ways (episodes re-run in the sandbox) counts each
    assert isolation_words([old] * 71 + [sandboxed]) == "no sandbox (71), sandbox (1)"
    assert isolation_words([{"isolation": {"mode": "vm"}}]) == "vm"  # a mode this version does not know


def test_the_committed_leaderboard_and_frame_use_the_same_words():
    board = (Path(__file__).parents[1] / "results" / "LEADERBOARD.md").read_text()
    assert "bwrap" not in board and "| process |" not in board
    assert (
        "| no sandbox (71), sandbox (1) |" in board and "| sandbox |" in board and "| no sandbox |" in board
    )


# ---- trajectory maps: the zoom and the numbers' places --------------------------------------------


def test_the_map_zooms_to_the_episode_within_the_house():
    from evl_bench.results.trajectory import zoom_box

    house = (-0.3, -0.3, 15.3, 10.3)
    # a path in the upper right corner: its box with the margin, not the house
    assert zoom_box([(12.0, 8.0), (13.5, 9.0)], house, margin=1.0, min_span=3.0) == (11.0, 7.0, 14.5, 10.0)
    # a point: grown to the minimum span about it; near the edge: shifted inside the house
    assert zoom_box([(5.0, 5.0)], house, margin=0.5, min_span=3.0) == (3.5, 3.5, 6.5, 6.5)
    assert zoom_box([(15.0, 0.0)], house, margin=0.5, min_span=3.0) == pytest.approx((12.3, -0.3, 15.3, 2.7))
    # a path over the whole house: the house, never more
    assert zoom_box([(0.0, 0.0), (15.0, 10.0)], house, margin=1.0, min_span=3.0) == pytest.approx(house)


def test_annotation_numbers_neither_overlap_nor_leave_the_map():
    from evl_bench.results.trajectory import _overlaps, place_labels

    offsets = ((5.0, 5.0), (-5.0, 5.0), (5.0, -5.0), (-5.0, -5.0), (12.0, 0.0), (-12.0, 0.0))
    size = (6.0, 6.0)
    # two markers on one spot: the second number takes the next free place
    assert place_labels([(50.0, 50.0), (50.0, 50.0)], [size, size], (0, 0, 100, 100), offsets) == [
        (5.0, 5.0), (-5.0, 5.0)
    ]  # fmt: skip
    # at the top right corner: the numbers go down and left, inside the map
    assert place_labels([(98.0, 98.0)], [size], (0, 0, 100, 100), offsets) == [(-5.0, -5.0)]
    # a marker to keep clear is never covered
    assert place_labels([(50.0, 50.0)], [size], (0, 0, 100, 100), offsets, [(52.0, 52.0, 60.0, 60.0)]) == [
        (-5.0, 5.0)
    ]  # fmt: skip
    # crowded: every number still inside, and none on another where there is room
    anchors = [(50.0 + i, 50.0) for i in range(6)]
    placed = place_labels(anchors, [size] * 6, (0, 0, 100, 100), offsets)
    boxes = [
        (a + dx - 3, b + dy - 3, a + dx + 3, b + dy + 3)
        for (a, b), (dx, dy) in zip(anchors, placed, strict=True)
    ]
    assert all(0 <= x0 and 0 <= y0 and x1 <= 100 and y1 <= 100 for x0, y0, x1, y1 in boxes)
    assert sum(_overlaps(p, q) for i, p in enumerate(boxes) for q in boxes[i + 1 :]) <= 1
    # no room at all: moved inside the bounds all the same
    ((dx, dy),) = place_labels([(1.0, 1.0)], [(10.0, 10.0)], (0, 0, 8, 8), ((0.0, 0.0),))
    assert (1 + dx - 5, 1 + dy - 5) == (0.0, 0.0)
