"""Route (a) of issue 40: the movement-only pretraining (``explore_pretrain`` on the explore env) and its
weight transfer into the full model. The fake-env tests are fast; the ``render`` ones use the real
explore env on ``evl/TinyFixedSteps-v0`` (32x32, tiny houses)."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch
from sb3_contrib import RecurrentPPO

import evl_bench.env as evl
from evl_bench.actions import ANNOTATE, COLLECT, NUM_MOVES
from evl_bench.env.coverage import ReferenceCoverage, voxels
from evl_bench.env.explore import ExploreEnv
from evl_bench.env.explore import make as make_explore
from evl_bench.loader import load_ref
from evl_bench.rl.agent import RLAgent
from evl_bench.rl.checkpoints import (
    TRANSFER,
    RunSetupError,
    explore_tag,
    export_policy,
    load_policy,
    lr_text,
    steps_tag,
)
from evl_bench.rl.mover import PretrainedMover, keep_mover, policy_digest
from evl_bench.rl.train import (
    EXPLORE_ENV_FACTORY,
    TASK_ENV_FACTORY,
    env_factory_ref,
    init_from_export,
    make_config,
    make_model,
    make_vec_env,
    train,
)
from evl_bench.rl.transfer import (
    BOUNCE_VAL_RATES,
    action_probabilities,
    perception_biases,
    reference_observation,
    transfer_state,
)
from evl_bench.rl.variants import VARIANTS, get_variant, network, pretraining_for, pretraining_mismatch
from evl_bench.taxonomy import UNKNOWN

FAKE = "tests.rl_fake_env:make"
TASK = "evl/TinyFixedSteps-v0"


pytestmark = pytest.mark.usefixtures("rl_test_backbone")


def fake(tmp_path, name, **changes):
    return make_config(
        "tiny",
        **{"env_factory": FAKE, "out_dir": str(tmp_path / name), "device": "cpu", "n_envs": 1, **changes},
    )


def head_logits(policy, obs: dict[str, np.ndarray]) -> np.ndarray:
    """The raw logits of the policy's head (its action net's output) at an episode's start."""
    seen: list[torch.Tensor] = []
    hook = policy.action_net.register_forward_hook(lambda _m, _i, out: seen.append(out.detach()))
    action_probabilities(policy, obs)
    hook.remove()
    return seen[0][0].numpy().astype(np.float64)


# -- env factory -------------------------------------------------------------------------------------
def test_the_pretraining_variant_trains_on_the_explore_env_by_default():
    assert env_factory_ref(make_config("tiny", variant="explore_pretrain")) == EXPLORE_ENV_FACTORY
    assert env_factory_ref(make_config("tiny", variant="full")) == TASK_ENV_FACTORY
    assert env_factory_ref(make_config("tiny", variant="explore_pretrain", env_factory=FAKE)) == FAKE


# -- weight transfer ---------------------------------------------------------------------------------
def test_transfer_keeps_the_movement_logits_and_sets_the_perception_rates(tmp_path):
    train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=64))
    export_policy(tmp_path / "pre", tmp_path / "pre-export")  # float16, as committed
    pre = load_policy(tmp_path / "pre-export" / "policy.zip")
    assert pre.action_space.n == NUM_MOVES
    summary = train(fake(tmp_path, "ft", total_timesteps=32), init_from=tmp_path / "pre-export")
    assert summary["timesteps"] == 32  # a new run: its steps count from 0
    meta = json.loads((tmp_path / "ft" / "rl_meta.json").read_text())["initialised_from"]
    assert meta["variant"] == "explore_pretrain" and meta["num_timesteps"] == 64
    export_policy(tmp_path / "ft", tmp_path / "ft-export")
    name = json.loads((tmp_path / "ft-export" / "rl_meta.json").read_text())["name"]
    assert name == "rl-full-explore0k-0k"  # not rl-full-0k: another agent than the original run's
    # a fine-tuning continued from its export (its folder lost) keeps the pretraining in its name
    train(fake(tmp_path, "ft-more", total_timesteps=64), init_from=tmp_path / "ft-export")
    export_policy(tmp_path / "ft-more", tmp_path / "ft-more-export")
    more = json.loads((tmp_path / "ft-more-export" / "rl_meta.json").read_text())
    assert more["name"] == "rl-full-explore0k-0k" and more["exported_from"]["num_timesteps"] == 64
    # the fine-tuned run's first weights: transfer again into a fresh model, without training
    cfg = fake(tmp_path, "ft2")
    model = make_model(cfg, make_vec_env(cfg))
    init_from_export(model, tmp_path / "pre-export", cfg, tmp_path / "ft2")
    full = model.policy
    full.set_training_mode(False)
    assert full.action_space.n == 7

    zero = reference_observation(full.observation_space)  # no perception in it: S_t, P_t unknown
    assert zero["segmentation"].max() == zero["propagated"].min() == UNKNOWN and zero["features"].max() == 0
    rng = np.random.default_rng(0)
    seen = {
        k: (rng.integers(0, 40, v.shape) if k != "features" else rng.normal(size=v.shape)).astype(v.dtype)
        for k, v in zero.items()
    }
    for obs in (zero, seen):
        before, after = head_logits(pre, obs), head_logits(full, obs)
        np.testing.assert_allclose(after[:NUM_MOVES], before, rtol=0, atol=1e-5)
    probs = action_probabilities(full, zero)
    assert probs[ANNOTATE] == pytest.approx(BOUNCE_VAL_RATES[ANNOTATE], abs=1e-5)
    assert probs[COLLECT] == pytest.approx(BOUNCE_VAL_RATES[COLLECT], abs=1e-5)
    w = full.state_dict()["action_net.weight"]
    assert torch.all(w[NUM_MOVES:] == 0)  # perception logits do not depend on the state at first
    # the value head and both LSTMs come over too
    for key in ("value_net.weight", "lstm_actor.weight_hh_l0", "lstm_critic.weight_ih_l0"):
        assert torch.equal(full.state_dict()[key], pre.state_dict()[key])


def test_transfer_rejects_another_network_and_other_sources(tmp_path):
    train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=32))
    with pytest.raises(ValueError, match="another network"):
        train(fake(tmp_path, "bad", variant="no_phi_res"), init_from=tmp_path / "pre")
    with pytest.raises(ValueError, match="only on its path"):  # another path than the pretraining's
        mp = "tests.test_rl:ForwardOnly"
        cfg = fake(tmp_path, "lp", variant="learnt_perception", movement_policy=mp)
        train(cfg, init_from=tmp_path / "pre")
    train(fake(tmp_path, "full", total_timesteps=32))
    with pytest.raises(ValueError, match="nor explore_pretrain"):
        train(fake(tmp_path, "other", variant="exploration_only"), init_from=tmp_path / "full")
    state = {"action_net.weight": torch.zeros(7, 4), "action_net.bias": torch.zeros(7)}
    with pytest.raises(ValueError, match="head"):
        transfer_state(state, state, {5: 0.0, 6: 0.0})


# -- Table 3's ablations: each starts from a pretraining of its own network, or from scratch -----------
TABLE_3 = ("no_phi_img", "no_phi_res", "no_exploration_reward", "no_collect_no_P", "exploration_only")


def test_each_ablation_has_its_own_networks_pretraining():
    own = {name: pretraining_for(get_variant(name)).name for name in ("full", *TABLE_3)}
    assert own == {
        "full": "explore_pretrain",
        "no_phi_img": "explore_pretrain_no_phi_img",
        "no_phi_res": "explore_pretrain_no_phi_res",
        "no_exploration_reward": "explore_pretrain",
        "no_collect_no_P": "explore_pretrain_no_P",
        "exploration_only": "explore_pretrain",
    }
    for name in TABLE_3:
        target = get_variant(name)
        for source in (v for v in VARIANTS.values() if v.explore_pretrain):
            why = pretraining_mismatch(source, target)
            if name == "no_exploration_reward":  # every pretraining is trained on an exploration reward
                assert why is not None and "from scratch" in why
            else:
                assert (why is None) == (source.name == own[name]), (source.name, name)
    assert network(get_variant("no_phi_img")) == (False, True, False)  # no phi_img: P_t is read by nothing


@pytest.mark.parametrize("name", ["no_phi_img", "no_phi_res", "no_collect_no_P", "exploration_only"])
def test_an_ablation_fine_tunes_from_its_own_pretraining(tmp_path, name):
    pre = pretraining_for(get_variant(name)).name
    train(fake(tmp_path, "pre", variant=pre, total_timesteps=32))
    export_policy(tmp_path / "pre", tmp_path / "pre-export")
    assert json.loads((tmp_path / "pre-export" / "rl_meta.json").read_text())["name"] == (
        "rl-" + pre.replace("_", "-") + "-0k"
    )
    # a training state goes on without the backbone's copy: a new run takes the default backbone
    (tmp_path / "pre-export" / "backbone.pt").unlink(missing_ok=True)
    more = train(
        fake(tmp_path, "pre-more", variant=pre, total_timesteps=64), init_from=tmp_path / "pre-export"
    )
    assert more["new_timesteps"] == 32
    train(fake(tmp_path, "ft", variant=name, total_timesteps=32), init_from=tmp_path / "pre-export")
    done = json.loads((tmp_path / "ft" / "rl_meta.json").read_text())["initialised_from"]
    assert done["variant"] == pre and done["how"].startswith(TRANSFER)
    cfg = fake(tmp_path, "ft2", variant=name)
    model = make_model(cfg, make_vec_env(cfg))
    init_from_export(model, tmp_path / "pre-export", cfg, tmp_path / "ft2")
    before, after = load_policy(tmp_path / "pre-export" / "policy.zip"), model.policy
    after.set_training_mode(False)
    obs = reference_observation(after.observation_space)
    np.testing.assert_allclose(head_logits(after, obs)[:NUM_MOVES], head_logits(before, obs), atol=1e-5)
    perception = action_probabilities(after, obs)[NUM_MOVES:]
    rates = [BOUNCE_VAL_RATES[ANNOTATE], BOUNCE_VAL_RATES[COLLECT]][: after.action_space.n - NUM_MOVES]
    np.testing.assert_allclose(perception, rates, atol=1e-5)  # none for exploration_only: it only moves
    export_policy(tmp_path / "ft", tmp_path / "ft-export")
    assert json.loads((tmp_path / "ft-export" / "rl_meta.json").read_text())["name"] == (
        f"rl-{name.replace('_', '-')}-explore0k-0k"
    )


def test_an_ablation_is_refused_another_networks_pretraining_before_anything_is_written(tmp_path):
    train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=32))
    for name, says in (
        ("no_phi_img", "--variant explore_pretrain_no_phi_img"),
        ("no_collect_no_P", "--variant explore_pretrain_no_P"),
        ("no_exploration_reward", "from scratch"),
    ):
        with pytest.raises(RunSetupError, match=says):
            train(fake(tmp_path, name, variant=name), init_from=tmp_path / "pre")
        assert not any((tmp_path / name).iterdir())  # no rl_meta.json, no env built
    train(fake(tmp_path, "pre-res", variant="explore_pretrain_no_phi_res", total_timesteps=32))
    with pytest.raises(RunSetupError, match="--variant explore_pretrain\\)"):
        train(fake(tmp_path, "eo", variant="exploration_only"), init_from=tmp_path / "pre-res")
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", "train-rl", "--variant", "no_exploration_reward", "--scale", "tiny",
         "--env-factory", FAKE, "--init-from", str(tmp_path / "pre"), "--out", str(tmp_path / "cli")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2 and "from scratch" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_training_stops_at_the_update_that_completes_the_episodes(tmp_path):
    def rows(run):
        return list(csv.DictReader((tmp_path / run / "curves.csv").open()))

    # a 32-step episode per 32-step update; a checkpoint every 3 updates, but the stop keeps its own
    cfg = fake(tmp_path, "full", total_timesteps=10_000, total_episodes=2, checkpoint_every=3)
    assert train(cfg)["timesteps"] == 64 and len(rows("full")) == 2
    assert (tmp_path / "full" / "checkpoints" / "step_000000064.zip").is_file()
    resumed = train(replace(cfg, total_episodes=3), resume=True)
    assert resumed["timesteps"] == 96 and resumed["episodes"] == 3
    assert train(replace(cfg, total_episodes=3), resume=True)["new_timesteps"] == 0  # done already
    # exploration_only: the threshold rule's steps are env steps inside a policy step
    summary = train(
        fake(tmp_path, "eo", variant="exploration_only", total_timesteps=10_000, total_episodes=2)
    )
    done = rows("eo")
    assert summary["timesteps"] % 32 == 0 and 2 <= len(done) <= 3 and summary["episodes"] == len(done)
    assert all(int(r["length"]) == 32 for r in done) and int(done[-1]["timesteps"]) <= summary["timesteps"]
    assert sum(int(r["n_annotate"]) + int(r["n_collect"]) for r in done) > 0


def test_a_pretraining_of_an_ablations_network_takes_the_pretraining_flags(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", "train-rl", "--variant", "explore_pretrain_no_phi_res",
         "--eps-ann", "0.005", "--out", str(tmp_path / "x")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2 and "never annotates" in run.stderr and "Traceback" not in run.stderr


# -- the frozen-movement form: learnt perception on the pretraining's own path ------------------------
def test_learnt_perception_on_the_pretrainings_path(tmp_path):
    """Phase 2 learns move-on / Annotate / Collect while the frozen pretraining makes every movement;
    the run and its exports carry that pretraining (``movement/``), and the agent plays from an export."""
    train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=64))
    export_policy(tmp_path / "pre", tmp_path / "pre-export")
    pre = load_policy(tmp_path / "pre-export" / "policy.zip")
    mp = str(tmp_path / "pre-export")
    # the first weights, before any training: every tensor but the head; the head at the given rates
    cfg = fake(tmp_path, "lp0", variant="learnt_perception", movement_policy=mp)
    keep_mover(mp, tmp_path / "lp0")
    model = make_model(cfg, make_vec_env(cfg))
    done = init_from_export(model, tmp_path / "pre-export", cfg, tmp_path / "lp0")
    assert set(done["perception_rates"]) == {str(ANNOTATE), str(COLLECT)}
    lp = model.policy
    lp.set_training_mode(False)
    assert lp.action_space.n == 3
    rng = np.random.default_rng(0)
    zero = reference_observation(lp.observation_space)
    seen = {
        k: (rng.integers(0, 40, v.shape) if k != "features" else rng.normal(size=v.shape)).astype(v.dtype)
        for k, v in zero.items()
    }
    rates = BOUNCE_VAL_RATES
    for obs in (zero, seen):  # the same rates whatever the observation (zero head weights)
        np.testing.assert_allclose(
            action_probabilities(lp, obs),
            [1 - rates[ANNOTATE] - rates[COLLECT], rates[ANNOTATE], rates[COLLECT]],
            rtol=0,
            atol=1e-6,
        )
    trunk = [k for k in pre.state_dict() if not k.startswith("action_net.")]
    assert "value_net.weight" in trunk and "lstm_actor.weight_hh_l0" in trunk
    for key in trunk:
        assert torch.equal(lp.state_dict()[key], pre.state_dict()[key]), key
    # training: the run keeps its mover; its export is a whole agent named by the pretraining's steps
    summary = train(fake(tmp_path, "lp", variant="learnt_perception", movement_policy=mp, total_timesteps=32),
                    init_from=tmp_path / "pre-export")  # fmt: skip
    assert summary["timesteps"] == 32
    kept = json.loads((tmp_path / "lp" / "movement" / "rl_meta.json").read_text())
    assert kept["kept_digest"] == policy_digest(tmp_path / "pre" / "latest.zip")  # float32 run = its export
    assert (
        kept["kept_from"] == str((tmp_path / "pre-export").resolve()) and kept["variant"]["explore_pretrain"]
    )
    export_policy(tmp_path / "lp", tmp_path / "lp-export")
    meta = json.loads((tmp_path / "lp-export" / "rl_meta.json").read_text())
    assert meta["name"] == "rl-learnt-perception-explore0k-0k"
    assert (tmp_path / "lp-export" / "movement" / "policy.zip").is_file()
    # a resumed run with another pretraining is refused (it keeps the movements it learnt on)
    train(fake(tmp_path, "pre-b", variant="explore_pretrain", total_timesteps=32))
    with pytest.raises(ValueError, match="follows the movement pretraining"):
        train(fake(tmp_path, "lp", variant="learnt_perception", movement_policy=str(tmp_path / "pre-b"),
                   total_timesteps=64), resume=True)  # fmt: skip
    # the export plays, from anywhere: its movements are the kept pretraining's
    moved = tmp_path / "elsewhere"
    shutil.copytree(tmp_path / "lp-export", moved)
    shutil.rmtree(tmp_path / "pre-export")
    agent = RLAgent(moved, deterministic=False)
    assert agent.name == "rl-learnt-perception-explore0k-0k-sampled" and agent.privileged == frozenset()

    def rollout() -> list[int]:
        env = load_ref(FAKE)(image_size=32, max_steps=24)
        obs, info = env.reset(seed=0)
        torch.manual_seed(0)  # as the runner seeds an episode
        agent.reset(obs, info)
        actions = []
        for _ in range(24):
            actions.append(agent.act(obs))
            obs, _, terminated, truncated, _ = env.step(actions[-1])
            if terminated or truncated:
                break
        return actions

    first = rollout()
    assert len(first) == 24 and first == rollout()  # the same episode gives the same actions
    assert any(a < NUM_MOVES for a in first) and any(a >= NUM_MOVES for a in first)  # moves and perceives
    # the learnt_perception run must start from the pretraining whose path it follows
    with pytest.raises(ValueError, match="starts from it: add --init-from"):
        train(fake(tmp_path, "lp-bare", variant="learnt_perception", movement_policy=mp))


def test_the_pretrained_mover_sees_what_its_pretraining_saw(tmp_path):
    """S_t masked to unknown (no network in the explore env), F_t from its own backbone, and the
    movements of its policy on that observation; a policy of another variant is refused."""
    train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=32))
    mover = PretrainedMover(tmp_path / "pre", deterministic=True)
    assert mover.base_name == "explore0k"
    rng = np.random.default_rng(1)
    env = load_ref(FAKE)(image_size=32, max_steps=8, features=True, feature_extractor=mover.features)
    obs, info = env.reset(seed=0)
    obs["segmentation"] = rng.integers(0, 40, obs["segmentation"].shape).astype(np.uint8)
    seen = mover.policy_observation(obs)
    assert (seen["segmentation"] == UNKNOWN).all() and set(seen) == set(mover.keys)
    np.testing.assert_array_equal(seen["propagated"], obs["propagated"])
    mover.reset(obs, info)
    want, _ = mover.policy.predict(seen, state=None, episode_start=np.array([True]), deterministic=True)
    assert mover.next_move(obs) == int(np.asarray(want).reshape(-1)[0])
    train(fake(tmp_path, "full", total_timesteps=32))
    with pytest.raises(ValueError, match="not a movement pretraining"):
        PretrainedMover(tmp_path / "full")


def test_perception_biases_solve_for_the_rates():
    m = np.array([0.3, -1.2, 2.0, 0.1, -0.4])
    p0 = 1 / (np.exp(m).sum() + 2)  # P(Annotate) = P(Collect) with zero perception rows
    b = perception_biases(p0, 2, {5: 0.1, 6: 0.05})
    logits = np.concatenate([m, [b[5], b[6]]])
    p = np.exp(logits) / np.exp(logits).sum()
    assert p[5] == pytest.approx(0.1, abs=1e-12) and p[6] == pytest.approx(0.05, abs=1e-12)
    with pytest.raises(ValueError):
        perception_biases(p0, 2, {5: 0.7, 6: 0.4})


def test_a_pretraining_is_no_agent_and_resumes(tmp_path):
    cfg = fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=64)
    assert train(cfg)["timesteps"] == 64
    with pytest.raises(ValueError, match="not an agent"):
        RLAgent(tmp_path / "pre")
    resumed = train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=128), resume=True)
    assert resumed["timesteps"] == 128 and resumed["new_timesteps"] == 64
    # continued from its export (the folder lost), it is still a pretraining, not a fine-tuning of one
    train(
        fake(tmp_path, "pre-more", variant="explore_pretrain", total_timesteps=160),
        init_from=tmp_path / "pre",
    )
    export_policy(tmp_path / "pre-more", tmp_path / "pre-more-export")
    assert (
        json.loads((tmp_path / "pre-more-export" / "rl_meta.json").read_text())["name"]
        == "rl-explore-pretrain-0k"
    )
    rows = list(csv.DictReader((tmp_path / "pre" / "curves.csv").open()))
    assert [int(r["episode"]) for r in rows] == list(range(4))
    assert all(int(r["n_annotate"]) == int(r["n_collect"]) == 0 for r in rows)
    from evl_bench.rl.report import read_curves, summary

    assert "r_exploration" in summary(read_curves(tmp_path / "pre"))["last"]


def test_cli_rejects_a_bad_initial_rate():
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.rl.commands", "train-rl", "--init-annotate-rate", "0.7"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and "probability in (0, 0.5)" in run.stderr
    assert "Traceback" not in run.stderr


# -- the real explore env ----------------------------------------------------------------------------
@pytest.mark.render
def test_explore_env_gives_the_task_envs_path_and_exploration_reward_exactly():
    rng = np.random.default_rng(3)
    actions = [int(a) for a in rng.integers(0, NUM_MOVES, 40)]
    task_env = evl.make(TASK, privileged={"pose", "depth"})
    explore = make_explore(TASK, privileged={"pose", "depth"})
    for episode in (0, 1):
        a_obs, a_info = task_env.reset(options={"split": "val", "episode": episode})
        b_obs, b_info = explore.reset(options={"split": "val", "episode": episode})
        assert a_info["camera"] == b_info["camera"] and a_info["collided"] == b_info["collided"]
        n_collided, done = 0, False
        for action in actions:
            for key in ("image", "propagated", "pose", "depth", "collided"):
                assert np.array_equal(a_obs[key], b_obs[key]), key
            assert b_obs["segmentation"].max() == b_obs["segmentation"].min() == UNKNOWN
            a_obs, _, a_term, a_trunc, a_info = task_env.step(action)
            b_obs, b_rew, b_term, _, b_info = explore.step(action)
            assert b_rew == a_info["reward_terms"]["exploration"]  # exactly
            assert b_info["unknown_fraction"] == a_info["unknown_fraction"]
            n_collided += b_info["collided"]
            # the same last step: the task env's time limit truncates, the explore env terminates there
            assert (a_term or a_trunc) == b_term
            if b_term:
                done = True
                break
        assert done and a_info["reward_terms"]["final"] == 0.0  # a movement-only episode: no final reward
        assert n_collided < len(actions)
    with pytest.raises(ValueError, match="movement actions"):
        explore.step(ANNOTATE)
    with pytest.raises(ValueError, match="exploration reward"):
        ExploreEnv(TASK, exploration_reward=False)


def frame_at(depth: np.ndarray, x: float = 0.0):
    """A frame looking along +z from (x, 0, 0), focal 1 px, principal point at the image's centre."""
    h, w = depth.shape
    K = np.array([[1.0, 0, w / 2], [0, 1.0, h / 2], [0, 0, 1]])
    pose = np.eye(4)
    pose[0, 3] = x
    return type("F", (), {"depth": depth, "K": K, "cam_to_world": pose})()


def test_reference_coverage_counts_reference_pixels_by_voxel_exactly():
    # one pixel per voxel: pixel centres (u + 0.5 - w/2) * z fall 1 voxel apart at z = 0.1 m
    ref = frame_at(np.full((1, 4), 0.1))  # 4 pixels, voxels x = -2..1 (z index 1)
    cov = ReferenceCoverage([ref, ref])  # seen twice: each voxel counts its 2 pixels
    assert cov.see(frame_at(np.full((1, 2), 0.1))) == pytest.approx(2 / 4)  # voxels -1, 0 of the 4
    assert cov.see(frame_at(np.full((1, 2), 0.1))) == 0.0  # nothing new
    assert cov.see(frame_at(np.full((1, 2), 0.1), x=0.2)) == pytest.approx(
        1 / 4
    )  # voxels 1, 2: one is a ref's
    assert cov.see(frame_at(np.zeros((1, 4)))) == 0.0  # no depth, nothing seen
    assert cov.share == pytest.approx(3 / 4)
    assert voxels(frame_at(np.full((1, 4), 0.1))) == {(-2, 0, 1), (-1, 0, 1), (0, 0, 1), (1, 0, 1)}


def test_a_pretraining_on_the_reference_seen_reward_is_named_apart(tmp_path):
    cfg = fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=32)
    train(cfg)
    meta_path = tmp_path / "pre" / "rl_meta.json"
    meta = json.loads(meta_path.read_text())
    meta["config"]["env_overrides"] = {"reward": "reference_seen"}  # as --explore-reward writes it
    meta_path.write_text(json.dumps(meta))
    export_policy(tmp_path / "pre", tmp_path / "pre-export")
    assert (
        json.loads((tmp_path / "pre-export" / "rl_meta.json").read_text())["name"]
        == "rl-explore-pretrain-refseen-0k"
    )
    train(fake(tmp_path, "ft", total_timesteps=32), init_from=tmp_path / "pre-export")
    export_policy(tmp_path / "ft", tmp_path / "ft-export")
    assert (
        json.loads((tmp_path / "ft-export" / "rl_meta.json").read_text())["name"] == "rl-full-exploreref0k-0k"
    )
    assert PretrainedMover(tmp_path / "pre-export").base_name == "exploreref0k"
    # continued on the same reward only, from its export or its folder
    with pytest.raises(ValueError, match="--explore-reward reference_seen; continue it with the same"):
        train(
            fake(tmp_path, "pre-more", variant="explore_pretrain", total_timesteps=64),
            init_from=tmp_path / "pre-export",
        )
    with pytest.raises(ValueError, match="continue it with the same"):
        train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=64), resume=True)


def test_learning_rates_name_apart_as_written():
    assert [lr_text(lr) for lr in (3e-4, 1.5e-4, 1e-3, 0.02, 1e-4)] == [
        "3e-4",
        "1.5e-4",
        "1e-3",
        "2e-2",
        "1e-4",
    ]
    assert explore_tag({"learning_rate": 1e-4}) == "explore" and explore_tag({}) == "explore"
    assert (
        explore_tag({"learning_rate": 3e-4, "env_overrides": {"reward": "reference_seen"}})
        == "exploreref-lr3e-4"
    )
    assert steps_tag("exploreref", 87_040) == "exploreref87k"
    assert steps_tag("exploreref-lr3e-4", 137_000) == "exploreref-lr3e-4-137k"


def test_a_branch_at_another_learning_rate_trains_at_it_and_is_named_apart(tmp_path):
    train(fake(tmp_path, "pre", variant="explore_pretrain", total_timesteps=32))
    export_policy(tmp_path / "pre", tmp_path / "pre-export")
    branch = fake(tmp_path, "branch", variant="explore_pretrain", total_timesteps=64, learning_rate=3e-4)
    train(branch, init_from=tmp_path / "pre-export")
    model = RecurrentPPO.load(tmp_path / "branch" / "latest.zip", device="cpu")
    assert model.learning_rate == 3e-4 and model.num_timesteps == 64  # the source's 32 steps, then 32 more
    assert {g["lr"] for g in model.policy.optimizer.param_groups} == {3e-4}
    export_policy(tmp_path / "branch", tmp_path / "branch-export")
    name = json.loads((tmp_path / "branch-export" / "rl_meta.json").read_text())["name"]
    assert name == "rl-explore-pretrain-lr3e-4-0k"  # not the 1e-4 run's rl-explore-pretrain-0k
    assert PretrainedMover(tmp_path / "branch-export").base_name == "explore-lr3e-4-0k"
    train(fake(tmp_path, "ft", total_timesteps=32), init_from=tmp_path / "branch-export")
    export_policy(tmp_path / "ft", tmp_path / "ft-export")
    assert (
        json.loads((tmp_path / "ft-export" / "rl_meta.json").read_text())["name"]
        == "rl-full-explore-lr3e-4-0k-0k"
    )
    with pytest.raises(ValueError, match=r"\(lr3e-4 in its name\): continue it with the same"):
        train(
            fake(tmp_path, "branch2", variant="explore_pretrain", total_timesteps=96),
            init_from=tmp_path / "branch-export",
        )
    # resumed at its own rate only: the checkpoint would go on at 3e-4 whatever was asked
    with pytest.raises(ValueError, match="trains at --learning-rate 0.0003: resume it with that"):
        train(fake(tmp_path, "branch", variant="explore_pretrain", total_timesteps=96), resume=True)
    train(replace(branch, total_timesteps=96), resume=True)
    assert RecurrentPPO.load(tmp_path / "branch" / "latest.zip", device="cpu").num_timesteps == 96
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", "train-rl", "--learning-rate", "3", "--out", str(tmp_path / "x")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2 and "a step size in (0, 1)" in run.stderr and "Traceback" not in run.stderr


def test_the_explore_reward_flag_is_the_pretrainings_only(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", "train-rl", "--variant", "full", "--explore-reward",
         "reference_seen", "--out", str(tmp_path / "x")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert (
        run.returncode == 2 and "explore_pretrain variant's" in run.stderr and "Traceback" not in run.stderr
    )
    # a run that cannot start as asked: one line, before any training (here, a mover that is no pretraining)
    train(fake(tmp_path, "full", total_timesteps=32))
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", "train-rl", "--variant", "learnt_perception", "--scale", "tiny",
         "--env-factory", FAKE, "--movement-policy", str(tmp_path / "full"), "--init-from", str(tmp_path / "full"),
         "--out", str(tmp_path / "lp")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2 and "not a movement pretraining" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


@pytest.mark.render
def test_the_reference_seen_reward_sums_to_the_share_of_the_references_seen():
    env = make_explore(TASK, max_steps=16, reward="reference_seen")
    obs, info = env.reset(options={"split": "val", "episode": 0})
    assert env.coverage is not None
    first = env.coverage.share
    assert 0 < first < 1  # the start view shows part of what the references show
    total = 0.0
    for action in [0, 0, 2, 2, 2, 0, 0, 3, 3, 3, 3, 3, 3, 0, 0, 0]:
        obs, reward, terminated, _, step_info = env.step(action)
        assert reward >= 0 and set(step_info["reward_terms"]) == {"reference_seen"}
        total += reward
    assert terminated and total == pytest.approx(env.coverage.share - first) and total > 0
    plain = make_explore(TASK, max_steps=16)
    plain.reset(options={"split": "val", "episode": 0})
    assert plain.coverage is None  # eq. 4 by default: no reference view rendered
    with pytest.raises(ValueError, match="choose one of"):
        make_explore(TASK, reward="floor")


@pytest.mark.render
def test_pretraining_on_the_real_explore_env_never_refines(tmp_path, monkeypatch):
    from evl_bench.env.episode import Episode
    from evl_bench.perception.trainer import OnlineSegmenter

    calls: list[str] = []

    def spy(name):
        def refuse(*args, **kwargs):
            calls.append(name)
            raise AssertionError(f"{name} called in pretraining")

        return refuse

    monkeypatch.setattr(OnlineSegmenter, "__init__", spy("OnlineSegmenter"))
    monkeypatch.setattr(OnlineSegmenter, "add_and_refine", spy("add_and_refine"))
    monkeypatch.setattr(Episode, "start", spy("Episode.start"))
    cfg = make_config(
        "tiny", task_id=TASK, variant="explore_pretrain", out_dir=str(tmp_path / "pre"), device="cpu",
        n_envs=1, n_steps=16, minibatch_size=16, max_steps=12, total_timesteps=32,
    )  # fmt: skip
    summary = train(cfg)
    assert summary["timesteps"] == 32 and calls == []
    rows = list(csv.DictReader((tmp_path / "pre" / "curves.csv").open()))
    assert len(rows) == 2 and all(float(r["r_exploration"]) > 0 for r in rows)


@pytest.mark.render
def test_the_coverage_script_walks_a_start_without_refining(load_script):
    bench = load_script("benchmarks/analyses/explore_coverage.py")
    env = make_explore(TASK, max_steps=12)
    rows = [
        bench.walk(bench.make_mover(name, None), env, TASK, "val", 0, 12) for name in ("bounce", "random")
    ]
    for row in rows:
        assert 1 <= row["cells"] <= 13 and row["path_m"] <= 12 * 0.25 + 1e-9 and row["floor_m2"] > 0
        assert 0 < row["r_exp"] <= 12 * 0.003
        assert 0 < row["ref_seen"] <= 1  # the start view already shows some of the references
    again = bench.walk(bench.make_mover("random", None), env, TASK, "val", 0, 12)
    assert again == rows[1]  # seeded by the episode


def test_the_curves_of_a_pretraining_leave_out_its_missing_miou():
    import pandas as pd

    from evl_bench.rl.report import columns

    df = pd.DataFrame({"reward": [0.5, 0.6], "miou": [float("nan")] * 2, "r_exploration": [0.5, 0.6]})
    assert columns(df) == ["reward", "r_exploration"]
    df["n_annotate"] = df["n_collect"] = 0  # as the curves of a pretraining log them
    df["r_reference_seen"] = [0.4, 0.5]
    assert columns(df) == ["reward", "r_exploration", "r_reference_seen"]
    df["miou"] = [0.1, 0.2]  # a full-reward run that never perceived keeps its (zero) counts
    assert columns(df) == ["reward", "miou", "n_annotate", "n_collect", "r_exploration", "r_reference_seen"]
