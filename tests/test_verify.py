"""``evl-bench verify`` and the official rows: fresh v2 records of the tiny task (32x32) replay exactly;
a changed action, an edited metric and a forged tag are each caught; v1 records are not replayable."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest

from evl_bench.actions import ROTATE_LEFT, ROTATE_RIGHT, is_movement
from evl_bench.runner.records import RecordError, append, iter_records, results_path
from evl_bench.runner.replay import compare, replay
from evl_bench.runner.run import RunConfig, run
from evl_bench.scoring.commands import register
from evl_bench.scoring.leaderboard import load_results, render_leaderboard

pytestmark = pytest.mark.render

TINY = "evl/TinyFixedSteps-v0"
AGENT = str(Path(__file__).parent / "plugins" / "random_agent.py") + ":SamplingAgent"


def cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="evl-bench")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def rewrite(path: Path, edit) -> None:
    """Rewrite the first record of a results file through ``edit(record) -> record``."""
    recs = list(iter_records(path))
    path.unlink()
    for i, d in enumerate(recs):
        append(path, edit(d) if i == 0 else d)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> Path:
    """A results folder with one fresh v2 record of the tiny task, made by the runner (sandboxed agent)."""
    root = tmp_path_factory.mktemp("fresh")
    summary = run(
        RunConfig(agent=AGENT, task_id=TINY, split="val", episodes="1", results_dir=root, progress=False)
    )
    assert summary.n_ok == 1
    return root


def copy(fresh: Path, tmp_path: Path) -> tuple[Path, Path]:
    root = tmp_path / "results"
    shutil.copytree(fresh, root)
    return root, results_path(root, TINY, "sampler", "val")


def test_a_fresh_v2_record_replays_exactly(fresh, tmp_path, capsys):
    root, path = copy(fresh, tmp_path)
    (d,) = iter_records(path)
    assert d["schema_version"] == 2 and len(d["actions"]) == d["n_steps"] == 12
    assert compare(d, replay(d)) == []
    assert cli(["verify", str(root), "--write"]) == 0
    out = capsys.readouterr().out
    assert f"{path}: replayed 1, exact 1, not replayable 0 (v1)" in out and "wrote " in out
    records, _ = load_results(root)
    from evl_bench.scoring.verified import verified_rows

    assert verified_rows(root, records) == {(TINY, "val", "sampler")}
    assert "| sampler (verified by replay) |" in render_leaderboard(
        records, verified=verified_rows(root, records)
    )


def test_a_changed_action_is_caught_by_replay(fresh, tmp_path, capsys):
    root, path = copy(fresh, tmp_path)

    def change(d: dict) -> dict:
        i = next(i for i, a in enumerate(d["actions"]) if is_movement(a))
        d["actions"][i] = ROTATE_RIGHT if d["actions"][i] == ROTATE_LEFT else ROTATE_LEFT
        return d

    rewrite(path, change)
    assert cli(["verify", str(root)]) == 1
    out = capsys.readouterr().out
    assert "replayed 1, exact 0" in out and "episode 1: poses[" in out


def test_an_edited_metric_is_caught_by_the_cheap_checks(fresh, tmp_path, capsys):
    root, path = copy(fresh, tmp_path)
    rewrite(path, lambda d: {**d, "metrics": {**d["metrics"], "miou": 0.99}})
    assert cli(["verify", str(root)]) == 1
    assert "check metrics: metrics.miou 0.99 differs" in capsys.readouterr().out


def test_v1_records_are_not_replayable_and_not_an_error(tmp_path, capsys, make_record):
    from evl_bench.env.tasks import registry_task_hash

    curve = [{"step": 0, "n_ann": 0, "n_coll": 0, "miou": 0.1, "acc": 0.2},
             {"step": 12, "n_ann": 3, "n_coll": 0, "miou": 0.5, "acc": 0.75}]  # fmt: skip
    v1 = make_record(
        0, schema_version=1, task_id=TINY, task_hash=registry_task_hash(TINY), n_steps=12, curve=curve
    )
    append(results_path(tmp_path, TINY, "a", "val"), v1)
    assert cli(["verify", str(tmp_path)]) == 0
    assert "replayed 0, exact 0, not replayable 1 (v1)" in capsys.readouterr().out


def test_challenge_records_tags_replay_and_official_rows(tmp_path, monkeypatch, capsys):
    from evl_bench.challenge.rounds import new_round, reveal_round
    from evl_bench.challenge.tags import make_tag

    monkeypatch.setenv("EVL_ROUNDS_DIR", str(tmp_path / "rounds"))
    secret = tmp_path / "secrets" / "t1.secret"
    new_round("t1", TINY, houses=1, starts=1, secret_file=secret)
    root = tmp_path / "results"
    summary = run(RunConfig(agent=AGENT, task_id=TINY, split="challenge:t1", results_dir=root,
                            progress=False, secret_file=str(secret)))  # fmt: skip
    assert summary.n_ok == 1
    path = summary.path
    assert cli(["verify", str(root), "--secret-file", str(secret)]) == 0
    out = capsys.readouterr().out
    assert "replayed 1, exact 1" in out and "tags checked: 1 of 1 valid" in out
    assert cli(["verify", str(root)]) == 0  # not revealed, no secret: nothing to check it with
    assert "tags not checked: round t1 is not revealed" in capsys.readouterr().out
    records, _ = load_results(root)
    text = render_leaderboard(records)
    assert "Round t1 is not revealed yet: its 1 records are not shown." in text and "sampler" not in text

    reveal_round("t1", secret)
    text = render_leaderboard(records)
    official = text.split("## Self-reported results")[0]
    assert "### evl/TinyFixedSteps-v0 · challenge:t1" in official and "| 1 | sampler |" in official

    rewrite(path, lambda d: {**d, "tag": make_tag(b"\x00" * 32, d)})  # a tag made without the secret
    assert cli(["verify", str(root)]) == 1
    assert "check tag: the tag does not check with round t1's secret" in capsys.readouterr().out
    with pytest.raises(RecordError, match="check tag: its tag does not check"):
        render_leaderboard(load_results(root)[0])


def test_a_committed_v2_public_split_record_replays_exactly():
    """tests/data/results-v2 holds records made by `evl-bench run --agent bounce --task
    evl/TinyFixedSteps-v0 --split val --episodes 0-1` with records schema 2 (sandboxed, one torch
    thread); replayed from their actions now, they match field for field. A change that moves any
    float of the tiny task fails here: make the records again under the new task version."""
    from evl_bench.env.tasks import registry_task_hash

    path = Path(__file__).parent / "data" / "results-v2" / "evl__TinyFixedSteps-v0" / "bounce" / "val.jsonl"
    records = list(iter_records(path))
    assert len(records) == 2 and all(d["schema_version"] == 2 for d in records)
    assert all(d["task_hash"] == registry_task_hash(TINY) for d in records), "the tiny task changed: remake"
    from evl_bench.runner.episode import cpu_fingerprint

    mismatches = {d["episode"]: compare(d, replay(d)) for d in records}
    if any(d["versions"]["cpu"] != cpu_fingerprint() for d in records):  # exact only on the same CPU
        pytest.skip(
            f"records made on {records[0]['versions']['cpu']}, this is {cpu_fingerprint()}: {mismatches}"
        )
    assert mismatches == {0: [], 1: []}
