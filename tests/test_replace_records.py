"""scripts/replace_records.py: re-runs replace committed records line for line; the old ones go to the archive."""

from __future__ import annotations

import json

import pytest

from evl_bench.runner.records import append, find_results_files, read_results_file, results_path

FS = "evl/FixedSteps-v0"


@pytest.fixture(scope="module")
def rep(load_script):
    return load_script("scripts/replace_records.py")


def _committed(tmp_path, make_record):
    results = tmp_path / "results"
    path = results_path(results, FS, "a", "val")
    for ep in range(3):
        append(path, make_record(ep, metrics={"miou": 0.1 * (ep + 1), "acc": 0.5, "miou_top10": 0.2}))
    return results, path


def _rerun(tmp_path, make_record, episode: int, threads: str = "1", **fields):
    reruns = tmp_path / "reruns"
    rec = make_record(episode, metrics={"miou": 0.9, "acc": 0.5, "miou_top10": 0.2}, **fields)
    rec.versions["torch_threads"] = threads
    append(results_path(reruns, FS, "a", "val"), rec)
    return reruns


def test_a_rerun_replaces_its_line_and_archives_the_old_one(tmp_path, make_record, rep):
    results, path = _committed(tmp_path, make_record)
    before = path.read_text().splitlines()
    reruns = _rerun(tmp_path, make_record, 1)
    assert rep.main([str(reruns), "--results", str(results), "--reason", "two-threads"]) == 0
    after = path.read_text().splitlines()
    assert after[0] == before[0] and after[2] == before[2]  # other lines keep their bytes and place
    assert json.loads(after[1])["metrics"]["miou"] == 0.9
    archived = results / "archive" / "two-threads" / path.relative_to(results)
    assert archived.read_text().splitlines() == [before[1]]
    assert [r["episode"] for r in read_results_file(path)] == [0, 1, 2]
    assert find_results_files(results) == [path]  # the leaderboard never reads the archive


def test_check_writes_nothing(tmp_path, make_record, rep):
    results, path = _committed(tmp_path, make_record)
    before = path.read_bytes()
    reruns = _rerun(tmp_path, make_record, 0)
    assert rep.main([str(reruns), "--results", str(results), "--reason", "x", "--check"]) == 0
    assert path.read_bytes() == before and not (results / "archive").exists()


@pytest.mark.parametrize(
    ("episode", "threads", "fields", "message"),
    [
        (1, "2", {}, "torch_threads=2"),
        (7, "1", {}, "episode 7 is not in the committed file"),
        (1, "1", {"task_hash": "h2"}, "task_hash"),
        (1, "1", {"status": "error", "error": "boom"}, "status 'error'"),
    ],
)
def test_a_bad_rerun_stops_before_any_write(
    tmp_path, make_record, rep, capsys, episode, threads, fields, message
):
    results, path = _committed(tmp_path, make_record)
    before = path.read_bytes()
    reruns = _rerun(tmp_path, make_record, episode, threads, **fields)
    assert rep.main([str(reruns), "--results", str(results), "--reason", "x"]) == 2
    assert message in capsys.readouterr().err
    assert path.read_bytes() == before and not (results / "archive").exists()
