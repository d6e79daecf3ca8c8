"""A training-only env: the EVAL env's movements and exploration reward (eq. 4), and nothing else.

For the first phase of the RL agent's training route (a) of issue 40 (``train-rl --variant
explore_pretrain``, docs/rl-agent.md "Training route for issue 40"): the five movement actions, the
same houses, starts, views, P_t and R^exp as ``evl_bench.env.make`` gives along the same path, but no
segmentation network, no reference views and no perception actions, so a step costs a render, the
flow and F_t (tens of milliseconds) instead of an online refinement (seconds).

It is not a task: it never scores anything and no result is ever made with it; evaluation always
uses ``evl_bench.env.make``. What differs from the task's env along a movement-only path:
- ``segmentation`` (S_t) is all ``UNKNOWN`` (255): there is no network to predict it (the RL
  policy's colour code of 255 is black, i.e. zeros in phi_img's S_t channels);
- the reward is R^exp alone (the final reward of a movement-only episode is 0 in the task's env too:
  its network never changes after the first view), or with ``reward="reference_seen"`` the share of
  the episode's hidden reference views that each new view is the first to show (a training reward,
  docs/rl-agent.md); ``info`` has no mIoU;
- the episode ends after ``max_steps`` steps, for either protocol (no annotation is ever made).

    make("evl/FixedSteps-v0", features=True, feature_extractor=fx, max_steps=256, flow="geometric")
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from evl_bench.actions import MOVEMENT_ACTIONS, NUM_MOVES, check_action
from evl_bench.env.core import (
    camera_info,
    env_setup,
    observation_of,
    observation_space,
    privileged_reset_info,
)
from evl_bench.env.coverage import ReferenceCoverage
from evl_bench.env.episode import Body, HouseWorld, Timer, episode_address, exploration_term, move_body
from evl_bench.env.reference import episode_start, episode_views
from evl_bench.env.tasks import TaskSpec, get_task
from evl_bench.perception.propagation import unknown_fraction
from evl_bench.taxonomy import UNKNOWN

#: The explore env's rewards: eq. 4 (the paper's R^exp), or the share of the episode's reference views
#: (their pixels, as 10 cm voxels) that the new view is the first to show, times ``REFERENCE_SEEN_SCALE``
#: (``reference_seen``: a training reward that uses the hidden reference views, as the final reward does).
EXPLORE_REWARDS = ("exploration", "reference_seen")
REFERENCE_SEEN_SCALE = 1.0


class ExploreEnv(gym.Env):
    """Movements and the exploration reward of a task's episodes, without perception (training only).

    Reset with ``options={"split": "val", "episode": i}`` for the start of an evaluation episode (the
    same start pose as the task's env) or with ``seed=s`` for a random train-split episode, drawn as
    the task's env draws it. Arguments as ``evl_bench.env.make``'s; ``exploration_reward`` must be
    True (it is the only reward here).
    """

    metadata = {"render_modes": [], "name": "evl_explore_v0"}

    def __init__(
        self,
        task: TaskSpec | str,
        privileged: frozenset[str] | set[str] | tuple[str, ...] = frozenset(),
        features: bool = False,
        feature_extractor: Callable[[np.ndarray], np.ndarray] | None = None,
        exploration_reward: bool = True,
        observation_keys: Iterable[str] | None = None,
        reward: str = "exploration",
        **overrides: Any,
    ) -> None:
        if not exploration_reward:
            raise ValueError(
                "the explore env's only reward is the exploration reward: exploration_reward=False"
            )
        if reward not in EXPLORE_REWARDS:
            raise ValueError(f"explore env reward {reward!r}: choose one of {', '.join(EXPLORE_REWARDS)}")
        self.reward = reward
        self.coverage: ReferenceCoverage | None = None
        setup = env_setup(task, privileged, features, feature_extractor, observation_keys, overrides)
        self.task, self.camera, self.privileged = setup.task, setup.camera, setup.privileged
        self.feature_extractor, self.observation_keys = setup.feature_extractor, setup.observation_keys
        space = observation_space(self.camera, self.privileged, self.feature_extractor, self.observation_keys)
        if "segmentation" in space.spaces:  # no network: S_t is all UNKNOWN (255)
            space.spaces["segmentation"] = spaces.Box(
                0, 255, (self.camera.height, self.camera.width), np.uint8
            )
        self.observation_space = space
        self.action_space = spaces.Discrete(NUM_MOVES)
        self.world: HouseWorld | None = None
        self.timing: dict[str, float] = defaultdict(float)
        self._body: Body | None = None

    @property
    def body(self) -> Body:
        if self._body is None:
            raise RuntimeError("call reset() before step()")
        return self._body

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        split = options.get("split", "train")
        house_seed, start_index = episode_address(self.task, split, options.get("episode"), self.np_random)
        self.world = None
        self.world = HouseWorld.get(house_seed, self.task.house_size, self.camera)
        if self.reward == "reference_seen":  # the reference views, for the reward only (never observed)
            start, references = episode_views(
                self.task.episode_seed, split, house_seed, start_index, self.world.nav,
                self.task.reference_radius_m, self.task.n_reference,
            )  # fmt: skip
            frame = self.world.scene.render(start)
            self.coverage = ReferenceCoverage(self.world.scene.render(p) for p in references)
            self.coverage.see(frame)
        else:
            start = episode_start(self.task.episode_seed, split, house_seed, start_index, self.world.nav)
            frame = self.world.scene.render(start)
        self._body = Body(start, frame, frame.labels.copy(), visited=[start.xy])
        self.t = 0
        self.house_seed, self.start_index = house_seed, start_index
        info: dict[str, Any] = {
            "camera": camera_info(self.camera),
            "reference_radius_m": self.task.reference_radius_m,
            "max_steps": self.task.max_steps,
            **self._body_info(),
        }
        info.update(privileged_reset_info(self.privileged, start, self.world.nav))
        return self._observation(), info

    def step(self, action):
        body = self.body
        action = check_action(action)
        if action not in MOVEMENT_ACTIONS:
            raise ValueError(f"the explore env has movement actions 0..{NUM_MOVES - 1} only, got {action}")
        assert self.world is not None
        body.actions.append(action)
        move_body(body, action, self.world, self.task.flow, self._timed)
        if self.coverage is not None:
            reward = REFERENCE_SEEN_SCALE * self.coverage.see(body.frame)
        else:
            reward = exploration_term(self.task, body, [body])
        self.t += 1
        body.visited.append(body.pose.xy)
        body.poses.append(body.pose.to_list())
        terminated = self.t >= self.task.max_steps
        info = {"reward_terms": {self.reward: reward}, **self._body_info()}
        return self._observation(), reward, terminated, False, info

    def _body_info(self) -> dict[str, Any]:
        body = self.body
        return {
            "step": self.t,
            "collided": bool(body.collided),
            "unknown_fraction": unknown_fraction(body.propagated),
        }

    def _observation(self) -> dict[str, Any]:
        return observation_of(
            self.body,
            _unknown_segmentation,
            self._timed,
            self.privileged,
            self.feature_extractor,
            self.observation_keys,
        )

    def _timed(self, name: str) -> Timer:
        return Timer(self.timing, name)

    def close(self) -> None:
        self.world = None
        self._body = None


def _unknown_segmentation(rgb: np.ndarray) -> np.ndarray:
    """S_t without a network: every pixel UNKNOWN."""
    return np.full(rgb.shape[:2], UNKNOWN, np.uint8)


def make(
    task_id: str, privileged: frozenset[str] | set[str] | tuple[str, ...] = frozenset(), **kwargs: Any
) -> ExploreEnv:
    """The explore env of a registered task (``evl_bench.env.make``'s signature: a train-rl env factory,
    ``evl_bench.env.explore:make``)."""
    return ExploreEnv(get_task(task_id), privileged=privileged, **kwargs)
