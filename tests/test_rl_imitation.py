"""Route (b) of issue 40: behaviour cloning of a baseline's movements (``evl_bench.rl.imitation``) into a
movement pretraining, and its fine-tuning through the same transfer as route (a). The fake-env tests
are fast; the ``render`` one clones frontier on the real explore env of ``evl/TinyFixedSteps-v0``."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from evl_bench.actions import MOVE_FORWARD as FORWARD
from evl_bench.actions import NUM_MOVES, ROTATE_LEFT
from evl_bench.rl.checkpoints import export_policy, load_policy
from evl_bench.rl.imitation import (
    CloningError,
    ImitationConfig,
    argmax_accuracy,
    bc_losses,
    clone,
    demo_seed,
    discounted_returns,
    load_demo,
    sequence_batch,
)
from evl_bench.rl.train import make_config, train

FAKE = "tests.rl_fake_env:make"


class TurnThenWalk:
    """A test expert: turns left on the first two steps of an episode, then walks forward (what it does
    depends on the step, so a student must carry its LSTM state along the sequence to copy it)."""

    base_name = "turnwalk"
    privileged: frozenset[str] = frozenset()

    def reset(self, observation: dict, info: dict) -> None:
        self.t = 0

    def next_move(self, observation: dict) -> int:
        self.t += 1
        return ROTATE_LEFT if self.t <= 2 else FORWARD

    act = next_move  # an agent's act: it only moves


EXPERT = "tests.test_rl_imitation:TurnThenWalk"


pytestmark = pytest.mark.usefixtures("rl_test_backbone")


@pytest.fixture(autouse=True)
def _seeded() -> None:
    torch.manual_seed(0)


def fake(tmp_path, name, **changes):
    return make_config(
        "tiny",
        **{"variant": "explore_pretrain", "env_factory": FAKE, "out_dir": str(tmp_path / name), "device": "cpu",
           "n_envs": 1, "max_steps": 8, **changes},
    )  # fmt: skip


def test_discounted_returns_exactly():
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5), [1.5, 1.0, 2.0], rtol=0)
    assert discounted_returns(np.array([]), 0.9).shape == (0,)
    assert demo_seed(0, 3) == demo_seed(0, 3) != demo_seed(0, 4) != demo_seed(1, 3)


def test_config_rejects_bad_counts():
    with pytest.raises(CloningError, match="held_out"):
        ImitationConfig(episodes=4, held_out=4)
    with pytest.raises(CloningError, match="positive"):
        ImitationConfig(epochs=0)


def test_cloning_learns_the_experts_sequence_and_resumes(tmp_path):
    cfg = fake(tmp_path, "bc")
    icfg = ImitationConfig(expert=EXPERT, episodes=5, held_out=1, epochs=10, sequences=2, learning_rate=1e-2)
    summary = clone(cfg, icfg, verbose=False)
    assert summary["demo_episodes"] == 5 and summary["demo_steps"] == 40
    demo = load_demo(tmp_path / "bc" / "demos" / "ep_0000.npz")
    assert demo["actions"].tolist() == [ROTATE_LEFT, ROTATE_LEFT] + [FORWARD] * 6
    assert set(demo) == {"actions", "rewards", "image", "segmentation", "propagated", "features", "wall_s"}
    rows = list(csv.DictReader((tmp_path / "bc" / "bc_curves.csv").open()))
    assert len(rows) == 10
    assert float(rows[-1]["val_nll"]) < 0.5 * float(rows[0]["val_nll"])
    assert float(rows[-1]["val_accuracy"]) == 1.0  # the two turns too, not only the majority move
    meta = json.loads((tmp_path / "bc" / "rl_meta.json").read_text())
    assert meta["config"]["variant"] == "explore_pretrain"
    assert meta["imitation"]["expert_name"] == "turnwalk" and meta["imitation"]["demo_steps"] == 40
    assert meta["imitation"]["collect_s"] == summary["collect_s"] > 0
    assert meta["imitation"]["epochs_done"] == 10
    best = min(range(10), key=lambda e: float(rows[e]["val_nll"]))
    assert meta["imitation"]["best_epoch"] == best and (tmp_path / "bc" / "best.zip").is_file()
    export_policy(tmp_path / "bc" / "best.zip", tmp_path / "bc-best")  # named by the epochs it had
    name = json.loads((tmp_path / "bc-best" / "rl_meta.json").read_text())["name"]
    assert name == f"rl-bc-turnwalk-0k-{best + 1}ep"
    # resuming at the epoch reached trains no further and keeps the demonstrations; two more epochs
    # go on from there, their wall time counted on from the last row's
    again = clone(cfg, icfg, resume=True, verbose=False)
    more = clone(cfg, ImitationConfig(**{**icfg.__dict__, "epochs": 12}), resume=True, verbose=False)
    grown = list(csv.DictReader((tmp_path / "bc" / "bc_curves.csv").open()))
    assert [int(r["epoch"]) for r in grown] == list(range(12)) and more["demo_steps"] == 40
    assert float(grown[10]["wall_s"]) > float(rows[-1]["wall_s"])
    # it went on from the trained student, not from a fresh one
    assert float(grown[10]["val_nll"]) < 0.5 * float(rows[0]["val_nll"])
    # demonstrations walked with other settings are refused, not mixed in
    with pytest.raises(CloningError, match="other settings"):
        clone(cfg, ImitationConfig(**{**icfg.__dict__, "seed": 1}), resume=True, verbose=False)
    assert again["demo_steps"] == 40 and again["train_s"] == pytest.approx(float(rows[-1]["wall_s"]), abs=1)


def test_sequences_are_sequence_major_and_match_stepping_the_policy(tmp_path):
    cfg = fake(tmp_path, "bc")
    clone(cfg, ImitationConfig(expert=EXPERT, episodes=3, held_out=1, epochs=1), verbose=False)
    policy = load_policy(tmp_path / "bc" / "latest.zip")
    demos = [load_demo(tmp_path / "bc" / "demos" / f"ep_{i:04d}.npz") for i in range(2)]
    obs, actions, returns, starts, states = sequence_batch(policy, demos, 0.9)
    assert starts.tolist() == [0.0] * 16  # whole sequences from zero states: sb3's fused LSTM path
    assert actions.tolist() == demos[0]["actions"].tolist() + demos[1]["actions"].tolist()
    np.testing.assert_allclose(returns[8:].numpy(), discounted_returns(demos[1]["rewards"], 0.9), rtol=1e-6)
    with torch.no_grad():
        _, log_prob, _ = policy.evaluate_actions(obs, actions, states, starts)
    # the same log-probabilities as acting step by step with the LSTM state carried (as RLAgent acts)
    for j, demo in enumerate(demos):
        state = None
        for t in range(len(demo["actions"])):
            one, _ = policy.obs_to_tensor({k: demo[k][t] for k in policy.observation_space.spaces})
            zeros = torch.zeros(policy.lstm_hidden_state_shape)
            state = state or (zeros, zeros.clone())
            with torch.no_grad():
                dist, state = policy.get_distribution(one, state, torch.tensor([float(t == 0)]))
            expected = dist.distribution.log_prob(torch.tensor([int(demo["actions"][t])]))
            assert float(log_prob[j * 8 + t]) == pytest.approx(float(expected), abs=1e-5)
    with torch.no_grad():
        nll, vf = bc_losses(policy, demos, 0.9)
    assert float(nll) == pytest.approx(-float(log_prob.mean()), abs=1e-5) and float(vf) >= 0
    assert 0 <= argmax_accuracy(policy, demos) <= 1


def test_a_cloned_pretraining_fine_tunes_under_its_own_name(tmp_path):
    clone(
        fake(tmp_path, "bc"), ImitationConfig(expert=EXPERT, episodes=3, held_out=1, epochs=1), verbose=False
    )
    export_policy(tmp_path / "bc", tmp_path / "bc-export")
    meta = json.loads((tmp_path / "bc-export" / "rl_meta.json").read_text())
    assert meta["name"] == "rl-bc-turnwalk-0k-1ep"
    assert (tmp_path / "bc-export" / "bc_curves.csv").read_text() == (
        tmp_path / "bc" / "bc_curves.csv"
    ).read_text()
    assert load_policy(tmp_path / "bc-export" / "policy.zip").action_space.n == NUM_MOVES
    train(
        fake(tmp_path, "ft", variant="full", total_timesteps=32, max_steps=32),
        init_from=tmp_path / "bc-export",
    )
    init = json.loads((tmp_path / "ft" / "rl_meta.json").read_text())["initialised_from"]
    assert init["imitation"]["expert_name"] == "turnwalk" and init["num_timesteps"] == 24
    # a cloning is not continued by PPO as if it were its own run
    with pytest.raises(ValueError, match="behaviour cloning"):
        train(fake(tmp_path, "bc-ppo", total_timesteps=16), init_from=tmp_path / "bc-export")
    with pytest.raises(ValueError, match="behaviour cloning"):
        train(fake(tmp_path, "bc", total_timesteps=48), resume=True)
    export_policy(tmp_path / "ft", tmp_path / "ft-export")
    assert (
        json.loads((tmp_path / "ft-export" / "rl_meta.json").read_text())["name"]
        == "rl-full-bcturnwalk0k1ep-0k"
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["--held-out", "64"], "held_out"),
        (["--expert", "baselines.frontier:Nope"], "Nope"),
        (["--epochs", "0"], "positive"),
    ],
)
def test_cli_rejects_bad_input_in_one_line(tmp_path, args, message):
    command = [sys.executable, "-m", "evl_bench.rl.commands", "train-bc", "--out", str(tmp_path), *args]
    run = subprocess.run(command, capture_output=True, text=True)
    assert run.returncode == 2 and message in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and not (tmp_path / "demos").exists()


# -- the real explore env ----------------------------------------------------------------------------
@pytest.mark.render
def test_cloning_frontier_on_the_real_explore_env(tmp_path):
    from baselines.frontier import FrontierAgent
    from evl_bench.env.explore import make as make_explore
    from evl_bench.rl.imitation import demo_seed as seed_of

    cfg = make_config(
        "tiny", variant="explore_pretrain", out_dir=str(tmp_path / "bc"), device="cpu", n_envs=1, max_steps=16
    )
    clone(cfg, ImitationConfig(episodes=2, held_out=1, epochs=1), verbose=False)
    demo = load_demo(tmp_path / "bc" / "demos" / "ep_0001.npz")
    assert demo["segmentation"].min() == 255  # S_t all unknown: no network, no refinement
    # frontier walked it with pose and depth; the demo holds neither, and its moves replay exactly
    assert "pose" not in demo and "depth" not in demo
    env = make_explore(cfg.task_id, privileged=FrontierAgent.privileged, max_steps=16, preset="tiny")
    obs, info = env.reset(seed=seed_of(0, 1))
    expert = FrontierAgent()
    expert.reset(obs, {**info, "seed": seed_of(0, 1)})
    moves = []
    for _ in range(16):
        moves.append(expert.next_move(obs))
        obs, *_ = env.step(moves[-1])
    assert moves == demo["actions"].tolist()
