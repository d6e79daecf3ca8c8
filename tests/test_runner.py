"""The runner on the fake environment: records, failures, determinism, resume, isolation, Ray."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from evl_bench.runner import records
from evl_bench.runner.episode import episode_seed
from evl_bench.runner.run import RunConfig, RunError, run
from evl_bench.runner.selection import parse_episodes

TESTS = Path(__file__).parent
REPO = TESTS.parent
PLUGINS = TESTS / "plugins"

import fake_env  # noqa: E402 (on sys.path through conftest.py)

TASK = "fake/Tiny-v0"
GOOD = str(PLUGINS / "good_agent.py") + ":GoodAgent"


def config(tmp_path: Path, agent: str = GOOD, **kw) -> RunConfig:
    kw = {
        "task_id": TASK,
        "split": "val",
        "results_dir": tmp_path,
        "progress": False,
        "env_module": "fake_env",
        "agent_env": ("EVL_TEST_FAIL_SEEDS",),  # the sandbox clears every other variable
        **kw,
    }
    return RunConfig(agent=agent, **kw)


def identities(path: Path, drop: tuple[str, ...] = ()) -> dict[int, dict]:
    """Records by episode, without timing fields (and without ``drop``)."""
    out = {}
    for d in records.iter_records(path):
        assert d["episode"] not in out, f"episode {d['episode']} recorded twice"
        out[d["episode"]] = {k: v for k, v in records.identity_view(d).items() if k not in drop}
    return out


def test_parse_episodes():
    assert parse_episodes("0-3,7", 10) == [0, 1, 2, 3, 7]
    assert parse_episodes(" 5 , 2-3,3", 10) == [2, 3, 5]
    assert parse_episodes(None, 3) == [0, 1, 2]
    for bad, msg in [
        ("1-", "bad episode list"),
        ("3-1", "end is before"),
        ("9", "episodes 0-4"),
        ("a", "bad episode"),
    ]:
        with pytest.raises(ValueError, match=msg):
            parse_episodes(bad, 5)


def test_episode_seed_is_a_fixed_function_of_the_address():
    assert episode_seed(TASK, "val", 3) == episode_seed(TASK, "val", 3)
    assert len({episode_seed(TASK, s, e) for s in ("val", "test") for e in range(50)}) == 100
    assert 0 <= episode_seed(TASK, "val", 0) < 2**32


def test_records_hold_what_the_env_reported(tmp_path):
    summary = run(config(tmp_path, agent=str(PLUGINS / "good_agent.py") + ":PoseAgent"))
    assert (summary.n_ok, summary.n_error, summary.agent) == (6, 0, "pose-user")
    recs = identities(summary.path)
    assert summary.path == records.results_path(tmp_path, TASK, "pose-user", "val") and sorted(recs) == list(
        range(6)
    )
    # Replay episode 4 in this process with the same agent and compare with the env's own summary.
    from good_agent import PoseAgent

    env = fake_env.make(TASK, privileged=PoseAgent.privileged)
    agent = PoseAgent()
    obs, info = env.reset(options={"split": "val", "episode": 4})
    agent.reset(obs, info)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(int(agent.act(obs)))
        done = term or trunc
    s, r = info["episode_summary"], recs[4]
    assert (r["house_seed"], r["start_index"], r["metrics"], r["curve"]) == (
        s.house_seed,
        s.start_index,
        s.metrics,
        s.curve,
    )
    assert (r["n_annotations"], r["n_collects"], r["n_steps"]) == (s.n_annotations, s.n_collects, s.n_steps)
    assert r["protocol"] == s.protocol == "fixed_steps"
    assert r["privileged"] == ["floor_plan", "pose"] and r["task_hash"] == fake_env.get_task(TASK).spec_hash()
    assert r["agent_ref"].endswith("good_agent.py:PoseAgent") and r["versions"]["evl-bench"]
    assert r["status"] == "ok" and r["error"] is None


@pytest.mark.parametrize(
    "plugin, timeout, error",
    [
        (
            "raising_agent.py",
            60.0,
            r"(?s)AgentError \(step 3\): act\(\) raised.*ValueError: boom at the third step",
        ),
        ("hanging_agent.py", 1.0, r"AgentTimeout \(step 2\): the agent did not answer act\(\) within 1 s"),
        ("invalid_action_agent.py:InvalidActionAgent", 60.0, r"InvalidAction \(step 2\): act\(\) returned 7"),
    ],
)
def test_a_failing_agent_fails_only_its_own_episode(tmp_path, monkeypatch, plugin, timeout, error):
    monkeypatch.setenv("EVL_TEST_FAIL_SEEDS", str(episode_seed(TASK, "val", 1)))
    summary = run(config(tmp_path, agent=str(PLUGINS / plugin), episodes="0-2", step_timeout=timeout))
    recs = identities(summary.path)
    assert (summary.n_ok, summary.n_error, summary.n_agent_error) == (2, 1, 1)
    assert [recs[e]["status"] for e in range(3)] == ["ok", "agent_error", "ok"]
    assert re.match(error, recs[1]["error"]), recs[1]["error"]
    n_steps = int(re.search(r"step (\d)", error)[1]) - 1
    assert recs[1]["n_steps"] == n_steps
    # Scored as it stands: exactly what the env reports when the episode is ended after those steps.
    env = fake_env.make(TASK)
    env.reset(options={"split": "val", "episode": 1})
    for t in range(n_steps):
        env.step((t + 1) % 7)  # what the misbehaving plugins do before they fail
    s = env.end_episode()
    assert (recs[1]["metrics"], recs[1]["curve"]) == (s.metrics, s.curve) and recs[1]["metrics"]["miou"] > 0
    # The episodes after the failure ran on a fresh agent process exactly as they would alone.
    monkeypatch.setenv("EVL_TEST_FAIL_SEEDS", "")
    alone = run(config(tmp_path / "alone", agent=str(PLUGINS / plugin), episodes="2"))
    assert identities(alone.path)[2] == recs[2]


def test_same_run_twice_gives_identical_records(tmp_path):
    sampler = str(PLUGINS / "random_agent.py") + ":SamplingAgent"
    a = run(config(tmp_path / "a", agent=sampler))
    b = run(config(tmp_path / "b", agent=sampler, workers=2))
    ra, rb = identities(a.path), identities(b.path)
    assert ra == rb and len(ra) == 6
    assert len({json.dumps(r["curve"]) for r in ra.values()}) > 1  # the sampler does differ between episodes


def test_existing_results_need_resume_and_a_matching_task(tmp_path):
    first = run(config(tmp_path, episodes="0-1"))
    with pytest.raises(RunError, match="already holds 1 of the requested episodes; pass --resume"):
        run(config(tmp_path, episodes="1-2"))
    resumed = run(config(tmp_path, episodes="1-2", resume=True))
    assert (resumed.n_skipped, resumed.n_ok) == (1, 1) and sorted(identities(first.path)) == [0, 1, 2]
    d = next(records.iter_records(first.path))
    records.append(first.path, {**d, "task_hash": "0123456789abcdef", "episode": 5})
    with pytest.raises(RunError, match="task hash 0123456789abcdef"):
        run(config(tmp_path, episodes="3", resume=True))


def test_bad_requests_are_explained(tmp_path):
    with pytest.raises(RunError, match="unknown task 'fake/Nope-v0'; known: fake/Long-v0, fake/Tiny-v0"):
        run(config(tmp_path, task_id="fake/Nope-v0"))
    with pytest.raises(RunError, match="has no split 'train'; splits: val, test"):
        run(config(tmp_path, split="train"))
    with pytest.raises(RunError, match="(?s)cannot load agent .*evl_bench_no_such_dependency"):
        run(config(tmp_path, agent=str(PLUGINS / "broken_import.py")))
    with pytest.raises(RunError, match="--address is for the ray backend"):
        run(config(tmp_path, address="auto"))


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "evl_bench.runner.commands", "run", "--task", TASK, "--split", "val",
            "--env-module", "fake_env", "--no-progress", *args]  # fmt: skip


def _sandbox_pids(marker: str) -> list[int]:
    """Processes (bwrap and what runs in its sandbox) whose command line holds ``marker``."""
    out = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and marker in (p / "cmdline").read_bytes().decode(errors="replace"):
                out.append(int(p.name))
        except OSError:
            pass
    return out


def test_kill_mid_run_then_resume_equals_an_uninterrupted_run(tmp_path):
    gated = str(PLUGINS / "good_agent.py") + ":GatedAgent"
    gates = tmp_path / "gates"
    gates.mkdir()
    gate = gates / "gate"
    gate.touch()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)]), "EVL_TEST_GATE": str(gate),
           "EVL_TEST_FAIL_SEEDS": str(episode_seed(TASK, "val", 2))}  # fmt: skip
    args = ("--agent", gated, "--results", str(tmp_path / "killed"), "--agent-env", "EVL_TEST_GATE",
            "--agent-env", "EVL_TEST_FAIL_SEEDS", "--agent-path", str(gates))  # fmt: skip
    proc = subprocess.Popen(_cli(*args), env=env)
    log = records.results_path(tmp_path / "killed", TASK, "gated", "val").parent / "logs" / "val-2.log"
    deadline = time.monotonic() + 60
    while not (log.exists() and "blocked" in log.read_text()) and proc.poll() is None:
        assert time.monotonic() < deadline, "the gated agent never reached its third episode"
        time.sleep(0.05)
    sandboxed = _sandbox_pids(gated)
    assert sandboxed, "no agent process found"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    path = records.results_path(tmp_path / "killed", TASK, "gated", "val")
    assert sorted(identities(path)) == [0, 1]  # two episodes finished before the kill
    for pid in sandboxed:
        _wait_gone(pid)  # the orphaned sandbox ended with its runner
    gate.unlink()
    # episode 2's agent had its first observation: only the host's explicit re-run runs it again
    resumed = run(config(tmp_path / "killed", agent=gated, resume=True, rerun="2", reason="test kill"))
    assert (resumed.n_skipped, resumed.n_ok) == (2, 4)
    whole = run(config(tmp_path / "whole", agent=gated))
    assert identities(path, drop=("rerun_reason",)) == identities(whole.path)


def test_a_dead_worker_process_is_a_clear_error_and_keeps_what_finished(tmp_path, monkeypatch):
    from concurrent.futures.process import BrokenProcessPool

    from evl_bench.runner import local

    real = local.run_local

    def dies_after_one(job, items, on_record, *args, **kw):
        real(job, items[:1], on_record, 1, None)  # one episode finishes, then the pool breaks
        raise BrokenProcessPool("A process in the process pool was terminated abruptly")

    monkeypatch.setattr(local, "run_local", dies_after_one)
    with pytest.raises(RunError, match=r"worker process died .* the 1 that finished .* --resume"):
        run(config(tmp_path, workers=2))
    path = records.results_path(tmp_path, TASK, "good", "val")
    assert sorted(identities(path)) == [0]
    monkeypatch.setattr(local, "run_local", real)
    resumed = run(config(tmp_path, resume=True))
    assert resumed.n_skipped == 1 and resumed.n_ok > 0


def _wait_gone(pid: int, seconds: float = 30) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    pytest.fail(f"agent process {pid} outlived its runner")


def test_snooping_agent_finds_nothing(tmp_path, monkeypatch):
    from snooping_agent import snoop

    # Control: in the environment's process the secrets are easy to reach ...
    env = fake_env.make(TASK)
    env.reset(options={"split": "val", "episode": 0})
    found_here = snoop()
    assert any("fake_env._LIVE" in f for f in found_here) and any(
        f.startswith("gc: FakeEnv") for f in found_here
    )
    del env
    # ... but the same snooping from the agent's process finds nothing.
    summary = run(config(tmp_path, agent=str(PLUGINS / "snooping_agent.py"), episodes="0"))
    assert summary.n_ok == 1
    log = summary.path.parent / "logs" / "val-0.log"
    seen = json.loads(log.read_text().splitlines()[-1])
    assert seen["found"] == [] and seen["pid"] != os.getpid()


def test_ray_backend_matches_local(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    local = run(config(tmp_path / "local", episodes="0-3"))
    # Ray's workers find the worktree and the fake env through PYTHONPATH; its socket paths must
    # stay short, hence a short temporary folder.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), str(TESTS)]))
    with tempfile.TemporaryDirectory(prefix="evlray", dir="/tmp") as ray_tmp:
        on_ray = run(config(tmp_path / "ray", episodes="0-3", backend="ray", workers=1, ray_temp_dir=ray_tmp))
    assert on_ray.n_ok == 4
    assert identities(on_ray.path) == identities(local.path)


@pytest.mark.parametrize("workers", [1, 2])
def test_an_agent_gets_only_the_observation_keys_it_declares(tmp_path, workers):
    agent = str(PLUGINS / "good_agent.py") + ":ImageOnlyAgent"
    narrow = run(config(tmp_path / "narrow", agent=agent, episodes="0-2", workers=workers))
    full = run(config(tmp_path / "full", episodes="0-2"))
    assert narrow.n_ok == 3  # the agent asserts what it receives
    drop = ("agent", "agent_ref", "agent_identity")  # another class, the same actions
    assert identities(narrow.path, drop) == identities(full.path, drop)


@pytest.mark.parametrize("workers", [1, 2])
def test_every_episode_computes_with_one_torch_thread(tmp_path, monkeypatch, workers):
    """Whatever --workers, the core count or OMP_NUM_THREADS: one thread in the env's process (the
    record says so, as a version: it decides the floats) and in the agent's."""
    import torch  # the real env's perception imports it; the fake env does not

    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    before = torch.get_num_threads()
    agent = str(PLUGINS / "threads_agent.py") + ":ThreadsAgent"
    summary = run(config(tmp_path, agent=agent, episodes="0-2", workers=workers))
    logs = [summary.path.parent / "logs" / f"val-{e}.log" for e in range(3)]
    assert [log.read_text().split()[-1] for log in logs] == ["1", "1", "1"]  # every agent process
    for d in records.iter_records(summary.path):
        assert d["versions"]["torch_threads"] == "1"
        assert "torch_threads" not in d["timing"]
    assert torch.get_num_threads() == before  # the caller's setting is put back


def test_pool_records_come_in_episode_order(tmp_path):
    summary = run(config(tmp_path, episodes="0-5", workers=2))
    assert [d["episode"] for d in records.iter_records(summary.path)] == [0, 1, 2, 3, 4, 5]


def test_a_warm_pool_serves_several_runs_with_the_same_workers(tmp_path):
    from evl_bench.runner.local import WorkerPool

    with WorkerPool(2) as pool:
        a = run(config(tmp_path / "a", episodes="0-3"), pool=pool)
        workers = set(pool.executor._processes)  # the pids; no public API before Python 3.14
        sampler = str(PLUGINS / "random_agent.py") + ":SamplingAgent"
        b = run(config(tmp_path / "b", agent=sampler, episodes="0-3"), pool=pool)  # another agent
        c = run(config(tmp_path / "c", episodes="4"), pool=pool)
        assert set(pool.executor._processes) == workers and len(workers) == 2  # no new worker
    assert a.n_ok == b.n_ok == 4 and c.n_ok == 1
    assert identities(b.path) == identities(
        run(config(tmp_path / "cold", agent=sampler, episodes="0-3", workers=2)).path
    )


def test_a_freed_worker_gets_the_next_start_of_its_house():
    from evl_bench.runner.local import next_episode

    houses = {("val", e): e // 3 for e in range(9)}  # 3 starts per house
    todo = [("val", e) for e in (2, 4, 5, 6, 7, 8)]
    assert next_episode(todo, 1, [0], houses) == ("val", 4)  # same house: no load
    assert next_episode(todo, 3, [0], houses) == ("val", 4)  # house 3 done: one nobody is on
    assert next_episode(todo, None, [0, 1], houses) == ("val", 6)
    assert next_episode([("val", 2)], 1, [0], houses) == ("val", 2)  # only one left
    with pytest.raises(ValueError):
        next_episode([], 0, [], houses)


def test_records_name_the_cpu_and_the_flow_library():
    from evl_bench.runner.episode import cpu_fingerprint, package_versions

    v = package_versions()
    assert v["cpu"] == cpu_fingerprint() and v["cpu"]
    if Path("/sys/devices/system/cpu/cpu0/cache").is_dir():
        assert v["cpu_caches"].startswith("L1") and "L2 " in v["cpu_caches"]
    assert v["opencv-python"] != "not installed"  # DIS flow decides Collect's labels


def test_records_name_a_onednn_isa_cap_only_where_one_is_set(monkeypatch):
    from evl_bench.runner import episode

    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)
    episode._versions.cache_clear()
    assert not any("isa" in k for k in episode.package_versions())
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")
    episode._versions.cache_clear()
    try:
        assert episode.package_versions()["onednn_max_cpu_isa"] == "AVX2"
    finally:
        monkeypatch.delenv("ONEDNN_MAX_CPU_ISA")
        episode._versions.cache_clear()
