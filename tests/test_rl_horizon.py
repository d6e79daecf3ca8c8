"""RL training ends its episodes at the task's step limit as a terminal state (no bootstrap past it),
although the task env reports that step as Gymnasium's truncation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from evl_bench.rl.train import HorizonEnds


class _Limited(gym.Env):
    observation_space = gym.spaces.Box(0, 1, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, steps: int = 3):
        self.steps, self.t = steps, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(1, np.float32), 1.0, False, self.t >= self.steps, {}


def test_the_step_limit_ends_a_training_episode_as_terminal():
    env = HorizonEnds(_Limited(3))
    env.reset(seed=0)
    ends = [env.step(0)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (True, False)]
    assert _Limited(1).step(0)[2:4] == (False, True)  # the env alone: truncated
