"""Tests of the RL agent: policy shapes, variants, PPO on the fake env, checkpoints, F_t backbone."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch

from evl_bench.actions import ANNOTATE, COLLECT
from evl_bench.rl import features as feat
from evl_bench.rl.agent import RLAgent
from evl_bench.rl.policy import EVLFeaturesExtractor, encode_labels, label_code_table, policy_kwargs
from evl_bench.rl.train import build_env, make_config, make_model, make_vec_env, train
from evl_bench.rl.variants import VARIANTS, ActionAdapter, get_variant, next_movement
from evl_bench.taxonomy import NUM_CLASSES, UNKNOWN
from tests.rl_fake_env import FakeEVLEnv

FAKE = "tests.rl_fake_env:make"


class ForwardOnly:
    """A movement policy for learnt_perception: always MoveForward."""

    def reset(self, observation, info):
        self.calls = 0

    def act(self, observation):
        self.calls += 1
        return 0


pytestmark = pytest.mark.usefixtures("rl_test_backbone")


def tiny(tmp_path, **changes):
    return make_config(
        "tiny", **{"env_factory": FAKE, "out_dir": str(tmp_path / "run"), "device": "cpu", **changes}
    )


# -- policy ------------------------------------------------------------------------------------------
def test_label_codes_keep_unknown_distinct():
    colour, onehot = label_code_table("colour"), label_code_table("onehot")
    assert colour.shape == (256, 3) and onehot.shape == (256, NUM_CLASSES + 1)
    assert torch.all(colour[UNKNOWN] == 0)
    assert torch.all(colour[:NUM_CLASSES].sum(1) > 0)  # no class is coded like unknown
    assert len({tuple(c.tolist()) for c in colour[:NUM_CLASSES]}) == NUM_CLASSES
    assert onehot[UNKNOWN, NUM_CLASSES] == 1 and onehot[UNKNOWN].sum() == 1
    assert torch.equal(onehot[7, :NUM_CLASSES], torch.eye(NUM_CLASSES)[7])
    codes = encode_labels(torch.tensor([[[7.0, 255.0]]]), onehot)
    assert (
        codes.shape == (1, NUM_CLASSES + 1, 1, 2)
        and codes[0, 7, 0, 0] == 1
        and codes[0, NUM_CLASSES, 0, 1] == 1
    )
    with pytest.raises(ValueError, match="label encoding"):
        label_code_table("rgb")


def test_policy_shapes_and_7_way_distribution(tmp_path):
    cfg = tiny(tmp_path)
    venv = make_vec_env(cfg)
    model = make_model(cfg, venv)
    policy = model.policy
    assert policy.features_extractor.features_dim == 1024
    assert policy.lstm_actor.hidden_size == 256 and policy.lstm_actor.input_size == 1024
    assert isinstance(policy.action_net, torch.nn.Linear)
    assert (policy.action_net.in_features, policy.action_net.out_features) == (256, 7)
    obs, _ = policy.obs_to_tensor(venv.reset())
    lstm = (torch.zeros(1, 2, 256), torch.zeros(1, 2, 256))
    dist, _ = policy.get_distribution(obs, lstm, torch.ones(2))
    probs = dist.distribution.probs
    assert probs.shape == (2, 7) and torch.allclose(probs.sum(1), torch.ones(2))
    assert "pose" not in model.observation_space.spaces and "collided" not in model.observation_space.spaces
    venv.close()


def test_extractor_rejects_missing_keys_and_empty_policy():
    space = FakeEVLEnv(image_size=32).observation_space
    with pytest.raises(ValueError, match="lacks"):
        EVLFeaturesExtractor(space, use_phi_res=True)  # no "features" in this space
    with pytest.raises(ValueError, match="both are disabled"):
        EVLFeaturesExtractor(space, use_phi_img=False, use_phi_res=False)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_variant_builds_and_acts(tmp_path, name):
    mp = "tests.test_rl:ForwardOnly" if name == "learnt_perception" else None
    cfg = tiny(tmp_path, variant=name, movement_policy=mp, n_envs=1, minibatch_size=32)
    v = get_variant(name)
    venv = make_vec_env(cfg)
    model = make_model(cfg, venv)
    expected_n = {
        "learnt_perception": 3,
        "exploration_only": 5,
        "no_collect_no_P": 6,
    }.get(name, 5 if v.explore_pretrain else 7)  # every movement pretraining has the 5 movements
    assert venv.action_space.n == expected_n
    assert model.policy.features_extractor.features_dim == 512 * (v.use_phi_img + v.use_phi_res)
    assert ("propagated" in model.observation_space.spaces) == (v.use_propagated and v.use_phi_img)
    assert ("features" in model.observation_space.spaces) == v.use_phi_res
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert 0 <= int(action[0]) < expected_n
    venv.close()


# -- variants' action mapping ------------------------------------------------------------------------
def test_action_adapter_learnt_perception_and_errors():
    obs = {"propagated": np.zeros((4, 4), np.uint8)}
    adapter = ActionAdapter(get_variant("learnt_perception"), ForwardOnly())
    adapter.reset(obs, {})
    assert [adapter.env_action(a, obs) for a in (0, 1, 2)] == [0, ANNOTATE, COLLECT]
    assert adapter.movement_policy.calls == 1
    with pytest.raises(ValueError, match="outside"):
        adapter.env_action(3, obs)
    with pytest.raises(ValueError, match="movement policy"):
        ActionAdapter(get_variant("learnt_perception"))
    with pytest.raises(KeyError, match="valid"):
        get_variant("nope")


class BaselineLike:
    """A baseline: ``act`` may return perception actions, ``next_move`` is its movement policy alone."""

    def act(self, observation):
        return ANNOTATE

    def next_move(self, observation):
        return 4


def test_movement_policy_prefers_next_move_and_checks_movements():
    assert next_movement(BaselineLike(), {}) == 4
    forward = ForwardOnly()
    forward.reset({}, {})
    assert next_movement(forward, {}) == 0 and forward.calls == 1
    with pytest.raises(ValueError, match="movements 0..4"):
        next_movement(type("Perceiver", (), {"act": lambda self, o: ANNOTATE})(), {})


def test_exploration_only_env_annotates_by_threshold(tmp_path):
    env = build_env(tiny(tmp_path, variant="exploration_only"))
    env.reset(seed=0)
    fake = env.unwrapped
    counts = []
    for _ in range(6):  # each fake movement makes 5 of the 32 columns of P_t unknown
        _, _, _, _, info = env.step(3)
        counts.append((fake.t, fake.n_annotations))
    # 10/32 unknown after 2 moves -> Collect (one extra env step); 30/32 after 6 -> Annotate
    assert counts == [(1, 0), (3, 0), (4, 0), (5, 0), (6, 0), (8, 1)]
    assert set(info["reward_terms"]) >= {"perception", "annotation_penalty"}


# -- training, checkpoints, agent --------------------------------------------------------------------
def test_ppo_updates_run_checkpoint_and_resume(tmp_path):
    cfg = tiny(tmp_path)
    summary = train(cfg)
    assert summary["timesteps"] == 256 and summary["env_steps_per_s"] > 0
    run = tmp_path / "run"
    assert (run / "latest.zip").is_file() and len(list((run / "checkpoints").glob("*.zip"))) == 4
    rows = list(csv.DictReader((run / "curves.csv").open()))
    assert len(rows) == 256 // 32
    assert {"reward", "miou", "n_annotate", "n_collect", "r_exploration"} <= set(rows[0])
    assert all(0.0 <= float(r["miou"]) <= 1.0 for r in rows)
    # an interruption after the last checkpoint: episodes logged past it are dropped and run again
    with (run / "curves.csv").open("a") as f:
        f.write(",".join(["999", "9", "8"] + ["0"] * (len(rows[0]) - 3)) + "\n")
    resumed = train(make_config("tiny", env_factory=FAKE, out_dir=str(run), total_timesteps=384), resume=True)
    assert resumed["timesteps"] == 384 and resumed["new_timesteps"] == 128
    after = list(csv.DictReader((run / "curves.csv").open()))
    assert len(after) == 384 // 32 and [int(r["episode"]) for r in after] == list(range(12))
    walls = [float(r["wall_s"]) for r in after]
    assert walls == sorted(walls) and walls[8] > walls[7]  # cumulative across the resumed segment
    with pytest.raises(ValueError, match="variant"):
        train(make_config("tiny", env_factory=FAKE, out_dir=str(run), variant="no_phi_res"), resume=True)


def test_training_report_summarises_and_plots(tmp_path):
    from evl_bench.rl.report import plot, read_curves, summary

    train(tiny(tmp_path))
    df = read_curves(tmp_path / "run")
    s = summary(df, window=3)
    assert s["episodes"] == 8 and s["timesteps"] == 256
    assert s["first"]["n_annotate"] == pytest.approx(df["n_annotate"].head(3).mean(), abs=1e-4)
    assert s["last"]["miou"] == pytest.approx(df["miou"].tail(3).mean(), abs=1e-4)
    png = plot(df, tmp_path / "curves.png", window=3)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileNotFoundError):
        read_curves(tmp_path / "nothing")


def run_agent(agent: RLAgent, episode: int, steps: int = 20) -> list[int]:
    env = FakeEVLEnv(image_size=32, max_steps=steps)  # the agent computes F_t itself
    obs, info = env.reset(options={"split": "val", "episode": episode})
    agent.reset(obs, info)
    actions = []
    for _ in range(steps):
        actions.append(agent.act(obs))
        obs, *_ = env.step(actions[-1])
    return actions


def test_saved_checkpoint_acts_deterministically(tmp_path, monkeypatch):
    train(tiny(tmp_path, total_timesteps=64))
    agent = RLAgent(tmp_path / "run")
    assert agent.name == "rl-agent" and agent.privileged == frozenset() and agent.deterministic
    first = run_agent(agent, 3)
    assert all(0 <= a < 7 for a in first)
    assert run_agent(agent, 3) == first  # LSTM state is reset by reset()
    monkeypatch.setenv("EVL_RL_CHECKPOINT", str(tmp_path / "run" / "latest.zip"))
    assert run_agent(RLAgent(), 3) == first
    with pytest.raises(FileNotFoundError):
        RLAgent(tmp_path / "missing.zip")


class PoseForward(ForwardOnly):
    """A movement policy that declares privileged pose (as frontier does) and reads it."""

    privileged = frozenset({"pose"})

    def act(self, observation):
        assert "pose" in observation, "the movement policy gets the privileged pose"
        return super().act(observation)


def fake_env_with_pose(task_id: str = "fake/FixedSteps-v0", privileged: frozenset = frozenset(), **overrides):
    """The fake env, recording what it was asked for and adding a pose observation when asked."""
    env = FakeEVLEnv(task_id=task_id, **overrides)
    env.asked_privileged = frozenset(privileged)
    if "pose" not in privileged:
        return env
    space = gym.spaces.Dict({**env.observation_space.spaces, "pose": gym.spaces.Box(-np.inf, np.inf, (3,))})
    return gym.wrappers.TransformObservation(env, lambda o: {**o, "pose": np.zeros(3, np.float32)}, space)


def test_learnt_perception_gets_its_movement_policys_privileged_information(tmp_path):
    cfg = tiny(
        tmp_path,
        variant="learnt_perception",
        movement_policy="tests.test_rl:PoseForward",
        env_factory="tests.test_rl:fake_env_with_pose",
        total_timesteps=64,
    )
    env = build_env(cfg)
    assert env.unwrapped.asked_privileged == {"pose"}
    obs, info = env.reset(seed=0)
    assert "pose" not in obs  # the policy network never sees it
    env.step(0)  # "move on": PoseForward reads the pose from the unfiltered observation
    train(cfg)
    assert RLAgent(tmp_path / "run").privileged == frozenset({"pose"})  # the runner will make the env with it
    from evl_bench.rl.checkpoints import export_policy

    export_policy(tmp_path / "run", tmp_path / "export")  # named after the path it learnt on
    exported = RLAgent(tmp_path / "export")
    assert exported.name == "rl-learnt-perception-PoseForward-0k" and exported.privileged == {"pose"}
    # without a privileged movement policy, nothing is asked for (the plain fake env would refuse it)
    plain = tiny(
        tmp_path,
        variant="learnt_perception",
        movement_policy="tests.test_rl:ForwardOnly",
        env_factory="tests.test_rl:fake_env_with_pose",
    )
    assert build_env(plain).unwrapped.asked_privileged == frozenset()


def test_sampled_agent_is_filed_apart_and_reproducible_per_seed(tmp_path):
    from evl_bench.agents.base import agent_problems
    from evl_bench.agents.isolation import seed_everything
    from evl_bench.rl.agent import SampledRLAgent
    from evl_bench.rl.checkpoints import export_policy
    from evl_bench.rl.policy import as_numpy_action

    train(tiny(tmp_path, total_timesteps=64))
    export_policy(tmp_path / "run", tmp_path / "export")
    agent = SampledRLAgent(tmp_path / "export")
    assert not agent_problems(agent) and not agent.deterministic
    assert agent.name == "rl-full-0k-sampled" and RLAgent(tmp_path / "export").name == "rl-full-0k"
    assert RLAgent(tmp_path / "run", deterministic=False).name == "rl-agent-sampled"

    def sampled(seed: int) -> list[int]:
        seed_everything(seed)  # what the runner does before reset
        return run_agent(agent, 3, steps=40)

    first = sampled(7)
    assert sampled(7) == first  # the same episode seed: the same actions
    assert any(sampled(s) != first for s in (8, 9, 10))  # it does sample
    # and it samples from the policy: the policy's own argmax is not what it plays every step
    env = FakeEVLEnv(image_size=32, max_steps=8)
    obs, _ = env.reset(options={"episode": 0})
    batch = agent.policy_observation(obs)  # F_t once, not per draw
    argmax, _ = agent.policy.predict(batch, deterministic=True)
    seed_everything(0)
    draws = {int(as_numpy_action(agent.policy.predict(batch, deterministic=False)[0])) for _ in range(50)}
    assert len(draws) > 1 and int(as_numpy_action(argmax)) in draws


def test_checkpoint_lookup_order(tmp_path, monkeypatch):
    import evl_bench.rl.checkpoints as checkpoints
    from evl_bench.rl.checkpoints import export_policy, locate_checkpoint

    train(tiny(tmp_path, total_timesteps=64))
    shipped = tmp_path / "shipped"
    export_policy(tmp_path / "run", shipped)
    monkeypatch.delenv("EVL_RL_CHECKPOINT", raising=False)
    monkeypatch.setattr(checkpoints, "SHIPPED_AGENT", tmp_path / "nothing-shipped")
    with pytest.raises(ValueError, match="none shipped"):
        locate_checkpoint(None)
    monkeypatch.setattr(checkpoints, "SHIPPED_AGENT", shipped)
    assert locate_checkpoint(None) == (shipped / "policy.zip", shipped)  # the package's policy
    monkeypatch.setenv("EVL_RL_CHECKPOINT", str(tmp_path / "run"))
    assert locate_checkpoint(None) == (tmp_path / "run" / "latest.zip", tmp_path / "run")  # env wins
    assert locate_checkpoint(shipped)[0] == shipped / "policy.zip"  # an argument wins over both


def test_exported_policy_acts_as_the_training_checkpoint(tmp_path):
    from evl_bench.rl.checkpoints import POLICY_FILE, export_policy, load_policy

    train(tiny(tmp_path, total_timesteps=64))
    run = tmp_path / "run"
    first = run_agent(RLAgent(run), 3)
    exact = export_policy(run, tmp_path / "exact", half=False)
    assert exact.name == POLICY_FILE and (tmp_path / "exact" / "rl_meta.json").is_file()
    assert (tmp_path / "exact" / "curves.csv").is_file()
    assert run_agent(RLAgent(tmp_path / "exact"), 3) == first  # float32: the same actions
    assert RLAgent(run).name == "rl-agent" and RLAgent(tmp_path / "exact").name == "rl-full-0k"
    half = export_policy(run, tmp_path / "half")
    assert half.stat().st_size < 0.6 * exact.stat().st_size < 0.6 * (run / "latest.zip").stat().st_size
    # float16 storage: the action distribution within rounding of the training checkpoint's
    env = FakeEVLEnv(image_size=32, max_steps=8)
    obs, _ = env.reset(options={"episode": 0})
    agent = RLAgent(run)
    batch = agent.policy_observation(obs)
    probs = []
    for path in (run / "latest.zip", half):
        policy = load_policy(path)
        lstm = policy.lstm_actor
        state = (torch.zeros(lstm.num_layers, 1, lstm.hidden_size),) * 2
        dist, _ = policy.get_distribution(policy.obs_to_tensor(batch)[0], (state[0], state[1]), torch.ones(1))
        probs.append(dist.distribution.probs.detach())
    assert torch.allclose(probs[0], probs[1], atol=1e-2)
    with pytest.raises(ValueError, match="not an sb3 checkpoint"):
        bogus = tmp_path / "bogus.zip"
        import zipfile

        with zipfile.ZipFile(bogus, "w") as z:
            z.writestr("data", "{}")
        load_policy(bogus)


def test_training_continues_from_an_export_when_the_run_folder_is_lost(tmp_path, monkeypatch):
    from evl_bench.rl import train as train_module
    from evl_bench.rl.checkpoints import export_policy

    train(tiny(tmp_path, total_timesteps=128))
    export_policy(tmp_path / "run", tmp_path / "export", half=False)
    cfg = make_config(
        "tiny", env_factory=FAKE, out_dir=str(tmp_path / "new"), total_timesteps=192, device="cpu"
    )
    seeds = []
    real_make_vec_env = train_module.make_vec_env

    def recording_make_vec_env(config):
        venv = real_make_vec_env(config)
        real_seed = venv.seed
        venv.seed = lambda seed=None: (seeds.append(seed), real_seed(seed))[1]
        return venv

    monkeypatch.setattr(train_module, "make_vec_env", recording_make_vec_env)
    summary = train(cfg, resume=True, init_from=tmp_path / "export")
    monkeypatch.undo()
    assert summary["timesteps"] == 192 and summary["new_timesteps"] == 64
    assert seeds[-1] == cfg.seed + 128  # new training episodes, not the first run's again
    rows = list(csv.DictReader((tmp_path / "new" / "curves.csv").open()))
    assert len(rows) == 192 // 32 and int(rows[-1]["timesteps"]) == 192
    from evl_bench.rl.checkpoints import load_policy
    from evl_bench.rl.train import init_from_export

    model = make_model(cfg, make_vec_env(cfg))
    init_from_export(model, tmp_path / "export", cfg, tmp_path / "new")
    exported = load_policy(tmp_path / "export" / "policy.zip").state_dict()
    assert all(torch.equal(v, exported[k]) for k, v in model.policy.state_dict().items())
    with pytest.raises(ValueError, match="variant"):
        bad = make_config("tiny", env_factory=FAKE, out_dir=str(tmp_path / "bad"), variant="no_phi_res")
        train(bad, init_from=tmp_path / "export")


def test_a_training_annotation_cost_replaces_the_tasks_only(tmp_path):
    plain, cheap = build_env(tiny(tmp_path)), build_env(tiny(tmp_path, eps_ann=0.002))
    plain.reset(seed=3)
    cheap.reset(seed=3)
    for action in [ANNOTATE, 0, COLLECT, ANNOTATE, 1]:
        _, r_plain, _, _, i_plain = plain.step(action)
        _, r_cheap, _, _, i_cheap = cheap.step(action)
        assert r_cheap - r_plain == pytest.approx(0.008 if action == ANNOTATE else 0.0, abs=1e-12)
        assert i_cheap["reward_terms"] == {
            **i_plain["reward_terms"], "annotation_penalty": -0.002 if action == ANNOTATE else 0.0
        }  # fmt: skip


def test_a_branch_at_another_annotation_cost_trains_with_it_and_is_named_apart(tmp_path):
    import json
    import subprocess
    import sys

    from evl_bench.rl.checkpoints import export_policy

    train(tiny(tmp_path, total_timesteps=64))
    export_policy(tmp_path / "run", tmp_path / "export")
    branch = tiny(tmp_path, out_dir=str(tmp_path / "branch"), total_timesteps=128, eps_ann=0.002)
    train(branch, init_from=tmp_path / "export")
    rows = list(csv.DictReader((tmp_path / "branch" / "curves.csv").open()))
    # the source's episodes (2 envs), then its own
    assert [int(r["timesteps"]) for r in rows] == [64, 64, 128, 128]
    for row in rows:
        cost = 0.002 if int(row["timesteps"]) > 64 else 0.01
        assert float(row["r_annotation_penalty"]) == pytest.approx(-cost * int(row["n_annotate"]))
    assert any(int(r["n_annotate"]) for r in rows[2:])
    export_policy(tmp_path / "branch", tmp_path / "branch-export")
    assert (
        json.loads((tmp_path / "branch-export" / "rl_meta.json").read_text())["name"] == "rl-full-eps2e-3-0k"
    )
    with pytest.raises(ValueError, match="trains with --eps-ann 0.002: resume it with that"):
        train(tiny(tmp_path, out_dir=str(tmp_path / "branch"), total_timesteps=160), resume=True)
    with pytest.raises(ValueError, match=r"\(eps2e-3 in its name\): continue it with the same"):
        train(
            tiny(tmp_path, out_dir=str(tmp_path / "branch2"), total_timesteps=160),
            init_from=tmp_path / "branch-export",
        )
    with pytest.raises(ValueError, match="trains with the task's eps_ann"):
        train(tiny(tmp_path, total_timesteps=96, eps_ann=0.005), resume=True)
    run = subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", "train-rl", "--variant", "explore_pretrain", "--eps-ann", "0.005",
         "--out", str(tmp_path / "x")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2 and "never annotates" in run.stderr and "Traceback" not in run.stderr


def test_agent_keeps_lstm_state_within_an_episode(tmp_path):
    train(tiny(tmp_path, total_timesteps=64))
    agent = RLAgent(tmp_path / "run")
    env = FakeEVLEnv(image_size=32, max_steps=8)
    obs, info = env.reset(options={"episode": 0})
    agent.reset(obs, info)
    agent.act(obs)
    h1 = agent._state[0].copy()
    agent.act(obs)
    assert not np.allclose(agent._state[0], h1)


# -- F_t backbone ------------------------------------------------------------------------------------
def synthetic_views(n: int, size: int = 32, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        labels = np.zeros((size, size), np.uint8)
        labels[:, size // 2 :] = rng.integers(1, NUM_CLASSES)
        labels[0, 0] = UNKNOWN
        rgb = np.stack([labels * 6, labels * 3, 255 - labels], axis=-1).astype(np.uint8)
        yield rgb, labels


def test_pretrain_backbone_saves_and_reloads(tmp_path):
    path, losses = feat.pretrain_backbone(
        synthetic_views(6), tmp_path / "bb.pt", steps=2, batch_size=2, log_every=0
    )
    assert len(losses) == 2 and all(np.isfinite(losses))
    fx = feat.FeatureExtractor(path)
    rgb = next(synthetic_views(1))[0]
    out = fx(rgb)
    assert out.dtype == np.float32 and out.shape == (256, 1, 1) == fx.output_shape((32, 32))
    assert np.array_equal(fx(rgb), out)
    assert fx(np.stack([rgb, rgb])).shape == (2, 256, 1, 1)
    payload = torch.load(path, weights_only=True)
    assert payload["arch"] == feat.DEFAULT_ARCH and payload["meta"]["steps"] == 2
    with pytest.raises(ValueError, match="fewer than"):
        feat.pretrain_backbone(synthetic_views(1), tmp_path / "x.pt", steps=2, batch_size=2)


def test_half_precision_file_is_half_the_size_and_computes_in_float32(tmp_path):
    torch.manual_seed(0)
    net = feat.ResNetBackbone().eval()
    full = feat.save_backbone(net, tmp_path / "full.pt")
    half = feat.save_backbone(net, tmp_path / "half.pt", half=True)
    assert half.stat().st_size < 0.6 * full.stat().st_size
    state = torch.load(half, weights_only=True)["state_dict"]
    assert (
        state["conv1.weight"].dtype == torch.float16 and state["bn1.num_batches_tracked"].dtype == torch.int64
    )
    rgb = next(synthetic_views(1, size=64))[0]
    a, b = feat.FeatureExtractor(full)(rgb), feat.FeatureExtractor(half)(rgb)
    assert b.dtype == np.float32
    np.testing.assert_allclose(b, a, rtol=0.02, atol=0.02 * float(np.abs(a).max()))


def test_loss_summary_and_shuffle_buffer():
    s = feat.loss_summary([4.0, 3.0, 2.0, 1.0], windows=2)
    assert s == {"window_means": [3.5, 1.5], "first": 4.0, "last10_mean": 2.5, "min": 1.0}
    views = [(np.full((1, 1, 3), i, np.uint8), np.zeros((1, 1), np.uint8)) for i in range(20)]
    out = [int(v[0][0, 0, 0]) for v in feat.shuffled(iter(views), buffer=5, seed=0)]
    assert sorted(out) == list(range(20)) and out != list(range(20))
    assert out == [int(v[0][0, 0, 0]) for v in feat.shuffled(iter(views), buffer=5, seed=0)]
    assert out[0] < 5  # the first view comes from the first window
    with pytest.raises(ValueError):
        feat.loss_summary([])


def test_user_supplied_torchvision_state_dict_round_trip(tmp_path):
    torch.manual_seed(0)
    net = feat.ResNetBackbone("resnet18").eval()
    state = {f"module.{k}": v for k, v in net.state_dict().items()}  # DataParallel-style names
    state |= {"module.fc.weight": torch.zeros(1000, 512), "module.fc.bias": torch.zeros(1000)}
    torch.save(state, tmp_path / "user.pt")
    fx = feat.FeatureExtractor(tmp_path / "user.pt")
    assert fx.backbone.arch == "resnet18"
    rgb = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = net(feat.to_input(rgb))[0].numpy()
    np.testing.assert_allclose(fx(rgb), expected, rtol=1e-5, atol=1e-6)
    assert not any(p.requires_grad for p in fx.backbone.parameters())
    assert feat.infer_arch(feat.ResNetBackbone("resnet50").state_dict()) == "resnet50"


def test_backbone_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="pretrain-backbone"):
        feat.FeatureExtractor(tmp_path / "none.pt")
    with pytest.raises(ValueError, match="uint8"):
        feat.to_input(np.zeros((8, 8, 3), np.float32))
    with pytest.raises(ValueError, match="unknown backbone"):
        feat.ResNetBackbone("vgg")
    torch.save({"weight": torch.zeros(1)}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="not a ResNet"):
        feat.load_backbone(tmp_path / "bad.pt")


def test_env_features_from_backbone_match_agent_features(tmp_path):
    """Training with a real backbone file: the env and the agent compute the same F_t."""
    path, _ = feat.pretrain_backbone(
        synthetic_views(2), tmp_path / "bb.pt", steps=1, batch_size=2, log_every=0
    )
    cfg = tiny(tmp_path, backbone_weights=str(path), total_timesteps=64)
    train(cfg)
    agent = RLAgent(tmp_path / "run")
    env = FakeEVLEnv(image_size=32, features=True, feature_extractor=feat.FeatureExtractor(path))
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(agent.policy_observation(obs)["features"], obs["features"])
    assert isinstance(env.observation_space["features"], gym.spaces.Box)


def test_policy_kwargs_are_the_papers():
    kw = policy_kwargs()
    assert kw["lstm_hidden_size"] == 256 and kw["net_arch"] == dict(pi=[], vf=[])


def test_cpu_fast_scale_trains_with_the_cheaper_reward_model_only():
    from evl_bench.perception.presets import get_preset
    from evl_bench.rl.train import env_overrides

    cfg = make_config("cpu-fast")
    over = env_overrides(cfg, get_variant(cfg.variant))
    assert over["preset"] == "rl-train" and over["n_reference"] == 16 and over["flow"] == "geometric"
    assert cfg.batch_size == 512 and cfg.learning_rate == 1e-4 and cfg.gamma == 0.99
    cheap, full = get_preset("rl-train"), get_preset("cpu")
    # the same network and images as the evaluation tasks' preset; only the refinement cap is lower
    assert (cheap.image_size, cheap.widths, cheap.acc_stop) == (full.image_size, full.widths, full.acc_stop)
    assert cheap.max_iters < full.max_iters
    import evl_bench.env as evl

    assert "rl-train" not in {evl.get_task(t).preset for t in evl.list_tasks()}
