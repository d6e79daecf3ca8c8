"""The single-agent EVAL environment (Gymnasium API). The episode semantics live in ``episode.py``."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from evl_bench.actions import ACTIONS, NUM_ACTIONS, check_action
from evl_bench.env.actions import DEFAULT_OBSERVATION_KEYS, OBSERVATION_KEYS, OPT_IN_KEYS, PRIVILEGED
from evl_bench.env.episode import Body, Episode
from evl_bench.env.summary import EpisodeSummary
from evl_bench.env.tasks import EpisodeTable, TaskSpec, get_task
from evl_bench.env.view import map_panel, side_by_side
from evl_bench.perception.presets import PerceptionPreset, get_preset
from evl_bench.taxonomy import NUM_CLASSES
from evl_bench.world.geometry import CameraConfig, Pose2D
from evl_bench.world.navigation import NavGrid


def observation_space(
    camera: CameraConfig,
    privileged: frozenset[str],
    feature_extractor: Callable[[np.ndarray], np.ndarray] | None = None,
    keys: frozenset[str] = DEFAULT_OBSERVATION_KEYS,
) -> spaces.Dict:
    """image I_t, predicted segmentation S_t, propagated annotation P_t (255 = unknown), the bump
    sensor; F_t when asked for; pose / depth only for agents that declared them; the network's
    uncertainty maps only where ``keys`` names them; of these only ``keys``."""
    H, W = camera.height, camera.width
    obs: dict[str, spaces.Space] = {
        "image": spaces.Box(0, 255, (H, W, 3), np.uint8),
        "segmentation": spaces.Box(0, NUM_CLASSES - 1, (H, W), np.uint8),
        "propagated": spaces.Box(0, 255, (H, W), np.uint8),
        "collided": spaces.Discrete(2),
    }
    if feature_extractor is not None:  # F_t's shape: run the extractor once on a blank image
        shape = np.asarray(feature_extractor(np.zeros((H, W, 3), np.uint8))).shape
        obs["features"] = spaces.Box(-np.inf, np.inf, shape, np.float32)
    if "pose" in privileged:
        obs["pose"] = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    if "depth" in privileged:
        obs["depth"] = spaces.Box(0.0, np.inf, (H, W), np.float32)
    obs.update(uncertainty_spaces(H, W, keys & OPT_IN_KEYS))
    return spaces.Dict({k: v for k, v in obs.items() if k in keys})


def uncertainty_spaces(H: int, W: int, keys: frozenset[str]) -> dict[str, spaces.Space]:
    """The opt-in uncertainty keys among ``keys``: ``uncertainty`` (3, H, W) float32, per pixel the
    softmax's entropy in nats (0 .. ln 40), its largest probability and the margin between the two
    largest (0 .. 1); ``bald`` (H, W) float32, the Monte-Carlo-dropout mutual information (0 .. ln 40)."""
    h_max = np.float32(np.log(NUM_CLASSES))
    high = np.broadcast_to(np.array([h_max, 1.0, 1.0], np.float32)[:, None, None], (3, H, W)).copy()
    out: dict[str, spaces.Space] = {}
    if "uncertainty" in keys:
        out["uncertainty"] = spaces.Box(np.zeros((3, H, W), np.float32), high, dtype=np.float32)
    if "bald" in keys:
        out["bald"] = spaces.Box(0.0, h_max, (H, W), np.float32)
    return out


def camera_info(camera: CameraConfig) -> dict[str, Any]:
    """The camera as the reset info gives it (intrinsics, height above the floor, size, field of view)."""
    return {
        "K": camera.intrinsics().tolist(),
        "height_m": camera.height_m,
        "width": camera.width,
        "height": camera.height,
        "fovy_deg": camera.fovy_deg,
    }


def privileged_reset_info(privileged: frozenset[str], start: Pose2D, nav: NavGrid) -> dict[str, Any]:
    """What the reset info adds for privileged agents: the start pose (``pose`` or ``floor_plan``)
    and the floor plan's free cells, cell size and origin (``floor_plan``)."""
    info: dict[str, Any] = {}
    if privileged & {"pose", "floor_plan"}:
        info["start_pose"] = start.to_list()
    if "floor_plan" in privileged:
        info["floor_plan"] = {
            "free": nav.free.copy(),
            "cell": float(nav.cell),
            "origin": [float(v) for v in nav.origin],
        }
    return info


def space_action(space: spaces.Discrete, action: object) -> int:
    """The action as a Python int when ``space.contains(action)`` (a Python int, bools included, a
    numpy integer scalar or 0-d integer array that casts to the space's dtype, in range), else a
    one-line ValueError naming the valid actions. The Gymnasium API's rule; the agent wire keeps its
    own stricter one (``evl_bench.actions.check_action``: JSON integers only)."""
    if not space.contains(action):
        names = ", ".join(f"{i} {n}" for i, n in enumerate(ACTIONS))
        raise ValueError(
            f"invalid action {_short_repr(action)} (not in the action space {space}): pass an int, a numpy "
            f"integer or a 0-d integer array in 0..{NUM_ACTIONS - 1} ({names})"
        )
    as_np = np.dtype(space.dtype).type(action) if isinstance(action, int) else action  # as contains reads it
    return check_action(int(cast("np.integer[Any] | np.ndarray", as_np)))


def _short_repr(value: object) -> str:
    try:
        text = repr(value)
    except Exception:  # a hostile repr must not replace the error
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= 80 else text[:77] + "..."


def address_info(
    seed: int | None, split: str, episode: int | None, house_seed: int, start_index: int, hidden: bool
) -> dict[str, Any]:
    """The reset info's episode address: the reset's ``seed``, the ``split`` and ``episode`` asked for
    (None: a random training episode) and the ``house_seed`` and ``start_index`` they resolve to, both
    None on a challenge round's hidden split (its houses and starts are the round's secret)."""
    return {
        "seed": seed,
        "split": split,
        "episode": episode,
        "house_seed": None if hidden else house_seed,
        "start_index": None if hidden else start_index,
    }


def check_observation_keys(keys: Iterable[str] | None) -> frozenset[str]:
    """The keys an agent asked for (None: every key but the opt-in ones), or ValueError naming the
    unknown ones."""
    if keys is None:
        return DEFAULT_OBSERVATION_KEYS
    keys = frozenset(keys)
    if keys - OBSERVATION_KEYS:
        raise ValueError(
            f"unknown observation keys {sorted(keys - OBSERVATION_KEYS)}; choose from {sorted(OBSERVATION_KEYS)}"
        )
    return keys


@dataclass(frozen=True)
class EnvSetup:
    """What an env of a task builds from its arguments, checked: the task's env and the training-only
    explore env (``evl_bench.env.explore``) alike."""

    task: TaskSpec
    preset: PerceptionPreset
    camera: CameraConfig
    privileged: frozenset[str]
    feature_extractor: Callable[[np.ndarray], np.ndarray] | None
    observation_keys: frozenset[str]


def env_setup(
    task: TaskSpec | str,
    privileged: Iterable[str],
    features: bool,
    feature_extractor: Callable[[np.ndarray], np.ndarray] | None,
    observation_keys: Iterable[str] | None,
    overrides: dict[str, Any],
) -> EnvSetup:
    """The task (a registered id or a spec, ``overrides`` applied), its preset and camera, and the
    checked privileged information, F_t extractor and observation keys; ValueError on bad ones."""
    spec = get_task(task) if isinstance(task, str) else task
    if overrides:
        spec = spec.replace(**overrides)
    privileged = frozenset(privileged)
    if privileged - PRIVILEGED:
        raise ValueError(
            f"unknown privileged information {sorted(privileged - PRIVILEGED)}; choose from {sorted(PRIVILEGED)}"
        )
    if features and feature_extractor is None:
        raise ValueError("features=True needs a feature_extractor")
    preset = get_preset(spec.preset)
    return EnvSetup(
        task=spec,
        preset=preset,
        camera=CameraConfig(width=preset.image_size, height=preset.image_size),
        privileged=privileged,
        feature_extractor=feature_extractor if features else None,
        observation_keys=check_observation_keys(observation_keys),
    )


#: Frames per second of a video of an episode (``RecordVideo``): four actions a second.
RENDER_FPS = 4
RENDER_MODES = ("rgb_array",)


class EVALEnv(gym.Env):
    """Embodied visual active learning for semantic segmentation, one agent.

    Reset with ``options={"split": "val", "episode": i}`` for an evaluation episode (fully determined
    by the task, split and index), or with ``seed=s`` (split "train" by default) for a random
    training episode. The reset info gives the episode's address (``seed``, ``split``, ``episode``,
    ``house_seed``, ``start_index``; see ``address_info``). An episode ends truncated at ``max_steps``
    (a time limit: the end of a fixed_steps episode, the action cap of a fixed_budget one) or
    terminated when a fixed_budget task's annotations are spent. ``step`` takes exactly the actions
    ``action_space.contains`` accepts.

    Args:
        task: a TaskSpec or a registered task id (see ``evl_bench.env.list_tasks()``).
        privileged: what the agent declared: "pose" and "depth" are added to the observation,
            "floor_plan" (and the start pose) arrive in the reset info. Recorded in the summary.
        features: add F_t, a deep feature map of the image, to the observation (the RL agent).
        feature_extractor: callable uint8 (H, W, 3) -> float32 (C, h, w); needed with features=True.
        exploration_reward: False drops eq. 4 (the paper's R_exp = 0 ablation).
        device: torch device of the segmentation network ("auto": a GPU if present).
        observation_keys: the observation keys the agent reads (None: all). The others are left
            out, and S_t (``segmentation``, a forward pass per step) is computed only when asked for;
            nothing else changes (the network's training does not depend on S_t).
        challenge: the hidden episodes of a challenge round (``evl_bench.challenge.rounds.Round`` with
            its secret): ``reset(options={"split": challenge.split, "episode": i})`` runs them. The
            reset info has the same keys as on a public split, but nothing in it names the house or
            the start (its ``house_seed`` and ``start_index`` are None).
        overrides: TaskSpec fields to change (e.g. max_steps=32); the spec hash changes with them.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS, "name": "evl_v0"}

    def __init__(
        self,
        task: TaskSpec | str,
        privileged: frozenset[str] | set[str] | tuple[str, ...] = frozenset(),
        features: bool = False,
        feature_extractor: Callable[[np.ndarray], np.ndarray] | None = None,
        exploration_reward: bool = True,
        render_mode: str | None = None,
        device: str = "auto",
        observation_keys: Iterable[str] | None = None,
        challenge: EpisodeTable | None = None,
        **overrides: Any,
    ) -> None:
        setup = env_setup(task, privileged, features, feature_extractor, observation_keys, overrides)
        self.task, self.camera, self.privileged = setup.task, setup.camera, setup.privileged
        self.feature_extractor, self.observation_keys = setup.feature_extractor, setup.observation_keys
        preset = setup.preset
        self.observation_space = observation_space(
            self.camera, self.privileged, self.feature_extractor, self.observation_keys
        )
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._segmentation: np.ndarray | None = None
        self._observed = False  # an observation was made (render has a frame to show)
        self.episode = Episode(self.task, preset, self.camera, device, challenge=challenge)
        self.episode.exploration_reward = exploration_reward
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        ep = self.episode
        ep.start(options.get("split", "train"), options.get("episode"), self.np_random)
        self._started = True
        seed = seed if seed is not None else self.np_random_seed  # Gymnasium drew one if none was given
        info: dict[str, Any] = {
            "camera": camera_info(self.camera),
            "reference_radius_m": self.task.reference_radius_m,
            "max_steps": self.task.max_steps,
            "max_annotations": self.task.max_annotations,
            **ep.body_info(0, with_scores=False),  # the reference views stay hidden
            **address_info(seed, ep.split, ep.episode, ep.house_seed, ep.start_index, ep.hidden),
        }
        info.update(privileged_reset_info(self.privileged, ep.bodies[0].pose, ep.house.nav))
        return self._observation(), info

    def step(self, action):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        action = space_action(cast("spaces.Discrete", self.action_space), action)
        ep = self.episode
        terms = ep.act(0, action)
        terminated, truncated, terms["final"] = ep.tick()
        reward = float(sum(terms.values()))
        ep.total_reward += reward
        info = {"reward_terms": terms, "action": ACTIONS[action], **ep.body_info(0)}
        if terminated or truncated:
            info["episode_summary"] = ep.summary(self.privileged)
            self._started = False
        return self._observation(), reward, terminated, truncated, info

    def end_episode(self) -> EpisodeSummary:
        """End the running episode where it stands (its agent failed) and return its
        ``episode_summary``: the network trained so far, scored on the reference views exactly as at
        a normal end, with a last curve point at the current step."""
        if not self._started:
            raise RuntimeError("no episode is running")
        ep = self.episode
        if ep.curve[-1]["step"] != ep.t:
            ep.curve.append(ep._curve_point())  # the scores of the network as it is now
        self._started = False
        return ep.summary(self.privileged)

    def _observation(self) -> dict[str, Any]:
        obs = body_observation(
            self.episode, 0, self.privileged, self.feature_extractor, self.observation_keys
        )
        self._segmentation = obs.get("segmentation")  # None when the agent does not read S_t
        self._observed = True
        return obs

    def close(self) -> None:
        """Let go of the house's scene (the renderer stays, for the next env of the process)."""
        self.episode.close()
        self._started = False

    def render(self) -> np.ndarray | None:
        """``render_mode="rgb_array"``: the first-person view, the network's segmentation of it and a
        top-down map with the path so far, side by side (uint8, 256 x 776 x 3); None before reset."""
        if self.render_mode != "rgb_array" or not self._observed or self.episode.world is None:
            return None
        from evl_bench.world.draw import label_colors

        body = self.episode.bodies[0]
        if self._segmentation is None:  # the agent does not read S_t: the picture still shows it
            self._segmentation = self.episode.predict(body.frame.rgb)
        return side_by_side([body.frame.rgb, label_colors(self._segmentation), episode_map(self.episode)])


def episode_map(ep: Episode) -> np.ndarray:
    """The top-down map of an episode's house with every body's path and pose."""
    nav = ep.house.nav
    paths = [b.visited for b in ep.bodies]
    return map_panel(nav.free, nav.origin, nav.cell, paths, [b.pose.to_list() for b in ep.bodies])


def body_observation(
    ep: Episode,
    i: int,
    privileged: frozenset[str],
    feature_extractor: Callable[[np.ndarray], np.ndarray] | None,
    keys: frozenset[str] = DEFAULT_OBSERVATION_KEYS,
) -> dict[str, Any]:
    """The observation of body i (shared by the single- and the multi-agent env), ``keys`` only."""
    body = ep.bodies[i]
    if not keys & OPT_IN_KEYS:
        return observation_of(body, ep.predict, ep.timed, privileged, feature_extractor, keys)
    network_keys = keys & (OPT_IN_KEYS | {"segmentation"})  # S_t and the maps, from one forward pass
    obs = observation_of(body, ep.predict, ep.timed, privileged, feature_extractor, keys - network_keys)
    obs.update(ep.view_outputs(i, network_keys))
    return obs


def observation_of(
    body: Body,
    predict: Callable[[np.ndarray], np.ndarray],
    timed: Callable[[str], Any],
    privileged: frozenset[str],
    feature_extractor: Callable[[np.ndarray], np.ndarray] | None,
    keys: frozenset[str] = DEFAULT_OBSERVATION_KEYS,
) -> dict[str, Any]:
    """A body's observation, ``keys`` only; ``predict`` gives S_t from the RGB image (the episode's
    network, or the explore env's all-unknown map), ``timed`` times the feature extractor. The opt-in
    uncertainty keys need the episode's network: ``body_observation`` adds them."""
    if keys & OPT_IN_KEYS:
        raise ValueError(
            f"the observation keys {sorted(keys & OPT_IN_KEYS)} need the task's segmentation network: "
            "leave them out here"
        )
    obs: dict[str, Any] = {}
    if "image" in keys:
        obs["image"] = body.frame.rgb.copy()
    if "segmentation" in keys:
        obs["segmentation"] = predict(body.frame.rgb)
    if "propagated" in keys:
        obs["propagated"] = body.propagated.astype(np.uint8)
    if "collided" in keys:
        obs["collided"] = int(body.collided)
    if feature_extractor is not None and "features" in keys:
        with timed("features"):
            obs["features"] = np.asarray(feature_extractor(body.frame.rgb), dtype=np.float32)
    if "pose" in privileged and "pose" in keys:
        obs["pose"] = np.array(body.pose.to_list(), dtype=np.float32)
    if "depth" in privileged and "depth" in keys:
        obs["depth"] = body.frame.depth.astype(np.float32)
    return obs
