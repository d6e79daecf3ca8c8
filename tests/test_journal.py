"""The run journal: an episode counts from the moment its first observation reaches the agent.

A runner that ends during an episode (killed, out of memory, a power cut) leaves the episode's start
in the journal and no record; ``--resume`` records it as an agent failure scored at step 0 instead
of running it again, and only the host's ``--rerun`` with a ``--reason`` runs it again.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from evl_bench.runner import records
from evl_bench.runner.episode import episode_seed
from evl_bench.runner.run import RunConfig, RunError, run

TESTS = Path(__file__).parent
REPO = TESTS.parent
PLUGINS = TESTS / "plugins"

import fake_env  # noqa: E402 (on sys.path through conftest.py)

TASK = "fake/Tiny-v0"
COUNTING = str(PLUGINS / "counting_agent.py") + ":CountingAgent"
IDENTITY = {"name": "counting", "version": "0", "sha256": "sha256:" + "0" * 64, "source": "file"}


def config(root: Path, **kw: Any) -> RunConfig:
    kw = {"task_id": TASK, "split": "val", "results_dir": root, "progress": False, "env_module": "fake_env",
          "agent_env": ("EVL_TEST_FAIL_SEEDS",), **kw}  # fmt: skip
    return RunConfig(agent=COUNTING, **kw)


def results_file(root: Path) -> Path:
    return records.results_path(root, TASK, "counting", "val")


def by_episode(path: Path, drop: tuple[str, ...] = ()) -> dict[int, dict[str, Any]]:
    """The records of ``path`` by episode, without timing fields (and ``drop``)."""
    out = {}
    for d in records.iter_records(path):
        assert d["episode"] not in out, f"episode {d['episode']} recorded twice"
        out[d["episode"]] = {k: v for k, v in records.identity_view(d).items() if k not in drop}
    return out


def resets(root: Path, episode: int) -> int:
    """How often the agent got the first observation of ``episode`` (its log is appended to)."""
    log = results_file(root).parent / "logs" / f"val-{episode}.log"
    return log.read_text().count("reset ") if log.exists() else 0


def step0(episode: int) -> tuple[dict[str, float], list[Any]]:
    """The metrics and curve of ``episode`` ended at its first observation."""
    env = fake_env.make(TASK)
    env.reset(options={"split": "val", "episode": episode})
    s = env.end_episode()
    return dict(s.metrics), [dict(p) for p in s.curve]


def crash_after_start(root: Path, episodes: list[int]) -> None:
    """What a runner killed during ``episodes`` leaves: their start lines, no records."""
    from evl_bench.runner import journal

    jpath = journal.journal_path(results_file(root))
    for e in episodes:
        journal.append(jpath, journal.start_line(TASK, fake_env.get_task(TASK).spec_hash(), "val", e,
                                                 "counting", IDENTITY))  # fmt: skip


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "evl_bench.runner.commands", "run", "--task", TASK, "--split", "val",
            "--env-module", "fake_env", "--no-progress", *args]  # fmt: skip


def test_a_runner_killed_after_the_first_observation_does_not_get_the_episode_again(tmp_path):
    """The runner is SIGKILLed while episode 2's agent holds its first observation; --resume records
    episode 2 as an agent failure at step 0 and never shows it to the agent again."""
    gates = tmp_path / "gates"
    gates.mkdir()
    gate = gates / "gate"
    gate.touch()
    root = tmp_path / "results"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)]), "EVL_TEST_GATE": str(gate),
           "EVL_TEST_FAIL_SEEDS": str(episode_seed(TASK, "val", 2))}  # fmt: skip
    proc = subprocess.Popen(
        _cli("--agent", COUNTING, "--results", str(root), "--agent-env", "EVL_TEST_GATE",
             "--agent-env", "EVL_TEST_FAIL_SEEDS", "--agent-path", str(gates)), env=env,
    )  # fmt: skip
    log = results_file(root).parent / "logs" / "val-2.log"
    deadline = time.monotonic() + 120
    while not (log.exists() and "blocked" in log.read_text()) and proc.poll() is None:
        assert time.monotonic() < deadline, "the gated agent never reached its third episode"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    assert sorted(by_episode(results_file(root))) == [0, 1]  # episode 2: seen, not recorded
    gate.unlink()
    resumed = run(config(root, resume=True))
    assert resets(root, 2) == 1, "the resumed run showed episode 2 to the agent again"
    assert (resumed.n_skipped, resumed.n_ok, resumed.n_agent_error, resumed.n_ended) == (2, 3, 1, 1)
    r = by_episode(results_file(root))[2]
    metrics, curve = step0(2)
    assert (r["status"], r["status_reason"], r["n_steps"], r["actions"]) == (
        "agent_error",
        "runner_ended",
        0,
        [],
    )
    assert r["metrics"] == metrics and r["curve"] == curve and "the runner ended" in r["error"]
    from evl_bench.runner import journal

    starts = journal.read(journal.journal_path(results_file(root)))
    assert [d["episode"] for d in starts] == [0, 1, 2, 3, 4, 5]  # one start each, 2 before the kill
    assert all(resets(root, e) == 1 for e in range(6)) and starts[2]["agent_identity"]["name"] == "counting"
    again = run(config(root, resume=True))  # nothing left, the same record
    assert again.n_run == 0 and by_episode(results_file(root))[2] == r


def test_runner_ended_records_are_the_same_whatever_the_worker_count(tmp_path):
    out = {}
    for workers in (1, 2):
        root = tmp_path / f"w{workers}"
        run(config(root, episodes="0,3"))
        crash_after_start(root, [1, 2, 4])
        summary = run(config(root, resume=True, workers=workers))
        assert (summary.n_ended, summary.n_ok) == (3, 1)
        assert [resets(root, e) for e in range(6)] == [1, 0, 0, 1, 0, 1]  # the agent ran 0, 3 and 5 only
        out[workers] = by_episode(results_file(root), drop=("isolation",))
    assert out[1] == out[2]
    for e in (1, 2, 4):
        assert (out[1][e]["metrics"], out[1][e]["curve"]) == step0(e)


def test_a_rerun_needs_a_reason_and_the_record_and_the_leaderboard_show_it(tmp_path):
    from evl_bench.runner import journal
    from evl_bench.scoring.leaderboard import render_leaderboard

    root = tmp_path / "results"
    run(config(root, episodes="0-1"))
    crash_after_start(root, [2])
    with pytest.raises(RunError, match="episodes? 2 started in a run that ended .* --resume .* --rerun"):
        run(config(root, episodes="2"))
    with pytest.raises(RunError, match="--rerun needs --reason"):
        run(config(root, rerun="2"))
    with pytest.raises(RunError, match="--reason is for --rerun"):
        run(config(root, episodes="2", resume=True, reason="x"))
    with pytest.raises(RunError, match="--reason: give one line"):
        run(config(root, rerun="2", reason="two\nlines"))
    with pytest.raises(RunError, match="--rerun 1: episode 1 already has a record"):
        run(config(root, rerun="1", reason="power cut"))
    with pytest.raises(RunError, match="--rerun 3: episode 3 has no start without a record"):
        run(config(root, rerun="3", reason="power cut"))
    reason = "power cut | on the <b>host</b>"
    summary = run(config(root, rerun="2", reason=reason))
    assert (summary.n_ok, summary.n_ended) == (1, 0) and resets(root, 2) == 1
    recs = by_episode(results_file(root))
    assert recs[2]["rerun_reason"] == reason and recs[2]["status"] == "ok" and "rerun_reason" not in recs[1]
    starts = journal.read(journal.journal_path(results_file(root)))
    assert [(d["episode"], d.get("rerun_reason")) for d in starts] == [
        (0, None),
        (1, None),
        (2, None),
        (2, reason),
    ]
    whole = run(config(tmp_path / "whole", episodes="0-2"))
    assert by_episode(results_file(root), drop=("rerun_reason",)) == by_episode(whole.path)
    resumed = run(config(root, episodes="0-2", resume=True))  # the re-run is done: nothing left
    assert resumed.n_run == 0
    text = render_leaderboard(records.load_records([results_file(root)]))
    assert "| counting (re-run: 1 episode) |" in text
    # a cell, escaped as names are
    assert "| counting | 2 | power cut \\| on the \\<b\\>host\\</b\\> |" in text


def test_a_torn_journal_line_is_tolerated_and_cut_off(tmp_path):
    from evl_bench.runner import journal

    path = tmp_path / "val.journal"
    line = journal.start_line(TASK, "h", "val", 0, "counting", IDENTITY)
    journal.append(path, line)
    with path.open("ab") as f:
        f.write(b'{"journal":1,"task_id":"fake/Ti')  # a write the runner did not finish
    with pytest.warns(UserWarning, match="torn last line"):
        assert journal.read(path) == [line]
    second = journal.start_line(TASK, "h", "val", 1, "counting", IDENTITY)
    journal.append(path, second)
    assert journal.read(path) == [line, second] and path.read_bytes().count(b"\n") == 2
    path.write_bytes(b"not json\n" + path.read_bytes())
    with pytest.raises(records.RecordError, match=r"val.journal:1: corrupt journal line; fix or delete"):
        journal.read(path)
    other = tmp_path / "other.journal"
    other.write_bytes(path.read_bytes().removeprefix(b"not json\n"))
    with pytest.raises(records.RecordError, match="task hash h, but the task now hashes to g"):
        journal.read(other, "g")


def test_an_episode_was_interrupted_when_its_starts_outnumber_its_records_and_reruns():
    from evl_bench.runner.journal import interrupted

    def start(e: int, reason: str | None = None) -> dict[str, Any]:
        return {"split": "val", "episode": e, **({} if reason is None else {"rerun_reason": reason})}

    def rec(e: int, status: str = "ok", **kw: str) -> dict[str, Any]:
        return {"split": "val", "episode": e, "status": status, **kw}

    assert interrupted([start(0), start(1)], [rec(0)]) == [("val", 1)]  # killed during 1
    assert interrupted([start(0)], [rec(0), rec(1)]) == []  # records older than the journal
    assert interrupted([start(0), start(0)], [rec(0), rec(0)]) == []  # a benchmark error, run again
    assert interrupted([start(0), start(0, "power cut")], [rec(0)]) == []  # re-run by the host
    assert interrupted([start(0), start(0, "power cut")], []) == [("val", 0)]  # the re-run ended too
    assert interrupted([start(0), start(0, "a"), start(0, "b")], [rec(0)]) == []
    assert interrupted(iter([start(2), start(1)]), iter([])) == [("val", 1), ("val", 2)]
    assert interrupted([start(0)], [rec(0, "error")]) == []  # a benchmark error: --resume runs it again
    failed_scoring = rec(0, "error", status_reason="runner_ended")  # scoring it at step 0 failed
    assert interrupted([start(0)], [failed_scoring]) == [("val", 0)]
    assert (
        interrupted([start(0)], [failed_scoring, rec(0, "agent_error", status_reason="runner_ended")]) == []
    )


def test_an_evaluation_with_only_episode_starts_needs_resume_and_one_submission(tmp_path):
    from evl_bench.challenge.submission import SubmissionError
    from evl_bench.runner import journal
    from evl_bench.runner.evaluate import check_results_file, evaluate

    path = tmp_path / "challenge-r1.jsonl"
    journal.append(
        journal.journal_path(path), journal.start_line("t", "h", "challenge:r1", 0, "me", IDENTITY)
    )
    with pytest.raises(
        SubmissionError, match="holds 1 episode starts of this submission; finish it with --resume"
    ):
        check_results_file(path, IDENTITY["sha256"], resume=False)
    check_results_file(path, IDENTITY["sha256"], resume=True)
    with pytest.raises(SubmissionError, match="holds records of another submission"):
        check_results_file(path, "sha256:" + "1" * 64, resume=True)
    with pytest.raises(RunError, match="--rerun needs --reason"):  # before the archive is even opened
        evaluate(tmp_path / "none.tar.gz", "r1", tmp_path / "none.secret", tmp_path, rerun="0")


def test_a_challenge_record_of_an_ended_run_is_tagged_checked_and_replays(tmp_path, monkeypatch):
    """On the real tiny task: a round's runner-ended record carries a valid tag, passes the cheap
    checks and replays exactly (``evl-bench verify``)."""
    from evl_bench.agents.plugins import AgentRef
    from evl_bench.challenge import rounds as C
    from evl_bench.challenge.tags import check_tag
    from evl_bench.env.tasks import get_task
    from evl_bench.runner.episode import Job, record_runner_ended
    from evl_bench.runner.local import limited_threads
    from evl_bench.runner.replay import verify_record
    from evl_bench.scoring.checks import record_problems

    tiny = "evl/TinyFixedSteps-v0"
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(tmp_path / "rounds"))
    secret = bytes(range(32))
    rnd, _ = C.new_round("j1", tiny, 1, 1, tmp_path / "secrets" / "j1.secret", secret=secret)
    task = get_task(tiny)
    job = Job(agent=AgentRef(kind="file", spec="agent.py", target="agent.py"), agent_name="me", task_id=tiny,
              task_hash=task.spec_hash(), privileged=frozenset(), protocol=task.protocol, identity=IDENTITY,
              challenge=rnd)  # fmt: skip
    with limited_threads():
        d = record_runner_ended(job, rnd.split, 0).to_dict()
    assert (d["status"], d["status_reason"], d["n_steps"], d["round"]["id"]) == (
        "agent_error",
        "runner_ended",
        0,
        "j1",
    )
    assert check_tag(secret, d) and not check_tag(secret, {**d, "status_reason": None})
    records.validate(d)
    assert record_problems(d, task) == []
    assert verify_record(d, challenge=rnd).exact


def test_a_start_line_is_fsynced_with_the_folders_made_for_it(tmp_path, monkeypatch):
    from evl_bench.runner import journal

    synced: list[str] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    path = tmp_path / "task" / "agent" / "val.journal"
    journal.append(path, journal.start_line(TASK, "h", "val", 0, "counting", IDENTITY))
    assert synced == [str(path), str(path.parent), str(path.parent.parent), str(tmp_path)]
    synced.clear()
    journal.append(path, journal.start_line(TASK, "h", "val", 1, "counting", IDENTITY))
    assert synced == [str(path)]


def test_the_cli_refuses_a_rerun_without_a_reason_and_a_run_over_a_started_episode_in_one_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)])}
    crash_after_start(tmp_path, [1])
    for args, fragment in [(("--rerun", "1"), "--rerun needs --reason"),
                           (("--episodes", "1"), "--resume to record them as agent failures")]:  # fmt: skip
        out = subprocess.run(_cli("--agent", COUNTING, "--results", str(tmp_path), "--no-sandbox", *args),
                             capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        assert out.returncode == 2 and len(lines) == 1 and fragment in lines[0], out.stderr


def test_a_benchmark_error_while_scoring_an_ended_episode_never_lets_its_agent_run_it(tmp_path, monkeypatch):
    """The environment fails while scoring the ended episode at step 0: its error record is run
    again by the next --resume as a scoring at step 0, not as an episode for the agent."""
    root = tmp_path / "results"
    crash_after_start(root, [1])

    def broken(self: Any) -> Any:
        raise RuntimeError("renderer lost")

    monkeypatch.setattr(fake_env.FakeEnv, "end_episode", broken)
    first = run(config(root, episodes="0-1", resume=True))
    assert (first.n_ok, first.n_error, first.n_agent_error) == (1, 1, 0)
    monkeypatch.undo()
    second = run(config(root, episodes="0-1", resume=True))
    assert (second.n_skipped, second.n_ended, resets(root, 1)) == (1, 1, 0)
    r = {d["episode"]: d for d in records.read_results_file(results_file(root))}[1]  # the error replaced
    assert (r["episode"], r["status"], r["status_reason"], r["n_steps"]) == (
        1,
        "agent_error",
        "runner_ended",
        0,
    )


def test_a_leaderboard_section_with_a_rerun_keeps_everything_else(make_record):
    """The re-run mark and table change nothing else of the section (its split size included)."""
    from evl_bench.env.tasks import get_task
    from evl_bench.scoring.leaderboard import render_leaderboard

    h = get_task("evl/FixedSteps-v0").spec_hash()
    plain = [make_record(e, task_hash=h, house_seed=e, start_index=0).to_dict() for e in range(3)]
    rerun = plain[:2] + [{**plain[2], "rerun_reason": "disk | full"}]
    before, after = render_leaderboard(plain, n_boot=50), render_leaderboard(rerun, n_boot=50)
    assert "The split has 33 episodes" in before and "Re-run" not in before
    same = after.replace(" (re-run: 1 episode)", "")
    assert same.startswith(before) and same[len(before) :].startswith("\n#### Re-run episodes\n\nThe run of")
    assert "| a (re-run: 1 episode) |" in after and after.endswith("| a | 2 | disk \\| full |\n")
