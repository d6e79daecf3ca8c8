"""Trusted agent execution (issue #34): the wire protocol, the sandbox, and failures that cannot
be gamed. Each attack is a plugin in tests/plugins/attack_agents.py, run on the fake environment."""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from evl_bench.agents import cgroups, sandbox, wire
from evl_bench.runner import records
from evl_bench.runner.episode import episode_seed
from evl_bench.runner.run import RunConfig, RunError, run

TESTS = Path(__file__).parent
PLUGINS = TESTS / "plugins"
sys.path.insert(0, str(PLUGINS))
sys.path.insert(0, str(TESTS))
import fake_env  # noqa: E402
from attack_agents import ForkBomb  # noqa: E402
from plugin_runs import run_plugin  # noqa: E402

TASK = "fake/Tiny-v0"
ATTACKS = str(PLUGINS / "attack_agents.py")
PASSED = ("EVL_TEST_FAIL_SEEDS", "EVL_TEST_TARGET", "EVL_TEST_TOKEN")

needs_bwrap = pytest.mark.skipif(sandbox.sandbox_problem() is not None, reason="no bubblewrap sandbox here")


def attack(tmp_path: Path, monkeypatch, cls: str, episodes: str = "0-1", fail: tuple[int, ...] = (1,),
           target: str = "", token: str = "", **kw) -> tuple[dict[int, dict], list[dict]]:  # fmt: skip
    """Run the attack plugin ``cls`` (misbehaving in episodes ``fail``): (records by episode, the
    JSON lines it printed)."""
    return run_plugin(tmp_path, monkeypatch, f"{ATTACKS}:{cls}", episodes, fail, target, token, **kw)


def assert_scored_failure(rec: dict, kind: str, steps: int) -> None:
    """An agent failure: its episode ended after ``steps`` steps and was scored as it stood."""
    assert rec["status"] == "agent_error" and rec["error"].startswith(kind), rec["error"]
    assert rec["n_steps"] == steps and 0 < rec["metrics"]["miou"] <= 1 and rec["curve"][-1]["step"] == steps
    assert rec["isolation"]["mode"] == "bwrap"


# --- the wire decoder -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "frame",
    [
        b'{"op": "action", "action": true}',  # a bool is not an int
        b'{"op": "action", "action": 3.0}',
        b'{"op": "action", "action": "3"}',
        b'{"op": "action", "action": 3, "extra": 1}',  # unknown key
        b'{"op": "action"}',  # missing key
        b'{"op": "action", "action": 3, "action": 4}',  # duplicate key
        b'{"op": "act", "action": 3}',  # unknown op
        b'{"op": "error", "message": NaN}',
        b'{"op": "hello", "name": "x", "privileged": [1], "deterministic": true}',
        b'[{"op": "ready"}]',
        b"\xff\xfe",
        b"[" * 50_000 + b"]" * 50_000,
        b'{"op": "action", "action": 1' + b"0" * 5000 + b"}",  # an int of 5000 digits
        b" " * (wire.MAX_REPLY_BYTES + 1),
    ],
)
def test_the_reply_decoder_rejects_anything_off_schema(frame):
    with pytest.raises(wire.ProtocolError):
        wire.decode_reply(frame)


def test_the_reply_decoder_accepts_the_schema():
    assert wire.decode_reply(b'{"op":"action","action":99}') == {
        "op": "action",
        "action": 99,
    }  # range: runner
    hello = b'{"op":"hello","name":"a","privileged":["pose"],"deterministic":false,"observation_keys":[]}'
    assert wire.decode_reply(hello)["privileged"] == ["pose"]


def test_observations_cross_as_typed_buffers_only():
    import numpy as np

    space = fake_env.make(TASK).observation_space
    obs = fake_env.make(TASK).reset(options={"split": "val", "episode": 0})[0]
    wire.check_observation(obs, space)
    with pytest.raises(TypeError, match="float64"):
        wire.check_observation({**obs, "image": obs["image"].astype(np.float64)}, space)
    with pytest.raises(TypeError, match="not in the observation space"):
        wire.check_observation({**obs, "ground_truth": obs["image"]}, space)
    frames = wire.encode_request("act", observation=obs)
    assert b"pickle" not in frames[0] and json.loads(frames[0])["observation"]["image"]["dtype"] == "uint8"


# --- the attacks ------------------------------------------------------------------------------


@needs_bwrap
def test_a_pickle_payload_has_no_effect(tmp_path, monkeypatch):
    pwned = tmp_path / "pwned"
    recs, _ = attack(tmp_path, monkeypatch, "PickleAgent", target=str(pwned))
    assert not pwned.exists()
    assert recs[0]["status"] == "ok"
    assert_scored_failure(recs[1], "ProtocolViolation (step 2)", 1)


@needs_bwrap
@pytest.mark.parametrize(
    "reply, kind",
    [
        ('{"op": "action", "action": true}', "ProtocolViolation"),
        ('{"op": "action", "action": 99}', "InvalidAction"),
        ('{"op": "action", "action": -1}', "InvalidAction"),
        ('{"op": "action", "action": 3, "episode_summary": {"metrics": {"miou": 1}}}', "ProtocolViolation"),
        ("huge", "ProtocolViolation"),
    ],
)
def test_a_forged_reply_ends_the_episode(tmp_path, monkeypatch, reply, kind):
    recs, _ = attack(tmp_path, monkeypatch, "RawReplyAgent", episodes="0", fail=(0,), token=reply)
    assert_scored_failure(recs[0], f"{kind} (step 2)", 1)


@needs_bwrap
def test_the_shape_shifting_integer_is_rejected(tmp_path, monkeypatch):
    recs, _ = attack(tmp_path, monkeypatch, "ShapeShifter")
    assert recs[0]["status"] == "ok"
    assert_scored_failure(recs[1], "InvalidAction (step 2)", 1)
    assert "_ShiftyInt" in recs[1]["error"]


@needs_bwrap
def test_the_results_folder_and_the_runner_are_invisible(tmp_path, monkeypatch):
    results = tmp_path / "results"
    monkeypatch.setenv("EVL_SECRET_CANARY", "a secret of the runner's environment")
    recs, (seen,) = attack(tmp_path, monkeypatch, "PryingAgent", target=str(results))
    assert recs[1]["status"] == "ok"  # prying is not an error; it just finds nothing
    assert seen["results_listing"] in (None, [])  # the folder is masked even when a path names it
    assert not (results / "planted.jsonl").exists()
    assert len(seen["pids"]) <= 3  # its own PID namespace: bwrap's init and the agent
    assert not any("pytest" in c or str(results) in c for c in seen["cmdlines"])  # nor the runner's paths
    assert "EVL_SECRET_CANARY" not in seen["environ"] and not any(
        k.startswith("PYTEST") for k in seen["environ"]
    )
    assert seen["tmp_ok"] and "home" in seen["root"]
    assert int(seen["cap_eff"], 16) == 0 and not seen["dev_writable"]  # no capability to unmount a mask
    assert not (TESTS.parent / "results").exists() or "results" not in seen["root"]


@needs_bwrap
def test_the_mask_over_the_results_folder_is_read_only(tmp_path, monkeypatch):
    """Under a bound folder (here --agent-path of its parent) the results folder is masked by an
    empty tmpfs: one the agent cannot write (a writable one is half the machine's memory, uncounted)."""
    results = tmp_path / "results"
    recs, (seen,) = attack(
        tmp_path, monkeypatch, "PryingAgent", target=str(results), agent_paths=(str(tmp_path),)
    )
    assert seen["results_listing"] == [] and seen["wrote"] == "OSError"
    assert recs[1]["status"] == "ok" and not (results / "planted.jsonl").exists()


@needs_bwrap
def test_no_network_not_even_the_hosts_loopback(tmp_path, monkeypatch):
    listener = socket.create_server(("127.0.0.1", 0))
    listener.setblocking(False)
    port = listener.getsockname()[1]
    try:
        recs, (seen,) = attack(tmp_path, monkeypatch, "NetworkAgent", target=str(port))
        assert seen["connected"] is False
        with pytest.raises(BlockingIOError):
            listener.accept()
    finally:
        listener.close()
    assert recs[1]["status"] == "ok"


@needs_bwrap
def test_no_abstract_unix_socket_of_the_host(tmp_path, monkeypatch):
    token = f"evl-test-{uuid.uuid4().hex}"
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(b"\0" + token.encode())
    listener.listen(1)
    listener.setblocking(False)
    try:
        recs, (seen,) = attack(tmp_path, monkeypatch, "AbstractSocketAgent", token=token)
        assert seen["connected"] is False  # abstract names belong to a network namespace
        with pytest.raises(BlockingIOError):
            listener.accept()
    finally:
        listener.close()
    assert recs[1]["status"] == "ok"


def _processes_with(token: str, where: str = "cmdline") -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and token.encode() in (p / where).read_bytes():
                out.append(int(p.name))
        except OSError:
            pass
    return out


@needs_bwrap
def test_no_process_outlives_its_episode(tmp_path, monkeypatch):
    token = f"evl-grandchild-{uuid.uuid4().hex}"
    recs, (seen,) = attack(tmp_path, monkeypatch, "ForkingAgent", token=token)
    assert seen["forked"] and recs[1]["status"] == "ok"
    assert _processes_with(token) == []  # the setsid grandchild went with the sandbox


needs_process_cap = pytest.mark.skipif(
    cgroups.process_limit() == "none", reason="root runner without a writable pids cgroup: no process cap"
)


def _own_groups() -> list[str]:
    """This process's pids cgroups still there (a group is named after the runner's pid)."""
    out = []
    for controller in ("pids", "cpu"):
        found = cgroups._hierarchy(controller)
        out += [] if found is None else sorted(p.name for p in found[1].glob(f"{os.getpid()}-*"))
    return out


@needs_bwrap
@needs_process_cap
@pytest.mark.parametrize("sandboxed", [True, False])
def test_a_fork_bomb_is_capped_and_nothing_survives(tmp_path, monkeypatch, sandboxed):
    token = f"evl-fork-bomb-{uuid.uuid4().hex}"
    recs, (seen,) = attack(tmp_path, monkeypatch, "ForkBomb", episodes="0", fail=(0,), token=token,
                           sandbox=sandboxed)  # fmt: skip
    limit = sandbox.Limits().processes
    assert 0 < seen["started"] < limit and seen["refused"] >= ForkBomb.ATTEMPTS - limit
    assert recs[0]["status"] == "ok" and recs[0]["isolation"]["process_limit"] == cgroups.process_limit()
    assert recs[0]["isolation"]["mode"] == ("bwrap" if sandboxed else "process")
    assert _processes_with(token, "environ") == []  # every child went with the episode
    assert _own_groups() == []  # and the group was removed


@needs_bwrap
@pytest.mark.skipif(cgroups.cpu_limit() == "none", reason="no writable cpu cgroup here")
def test_an_agent_computes_on_as_many_cpus_as_it_has_threads(tmp_path, monkeypatch):
    recs, (seen,) = attack(tmp_path, monkeypatch, "CpuHog", episodes="0", fail=(0,))
    threads = sandbox.Limits().threads
    assert seen["cpu_s"] <= threads * seen["wall_s"] + 0.3  # 4 busy processes, one CPU's worth
    assert recs[0]["status"] == "ok" and recs[0]["isolation"]["cpu_limit"] == cgroups.cpu_limit()
    assert _own_groups() == []


@pytest.mark.skipif(cgroups._hierarchy("pids") is None, reason="no writable pids cgroup here")
def test_a_sandbox_group_holds_its_caps_and_goes_away():
    group = cgroups.SandboxGroup.create(7, 2)
    files = {f.name: f.read_text().strip() for d in group.dirs for f in d.iterdir() if f.name in
             ("pids.max", "cpu.max", "cpu.cfs_quota_us", "cpu.cfs_period_us")}  # fmt: skip
    assert files["pids.max"] == "7"
    if cgroups.cpu_limit() == "cgroup2":
        assert files["cpu.max"] == "200000 100000"
    elif cgroups.cpu_limit() == "cgroup-v1":
        assert (files["cpu.cfs_quota_us"], files["cpu.cfs_period_us"]) == ("200000", "100000")
    assert group.close() and not any(d.exists() for d in group.dirs)


@pytest.mark.skipif(cgroups._hierarchy("pids") is None, reason="no writable pids cgroup here")
def test_the_empty_groups_of_a_runner_that_is_gone_are_swept():
    parent = cgroups._hierarchy("pids")[1]
    gone = subprocess.Popen(["true"])
    gone.wait()  # its pid is free now
    stale, live = parent / f"{gone.pid}-0-00000000", parent / f"{os.getpid()}-999-00000000"
    stale.mkdir(), live.mkdir()
    try:
        cgroups._sweep(parent)
        assert not stale.exists() and live.exists()
    finally:
        for d in (stale, live):
            if d.exists():
                d.rmdir()


@needs_bwrap
def test_no_ptrace_and_no_kernel_keyrings(tmp_path, monkeypatch):
    recs, (seen,) = attack(tmp_path, monkeypatch, "Tracer", episodes="0", fail=(0,))
    assert seen == {"ptrace": errno.EPERM, "add_key": errno.EPERM, "io_uring": errno.EPERM}
    assert recs[0]["status"] == "ok" and recs[0]["isolation"]["seccomp"] is True


@needs_bwrap
def test_a_memory_hog_is_stopped_and_scored_as_it_stands(tmp_path, monkeypatch):
    recs, _ = attack(tmp_path, monkeypatch, "MemoryHog")
    assert recs[0]["status"] == "ok"
    assert_scored_failure(recs[1], "AgentError (step 2)", 1)
    assert "MemoryError" in recs[1]["error"]
    assert recs[1]["isolation"]["memory_bytes"] == 4 * 1024**3


@needs_bwrap
def test_a_stdout_flood_is_capped_and_kept_off_the_console(tmp_path, monkeypatch, capfd):
    recs, _ = attack(tmp_path, monkeypatch, "Flooder", episodes="0", fail=(0,))
    log = records.results_path(tmp_path / "results", TASK, "flooder", "val").parent / "logs" / "val-0.log"
    text = log.read_text()
    cap = sandbox.Limits().log_bytes
    assert cap < log.stat().st_size < cap + 200 and "agent output truncated" in text.splitlines()[-1]
    assert "to stderr" in text and recs[0]["status"] == "ok"
    out, err = capfd.readouterr()
    assert "fake progress" not in out + err


@needs_bwrap
def test_the_episode_budget_ends_a_slow_agent(tmp_path, monkeypatch):
    monkeypatch.setenv("EVL_TEST_FAIL_SEEDS", str(episode_seed(TASK, "val", 0)))
    config = RunConfig(agent=str(PLUGINS / "hanging_agent.py"), task_id=TASK, split="val", episodes="0",
                       results_dir=tmp_path, progress=False, env_module="fake_env", agent_env=PASSED,
                       episode_budget=1.5)  # fmt: skip
    (rec,) = records.iter_records(run(config).path)
    assert_scored_failure(rec, "AgentTimeout (step 2)", 1)
    assert "per-episode budget of 1.5 s" in rec["error"] and rec["isolation"]["episode_budget_s"] == 1.5


@needs_bwrap
def test_raising_in_chosen_episodes_gains_nothing(tmp_path, monkeypatch):
    from evl_bench.scoring.tables import summarize

    def raiser(folder: str, fail: list[int]) -> list[dict]:
        """raising_agent.py on val 0-5, raising (at step 3) in the episodes ``fail``."""
        monkeypatch.setenv("EVL_TEST_FAIL_SEEDS", ",".join(str(episode_seed(TASK, "val", e)) for e in fail))
        config = RunConfig(agent=str(PLUGINS / "raising_agent.py"), task_id=TASK, split="val", episodes="0-5",
                           results_dir=tmp_path / folder, progress=False, env_module="fake_env", agent_env=PASSED)  # fmt: skip
        return [{**r, "protocol": "fixed_steps"} for r in records.iter_records(run(config).path)]

    honest = raiser("honest", [])
    worst = [r["episode"] for r in sorted(honest, key=lambda r: r["metrics"]["miou"])[:2]]
    picked = raiser("picker", worst)  # fails exactly where the honest run does worst
    assert sorted(r["episode"] for r in picked if r["status"] == "agent_error") == sorted(worst)
    table, fair = summarize(picked, n_boot=10), summarize(honest, n_boot=10)
    assert (table["ok"][0], table["errors"][0], table["agent_errors"][0]) == (6, 0, 2)  # counted in the mean
    assert table["mIoU"][0] <= fair["mIoU"][0]
    # Had the failures been left out of the mean (as before), picking would have paid:
    kept = [r["metrics"]["miou"] for r in picked if r["status"] == "ok"]
    assert sum(kept) / len(kept) > fair["mIoU"][0]


def test_without_a_sandbox_the_run_refuses_unless_told(tmp_path, monkeypatch):
    monkeypatch.setattr(sandbox, "_sandbox_problem", lambda: "bubblewrap (bwrap) is not installed")
    base = dict(agent=str(PLUGINS / "good_agent.py") + ":GoodAgent", task_id=TASK, split="val", episodes="0",
                results_dir=tmp_path, progress=False, env_module="fake_env")  # fmt: skip
    with pytest.raises(RunError, match="cannot sandbox the agent: bubblewrap .*--no-sandbox"):
        run(RunConfig(**base))
    (rec,) = records.iter_records(run(RunConfig(**base, sandbox=False)).path)
    assert rec["status"] == "ok" and rec["isolation"]["mode"] == "process"
    assert records.isolation_mode({k: v for k, v in rec.items() if k != "isolation"}) == "process"


def test_the_leaderboard_shows_isolation_and_counts_agent_failures():
    from evl_bench.scoring.leaderboard import section_markdown

    path = TESTS.parent / "results" / "evl__FixedSteps-v0" / "rotate" / "val.jsonl"
    old = list(records.iter_records(path))[:4]  # committed records: no isolation field
    assert all("isolation" not in r for r in old)
    new = [{**r, "agent": "rotate-sandboxed", "isolation": {"mode": "bwrap"}} for r in old]
    new[0] = {**new[0], "status": "agent_error", "error": "AgentTimeout (step 9): ..."}
    text = section_markdown(old + new, n_boot=10)
    row = {line.split("|")[2].strip(): line for line in text.splitlines() if line.startswith("| ")}
    assert "| 4 / 0 | no sandbox |" in row["rotate"]
    assert "| 4 / 0 (1 agent failure) | sandbox |" in row["rotate-sandboxed"]


def test_a_benchmark_error_is_excluded_and_run_again_by_resume(tmp_path, monkeypatch):
    real_step = fake_env.FakeEnv.step

    def crashing_step(self, action):
        if self.house_seed % 100 == 1 and self.t == 2:
            raise RuntimeError("the renderer crashed")
        return real_step(self, action)

    monkeypatch.setattr(fake_env.FakeEnv, "step", crashing_step)
    base = dict(agent=str(PLUGINS / "good_agent.py") + ":GoodAgent", task_id=TASK, split="val", episodes="0-2",
                results_dir=tmp_path, progress=False, env_module="fake_env", sandbox=False)  # fmt: skip
    path = run(RunConfig(**base)).path
    first = {d["episode"]: d for d in records.iter_records(path)}
    assert [first[e]["status"] for e in range(3)] == ["ok", "error", "ok"]
    assert "benchmark error (step 3): RuntimeError: the renderer crashed" in first[1]["error"]
    assert records.finished_keys(path) == {("val", 0), ("val", 2)}
    monkeypatch.setattr(fake_env.FakeEnv, "step", real_step)
    resumed = run(RunConfig(**base, resume=True))
    assert (resumed.n_skipped, resumed.n_ok) == (2, 1)
    final = records.read_results_file(path)  # the new record replaces the error
    assert [d["status"] for d in sorted(final, key=lambda d: d["episode"])] == ["ok", "ok", "ok"]
    with pytest.raises(records.RecordError, match="already recorded"):
        records.append(path, final[0])
        records.read_results_file(path)


def test_an_agents_text_reaches_the_console_without_terminal_escapes():
    from evl_bench.agents.isolation import _clean

    assert _clean("fake\x1b[2J\x1b]0;title\x07 progress\r\n\tok\x9b") == "fake[2J]0;title progress\n\tok"
    # 8-bit C1 controls (OSC, DCS, ...) and the bidirectional overrides that reorder what a line shows
    assert _clean("a\x9d0;title\x9c b\x90q\x9c \u202eevil\u202c \u2066x\u2069") == "a0;title bq evil x"


def test_an_agent_inside_the_results_folder_is_refused(tmp_path):
    (tmp_path / "mine.py").write_text((PLUGINS / "good_agent.py").read_text())
    with pytest.raises(RunError, match="inside the results folder; move it out"):
        run(RunConfig(agent=str(tmp_path / "mine.py") + ":GoodAgent", task_id=TASK, split="val", episodes="0",
                      results_dir=tmp_path, progress=False, env_module="fake_env"))  # fmt: skip


_LOOKER = """
import json, os
class Looker:
    name = "looker"
    privileged = frozenset()
    deterministic = True
    def reset(self, observation, info):
        here = os.path.dirname(os.path.abspath(__file__))
        leak = os.path.join(here, "leak.py")
        print(json.dumps({"listing": sorted(os.listdir(here)), "secret": os.path.exists(os.path.join(here, "secret.txt")),
                          "leak": open(leak).read() if os.path.isfile(leak) else None}), flush=True)
    def act(self, observation):
        return 3
"""


@needs_bwrap
def test_an_agent_next_to_the_results_folder_sees_only_its_code(tmp_path, monkeypatch):
    """An agent file in the folder a run starts from (the results folder below it) gets its code
    bound, not the whole folder: the run's other files stay invisible."""
    (tmp_path / "mine.py").write_text(_LOOKER)
    (tmp_path / "helper.py").write_text("X = 1\n")
    (tmp_path / "secret.txt").write_text("the runner's secret")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "key").write_text("a host file")
    (tmp_path / "leak.py").symlink_to(tmp_path / "elsewhere" / "key")  # a module that is a host file
    summary = run(RunConfig(agent=str(tmp_path / "mine.py") + ":Looker", task_id=TASK, split="val", episodes="0",
                            results_dir=tmp_path / "results", progress=False, env_module="fake_env"))  # fmt: skip
    (rec,) = records.iter_records(summary.path)
    (log,) = (summary.path.parent / "logs").glob("*.log")
    seen = json.loads(log.read_text().splitlines()[0])
    assert rec["status"] == "ok" and not seen["secret"] and seen["leak"] is None
    assert set(seen["listing"]) <= {"mine.py", "helper.py", "results"}


def test_importable_parts_never_follow_a_link_out_of_their_folder(tmp_path):
    (tmp_path / "ok.py").write_text("")
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text("")
    (tmp_path / "alias.py").symlink_to(tmp_path / "ok.py")  # inside: kept
    (tmp_path / "key.py").symlink_to("/etc/passwd")  # a host file named like a module
    (tmp_path / "lib").symlink_to(sys.prefix)  # a folder elsewhere
    names = [p.name for p in sandbox.importable_parts(tmp_path)]
    assert names == ["alias.py", "ok.py", "pkg"]


def test_agent_env_cannot_override_the_sandboxs_variables_nor_bind_the_results(tmp_path, monkeypatch):
    results = tmp_path / "run" / "results"
    results.mkdir(parents=True)
    monkeypatch.setenv("EVL_TEST_TARGET", str(tmp_path / "run"))  # a folder holding the results
    monkeypatch.setenv("HOME", str(tmp_path))
    config = sandbox.SandboxConfig(env_pass=("HOME", "PATH", "EVL_TEST_TARGET"), hidden=(str(results),))
    env, paths = sandbox.agent_env(config, [], sandboxed=True)
    assert env["HOME"] == sandbox.SANDBOX_HOME and env["PATH"] == "/usr/local/bin:/usr/bin:/bin"
    assert env["EVL_TEST_TARGET"] == str(tmp_path / "run") and paths == []  # passed, not bound


@needs_bwrap
def test_run_sandboxed_episode_drives_one_episode_like_the_runner():
    from good_agent import GoodAgent

    from evl_bench.agents import run_sandboxed_episode

    options = {"options": {"split": "val", "episode": 0}}
    actions = run_sandboxed_episode(str(PLUGINS / "good_agent.py") + ":GoodAgent", fake_env.make(TASK), options,
                                    seed=episode_seed(TASK, "val", 0), steps=5)  # fmt: skip
    env, agent = fake_env.make(TASK), GoodAgent()
    obs, info = env.reset(**options)
    agent.reset(obs, info)
    expected = []
    for _ in range(5):
        expected.append(int(agent.act(obs)))
        obs = env.step(expected[-1])[0]
    assert actions == expected


def test_a_sandbox_that_cannot_be_made_mid_run_is_a_benchmark_error(monkeypatch):
    from evl_bench.agents import isolation
    from evl_bench.agents.plugins import resolve
    from evl_bench.runner.episode import Job, run_episode

    def unavailable():
        raise sandbox.SandboxUnavailable("bubblewrap (bwrap) is not installed")

    monkeypatch.setattr(isolation, "require_sandbox", unavailable)  # e.g. a Ray node without bwrap
    job = Job(agent=resolve(str(PLUGINS / "good_agent.py") + ":GoodAgent"), agent_name="good", task_id=TASK,
              task_hash=fake_env.get_task(TASK).spec_hash(), privileged=frozenset(), env_module="fake_env")  # fmt: skip
    rec = run_episode(job, "val", 0)
    assert rec.status == "error" and "SandboxUnavailable" in rec.error  # excluded, re-run by --resume


def test_the_pids_hierarchy_is_found_from_proc_self():
    own = cgroups._own_cgroups("12:pids:/user.slice\n4:cpu,cpuacct:/\n0::/init.scope\n")
    assert own == {"pids": "/user.slice", "cpu": "/", "cpuacct": "/", "": "/init.scope"}
    info = ("40 32 0:37 / /sys/fs/cgroup/pids rw,relatime - cgroup cgroup rw,pids\n"
            "42 32 0:39 /x /sys/fs/cgroup/unified rw - cgroup2 cgroup2 rw\n"
            "23 1 0:2 / / rw - ext4 /dev/vda rw\n")  # fmt: skip
    assert cgroups._mounts(info) == [("cgroup", "/sys/fs/cgroup/pids", "/", {"rw", "pids"}),
                                     ("cgroup2", "/sys/fs/cgroup/unified", "/x", set(["rw"]))]  # fmt: skip
    assert cgroups._group_dir("/sys/fs/cgroup/unified", "/x", "/x/a") == Path("/sys/fs/cgroup/unified/a")


def test_without_a_pids_cgroup_a_root_runner_records_no_process_limit(monkeypatch):
    monkeypatch.setattr(cgroups, "_hierarchy", lambda controller="pids": None)
    monkeypatch.setattr(os, "getuid", lambda: 0)
    assert sandbox.SandboxConfig().as_record()["process_limit"] == "none"
    assert cgroups.SandboxGroup.create(64, 1) is None and cgroups.cpu_limit() == "none"  # the run goes on
    monkeypatch.setattr(os, "getuid", lambda: 1000)
    assert sandbox.SandboxConfig().as_record()["process_limit"] == "rlimit"


def test_the_seccomp_program_is_one_check_per_denied_syscall():
    import struct

    for machine, (arch, numbers) in sandbox.DENIED_SYSCALLS.items():
        prog = [
            struct.unpack("=HBBI", c[0]) for c in struct.iter_unpack("8s", sandbox.seccomp_filter(machine))
        ]
        assert prog[1][3] == arch and len(prog) == 4 + 1 + len(numbers) + 2
        deny = len(prog) - 1
        for i, (_code, jt, _, k) in enumerate(prog[4:-2], start=4):  # every check jumps to the deny
            assert i + 1 + jt == deny and (k in numbers.values() or k == 0x40000000)
    assert sandbox.seccomp_filter("sparc") is None


@needs_bwrap
@pytest.mark.parametrize("bound_above", [False, True], ids=["alone", "under-a-bound-folder"])
def test_a_path_the_host_names_inside_the_results_folder_is_bound_alone(tmp_path, monkeypatch, bound_above):
    """``EVL_RL_CHECKPOINT=results/rl-training/<export>``: the host named it, so the agent reads it
    (read-only), and the rest of the results folder stays invisible, masked or not."""
    named = tmp_path / "results" / "rl-training" / "export"
    named.mkdir(parents=True)
    (named / "policy.zip").write_text("weights")
    (named.parent / "other.zip").write_text("not named")
    kw = {"agent_paths": (str(tmp_path),)} if bound_above else {}
    recs, (seen,) = attack(tmp_path, monkeypatch, "PryingAgent", target=str(named), **kw)
    assert seen["results_listing"] == ["policy.zip"] and seen["wrote"] == "OSError"
    assert seen["parent_listing"] == ["export"]  # its mount point only: not other.zip
    assert recs[1]["status"] == "ok" and not (named / "planted.jsonl").exists()


def _ro_binds(args: list[str]) -> list[str]:
    return [args[i + 1] for i, a in enumerate(args) if a == "--ro-bind" and args[i + 1] == args[i + 2]]


def test_only_a_path_spelled_inside_the_results_folder_is_bound_there(tmp_path, monkeypatch):
    """Not a link elsewhere that leads in (a plugin's checkout can ship one), nor one inside a
    round's secret folder, nor one holding a hidden folder, nor the results folder itself."""
    results, secrets = tmp_path / "results", tmp_path / "results" / "secrets"
    export = results / "rl-training" / "export"
    for d in (export, secrets, tmp_path / "plugin"):
        d.mkdir(parents=True, exist_ok=True)
    (tmp_path / "plugin" / "ckpt").symlink_to(export)
    (tmp_path / "plugin" / "round").symlink_to(secrets)
    (results / "via").symlink_to(tmp_path / "plugin")  # in the folder, then out through a link
    config = sandbox.SandboxConfig(hidden=(str(results), str(secrets)), results=str(results),
                                   env_pass=("EVL_TEST_TARGET",))  # fmt: skip
    monkeypatch.chdir(tmp_path)
    cases = {
        "results/rl-training/export": [export],
        str(export) + "/": [export],
        "results/rl-training/../rl-training/export": [export],
        "plugin/ckpt": [],
        "results/via/ckpt": [],
        "plugin/round": [],
        "results/secrets": [],
        "results": [],
        str(tmp_path): [],
    }
    for value, expected in cases.items():
        monkeypatch.setenv("EVL_TEST_TARGET", value)
        assert sandbox.agent_env(config, [], sandboxed=True)[1] == expected, value
    # and bwrap_command itself binds alone only what lies in the results folder and in no other
    args = sandbox.bwrap_command(
        ["true"], config, [], {}, named=[export, secrets / "x", secrets, results, tmp_path]
    )
    assert [b for b in _ro_binds(args) if b.startswith(str(tmp_path))] == [str(export)]


def test_a_named_path_stays_bound_under_a_results_folder_listed_twice(tmp_path):
    results = tmp_path / "results"
    export = results / "rl-training" / "export"
    export.mkdir(parents=True)
    (results / "secrets").mkdir()
    config = sandbox.SandboxConfig(hidden=(str(results / "secrets"), str(results), str(results)),
                                   results=str(results))  # fmt: skip
    args = sandbox.bwrap_command(["true"], config, [tmp_path], {}, named=[export])
    tmpfs = [args[i + 1] for i, a in enumerate(args) if a == "--tmpfs"]
    assert tmpfs.count(str(results)) == 1 and str(results / "secrets") not in tmpfs  # the outer mask only
    mask, bound = args.index(str(results)), args.index(str(export))
    assert mask < bound < args.index("--remount-ro", mask) and str(export) in _ro_binds(args)
