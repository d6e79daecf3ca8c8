"""Cooperative embodied active learning: N agents in one house (PettingZoo ParallelEnv).

All agents share one segmentation network, one training set, one annotation budget and one
reference set; each has its own body (pose, view, propagated annotation). Every step all agents act
at once, in the fixed order of ``possible_agents``; perception actions refine the shared network in
that order. Each agent is rewarded for its own actions (perception improvement, annotation penalty,
exploration measured against the visits of the whole team) and all share the final reward.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from evl_bench.actions import NUM_ACTIONS
from evl_bench.env.core import (
    RENDER_FPS,
    RENDER_MODES,
    address_info,
    body_observation,
    episode_map,
    observation_space,
    space_action,
)
from evl_bench.env.episode import Episode
from evl_bench.env.tasks import TaskSpec, get_task
from evl_bench.env.view import side_by_side
from evl_bench.perception.presets import get_preset
from evl_bench.world.geometry import CameraConfig


def _fresh_seed() -> int:
    """A seed from the OS's entropy (what Gymnasium seeds an unseeded env with)."""
    entropy = np.random.SeedSequence().entropy
    assert isinstance(entropy, int)
    return entropy


class EVALParallelEnv(ParallelEnv):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS, "name": "evl_parallel_v0"}

    def __init__(
        self,
        task: TaskSpec | str,
        num_agents: int = 2,
        privileged: frozenset[str] = frozenset(),
        feature_extractor: Callable[[np.ndarray], np.ndarray] | None = None,
        device: str = "auto",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.task = get_task(task) if isinstance(task, str) else task
        if overrides:
            self.task = self.task.replace(**overrides)
        if num_agents < 1:
            raise ValueError("num_agents must be >= 1")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(num_agents)]
        self.agents: list[str] = []
        self.privileged = frozenset(privileged)
        self.feature_extractor = feature_extractor
        preset = get_preset(self.task.preset)
        self.camera = CameraConfig(width=preset.image_size, height=preset.image_size)
        self._obs_space = observation_space(self.camera, self.privileged, feature_extractor)
        self._act_space = spaces.Discrete(NUM_ACTIONS)
        self.episode = Episode(self.task, preset, self.camera, device)
        self._seed: int | None = None  # the seed of ``_rng``: the reset info's ``seed``
        self._rng = np.random.default_rng()

    @property
    def timing(self) -> dict[str, float]:
        """Seconds spent loading, rendering, refining, ... in the current episode (wall clock)."""
        return dict(self.episode.timing)

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None or self._seed is None:  # unseeded at first: a seed from the OS, as Gymnasium's
            self._seed = int(seed) if seed is not None else _fresh_seed()
            self._rng = np.random.default_rng(self._seed)
        options = dict(options or {})
        self.agents = list(self.possible_agents)
        ep = self.episode
        ep.start(
            options.get("split", "train"), options.get("episode"), self._rng, n_bodies=self.max_num_agents
        )
        obs = {
            a: body_observation(ep, i, self.privileged, self.feature_extractor)
            for i, a in enumerate(self.agents)
        }
        address = address_info(self._seed, ep.split, ep.episode, ep.house_seed, ep.start_index, ep.hidden)
        infos = {a: {**ep.body_info(i, with_scores=False), **address} for i, a in enumerate(self.agents)}
        return obs, infos

    def render(self) -> np.ndarray | None:
        """``render_mode="rgb_array"``: each agent's first-person view and a top-down map with every
        agent's path and pose (in the colours of agent_0, agent_1, ...), side by side."""
        ep = self.episode
        if self.render_mode != "rgb_array" or ep.world is None or not hasattr(ep, "bodies"):
            return None
        return side_by_side([b.frame.rgb for b in ep.bodies] + [episode_map(ep)])

    def close(self) -> None:
        """Let go of the house's scene (the renderer stays, for the next env of the process)."""
        self.episode.close()
        self.agents = []

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {missing}")
        ep = self.episode
        terms = {a: ep.act(i, space_action(self._act_space, actions[a])) for i, a in enumerate(self.agents)}
        terminated, truncated, final = ep.tick()
        rewards = {}
        for a in self.agents:
            terms[a]["final"] = final
            rewards[a] = float(sum(terms[a].values()))
        ep.total_reward += float(np.mean(list(rewards.values())))
        obs = {
            a: body_observation(ep, i, self.privileged, self.feature_extractor)
            for i, a in enumerate(self.agents)
        }
        infos = {a: {"reward_terms": terms[a], **ep.body_info(i)} for i, a in enumerate(self.agents)}
        if terminated or truncated:
            # Wall-clock timing stays out of the infos (they repeat exactly for a seed): ``self.timing``.
            summary = dataclasses.replace(ep.summary(self.privileged), timing={})
            for a in self.agents:
                infos[a]["episode_summary"] = summary
        terms_d = {a: terminated for a in self.agents}
        trunc_d = {a: truncated for a in self.agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms_d, trunc_d, infos
