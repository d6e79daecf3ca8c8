"""Trajectory maps: the path of a schema-2 record, its reference views, and the PNG of
``evl-bench trajectory`` (tiny task, 32x32 thumbnails)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from evl_bench.cli import main
from evl_bench.runner.records import RecordError, append, results_path
from evl_bench.world.geometry import Pose2D

V2_FILE = Path(__file__).parent / "data" / "results-v2" / "evl__TinyFixedSteps-v0" / "bounce" / "val.jsonl"
TINY = "evl/TinyFixedSteps-v0"


def test_the_path_of_a_v2_record_its_views_and_collisions(make_record):
    from evl_bench.results.trajectory import trajectory_of

    poses = [[0.25, 0.0, 0.0], [0.25, 0.0, 0.0], [0.25, 0.0, 0.26], [0.25, 0.0, 0.26], [0.25, 0.0, 0.26]]
    d = make_record(actions=[0, 0, 3, 5, 6], poses=poses, start_pose=[0.0, 0.0, 0.0], n_steps=5,
                    annotated_steps=[4], collected_steps=[5], n_annotations=1, n_collects=1).to_dict()  # fmt: skip
    t = trajectory_of(d)
    assert t.collisions == [2] and t.annotated == [4] and t.collected == [5]  # Annotate / Collect stay put
    assert t.pose_at(0) == Pose2D(0.0, 0.0, 0.0) and t.pose_at(4) == Pose2D(0.25, 0.0, 0.26)


def test_a_v1_record_holds_no_path(tmp_path, make_record, capsys):
    from evl_bench.results.trajectory import NoPath, trajectory_of

    v1 = make_record(0, schema_version=1)
    with pytest.raises(NoPath, match="records of schema 1 hold no path"):
        trajectory_of(v1.to_dict())
    append(results_path(tmp_path, v1.task_id, v1.agent, v1.split), v1)
    base = [
        "trajectory",
        "--results",
        str(tmp_path),
        "--task",
        v1.task_id,
        "--split",
        "val",
        "--out",
        "x.png",
    ]
    assert main([*base, "--agent", "a", "--episode", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "schema 1 hold no path" in err
    assert main([*base, "--agent", "b", "--episode", "0"]) == 2
    assert "no record of agent 'b'" in (err := capsys.readouterr().err) and "a evl/FixedSteps-v0 val" in err


def test_thumbnails_are_evenly_spaced_keeping_the_first_and_last():
    from evl_bench.results.trajectory import thumb_steps

    assert thumb_steps([3, 5, 9]) == [3, 5, 9]
    picked = thumb_steps(list(range(1, 101)), 5)
    assert picked == [1, 26, 51, 75, 100]


@pytest.mark.render
def test_trajectory_map_of_the_committed_v2_records(tmp_path, capsys):
    from evl_bench.env.tasks import get_task
    from evl_bench.results.trajectory import reference_poses
    from evl_bench.world.house import generate_house
    from evl_bench.world.navigation import NavGrid

    record = json.loads(V2_FILE.read_text().splitlines()[0])
    nav = NavGrid.from_house(generate_house(record["house_seed"], size=get_task(TINY).house_size))
    refs = reference_poses(record, nav)  # raises unless the task gives the record's start
    assert len(refs) == get_task(TINY).n_reference
    with pytest.raises(RecordError, match="not this episode"):
        reference_poses({**record, "start_pose": [0.0, 0.0, 0.0]}, nav)
    out = tmp_path / "map.png"
    args = ["trajectory", "--results", str(V2_FILE.parents[2]), "--agent", "bounce", "--task", TINY]
    assert main([*args, "--split", "val", "--episode", "0", "--out", str(out), "--thumb", "32"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG") and len(data) > 20_000
