"""The env behaves the way Gymnasium, PettingZoo and SB3 users expect: many envs per process (each
owns its scene), registration, spec, rendering, vector envs, the PettingZoo module shape."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest

import evl_bench.env as evl
from evl_bench.env import view
from evl_bench.env.actions import ANNOTATE, COLLECT, MOVE_FORWARD, ROTATE_LEFT, ROTATE_RIGHT
from evl_bench.world.draw import label_colors

pytestmark = pytest.mark.render

TASK = "evl/TinyFixedSteps-v0"
SCRIPT = [MOVE_FORWARD, ROTATE_LEFT, COLLECT, MOVE_FORWARD, ANNOTATE, ROTATE_RIGHT, MOVE_FORWARD, COLLECT]


def _record(obs, reward=None, info=None):
    """Everything an agent or a trainer sees at one step, wall-clock timing left out."""
    info = {k: v for k, v in (info or {}).items() if k != "episode_summary"}
    return {k: np.asarray(v).copy() for k, v in obs.items()}, reward, info


def _same(a, b) -> bool:
    (obs_a, r_a, i_a), (obs_b, r_b, i_b) = a, b
    return (
        obs_a.keys() == obs_b.keys()
        and all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)
        and (
            r_a,
            i_a,
        )
        == (r_b, i_b)
    )


def test_two_envs_on_different_houses_stepped_interleaved_see_what_each_sees_alone():
    def alone(episode):
        env = evl.make(TASK)
        out = [_record(*env.reset(options={"split": "val", "episode": episode})[:1])]
        for a in SCRIPT:
            obs, r, _, _, info = env.step(a)
            out.append(_record(obs, r, info))
        env.close()
        return out

    solo = [alone(0), alone(1)]
    envs = [evl.make(TASK), evl.make(TASK)]
    both = [[_record(*e.reset(options={"split": "val", "episode": i})[:1])] for i, e in enumerate(envs)]
    assert envs[0].episode.house_seed != envs[1].episode.house_seed
    for a in SCRIPT:
        for e, out in zip(envs, both, strict=True):
            obs, r, _, _, info = e.step(a)
            out.append(_record(obs, r, info))
    for s, b in zip(solo, both, strict=True):
        assert len(s) == len(b) and all(_same(x, y) for x, y in zip(s, b, strict=True))
    assert not np.array_equal(both[0][0][0]["image"], both[1][0][0]["image"])
    for e in envs:
        e.close()


# --- Gymnasium: registration, spec, metadata, rendering, vector envs ---------------------------------


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_import_evl_bench_registers_the_ids_without_torch_or_sapien():
    out = _python(
        "import sys, gymnasium, evl_bench\n"
        "assert 'evl/FixedSteps-v0' in gymnasium.registry and 'evl/FixedBudget-v0' in gymnasium.registry\n"
        "print(sorted(m for m in ('torch', 'sapien', 'scipy', 'matplotlib') if m in sys.modules))"
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


def test_gymnasium_make_with_the_module_prefix_imports_and_makes():
    out = _python(
        "import gymnasium\n"
        "env = gymnasium.make('evl_bench:evl/TinyFixedSteps-v0')\n"
        "print(env.spec.id, env.unwrapped.task.task_id)"
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == [TASK, TASK]


def test_evl_make_returns_the_env_with_its_spec():
    env = evl.make(TASK, privileged={"pose"}, max_steps=3)
    assert env.spec.id == TASK and env.spec.kwargs == {"task": TASK, "privileged": ["pose"], "max_steps": 3}
    again = gymnasium.make(gymnasium.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.task == env.task and again.unwrapped.privileged == env.privileged
    assert evl.make(TASK).spec == gymnasium.spec(TASK)
    assert env.metadata["render_modes"] == ["rgb_array"] and env.metadata["render_fps"] > 0


def test_rgb_array_render_shows_the_view_the_segmentation_and_the_map():
    env = gymnasium.make(TASK, render_mode="rgb_array")
    assert env.unwrapped.render() is None  # before reset
    obs, _ = env.reset(options={"split": "val", "episode": 0})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (256, 3 * 256 + 2 * 4, 3)
    assert np.array_equal(frame[:, :256], view.fit_square(obs["image"], 256))  # first-person view
    assert np.array_equal(frame[:, 260:516], view.fit_square(label_colors(obs["segmentation"]), 256))
    env.step(MOVE_FORWARD)
    env.step(ROTATE_LEFT)
    after = env.render()
    assert not np.array_equal(after[:, 520:], frame[:, 520:])  # the map shows the new pose and the path
    with pytest.raises(ValueError, match="render_mode must be one of"):
        evl.make(TASK, render_mode="human")


def test_map_panel_draws_the_path_and_the_pose():
    free = np.ones((20, 40), bool)
    free[:, 0] = False
    img = view.map_panel(
        free, origin=(0.0, 0.0), cell=0.1, paths=[[(0.5, 0.5), (3.5, 0.5)]], poses=[(3.5, 0.5, 0.0)]
    )
    assert img.shape == (256, 256, 3)
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert tuple(view.BODY_COLOURS[0]) in colours and tuple(view.FREE) in colours and (0, 0, 0) in colours


def _step_vector(venv, n_steps=2):
    obs, _ = venv.reset(seed=[1, 2])
    for _ in range(n_steps):
        obs, rewards, *_ = venv.step(np.array([MOVE_FORWARD, ROTATE_LEFT]))
    return obs, rewards


def test_make_vec_sync_steps_several_envs():
    venv = gymnasium.make_vec(TASK, num_envs=2, vectorization_mode="sync")
    obs, rewards = _step_vector(venv)
    assert obs["image"].shape == (2, 32, 32, 3) and rewards.shape == (2,)
    venv.close()


def test_make_vec_async_with_spawned_workers():
    venv = gymnasium.make_vec(
        TASK, num_envs=2, vectorization_mode="async", vector_kwargs={"context": "spawn"}
    )
    obs, rewards = _step_vector(venv)
    assert obs["image"].shape == (2, 32, 32, 3) and rewards.shape == (2,)
    venv.close()


def test_forked_workers_after_an_episode_fail_clearly_instead_of_hanging():
    evl.make(TASK).reset(options={"split": "val", "episode": 0})  # torch and SAPIEN now run here
    venv = gymnasium.make_vec(TASK, num_envs=1, vectorization_mode="async", vector_kwargs={"context": "fork"})
    with (
        pytest.warns(UserWarning),
        pytest.raises(RuntimeError, match="use .*'spawn'|start worker processes with the 'spawn'"),
    ):
        venv.reset(seed=0)
    venv.close(terminate=True)


def _sb3_fns(n):
    """The prefix makes a worker process import evl_bench (which registers the ids) by itself."""
    return [lambda: gymnasium.make(f"evl_bench:{TASK}") for _ in range(n)]


def test_sb3_dummy_vec_env_with_several_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv(_sb3_fns(2))
    venv.seed(5)
    venv.reset()
    obs, rewards, dones, infos = venv.step(np.array([MOVE_FORWARD, ROTATE_LEFT]))
    assert obs["image"].shape == (2, 32, 32, 3) and len(infos) == 2
    venv.close()


@pytest.mark.slow
def test_sb3_subproc_vec_env_with_several_envs():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv(_sb3_fns(2))  # SB3's default start method (forkserver)
    venv.seed(5)
    venv.reset()
    obs, rewards, dones, infos = venv.step(np.array([MOVE_FORWARD, ROTATE_LEFT]))
    assert obs["image"].shape == (2, 32, 32, 3) and len(infos) == 2
    venv.close()


# --- PettingZoo: module shape, AEC and parallel API tests, seeds ----------------------------------


def _tiny_module(name: str):
    import importlib

    module = importlib.import_module(f"evl_bench.env.{name}")
    return module.metadata, module.env, module.raw_env, module.parallel_env


TINY = _tiny_module("tiny_fixed_steps_v0")
TINY_BUDGET = _tiny_module("tiny_fixed_budget_v0")


def test_task_modules_have_the_pettingzoo_shape():
    from pettingzoo import AECEnv, ParallelEnv
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    from evl_bench.env import fixed_budget_v0, fixed_steps_v0, tiny_fixed_budget_v0, tiny_fixed_steps_v0

    for module, task in (
        (fixed_steps_v0, "evl/FixedSteps-v0"),
        (fixed_budget_v0, "evl/FixedBudget-v0"),
        (tiny_fixed_steps_v0, TASK),
        (tiny_fixed_budget_v0, "evl/TinyFixedBudget-v0"),
    ):
        name = module.__name__.rsplit(".", 1)[1]
        aec = module.env(render_mode="rgb_array")
        assert isinstance(aec, AECEnv) and isinstance(aec, OrderEnforcingWrapper)
        assert (
            aec.metadata["name"] == name == module.metadata["name"]
            and aec.unwrapped.render_mode == "rgb_array"
        )
        raw = module.raw_env(num_agents=3)
        assert isinstance(raw, parallel_to_aec_wrapper) and raw.possible_agents == [
            "agent_0",
            "agent_1",
            "agent_2",
        ]
        par = module.parallel_env(render_mode="rgb_array")
        assert isinstance(par, ParallelEnv) and par.task.task_id == task and par.metadata["name"] == name


def test_pettingzoo_api_test_on_the_aec_env():
    from pettingzoo.test import api_test

    metadata, env, raw_env, parallel_env = TINY
    api_test(env(), num_cycles=14)  # past the end of the 12-step episode


def test_pettingzoo_parallel_api_and_seed_tests_through_the_episode_end():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    metadata, env, raw_env, parallel_env = TINY
    parallel_api_test(parallel_env(), num_cycles=14)
    parallel_seed_test(lambda: parallel_env(), num_cycles=14)  # the final infos repeat exactly too


def test_pettingzoo_api_tests_on_the_tiny_fixed_budget_module():
    from pettingzoo.test import api_test, parallel_api_test

    metadata, env, raw_env, parallel_env = TINY_BUDGET
    api_test(env(max_steps=6), num_cycles=8)  # past the (shortened) action cap
    parallel_api_test(parallel_env(max_steps=6), num_cycles=8)


def test_pettingzoo_time_limits_and_reset_infos():
    metadata, env, raw_env, parallel_env = TINY
    par = parallel_env(num_agents=2)
    _, infos = par.reset(seed=3, options={"split": "val", "episode": 1})
    address = evl.get_task(TASK).episode_address("val", 1)
    for info in infos.values():
        assert (info["seed"], info["split"], info["episode"]) == (3, "val", 1)
        assert (info["house_seed"], info["start_index"]) == address
    for _ in range(12):
        _, _, terms, truncs, _ = par.step({a: np.array(ROTATE_LEFT) for a in par.agents})
    assert terms == {"agent_0": False, "agent_1": False} and truncs == {"agent_0": True, "agent_1": True}
    par.close()


def test_aec_and_parallel_render_every_agent_and_the_map():
    metadata, env, raw_env, parallel_env = TINY
    aec = env(num_agents=2, render_mode="rgb_array")
    aec.reset(seed=0, options={"split": "val", "episode": 0})
    frame = aec.render()
    assert frame.shape == (256, 3 * 256 + 2 * 4, 3)
    par = parallel_env(num_agents=3, render_mode="rgb_array")
    assert par.render() is None
    par.reset(seed=0, options={"split": "val", "episode": 0})
    assert par.render().shape == (256, 4 * 256 + 3 * 4, 3)
    assert metadata["render_fps"] == par.metadata["render_fps"] > 0
