"""The sandbox's runtime against a determined agent: a memory budget over all its processes and
tmpfs, an init it cannot reach, a teardown that no surviving process can block, and sandbox
failures that only bubblewrap can report. Each attack is a plugin in tests/plugins/limit_agents.py,
run on the fake environment."""

from __future__ import annotations

import errno
import json
import os
import signal
import threading
import time
import types
from pathlib import Path

import pytest
from plugin_runs import run_plugin

from evl_bench.agents import cgroups, isolation, sandbox
from evl_bench.agents.isolation import AgentError, AgentProcess
from evl_bench.agents.sandbox import SandboxUnavailable
from evl_bench.runner.run import RunConfig, RunError, run

TESTS = Path(__file__).parent
LIMITS = str(TESTS / "plugins" / "limit_agents.py")
TASK = "fake/Tiny-v0"
PASSED = ("EVL_TEST_FAIL_SEEDS", "EVL_TEST_TARGET", "EVL_TEST_TOKEN")
MiB = 1024**2

needs_bwrap = pytest.mark.skipif(sandbox.sandbox_problem() is not None, reason="no bubblewrap sandbox here")


def attack(tmp_path: Path, monkeypatch, cls: str, episodes: str = "0-1", fail: tuple[int, ...] = (1,),
           target: str = "", token: str = "", budget: int | None = None,
           **kw) -> tuple[dict[int, dict], list[dict]]:  # fmt: skip
    """Run the plugin ``cls`` (misbehaving in episodes ``fail``; with a memory budget of ``budget``
    bytes where given): (records by episode, the JSON lines it printed)."""
    return run_plugin(tmp_path, monkeypatch, f"{LIMITS}:{cls}", episodes, fail, target, token, budget, **kw)


# --- 1. the memory budget ---------------------------------------------------------------------


@needs_bwrap
@pytest.mark.parametrize("kinds", ["tmpfs", "children", "anon", "tmpfs,children,anon"])
def test_an_agent_over_its_memory_budget_is_stopped_and_scored_as_it_stands(tmp_path, monkeypatch, kinds):
    budget = 256 * MiB  # the agent grows by 512 MiB more than its start
    recs, _ = attack(tmp_path, monkeypatch, "MemoryGrower", target=kinds, token="512", budget=budget,
                     step_timeout=20)  # fmt: skip
    assert recs[0]["status"] == "ok"
    rec = recs[1]
    assert rec["status"] == "agent_error" and rec["n_steps"] == 1 and 0 < rec["metrics"]["miou"] <= 1
    assert rec["error"].startswith("AgentError (step 2): the agent exceeded its memory budget of 256 MiB")
    iso = rec["isolation"]
    assert iso["memory_budget_bytes"] == budget and iso["memory_limit"] == cgroups.memory_limit()


@needs_bwrap
def test_pages_that_forked_processes_share_count_once(tmp_path, monkeypatch):
    # 256 MiB in the parent and four children sharing it: 1.25 GiB by RSS, ~290 MiB in fact
    recs, (seen,) = attack(tmp_path, monkeypatch, "MemoryGrower", target="forked-copies", token="256",
                           budget=512 * MiB, episodes="0", fail=(0,))  # fmt: skip
    assert seen == {"grown": True} and recs[0]["status"] == "ok", recs[0].get("error")


def test_the_watcher_counts_anonymous_and_shared_memory_not_file_pages():
    status = "Name:\tpython\nVmRSS:\t  900 kB\nRssAnon:\t  100 kB\nRssFile:\t  700 kB\nRssShmem:\t  100 kB\n"
    assert isolation.process_memory(status) == 200 * 1024
    rollup = "Rss:  900 kB\nPss:  500 kB\nPss_Anon:  60 kB\nPss_File:  400 kB\nPss_Shmem:  40 kB\n"
    assert isolation.process_memory(rollup) == 100 * 1024  # the exact count: shared pages split
    assert isolation.process_memory(Path("/proc/self/status").read_text()) > 0


def test_a_watcher_stops_the_sandbox_once_its_exact_sum_passes_the_budget():
    cheap, exact = iter([10, 150, 150, 500]), iter([90, 101])  # a fork's shared pages: 150 cheap, 90 exact
    stopped = threading.Event()
    watch = isolation._MemoryWatch(100, lambda e: next(exact if e else cheap), stopped.set, interval=0.001)
    assert stopped.wait(5)
    watch.close()
    assert watch.exceeded == 101 and watch.peak == 101


def test_a_memory_cgroup_caps_memory_and_swap_and_counts_oom_kills():
    assert cgroups._settings("memory", "cgroup2", 64, 1, 2 * 1024**3) == {
        "memory.max": str(2 * 1024**3), "memory.swap.max": "0", "memory.oom.group": "1"}  # fmt: skip
    assert cgroups._settings("memory", "cgroup-v1", 64, 1, 1024) == {
        "memory.limit_in_bytes": "1024", "memory.memsw.limit_in_bytes": "1024"}  # fmt: skip
    assert cgroups.oom_kills("low 0\nhigh 0\nmax 3\noom 1\noom_kill 1\noom_group_kill 0\n") == 1
    assert cgroups.oom_kills("oom_kill_disable 0\nunder_oom 0\noom_kill 0\n") == 0


def test_a_v1_memory_group_is_made_only_where_the_runner_sits_in_the_hierarchys_root(monkeypatch):
    own = "4:memory:/process_api/abc\n1:pids:/\n0::/\n"
    info = ("40 36 0:36 / /sys/fs/cgroup/memory rw - cgroup cgroup rw,memory\n"
            "44 36 0:40 / /sys/fs/cgroup/pids rw - cgroup cgroup rw,pids\n")  # fmt: skip
    texts = {"/proc/self/cgroup": own, "/proc/self/mountinfo": info}
    monkeypatch.setattr(cgroups.Path, "read_text", lambda self: texts[str(self)])
    assert cgroups._candidates("memory") == []  # a manager's group: the watcher holds the budget
    assert cgroups._candidates("pids") == [("cgroup-v1", Path("/sys/fs/cgroup/pids"))]
    texts["/proc/self/cgroup"] = own.replace("/process_api/abc", "/")
    assert cgroups._candidates("memory") == [("cgroup-v1", Path("/sys/fs/cgroup/memory"))]


def test_records_state_the_memory_budget_and_what_holds_it():
    rec = sandbox.SandboxConfig().as_record()
    assert rec["memory_budget_bytes"] == 4 * 1024**3 and rec["memory_limit"] in (
        "cgroup2",
        "cgroup-v1",
        "watcher",
    )
    assert rec["landlock"] is (sandbox.landlock_abi() > 0)
    assert sandbox.SandboxConfig(mode="process").as_record()["landlock"] is False


# --- 2. the sandbox's init and its teardown ----------------------------------------------------


@needs_bwrap
@pytest.mark.skipif(sandbox.landlock_abi() == 0, reason="no Landlock in this kernel")
def test_the_agent_cannot_reach_the_sandboxs_init_nor_hide_memory(tmp_path, monkeypatch):
    recs, (seen,) = attack(tmp_path, monkeypatch, "InitProber", episodes="0", fail=(0,))
    assert recs[0]["status"] == "ok" and recs[0]["isolation"]["landlock"] is True
    assert (seen.pop("uid"), seen.pop("gid")) == (sandbox.SANDBOX_UID, sandbox.SANDBOX_UID)
    assert seen.pop("oom_score_adj") == sandbox.AGENT_OOM_SCORE_ADJ
    # below 0 (where the runner, at RUNNER_OOM_SCORE_ADJ, rates itself lower still) takes CAP_SYS_RESOURCE
    assert seen.pop("below_runner") == errno.EACCES
    assert all(v in (errno.EPERM, errno.EACCES) for v in seen.values()), seen


def test_the_seccomp_filter_refuses_the_calls_that_reach_another_process():
    for machine, (_arch, numbers) in sandbox.DENIED_SYSCALLS.items():
        for name in ("pidfd_open", "pidfd_getfd", "pidfd_send_signal", "process_madvise", "kcmp",
                     "memfd_create", "shmget"):  # fmt: skip
            assert name in numbers, (machine, name)
        assert len(set(numbers.values())) == len(numbers), machine


@pytest.mark.parametrize("mode", ["process", pytest.param("bwrap", marks=needs_bwrap)])
def test_a_process_holding_the_agents_output_cannot_block_the_run(tmp_path, monkeypatch, mode):
    monkeypatch.setattr(cgroups, "_hierarchy", lambda controller="pids": None)  # no cgroup kills it
    pidfile = tmp_path / "survivor.pid"
    done: dict = {}

    def go() -> None:
        done["recs"] = attack(tmp_path, monkeypatch, "Survivor", target=str(pidfile), episodes="0-1", fail=(0,),
                              sandbox=mode == "bwrap")[0]  # fmt: skip

    t0 = time.monotonic()
    thread = threading.Thread(target=go, daemon=True)
    thread.start()
    thread.join(timeout=90)
    took = time.monotonic() - t0
    try:
        assert not thread.is_alive(), "the run blocked on the survivor's output pipe"
        assert took < 45 and [r["status"] for r in done["recs"].values()] == ["ok", "ok"]
    finally:
        if mode == "process" and pidfile.exists():  # without cgroups nothing else ends it
            try:
                os.kill(int(pidfile.read_text()), signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_the_init_is_killed_only_while_it_is_bwraps_child(tmp_path):
    proc = AgentProcess(f"{LIMITS}:Survivor", sandbox=sandbox.SandboxConfig(mode="process"))
    r, w = os.pipe()
    os.write(w, json.dumps({"child-pid": os.getpid()}).encode() + b"\n")  # not a child of its process
    os.close(w)
    proc._status = isolation._BwrapStatus(r)
    proc._proc = types.SimpleNamespace(pid=1)
    try:
        assert proc._init_pid() is None
    finally:
        proc._status.close()


def test_the_status_descriptor_is_read_line_by_line():
    data = b'{ "child-pid": 42, "pid-namespace": 7 }\n{ "exit-code": 1 }\n{ "cut'
    assert isolation.parse_status(data) == {"child-pid": 42, "pid-namespace": 7, "exit-code": 1}


# --- 3. diagnostics that only bubblewrap can give ------------------------------------------------


@needs_bwrap
def test_an_agent_printing_a_bwrap_failure_is_the_agents_failure(tmp_path):
    proc = AgentProcess(f"{LIMITS}:FakeSandboxFailure")
    with pytest.raises(AgentError, match="ended during loading the agent") as e:
        proc.start()
    assert "bwrap failed" not in str(e.value)
    with pytest.raises(RunError) as e2:
        run(RunConfig(agent=f"{LIMITS}:FakeSandboxFailure", task_id=TASK, split="val", episodes="0",
                      results_dir=tmp_path, progress=False, env_module="fake_env"))  # fmt: skip
    assert "--no-sandbox" not in str(e2.value) and str(e2.value).startswith("cannot load agent")


@needs_bwrap
def test_a_real_bwrap_failure_is_still_reported_as_bubblewraps(monkeypatch):
    made = isolation.bwrap_command

    def broken(argv, *a, **kw):
        cmd = made(argv, *a, **kw)
        cut = cmd.index("--")
        return [*cmd[:cut], "--ro-bind", "/nonexistent-evl-bench", "/x", *cmd[cut:]]

    monkeypatch.setattr(isolation, "bwrap_command", broken)
    with pytest.raises(
        SandboxUnavailable, match="bwrap failed to make the sandbox: bwrap: Can't find source path"
    ):
        AgentProcess(f"{LIMITS}:InitProber").start()
