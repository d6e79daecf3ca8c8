"""The EVAL environment on the tiny tasks (tiny houses, 32x32 images, few refinement iterations)."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evl_bench.env as evl
from evl_bench.actions import ANNOTATE, COLLECT, MOVE_FORWARD, ROTATE_LEFT

pytestmark = pytest.mark.render

TASK = "evl/TinyFixedSteps-v0"
SCRIPT = [MOVE_FORWARD, ROTATE_LEFT, COLLECT, MOVE_FORWARD, ANNOTATE, ROTATE_LEFT, MOVE_FORWARD, COLLECT]


def run_script(env, actions, split="val", episode=0):
    obs, info = env.reset(options={"split": split, "episode": episode})
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((r, dict(info["reward_terms"]), info["miou"], term, trunc))
        if term or trunc:
            break
    return out, info


@pytest.fixture(scope="module")
def env():
    e = evl.make(TASK)
    yield e
    e.close()


def test_check_env_passes():
    check_env(evl.make(TASK).unwrapped, skip_render_check=True)


def test_gymnasium_make_uses_the_registry():
    import gymnasium

    e = gymnasium.make(TASK)
    assert e.unwrapped.task.task_id == TASK


def test_same_address_same_episode(env):
    a1, _ = run_script(env, SCRIPT)
    ep = env.unwrapped.episode
    refs1, start1 = list(ep.reference_poses), ep.bodies[0].visited[0].copy()
    other = evl.make(TASK)
    a2, _ = run_script(other, SCRIPT)
    assert a1 == a2  # rewards, reward terms, mIoU, termination flags, step by step
    ep2 = other.unwrapped.episode
    assert refs1 == ep2.reference_poses
    assert np.array_equal(start1, ep2.bodies[0].visited[0])
    assert np.array_equal(ep._ref_labels, ep2._ref_labels)


def test_different_episodes_differ(env):
    env.reset(options={"split": "val", "episode": 0})
    r0 = list(env.unwrapped.episode.reference_poses)
    env.reset(options={"split": "val", "episode": 1})
    assert env.unwrapped.episode.reference_poses != r0


def test_reference_views_within_radius_and_navigable(env):
    env.reset(options={"split": "val", "episode": 0})
    ep = env.unwrapped.episode
    nav, start = ep.world.nav, ep.bodies[0].pose
    field = nav.geodesic_from(start.xy)
    assert len(ep.reference_poses) == env.unwrapped.task.n_reference
    for p in ep.reference_poses:
        assert nav.is_navigable(p.xy)
        r, c = nav.world_to_cell(p.xy)
        assert field[r, c] <= env.unwrapped.task.reference_radius_m + 1e-6


def test_counters_training_set_and_reward_terms(env):
    obs, info = env.reset(options={"split": "val", "episode": 0})
    ep = env.unwrapped.episode
    seg = ep._segmenter
    n0 = seg.num_samples
    assert n0 == 1 and info["n_annotations"] == 0
    assert info["unknown_fraction"] == 0.0  # P_0 is the first view's ground truth
    eps = env.unwrapped.task.rewards.eps_ann
    before = ep.scores["miou_top10"]
    _, r, *_, info = env.step(ANNOTATE)
    t = info["reward_terms"]
    assert info["n_annotations"] == 1 and seg.num_samples == n0 + 1
    assert t["annotation_penalty"] == -eps and t["exploration"] == 0.0
    assert t["perception"] == pytest.approx(ep.scores["miou_top10"] - before)
    assert r == pytest.approx(sum(t.values()))
    _, r, *_, info = env.step(COLLECT)
    assert info["n_collects"] == 1 and seg.num_samples == n0 + 2
    assert info["reward_terms"]["annotation_penalty"] == 0.0
    _, r, *_, info = env.step(ROTATE_LEFT)
    t = info["reward_terms"]
    assert t["perception"] == 0.0 and seg.num_samples == n0 + 2
    # The agent stood on one spot for 3 steps, rotating does not move it: a - b * 1 = 0.
    assert t["exploration"] == pytest.approx(0.0, abs=1e-12)


def test_fixed_steps_ends_exactly_at_max_steps(env):
    env.reset(options={"split": "val", "episode": 1})
    n = env.unwrapped.task.max_steps
    for i in range(n):
        _, r, term, trunc, info = env.step(ROTATE_LEFT)
        assert trunc == (i == n - 1) and not term  # a fixed number of steps is a time limit
    s = info["episode_summary"]
    assert s.n_steps == n and info["reward_terms"]["final"] == pytest.approx(
        s.metrics["miou_top10"] - env.unwrapped.episode.miou0
    )
    assert s.curve[0]["step"] == 0 and s.curve[-1]["step"] == n
    assert s.protocol == env.unwrapped.task.protocol and s.task_hash == env.unwrapped.task.spec_hash()
    with pytest.raises(RuntimeError):
        env.step(ROTATE_LEFT)


def test_fixed_budget_ends_at_the_budget():
    e = evl.make("evl/TinyFixedBudget-v0")
    e.reset(options={"split": "val", "episode": 0})
    budget = e.unwrapped.task.max_annotations
    for i in range(budget):
        _, _, term, trunc, info = e.step(ANNOTATE)
        assert term == (i == budget - 1) and not trunc
    assert info["episode_summary"].n_annotations == budget


def test_fixed_budget_is_truncated_at_the_action_cap():
    e = evl.make("evl/TinyFixedBudget-v0", max_steps=3)
    e.reset(options={"split": "val", "episode": 0})
    outs = [e.step(ROTATE_LEFT)[2:4] for _ in range(3)]
    assert outs == [(False, False), (False, False), (False, True)]


def test_invalid_action_is_a_clear_error(env):
    env.reset(options={"split": "val", "episode": 0})
    for bad in (7, -1, 2.5, "MoveForward", np.array([1]), np.uint64(1)):
        with pytest.raises(
            ValueError, match=r"invalid action .*not in the action space Discrete\(7\).*0 MoveForward"
        ):
            env.step(bad)


def test_privileged_information_only_when_declared():
    plain = evl.make(TASK)
    obs, info = plain.reset(options={"split": "val", "episode": 0})
    assert "pose" not in obs and "depth" not in obs and "floor_plan" not in info and "start_pose" not in info
    priv = evl.make(TASK, privileged={"pose", "depth", "floor_plan"})
    obs, info = priv.reset(options={"split": "val", "episode": 0})
    assert obs["pose"].shape == (3,) and obs["depth"].shape == obs["image"].shape[:2]
    assert info["floor_plan"]["free"].dtype == bool and len(info["start_pose"]) == 3
    for _ in range(priv.unwrapped.task.max_steps):
        *_, term, trunc, info = priv.step(ROTATE_LEFT)
    assert info["episode_summary"].privileged == ["depth", "floor_plan", "pose"]
    with pytest.raises(ValueError, match="unknown privileged"):
        evl.make(TASK, privileged={"ground_truth"})


def test_collision_leaves_the_agent_in_place(env):
    env.reset(options={"split": "val", "episode": 0})
    ep = env.unwrapped.episode
    for _ in range(60):  # walk forward until a wall blocks
        before = ep.bodies[0].pose
        _, _, term, trunc, info = env.step(MOVE_FORWARD)
        if info["collided"] or term:
            break
    if info["collided"]:
        assert ep.bodies[0].pose == before


def test_random_training_episodes_are_seeded():
    e = evl.make(TASK)
    e.reset(seed=3)
    a = (e.unwrapped.episode.house_seed, e.unwrapped.episode.start_index)
    e.reset(seed=3)
    assert (e.unwrapped.episode.house_seed, e.unwrapped.episode.start_index) == a


def test_parallel_env_api_and_shared_budget():
    from pettingzoo.test import parallel_api_test

    from evl_bench.env import fixed_steps_v0

    penv = evl.make_parallel("evl/TinyFixedSteps-v0", num_agents=2)
    parallel_api_test(penv, num_cycles=5)
    obs, infos = penv.reset(seed=0, options={"split": "val", "episode": 0})
    assert set(obs) == {"agent_0", "agent_1"}
    _, rewards, terms, truncs, infos = penv.step({"agent_0": ANNOTATE, "agent_1": ANNOTATE})
    assert infos["agent_0"]["n_annotations"] == 2 == infos["agent_1"]["n_annotations"]
    assert penv.episode._segmenter.num_samples == 3
    assert fixed_steps_v0.metadata["name"] == "fixed_steps_v0"


def test_parallel_env_seed_test():
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: evl.make_parallel("evl/TinyFixedSteps-v0", num_agents=2), num_cycles=5)


def test_the_documented_random_policy_example_runs():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parent.parent / "docs" / "examples" / "random_policy.py"
    out = subprocess.run([sys.executable, str(script), TASK], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"{TASK}: 12 steps" in out.stdout and "final mIoU" in out.stdout


def test_parallel_env_shares_one_budget_and_only_body_0_gets_ground_truth():
    from evl_bench.taxonomy import UNKNOWN

    penv = evl.make_parallel("evl/TinyFixedBudget-v0", num_agents=2)
    obs, _ = penv.reset(seed=0, options={"split": "val", "episode": 0})
    assert (obs["agent_1"]["propagated"] == UNKNOWN).all() and (obs["agent_0"]["propagated"] != UNKNOWN).all()
    budget = penv.task.max_annotations  # 3
    _, _, terms, _, infos = penv.step({"agent_0": ANNOTATE, "agent_1": ANNOTATE})
    assert infos["agent_0"]["n_annotations"] == 2 and not terms["agent_0"]
    _, rewards, terms, _, infos = penv.step({"agent_0": ANNOTATE, "agent_1": ANNOTATE})
    assert infos["agent_1"]["n_annotations"] == budget and terms["agent_0"] and terms["agent_1"]
    assert infos["agent_1"]["reward_terms"]["annotation_penalty"] == 0.0  # its Annotate came too late
