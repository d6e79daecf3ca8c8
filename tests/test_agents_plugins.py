"""Agent protocol, plugin loading by the three routes, process isolation, and check_agent."""

from __future__ import annotations

import importlib
import time
from pathlib import Path

import numpy as np
import pytest

from evl_bench.agents.base import AgentSpecError, agent_problems, validate_agent
from evl_bench.agents.isolation import AgentError, AgentProcess, AgentTimeout, InvalidAction, check_plain
from evl_bench.agents.plugins import PluginError, list_agents, load_agent, load_factory, resolve
from evl_bench.runner.commands import describe_agents
from evl_bench.test import AgentCheckError, check_agent

PLUGINS = Path(__file__).parent / "plugins"

import fake_env  # noqa: E402 (on sys.path through conftest.py)
from good_agent import GoodAgent  # noqa: E402

OBS = {"image": np.zeros((4, 4, 3), np.uint8), "segmentation": np.full((4, 4), 255, np.uint8), "collided": 0}


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """Install entry points 'ep-good' and 'ep-broken' through a dist-info folder on sys.path."""
    dist = tmp_path / "evl_test_plugins-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: evl-test-plugins\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[evl_bench.agents]\nep-good = good_agent:GoodAgent\nep-broken = broken_import:BrokenAgent\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    return tmp_path


# --- protocol ---------------------------------------------------------------------------------


def test_protocol_problems_are_all_listed():
    from not_an_agent import BadPrivileged, NoAct

    assert agent_problems(NoAct()) == ["missing method act()"]
    problems = agent_problems(BadPrivileged())
    assert len(problems) == 3
    assert (
        "name must be" in problems[0] and "['ground_truth']" in problems[1] and "deterministic" in problems[2]
    )
    with pytest.raises(AgentSpecError, match="BadPrivileged is not a valid evl-bench agent"):
        validate_agent(BadPrivileged())


def test_observation_keys_are_optional_and_checked():
    from good_agent import GoodAgent, ImageOnlyAgent

    assert agent_problems(GoodAgent()) == agent_problems(ImageOnlyAgent()) == []
    bad = ImageOnlyAgent()
    bad.observation_keys = frozenset({"image", "ground_truth"})
    assert agent_problems(bad) == [
        "observation_keys has unknown entries ['ground_truth']; allowed: "
        "['bald', 'collided', 'depth', 'features', 'image', 'pose', 'propagated', 'segmentation', 'uncertainty']"
    ]


# --- the three routes -------------------------------------------------------------------------


def test_resolve_routes(installed):
    file_ref = resolve(str(PLUGINS / "good_agent.py") + ":PoseAgent")
    assert (file_ref.kind, file_ref.attr) == ("file", "PoseAgent") and Path(file_ref.target).is_absolute()
    assert resolve(str(PLUGINS / "raising_agent.py")).attr is None
    assert resolve("good_agent:GoodAgent") == resolve("good_agent:GoodAgent")
    assert resolve("good_agent:GoodAgent").kind == "module"
    assert resolve("ep-good").kind == "entry-point"
    with pytest.raises(PluginError, match="does not exist"):
        resolve("no/such/agent.py")


def test_load_by_file_path():
    assert load_agent(str(PLUGINS / "raising_agent.py")).name == "raiser"  # the one class in the file
    assert load_agent(str(PLUGINS / "good_agent.py") + ":PoseAgent").name == "pose-user"
    with pytest.raises(
        PluginError, match="several agent classes \\(GoodAgent, PoseAgent, GatedAgent, ImageOnlyAgent\\)"
    ):
        load_agent(str(PLUGINS / "good_agent.py"))
    with pytest.raises(PluginError, match="defines no agent class \\(classes: NoAct, BadPrivileged\\)"):
        load_agent(str(PLUGINS / "not_an_agent.py"))


def test_load_by_module_and_class():
    assert load_agent("good_agent:GoodAgent").name == "good"
    with pytest.raises(PluginError, match="no attribute 'Nope' .*defines: GoodAgent, PoseAgent, GatedAgent"):
        load_agent("good_agent:Nope")
    with pytest.raises(PluginError, match="no module named 'evl_no_such_package'; is the package installed"):
        load_agent("evl_no_such_package.agent:Agent")
    with pytest.raises(AgentSpecError, match="missing method act"):
        load_agent("not_an_agent:NoAct")


def test_load_by_entry_point(installed):
    names = [e.name for e in list_agents()]
    assert "ep-good" in names and "ep-broken" in names
    assert load_agent("ep-good").name == "good"
    with pytest.raises(PluginError, match="no installed agent named 'nope' \\(installed: .*ep-good"):
        load_agent("nope")


@pytest.mark.parametrize("ref", ["ep-broken", "broken_import:BrokenAgent", str(PLUGINS / "broken_import.py")])
def test_broken_plugin_shows_its_traceback(installed, ref):
    with pytest.raises(PluginError) as err:
        load_factory(ref)
    msg = str(err.value)
    assert "broken_import.py" in msg and "No module named 'evl_bench_no_such_dependency'" in msg
    assert "importlib" not in msg  # the plugin's frames, not the loader's


def test_agents_listing_marks_broken_plugins(installed):
    rows = {r["name"]: r for r in describe_agents()}
    assert rows["ep-good"]["status"] == "ok" and rows["ep-good"]["privileged"] == "-"
    assert rows["ep-good"]["deterministic"] == "yes" and rows["ep-good"]["distribution"] == "evl-test-plugins"
    assert (
        rows["ep-broken"]["status"] == "broken"
        and "evl_bench_no_such_dependency" in rows["ep-broken"]["error"]
    )


# --- isolation --------------------------------------------------------------------------------


def test_check_plain_rejects_live_objects():
    check_plain({"a": [1, 2.0, "x", None], "b": np.zeros(3), "c": np.float32(1)})
    with pytest.raises(TypeError, match=r"info\['env'\]: a FakeEnv may not be sent"):
        check_plain({"env": fake_env.make("fake/Tiny-v0")}, "info")
    with pytest.raises(TypeError, match="object arrays"):
        check_plain(np.array([object()]))


def test_agent_process_round_trip():
    with AgentProcess(str(PLUGINS / "random_agent.py") + ":SamplingAgent") as proc:
        assert (proc.info.name, proc.info.privileged, proc.info.deterministic) == (
            "sampler",
            frozenset(),
            False,
        )
        runs = []
        for _ in range(2):
            proc.reset(OBS, {}, seed=123)
            runs.append([proc.act(OBS) for _ in range(8)])
        assert runs[0] == runs[1]  # seeded per episode in the agent's process
        np.random.seed(123)
        assert runs[0] == [int(np.random.randint(0, 7)) for _ in range(8)]
    assert not proc.alive


def test_agent_process_failures():
    with AgentProcess(str(PLUGINS / "raising_agent.py")) as proc:
        proc.reset(OBS, {}, seed=0)
        assert [proc.act(OBS), proc.act(OBS)] == [1, 2]
        with pytest.raises(AgentError, match="(?s)act\\(\\) raised.*raising_agent.py.*ValueError: boom"):
            proc.act(OBS)
    with AgentProcess(str(PLUGINS / "invalid_action_agent.py") + ":StringActionAgent") as proc:
        proc.reset(OBS, {}, seed=0)
        with pytest.raises(InvalidAction, match="returned 'left'"):
            proc.act(OBS)
    with AgentProcess(str(PLUGINS / "hanging_agent.py"), step_timeout=1.0) as proc:
        proc.reset(OBS, {}, seed=0)
        proc.act(OBS)
        with pytest.raises(AgentTimeout, match="did not answer act\\(\\) within 1 s"):
            proc.act(OBS)
        assert not proc.alive
    with pytest.raises(AgentError, match="evl_bench_no_such_dependency"):
        AgentProcess(str(PLUGINS / "broken_import.py")).start()


# --- check_agent ------------------------------------------------------------------------------


GOOD_REF = str(PLUGINS / "good_agent.py") + ":GoodAgent"


def test_check_agent_passes_good_agents():
    report = check_agent(GOOD_REF, env_module_name="fake_env")
    assert len(report.actions) == fake_env.TASKS["fake/Tiny-v0"].max_steps
    assert (report.task, report.split, report.episode) == ("fake/Tiny-v0", "val", 0)
    assert report.where == "in its own process, sandboxed"
    assert len(report.times.act_s) == len(report.actions) and report.times.act_max_s < report.step_timeout_s
    from random_agent import SamplingAgent

    from evl_bench.agents.sandbox import SandboxConfig

    unsandboxed = check_agent(GOOD_REF, env_module_name="fake_env", sandbox=SandboxConfig(mode="process"))
    assert unsandboxed.where == "in its own process" and unsandboxed.actions == report.actions
    report = check_agent(SamplingAgent(), env_module_name="fake_env", steps=5)
    assert len(report.actions) == 5 and report.where == "in this process"


class SlowAgent(GoodAgent):
    def act(self, observation):
        time.sleep(0.05)
        return super().act(observation)


@pytest.mark.parametrize(
    "ref, kwargs, message",
    [
        ("invalid_action_agent.py:InvalidActionAgent", {}, "returned 7 at step 2"),
        ("random_agent.py:UnseededAgent", {}, "not reproducible"),
        ("random_agent.py:FalselyDeterministicAgent", {}, "declares deterministic = True but another seed"),
        ("not_an_agent.py:NoAct", {}, "missing method act"),
        ("broken_import.py", {}, "evl_bench_no_such_dependency"),
        ("good_agent.py:GoodAgent", {"task": "fake/Nope-v0"}, "unknown task 'fake/Nope-v0'"),
        ("good_agent.py:GoodAgent", {"split": "train"}, "no split 'train'.*split='val'"),
        ("good_agent.py:GoodAgent", {"episode": 99}, "has episodes 0..5, not 99"),
    ],
)
def test_check_agent_finds_problems(ref, kwargs, message):
    with pytest.raises(AgentCheckError, match=message):
        check_agent(str(PLUGINS / ref), env_module_name="fake_env", **kwargs)


def test_check_agent_times_each_call_against_the_limit():
    limit = r"act\(\) at step 1 took 0.\d s; the runner allows 0.01 s per call"
    with pytest.raises(AgentCheckError, match=limit):
        check_agent(SlowAgent(), env_module_name="fake_env", step_timeout=0.01)


def test_agents_of_one_package_have_different_code_identities():
    """The five baselines come from one package: their identities still differ (the hash covers what
    loads each), so the relabel check never takes one for another's relabelled copy."""
    from evl_bench.agents.plugins import code_identity

    names = ["random", "rotate", "bounce", "frontier", "space-filler"]
    hashes = {code_identity(n, n)["sha256"] for n in names}
    assert len(hashes) == 5
    assert code_identity("bounce", "x")["sha256"] == code_identity("bounce", "y")["sha256"]  # not the name
