"""The Gymnasium conventions a newcomer's code relies on: actions as the action space defines them,
time limits (``max_episode_steps``, ``truncated``), the reset info's seed and episode address, videos,
and SB3's checks and training loop on the tiny tasks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

import evl_bench.env as evl
from evl_bench.actions import ANNOTATE, NUM_ACTIONS, ROTATE_LEFT, ROTATE_RIGHT, check_action

TASK = "evl/TinyFixedSteps-v0"
BUDGET = "evl/TinyFixedBudget-v0"
SB3_TASK = "evl/TinySB3FixedSteps-v0"
ROOT = Path(__file__).resolve().parent.parent


class _IndexLies(int):
    def __int__(self) -> int:
        return 99

    def __index__(self) -> int:
        return 99


CANDIDATES = [
    0, 4, 6, 7, -1, 2**70, True, False,
    np.int64(4), np.int8(4), np.uint8(4), np.uint64(4), np.int64(7), np.bool_(True),
    np.array(4), np.array(4, dtype=np.int32), np.array(4, dtype=np.uint64), np.array([4]), np.array([[4]]),
    np.array(4.0), 4.0, np.float32(4), "4", b"\x04", None, [4], (4,), 4 + 0j, _IndexLies(3),
]  # fmt: skip


@pytest.mark.parametrize("action", CANDIDATES, ids=repr)
def test_step_takes_exactly_what_the_action_space_contains(action):
    from evl_bench.env.core import space_action

    space = spaces.Discrete(NUM_ACTIONS)
    if space.contains(action):
        assert (
            space_action(space, action) == int(np.asarray(action))
            and type(space_action(space, action)) is int
        )
    else:
        with pytest.raises(
            ValueError, match=r"^invalid action .* \(not in the action space Discrete\(7\)\): .*6 Collect\)$"
        ):
            space_action(space, action)


def test_the_wire_stays_strict_where_the_env_follows_the_space():
    space = spaces.Discrete(NUM_ACTIONS)
    for action in (np.array(4), True, np.array(4, dtype=np.int32)):
        assert space.contains(action)
        with pytest.raises(ValueError, match="invalid action"):
            check_action(action)  # what an agent's reply over the wire must be: an int


@pytest.mark.render
def test_sb3_predict_output_steps_the_env():
    """``model.predict`` gives a 0-d array; np.int64 comes from ``action_space.sample()``."""
    env = evl.make(TASK)
    env.reset(options={"split": "val", "episode": 0})
    ep = env.unwrapped.episode
    for action in (np.array(ROTATE_LEFT), np.int64(ROTATE_RIGHT), np.array(ROTATE_LEFT, dtype=np.int32)):
        env.step(action)
    assert ep.bodies[0].actions == [ROTATE_LEFT, ROTATE_RIGHT, ROTATE_LEFT]
    assert all(type(a) is int for a in ep.bodies[0].actions)  # records stay plain ints
    env.close()


def test_max_episode_steps_is_the_step_limit_of_every_task():
    for task_id in evl.list_tasks():
        task = evl.get_task(task_id)
        assert gymnasium.spec(task_id).max_episode_steps == task.max_steps
        assert evl.make(task_id).spec.max_episode_steps == task.max_steps
    assert gymnasium.spec("evl/FixedSteps-v0").max_episode_steps == 256
    assert gymnasium.spec("evl/FixedBudget-v0").max_episode_steps == 3000  # the action cap
    assert evl.make(TASK, max_steps=3).spec.max_episode_steps == 3  # an override's own limit
    assert gymnasium.make(TASK).spec.max_episode_steps == 12


@pytest.mark.render
def test_a_fixed_budget_episode_terminates_at_its_budget_and_is_truncated_at_its_cap():
    env = evl.make(BUDGET)
    env.reset(options={"split": "val", "episode": 0})
    ends = [env.step(ANNOTATE)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (True, False)]
    capped = evl.make(BUDGET, max_steps=2)
    capped.reset(options={"split": "val", "episode": 0})
    assert [capped.step(ANNOTATE)[2:4] for _ in range(2)] == [(False, False), (False, True)]


@pytest.mark.render
def test_gymnasium_make_truncates_a_fixed_steps_episode_once_at_its_end():
    env = gymnasium.make(TASK)  # with Gymnasium's TimeLimit at the same step
    env.reset(options={"split": "val", "episode": 1})
    ends = [env.step(ROTATE_LEFT)[2:4] for _ in range(12)]
    assert ends == [(False, False)] * 11 + [(False, True)]


def test_address_info_hides_a_hidden_rounds_house_and_start():
    from evl_bench.env.core import address_info

    public = address_info(7, "val", 1, 1234, 2, hidden=False)
    assert public == {"seed": 7, "split": "val", "episode": 1, "house_seed": 1234, "start_index": 2}
    hidden = address_info(None, "challenge:r1", 0, 98765, 4321, hidden=True)
    assert hidden == {
        "seed": None,
        "split": "challenge:r1",
        "episode": 0,
        "house_seed": None,
        "start_index": None,
    }


class _HiddenSplit:
    """A challenge round's hidden split as the env sees it (``EpisodeTable``)."""

    split = "challenge:h1"

    def num_episodes(self) -> int:
        return 1

    def episode_address(self, episode: int) -> tuple[int, int]:
        return 3_000_017, 1_234_567


@pytest.mark.render
def test_the_reset_info_gives_the_seed_and_the_episode_address():
    env = evl.make(TASK)
    _, info = env.reset(seed=5, options={"split": "val", "episode": 1})
    task = evl.get_task(TASK)
    assert info["seed"] == 5 and (info["split"], info["episode"]) == ("val", 1)
    assert (info["house_seed"], info["start_index"]) == task.episode_address("val", 1)
    _, info = env.reset()  # a random training episode; the generator's seed is the one of the first reset
    ep = env.unwrapped.episode
    assert info["seed"] == 5 and (info["split"], info["episode"]) == ("train", None)
    assert (info["house_seed"], info["start_index"]) == (ep.house_seed, ep.start_index)
    _, info = evl.make(TASK).reset(options={"split": "val", "episode": 0})
    assert isinstance(info["seed"], int)  # drawn by Gymnasium when none is given
    hidden = evl.make(TASK, challenge=_HiddenSplit())
    _, info = hidden.reset(options={"split": "challenge:h1", "episode": 0})
    assert (info["house_seed"], info["start_index"]) == (None, None) and info["split"] == "challenge:h1"
    assert "3000017" not in json.dumps(info, default=str) and "1234567" not in json.dumps(info, default=str)
    assert hidden.unwrapped.episode.house_seed == 3_000_017  # the episode did run on the hidden house
    env.close()
    hidden.close()


@pytest.mark.render
def test_the_documented_agent_resets_in_a_plain_gymnasium_loop():
    """The first agent of docs/writing-an-agent.md seeds itself from ``info["seed"]``."""
    doc = (ROOT / "docs" / "writing-an-agent.md").read_text()
    namespace: dict = {}
    exec(doc.split("```python\n", 1)[1].split("```", 1)[0], namespace)
    env = gymnasium.make(TASK)
    obs, info = env.reset(seed=0)
    agent = namespace["MyAgent"]()
    agent.reset(obs, info)
    for _ in range(2):
        obs, *_ = env.step(agent.act(obs))
    env.close()


def test_the_default_video_trigger_is_gymnasiums():
    from evl_bench.env.video import capped_cubic_video_schedule

    assert [e for e in range(3001) if capped_cubic_video_schedule(e)] == [
        0, 1, 8, 27, 64, 125, 216, 343, 512, 729, 1000, 2000, 3000,
    ]  # fmt: skip


def test_write_video_refuses_what_it_cannot_write(tmp_path):
    from evl_bench.env.video import write_video

    frame = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ValueError, match=r"name the video \.mp4 or \.gif"):
        write_video([frame], tmp_path / "a.avi", 4)
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "a.mp4", 4)
    with pytest.raises(ValueError, match=r"frame 1 is uint8 \(4, 8, 3\)"):
        write_video([frame, frame[:4]], tmp_path / "a.gif", 4)


@pytest.mark.render
@pytest.mark.parametrize("video_format", ["mp4", "gif"])
def test_record_video_writes_each_recorded_episode(tmp_path, video_format):
    import cv2
    from PIL import Image

    from evl_bench.env.video import RecordVideo

    env = RecordVideo(
        gymnasium.make(TASK, render_mode="rgb_array"), tmp_path, episode_trigger=lambda e: e == 0,
        video_format=video_format,
    )  # fmt: skip
    for _ in range(2):
        env.reset(options={"split": "val", "episode": 0})
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(ROTATE_LEFT)
            done = terminated or truncated
    env.close()
    assert [p.name for p in env.paths] == [f"rl-video-episode-0.{video_format}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"rl-video-episode-0.{video_format}"]
    path = env.paths[0]
    if video_format == "gif":
        with Image.open(path) as gif:
            assert (gif.n_frames, gif.size) == (13, (776, 256))  # the reset's frame and 12 steps
    else:
        cap = cv2.VideoCapture(str(path))
        frames = []
        while (got := cap.read())[0]:
            frames.append(got[1])
        cap.release()
        assert len(frames) == 13 and frames[0].shape == (256, 776, 3)
    with pytest.raises(ValueError, match="make it with render_mode='rgb_array'"):
        RecordVideo(gymnasium.make(TASK), tmp_path)


# --- SB3 -------------------------------------------------------------------------------------


@pytest.mark.render
@pytest.mark.parametrize("task_id", [TASK, BUDGET, SB3_TASK])
def test_gymnasium_and_sb3_check_env_pass_on_the_tiny_tasks(task_id):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    gym_check_env(evl.make(task_id).unwrapped, skip_render_check=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(evl.make(task_id).unwrapped)
    small = [
        str(w.message) for w in caught if "36x36" in str(w.message) or "minimal resolution" in str(w.message)
    ]
    assert bool(small) == (task_id != SB3_TASK), small  # 32 px is below SB3's CNN minimum; 48 px is not


@pytest.mark.render
# Runs in the default suite (and so in CI): 104 s measured on 2 shared cores (10 min when they were
# heavily loaded).
def test_the_sb3_ppo_example_trains_and_predicts():
    """docs/examples/sb3_ppo_tiny.py with 32 training steps (one PPO rollout and update)."""
    script = ROOT / "docs" / "examples" / "sb3_ppo_tiny.py"
    out = subprocess.run(
        [sys.executable, str(script), "32"], capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert lines[0].startswith("trained 32 steps") and lines[1].startswith("val episode 0: house ")
    assert lines[2].startswith("16 steps (truncated)")
