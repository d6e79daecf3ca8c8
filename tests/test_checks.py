"""The cheap checks (no replay) and how the leaderboard applies them: every input, incomplete splits
unranked, forgeries rejected naming the file, the line and the check."""

from __future__ import annotations

import json

import pytest

from evl_bench.actions import ANNOTATE, COLLECT, MOVE_FORWARD, ROTATE_LEFT
from evl_bench.env.tasks import get_task, registry_task_hash
from evl_bench.runner.records import RecordError, append, read_results_file, results_path
from evl_bench.scoring import checks
from evl_bench.scoring.bundle import make_bundle
from evl_bench.scoring.leaderboard import load_results, write_leaderboard
from evl_bench.scoring.verified import record_hash, verified_path, verified_rows

TINY = "evl/TinyFixedSteps-v0"  # max_steps 12, val: 2 houses x 1 start


def problems(d: dict, task=None) -> list[str]:
    return [str(p) for p in checks.record_problems(d, task)]


def tiny_record(make_record, episode: int = 0, **fields) -> dict:
    """A consistent v1 record of the tiny task at its current hash (12 steps, one annotation, one collect)."""
    task = get_task(TINY)
    house, start = task.episode_address("val", episode)
    curve = [{"step": 0, "n_ann": 0, "n_coll": 0, "miou": 0.1, "acc": 0.4},
             {"step": 5, "n_ann": 1, "n_coll": 0, "miou": 0.2, "acc": 0.5},
             {"step": 12, "n_ann": 1, "n_coll": 1, "miou": 0.25, "acc": 0.55}]  # fmt: skip
    base = dict(schema_version=1, task_id=TINY, task_hash=registry_task_hash(TINY), protocol="fixed_steps", house_seed=house,
                start_index=start, metrics={"miou": 0.25, "acc": 0.55, "miou_top10": 0.3}, n_annotations=1,
                n_collects=1, n_steps=12, curve=curve)  # fmt: skip
    return make_record(episode, **{**base, **fields}).to_dict()


def v2(d: dict) -> dict:
    """``d`` as a schema-2 record whose trajectory fits its curve (annotate at 5, collect at 9)."""
    actions = [MOVE_FORWARD] * 12
    actions[4], actions[8] = ANNOTATE, COLLECT
    return {**d, "schema_version": 2, "actions": actions, "poses": [[0.0, 0.0, 0.0]] * 12,
            "start_pose": [0.0, 0.0, 0.0], "annotated_steps": [5], "collected_steps": [9],
            "agent_identity": {"name": "a", "version": "1", "sha256": "sha256:00", "source": "file"}}  # fmt: skip


def test_a_consistent_record_passes_every_check(make_record):
    d = tiny_record(make_record)
    assert problems(d, get_task(TINY)) == [] and problems(v2(d), get_task(TINY)) == []
    assert problems(make_record(0).to_dict()) == []  # the shared fixture is consistent too


def test_an_edited_metric_no_longer_equals_the_curves_last_point(make_record):
    d = tiny_record(make_record)
    d["metrics"]["miou"] = 0.9
    assert problems(d) == ["metrics: metrics.miou 0.9 differs from the last curve point's 0.25"]
    d = tiny_record(make_record)
    d["curve"][-1]["acc"] = 0.99
    assert "metrics: metrics.acc 0.55 differs from the last curve point's 0.99" in problems(d)


def test_exact_types_no_bool_for_an_int_no_float_for_a_count(make_record):
    d = tiny_record(make_record)
    assert problems({**d, "episode": True}) == ["types: episode must be a non-negative int, got True"]
    assert problems({**d, "n_collects": 1.0}) == ["types: n_collects must be a non-negative int, got 1.0"]
    assert problems({**d, "house_seed": False})[0].startswith("types: house_seed")
    bad_curve = [dict(p) for p in d["curve"]]
    bad_curve[1]["n_ann"] = True
    assert problems({**d, "curve": bad_curve})[0].startswith("curve: point 1 has bad n_ann")
    assert problems({**d, "metrics": {"miou": True, "acc": 0.55}})[0].startswith("range: metrics.miou")
    assert problems({**d, "privileged": ["x-ray"]})[0].startswith("range: privileged names ['x-ray']")


def test_curve_order_range_and_last_point(make_record):
    d = tiny_record(make_record)
    c = [dict(p) for p in d["curve"]]
    c[1]["step"], c[1]["n_ann"] = 13, 1
    assert "curve: a curve point lies beyond n_steps 12" in problems({**d, "curve": c})
    assert "curve: curve step decreases: [0, 13, 12]" in problems({**d, "curve": c})
    assert (
        problems({**d, "n_annotations": 2})[0]
        == "curve: the last curve point has n_ann 1, the record n_annotations 2"
    )
    assert problems({**d, "curve": []}) == [
        "curve: a scored record needs a curve with at least its last point"
    ]
    assert problems({**d, "status": "error", "curve": [], "metrics": {}}) == []  # excluded anyway
    assert problems({**d, "n_steps": 1, "curve": [{**c[0], "step": 1, "n_ann": 1, "n_coll": 1}],
                     "metrics": {"miou": 0.1, "acc": 0.4}}) == [
        "counts: n_annotations + n_collects (1 + 1) exceed n_steps 1"]  # fmt: skip


def test_protocol_limits_and_addresses_need_the_task_version(make_record):
    task = get_task(TINY)
    d = tiny_record(make_record)
    last = {**d["curve"][-1], "step": 13}
    longer = {**d, "n_steps": 13, "curve": [*d["curve"][:-1], last]}
    assert "limits: n_steps 13 exceeds the task's max_steps 12" in problems(longer, task)
    shorter = {**d, "n_steps": 11, "curve": [*d["curve"][:-1], {**last, "step": 11}]}
    assert problems(shorter, task) == ["limits: an ok fixed-steps episode ends at step 12, this one at 11"]
    assert problems({**shorter, "status": "agent_error"}, task) == []  # an agent failure ends early
    assert problems(shorter) == []  # task version unknown: not checked
    assert problems({**d, "episode": 2}, task) == [
        "address: episode 2 lies outside split val (episodes 0..1)"
    ]
    other = task.episode_address("val", 1)
    assert problems({**d, "house_seed": other[0]}, task)[0].startswith("address: (house_seed, start_index)")
    budget = get_task("evl/TinyFixedBudget-v0")
    assert "limits: n_annotations 4 exceeds the task's budget 3" in problems(
        {**d, "protocol": "fixed_budget", "n_annotations": 4, "n_collects": 0,
         "curve": [{**d["curve"][-1], "n_ann": 4, "n_coll": 0}]}, budget)  # fmt: skip


def test_v2_trajectory_must_give_the_counts_and_the_curve(make_record):
    d = v2(tiny_record(make_record))
    assert problems({**d, "actions": d["actions"][:-1]}) == ["trajectory: 11 actions for n_steps 12"]
    assert problems({**d, "actions": [*d["actions"][:-1], 7]})[0].startswith("trajectory: actions must be")
    assert problems({**d, "actions": [*d["actions"][:-1], True]})[0].startswith("trajectory: actions must be")
    moved = list(d["actions"])
    moved[4], moved[5] = ROTATE_LEFT, ANNOTATE  # the annotation moved to step 6: steps and curve disagree
    found = problems({**d, "actions": moved})
    assert any("annotated_steps [5] are not the steps whose action is 5 ([6])" in p for p in found)
    found = problems({**d, "annotated_steps": [6], "actions": moved})
    assert found == ["trajectory: curve point at step 5 has n_ann 1, annotated_steps give 0"]
    assert problems({**d, "poses": d["poses"][:3]}) == [
        "trajectory: poses must be n_steps (12) [x, y, yaw] triples"
    ]
    assert problems({**d, "tag": "hmac-sha256:00"}) == [
        "identity: a public-split record carries no round and no tag"
    ]
    ch = {**d, "split": "challenge:r1", "round": {"id": "r1", "commitment": "sha256:00"}}
    assert problems(ch) == ["tag: a challenge record needs a tag 'hmac-sha256:<hex>', got None"]


def test_completeness_counts_scored_episodes_of_the_split(make_record):
    recs = [tiny_record(make_record, 0), {**tiny_record(make_record, 1), "status": "error"}]
    c = checks.completeness(recs, 2)
    assert not c.complete and c.label() == "incomplete (1 of 2 episodes)"
    assert checks.completeness(recs[:1], 1).complete and checks.completeness(recs[:1], None).complete
    assert checks.episode_count(TINY, registry_task_hash(TINY), "val") == 2
    assert checks.episode_count(TINY, "sha256:stale", "val") is None


def write(root, records) -> None:
    for r in records:
        append(results_path(root, r["task_id"], r["agent"], r["split"]), r)


def test_leaderboard_rejects_a_broken_record_naming_file_line_and_check(tmp_path, make_record):
    good = [tiny_record(make_record, e, agent="a") for e in range(2)]
    bad = tiny_record(make_record, 1, agent="b")
    bad["metrics"]["miou"] = 0.9
    write(tmp_path, good + [tiny_record(make_record, 0, agent="b"), bad])
    with pytest.raises(RecordError, match=r"b/val\.jsonl:2: check metrics: metrics\.miou 0\.9 differs"):
        load_results(tmp_path)


def test_an_edited_metric_in_a_bundle_with_a_recomputed_manifest_is_rejected(tmp_path, make_record):
    write(tmp_path / "mine", [tiny_record(make_record, e, agent="mine") for e in range(2)])
    out = make_bundle(tmp_path / "mine", "mine", tmp_path / "bundle")
    f = out / "results/evl__TinyFixedSteps-v0/mine/val.jsonl"
    lines = f.read_text().splitlines()
    d = json.loads(lines[0])
    d["metrics"]["miou"] = 0.99  # the forger also fixes the manifest's sha256
    f.write_text("\n".join([json.dumps(d, sort_keys=True, separators=(",", ":")), *lines[1:]]) + "\n")
    manifest = json.loads((out / "manifest.json").read_text())
    import hashlib

    manifest["files"][0]["sha256"] = hashlib.sha256(f.read_bytes()).hexdigest()
    (out / "manifest.json").write_text(json.dumps(manifest))
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordError, match=r"mine/val\.jsonl:1: check metrics"):
        load_results(tmp_path / "empty", [out])


def test_a_relabelled_copy_of_another_agents_records_is_rejected(tmp_path, make_record, monkeypatch):
    sf = [tiny_record(make_record, e, agent="space-filler", privileged=["floor_plan"]) for e in range(2)]
    write(tmp_path / "results", sf)
    write(tmp_path / "mine", [{**d, "agent": "mine", "privileged": []} for d in sf])
    bundle = make_bundle(tmp_path / "mine", "mine", tmp_path / "b.tar.gz")
    assert load_results(tmp_path / "results", [bundle])  # 12 steps: too short to tell a copy
    monkeypatch.setattr(checks, "RELABEL_MIN_STEPS", 12)  # as long as a real task's episodes
    with pytest.raises(
        RecordError, match=r"check relabel: mine .* has exactly the outcome of space-filler's record"
    ):
        load_results(tmp_path / "results", [bundle])
    assert checks.relabel_problems([*sf, {**sf[1], "agent": "other", "privileged": []}]) != []
    two = [{**sf[0], "agent": "other", "privileged": []}, {**sf[1], "agent": "other", "privileged": [],
           "curve": [*sf[1]["curve"][:-1], {**sf[1]["curve"][-1], "acc": 0.56}], "metrics": {**sf[1]["metrics"], "acc": 0.56}}]  # fmt: skip
    assert checks.relabel_problems([*sf, *two]) == []  # one episode in common is a coincidence


def test_an_incomplete_split_is_listed_apart_and_not_ranked(tmp_path, make_record):
    write(tmp_path, [tiny_record(make_record, e, agent="full") for e in range(2)])
    write(tmp_path, [tiny_record(make_record, 0, agent="dropped")])  # episode 1 dropped
    out = tmp_path / "L.md"
    write_leaderboard(tmp_path, out, n_boot=20)
    text = out.read_text()
    ranked, incomplete = text.split("#### Incomplete (not ranked: episodes of the split are missing)")
    assert "| 1 | full |" in ranked and "dropped" not in ranked
    assert "| incomplete (1 of 2 episodes) | dropped |" in incomplete
    assert "No official results yet" in text
    assert text.index("## Official results") < text.index("## Self-reported results (public splits)")


def test_verified_mark_needs_every_current_record_hash(tmp_path, make_record):
    recs = [v2(tiny_record(make_record, e, agent="a")) for e in range(2)]  # only v2 records replay
    write(tmp_path, recs)
    path = results_path(tmp_path, TINY, "a", "val")
    stored = read_results_file(path)
    assert verified_rows(tmp_path, stored) == frozenset()
    body = {"format": 1, "evl_bench": "x", "records": {str(d["episode"]): record_hash(d) for d in stored}}
    verified_path(path).write_text(json.dumps(body))
    assert verified_rows(tmp_path, stored) == {(TINY, "val", "a")}
    out = tmp_path / "L.md"
    write_leaderboard(tmp_path, out, n_boot=20)
    assert "| 1 | a (verified by replay) |" in out.read_text()
    body["records"]["1"] = "sha256:other"  # a record changed after the replay
    verified_path(path).write_text(json.dumps(body))
    assert verified_rows(tmp_path, stored) == frozenset()


def test_the_same_agent_code_with_another_privileged_set_is_rejected(make_record):
    a = v2(tiny_record(make_record, 0, agent="space-filler", privileged=["floor_plan"]))
    b = {**v2(tiny_record(make_record, 1, agent="mine")), "agent_identity": a["agent_identity"]}
    (msg,) = checks.relabel_problems([a, b])
    assert "mine evl/TinyFixedSteps-v0 val episode 1 declares privileged []" in msg and "space-filler" in msg
    assert checks.relabel_problems([a, {**b, "privileged": ["floor_plan"]}]) == []


def test_verify_checks_a_bundle_and_counts_v1_records(tmp_path, capsys, make_record):
    import argparse

    from evl_bench.scoring.commands import register

    def cli(argv: list[str]) -> int:
        parser = argparse.ArgumentParser(prog="evl-bench")
        register(parser.add_subparsers(dest="command", required=True))
        args = parser.parse_args(argv)
        return args.func(args)

    write(tmp_path / "mine", [tiny_record(make_record, e, agent="mine") for e in range(2)])
    bundle = make_bundle(tmp_path / "mine", "mine", tmp_path / "b.tar.gz")
    assert cli(["verify", str(bundle)]) == 0
    assert "val.jsonl: replayed 0, exact 0, not replayable 2 (v1)" in capsys.readouterr().out
    bad = tiny_record(make_record, 0, agent="bad")
    bad["n_collects"] = 0
    write(tmp_path / "bad", [bad])
    assert cli(["verify", str(tmp_path / "bad")]) == 1
    assert (
        "check curve: the last curve point has n_coll 1, the record n_collects 0" in capsys.readouterr().out
    )
    assert cli(["verify", str(tmp_path / "nope")]) == 2
    assert "no such results folder, file or bundle" in capsys.readouterr().err
    assert cli(["verify", str(tmp_path / "mine"), "--limit", "0"]) == 2
    assert "--limit and --workers must be at least 1" in capsys.readouterr().err
