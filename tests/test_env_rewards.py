"""Rewards (paper eq. 1-4) against hand-computed values."""

import math

import numpy as np
import pytest

from evl_bench.env import rewards as R


def test_final_reward_is_the_miou_difference():
    assert R.final_reward(0.42, 0.12) == pytest.approx(0.30)


def test_annotate_is_penalised_collect_is_not():
    assert R.perception_reward(0.50, 0.45, annotate=True, eps_ann=0.01) == pytest.approx(0.04)
    assert R.perception_reward(0.50, 0.45, annotate=False, eps_ann=0.01) == pytest.approx(0.05)
    assert R.perception_reward(0.40, 0.45, annotate=True, eps_ann=0.01) == pytest.approx(-0.06)


def test_visit_density_by_hand():
    visited = np.array([[0.0, 0.0], [0.3, 0.0]])
    # k(x, x_i) = exp(-d^2 / (2 h^2)), h = 0.3: d = 0 -> 1, d = 0.3 -> exp(-0.5)
    assert R.visit_density(np.array([0.0, 0.0]), visited, 0.3) == pytest.approx((1 + math.exp(-0.5)) / 2)
    assert R.visit_density(np.array([0.0, 0.0]), np.zeros((0, 2)), 0.3) == 0.0


def test_exploration_reward_by_hand():
    a = b = 0.003
    # Standing on the only visited spot: a - b * 1 = 0.
    assert R.exploration_reward(np.array([1.0, 2.0]), np.array([[1.0, 2.0]]), a, b, 0.3) == pytest.approx(0.0)
    # Far from everything: the full a.
    assert R.exploration_reward(np.array([10.0, 0.0]), np.array([[0.0, 0.0]]), a, b, 0.3) == pytest.approx(a)
    # One move of 25 cm from a single visit: a - b exp(-0.25^2 / 0.18).
    expected = 0.003 - 0.003 * math.exp(-(0.25**2) / (2 * 0.09))
    assert R.exploration_reward(np.array([0.25, 0.0]), np.array([[0.0, 0.0]]), a, b, 0.3) == pytest.approx(
        expected
    )
