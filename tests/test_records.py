"""The results store: atomic appends, torn and corrupt lines, schema and task-hash checks."""

from __future__ import annotations

import json
import os

import pytest

from evl_bench.runner import records as R
from evl_bench.runner.records import (
    EpisodeRecord,
    RecordError,
    append,
    find_results_files,
    finished_keys,
    iter_records,
    read_results_file,
    results_path,
)


def line_of(r: EpisodeRecord) -> bytes:
    return (json.dumps(r.to_dict(), sort_keys=True, separators=(",", ":")) + "\n").encode()


def test_append_writes_each_record_as_one_whole_line_in_one_write(tmp_path, monkeypatch, make_record):
    path = results_path(tmp_path, "evl/FixedSteps-v0", "a", "val")
    assert path == tmp_path / "evl__FixedSteps-v0" / "a" / "val.jsonl"
    writes: list[bytes] = []
    real_write = os.write
    monkeypatch.setattr(R.os, "write", lambda fd, b: (writes.append(bytes(b)), real_write(fd, b))[1])
    append(path, make_record(0))
    append(path, make_record(1))
    assert writes == [line_of(make_record(0)), line_of(make_record(1))]
    assert path.read_bytes() == line_of(make_record(0)) + line_of(make_record(1))
    assert [d["episode"] for d in iter_records(path)] == [0, 1]
    assert EpisodeRecord.from_dict(next(iter_records(path))) == make_record(0)


def test_append_rejects_an_invalid_record_and_writes_nothing(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    with pytest.raises(RecordError, match=r"metrics.miou must be a number in \[0, 1\]"):
        append(path, make_record(0, metrics={"miou": 1.5, "acc": 0.5}))
    assert not path.exists()


def test_torn_last_line_is_skipped_with_a_warning_and_cut_by_the_next_append(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    append(path, make_record(0))
    with open(path, "ab") as f:
        f.write(line_of(make_record(1))[:40])  # a run killed mid-write
    with pytest.warns(UserWarning, match=r"r.jsonl:2: ignoring a torn last line"):
        assert finished_keys(path) == {("val", 0)}
    append(path, make_record(2))  # the resumed run
    assert path.read_bytes() == line_of(make_record(0)) + line_of(make_record(2))


def test_complete_last_record_without_newline_is_kept(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    path.write_bytes(line_of(make_record(0)).rstrip(b"\n"))
    append(path, make_record(1))
    assert [d["episode"] for d in iter_records(path)] == [0, 1]


def test_corrupt_middle_line_is_rejected_with_file_and_line(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    path.write_bytes(line_of(make_record(0)) + b'{"task_id": "evl/Fix\n' + line_of(make_record(2)))
    with pytest.raises(RecordError, match=r"r\.jsonl:2: corrupt line .*fix or delete this line"):
        list(iter_records(path))
    path.write_bytes(line_of(make_record(0)) + b"\xc3\x28\n")
    with pytest.raises(RecordError, match=r"r\.jsonl:2: corrupt line \(not UTF-8\)"):
        list(iter_records(path))


def test_schema_mismatch_and_missing_fields_are_rejected(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    d = make_record(0).to_dict() | {"schema_version": 3}
    path.write_text(json.dumps(d) + "\n")
    with pytest.raises(RecordError, match=r"r\.jsonl:1: schema_version 3, this evl-bench reads 1 and 2"):
        list(iter_records(path))
    del d["curve"]
    path.write_text(json.dumps(d | {"schema_version": 1}) + "\n")
    with pytest.raises(RecordError, match=r"missing fields \['curve'\]"):
        list(iter_records(path))
    path.write_text(json.dumps(make_record(0).to_dict() | {"n_steps": -1}) + "\n")
    with pytest.raises(RecordError, match="n_steps must be a non-negative integer"):
        list(iter_records(path))


def test_task_hash_mismatch_is_rejected_on_resume_and_within_a_file(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    append(path, make_record(0))
    assert finished_keys(path, task_hash="h1") == {("val", 0)}
    with pytest.raises(RecordError, match="task hash h1, but the task now hashes to h2"):
        finished_keys(path, task_hash="h2")
    append(path, make_record(1, task_hash="h2"))
    with pytest.raises(
        RecordError, match=r"r\.jsonl:2: task_hash is 'h2' but the file's first record has 'h1'"
    ):
        read_results_file(path)


def test_read_results_file_rejects_a_repeated_episode(tmp_path, make_record):
    path = tmp_path / "r.jsonl"
    for e in (0, 1, 0):
        append(path, make_record(e))
    with pytest.raises(RecordError, match=r"r\.jsonl:3: episode 0 already recorded on line 1"):
        read_results_file(path)


def test_find_results_files_is_sorted_and_rejects_a_missing_root(tmp_path, make_record):
    for task, agent in (("evl/FixedSteps-v0", "b"), ("evl/FixedBudget-v0", "a"), ("evl/FixedSteps-v0", "a")):
        append(results_path(tmp_path, task, agent, "val"), make_record(0, task_id=task, agent=agent))
    rel = [p.relative_to(tmp_path).as_posix() for p in find_results_files(tmp_path)]
    assert rel == [
        "evl__FixedBudget-v0/a/val.jsonl",
        "evl__FixedSteps-v0/a/val.jsonl",
        "evl__FixedSteps-v0/b/val.jsonl",
    ]
    with pytest.raises(RecordError, match="no such results directory"):
        find_results_files(tmp_path / "nope")


def test_find_results_files_skips_the_archive_and_the_ledgers(tmp_path, make_record):
    append(results_path(tmp_path, "evl/FixedSteps-v0", "a", "val"), make_record(0))
    archived = results_path(tmp_path / "archive" / "two-threads", "evl/FixedSteps-v0", "a", "val")
    append(archived, make_record(0))
    append(tmp_path / "challenges" / "round-1" / "submissions.jsonl", make_record(0))
    assert [p.relative_to(tmp_path).as_posix() for p in find_results_files(tmp_path)] == [
        "evl__FixedSteps-v0/a/val.jsonl"
    ]
    # the archive is a results directory of its own
    assert find_results_files(tmp_path / "archive" / "two-threads") == [archived]
