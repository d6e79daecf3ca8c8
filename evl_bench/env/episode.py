"""One EVAL episode's state and dynamics, shared by the single-agent and the multi-agent env.

An episode holds the house (spec, SAPIEN scene, navigation grid), the hidden reference views, one
segmentation network with its growing training set, the annotation counters and the curves. Agents
act through *bodies*: each body has a pose, its current view and its propagated annotation P_t.
The single-agent env has one body; the multi-agent env has N bodies sharing everything else.

Semantics (Nilsson et al., AAAI 2021, sections 3-4):
- start: a seeded start pose and 32 reference views within 5 m geodesic of it; a freshly (seeded)
  initialised network is trained on the ground truth of the first view, which also initialises
  P_0. S_0, the reference of the final reward, is the network after that first training.
- movement actions (25 cm / 15 deg) move the body unless blocked (a collision leaves it in place)
  and carry P_t to the new view with optical flow (simulator flow or estimated DIS flow, per task);
  pixels failing the 2-pixel forward-backward check or coming from outside become unknown.
- Collect adds (I_t, P_t) to the training set; Annotate adds (I_t, ground truth), resets P_t to the
  ground truth and counts one annotation; the network is refined after each and scored on the
  reference views (mIoU, accuracy; the reward's mIoU is over the 10 largest reference classes).
- rewards (eq. 1-4), each term reported separately: "final" (mIoU(S_T) - mIoU(S_0), at the last
  step), "perception" (the improvement after a perception action), "annotation_penalty"
  (-eps_ann per Annotate) and "exploration" (a - b p_t(x_t), movement actions only).
"""

from __future__ import annotations

import os
import time
import weakref
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evl_bench.actions import ANNOTATE, is_movement
from evl_bench.env import rewards as R
from evl_bench.env.reference import episode_rng, episode_views, sample_near
from evl_bench.env.summary import CurvePoint, EpisodeSummary, Metrics
from evl_bench.env.tasks import EpisodeTable, TaskSpec
from evl_bench.perception import flow as F
from evl_bench.perception.metrics import confusion_matrix, scores, top_k_classes
from evl_bench.perception.presets import PerceptionPreset
from evl_bench.perception.propagation import propagate_step, unknown_fraction
from evl_bench.perception.trainer import OnlineSegmenter
from evl_bench.taxonomy import NUM_CLASSES, UNKNOWN
from evl_bench.world.geometry import CameraConfig, Pose2D

_STARTED_HERE = False  # an episode started in this process: torch's and SAPIEN's threads are running
_FORKED_AFTER_START = False  # this process was forked from one in which an episode had started


def _after_fork_in_child() -> None:
    global _FORKED_AFTER_START
    _FORKED_AFTER_START = _FORKED_AFTER_START or _STARTED_HERE


os.register_at_fork(after_in_child=_after_fork_in_child)

FORK_ERROR = (
    "this process was forked from one that had already run an evl-bench episode, and torch's and SAPIEN's "
    "threads do not survive a fork (it would hang): start worker processes with the 'spawn' or 'forkserver' "
    "method, e.g. gymnasium.make_vec(..., vectorization_mode='async', vector_kwargs={'context': 'spawn'}) "
    "or SubprocVecEnv(..., start_method='spawn')"
)


class HouseWorld:
    """A house as the episode sees it: spec, SAPIEN scene and navigation grid.

    Each env holds the world of its current house (its own scene on the process's one renderer);
    envs on the same house share one, since rendering only reads the scene. The last house loaded
    stays cached after its env lets it go, so consecutive episodes on one house load it once; it is
    freed before another house is loaded unless an env still holds it.
    """

    _live: weakref.WeakValueDictionary[tuple, HouseWorld] = weakref.WeakValueDictionary()
    _last: HouseWorld | None = None

    def __init__(self, house_seed: int, size: str, camera: CameraConfig) -> None:
        from evl_bench.world.house import generate_house
        from evl_bench.world.navigation import NavGrid
        from evl_bench.world.render import get_renderer

        self.key = (house_seed, size, camera)
        self.spec = generate_house(house_seed, size=size)
        self.nav = NavGrid.from_house(self.spec)
        self.scene = get_renderer().load(self.spec, camera)

    @classmethod
    def get(cls, house_seed: int, size: str, camera: CameraConfig) -> HouseWorld:
        key = (house_seed, size, camera)
        world = cls._live.get(key)
        if world is None:
            cls._last = None  # free the cached house first unless an env holds it
            world = cls._live[key] = cls(house_seed, size, camera)
        cls._last = world
        return world


@dataclass
class Body:
    """One agent's embodiment: pose, current view (a rendered Frame) and propagated annotation."""

    pose: Pose2D
    frame: Any
    propagated: np.ndarray
    collided: bool = False
    visited: list[np.ndarray] = field(default_factory=list)
    #: The trajectory (records schema v2): the action of every step, the pose after it, and the
    #: (1-based) steps at which an Annotate / a Collect of this body took effect.
    actions: list[int] = field(default_factory=list)
    poses: list[list[float]] = field(default_factory=list)
    annotated: list[int] = field(default_factory=list)
    collected: list[int] = field(default_factory=list)


def episode_address(
    task: TaskSpec,
    split: str,
    episode: int | None,
    np_random: np.random.Generator,
    challenge: EpisodeTable | None = None,
) -> tuple[int, int]:
    """(house seed, start index) of an episode: an evaluation episode's (of the task's split, or of a
    challenge round's hidden split), or for ``episode=None`` a random training house and start drawn
    from the env's seeded generator."""
    if episode is not None and challenge is not None and split == challenge.split:
        return challenge.episode_address(episode)
    if episode is not None:
        return task.episode_address(split, episode)
    houses = task.split_houses(split)
    house_seed = int(houses[np_random.integers(len(houses))])
    return house_seed, int(np_random.integers(2**31 - 1))


def move_body(body: Body, action: int, house: HouseWorld, flow: str, timed: Callable[[str], Any]) -> None:
    """Apply a movement action to a body: a blocked move (a collision) leaves pose, view and P_t as
    they are; otherwise the new view is rendered and P_t carried to it with ``flow``'s optical flow."""
    new_pose, body.collided = house.nav.step(body.pose, action)
    if body.collided:
        return  # same pose, same view: P_t stays as it is
    with timed("render"):
        frame = house.scene.render(new_pose)
    with timed("flow"):
        flow_ab, flow_ba = F.compute_flow(flow, body.frame, frame)
        body.propagated = propagate_step(body.propagated, flow_ab, flow_ba)
    body.pose, body.frame = new_pose, frame


def exploration_term(task: TaskSpec, body: Body, bodies: list[Body]) -> float:
    """Eq. 4 for ``body`` after a movement: a - b p_t(x_t) over every body's positions so far."""
    rw = task.rewards
    visited = np.array([x for b in bodies for x in b.visited])
    return R.exploration_reward(body.pose.xy, visited, rw.a, rw.b, rw.bandwidth_m)


def episode_end(t: int, n_annotations: int, task: TaskSpec) -> tuple[bool, bool]:
    """(terminated, truncated) after step ``t``: terminated once a fixed_budget task's annotations are
    spent, else truncated at ``max_steps`` (a time limit); never both."""
    budget = task.max_annotations
    terminated = budget is not None and n_annotations >= budget
    return terminated, not terminated and t >= task.max_steps


class Episode:
    def __init__(
        self,
        task: TaskSpec,
        preset: PerceptionPreset,
        camera: CameraConfig,
        device: str = "auto",
        challenge: EpisodeTable | None = None,
    ) -> None:
        self.task, self.preset, self.camera, self.device = task, preset, camera, device
        self.challenge = challenge  # a split of hidden episodes (a challenge round), if any
        self._segmenter: OnlineSegmenter | None = None
        self.exploration_reward = True
        self.world: HouseWorld | None = None

    @property
    def hidden(self) -> bool:
        """The running episode is one of a challenge round's hidden episodes."""
        return self.challenge is not None and self.episode is not None and self.split == self.challenge.split

    @property
    def house(self) -> HouseWorld:
        """The current house (RuntimeError once the env was closed, until the next reset)."""
        if self.world is None:
            raise RuntimeError("the env was closed: reset() it to load a house")
        return self.world

    def close(self) -> None:
        """Let go of the house (its scene is freed once no env holds it and another house is loaded)."""
        self.world = None

    @property
    def segmenter(self) -> OnlineSegmenter:
        """The episode's segmentation network and trainer (made by the first ``start``)."""
        if self._segmenter is None:
            raise RuntimeError("start() the episode first")
        return self._segmenter

    # ------------------------------------------------------------------ set-up
    def start(
        self, split: str, episode: int | None, np_random: np.random.Generator, n_bodies: int = 1
    ) -> None:
        global _STARTED_HERE
        if _FORKED_AFTER_START:
            raise RuntimeError(FORK_ERROR)
        _STARTED_HERE = True
        house_seed, start_index = episode_address(self.task, split, episode, np_random, self.challenge)
        self.split, self.episode, self.house_seed, self.start_index = split, episode, house_seed, start_index
        self.timing: dict[str, float] = defaultdict(float)

        with self.timed("load"):
            self.world = None  # let go of the previous house before loading the next
            self.world = HouseWorld.get(house_seed, self.task.house_size, self.camera)
        nav = self.world.nav

        def rng(stream: str) -> np.random.Generator:
            return episode_rng(self.task.episode_seed, split, house_seed, start_index, stream)

        start, self.reference_poses = episode_views(
            self.task.episode_seed, split, house_seed, start_index, nav, self.task.reference_radius_m,
            self.task.n_reference,
        )  # fmt: skip
        self.start_pose = start.to_list()
        poses = [start] + sample_near(nav, rng("bodies"), start, n_bodies - 1)
        with self.timed("render"):
            refs = [self.world.scene.render(p) for p in self.reference_poses]
            frames = [self.world.scene.render(p) for p in poses]
        self._ref_images = np.stack([f.rgb for f in refs])
        self._ref_labels = np.stack([f.labels for f in refs])
        labelled = self._ref_labels[self._ref_labels != UNKNOWN]
        counts = np.bincount(labelled, minlength=NUM_CLASSES)[:NUM_CLASSES]
        self._top_classes = top_k_classes(counts, k=self.task.rewards.top_k_classes)

        net_seed = int(rng("network").integers(2**31 - 1))
        if self._segmenter is None:
            self._segmenter = OnlineSegmenter(self.preset, seed=net_seed, device=self.device)
        else:
            self._segmenter.reset(net_seed)
        self.t = 0
        self.n_annotations = 0
        self.n_collects = 0
        # Only the first body's view comes with its ground truth; the others start knowing nothing.
        self.bodies = [
            Body(p, f, f.labels.copy() if i == 0 else np.full_like(f.labels, UNKNOWN), visited=[p.xy])
            for i, (p, f) in enumerate(zip(poses, frames, strict=True))
        ]
        self._refine(frames[0].rgb, frames[0].labels)  # the first view's ground truth is given
        self.scores = self._evaluate()
        self.miou0 = self.scores["miou_top10"]
        self.curve: list[CurvePoint] = [self._curve_point()]
        self.total_reward = 0.0

    # ------------------------------------------------------------------ dynamics
    def act(self, i: int, action: int) -> dict[str, float]:
        """Apply body i's action (the caller advances time with ``tick``); returns its reward terms."""
        terms = {"final": 0.0, "perception": 0.0, "annotation_penalty": 0.0, "exploration": 0.0}
        body = self.bodies[i]
        body.actions.append(int(action))
        if is_movement(action):
            self._move(body, action)
            if self.exploration_reward:
                terms["exploration"] = exploration_term(self.task, body, self.bodies)
            return terms
        annotate = action == ANNOTATE
        budget = self.task.max_annotations
        if annotate and budget is not None and self.n_annotations >= budget:
            return terms  # another agent spent the last annotation this step: nothing happens
        before = self.scores["miou_top10"]
        (body.annotated if annotate else body.collected).append(self.t + 1)
        if annotate:
            self.n_annotations += 1
            body.propagated = body.frame.labels.copy()
            self._refine(body.frame.rgb, body.frame.labels)
        else:
            self.n_collects += 1
            self._refine(body.frame.rgb, body.propagated)
        self.scores = self._evaluate()
        eps = self.task.rewards.eps_ann
        total = R.perception_reward(self.scores["miou_top10"], before, annotate, eps)  # eq. 2 / eq. 3
        terms["annotation_penalty"] = -eps if annotate else 0.0
        terms["perception"] = total - terms["annotation_penalty"]
        self.curve.append(self._curve_point(step=self.t + 1))
        return terms

    def tick(self) -> tuple[bool, bool, float]:
        """Advance time by one step after every body acted: (terminated, truncated, final reward).

        As Gymnasium defines them: reaching ``max_steps`` is a time limit, so it truncates (the end
        of a fixed_steps episode, the action cap of a fixed_budget one); spending a fixed_budget
        task's last annotation is the task's terminal condition. Both end the episode alike."""
        self.t += 1
        for b in self.bodies:
            b.visited.append(b.pose.xy)
            b.poses.append(b.pose.to_list())
        terminated, truncated = episode_end(self.t, self.n_annotations, self.task)
        if self.t % self.task.checkpoint_every == 0 and self.curve[-1]["step"] != self.t:
            self.curve.append(self._curve_point())  # exact: the network only changes at perception actions
        final = 0.0
        if terminated or truncated:
            final = R.final_reward(self.scores["miou_top10"], self.miou0)
            if self.curve[-1]["step"] != self.t:
                self.curve.append(self._curve_point())
        return terminated, truncated, final

    def _move(self, body: Body, action: int) -> None:
        move_body(body, action, self.house, self.task.flow, self.timed)

    def _refine(self, image: np.ndarray, labels: np.ndarray) -> None:
        with self.timed("refine"):
            stats = self.segmenter.add_and_refine(image, labels)
        self.timing["refine_iterations"] += stats.iterations
        self.timing["refinements"] += 1
        self.timing["diverged_refinements"] += int(stats.diverged)  # undone by the trainer's guard

    def _evaluate(self) -> dict[str, float]:
        with self.timed("evaluate"):
            pred = self.segmenter.predict(self._ref_images)
            cm = confusion_matrix(pred, self._ref_labels, NUM_CLASSES, ignore=UNKNOWN)
            out = scores(cm, top_classes=self._top_classes)
        return {k: float(v) for k, v in out.items()}

    def predict(self, image: np.ndarray) -> np.ndarray:
        with self.timed("predict"):
            return self.segmenter.predict(image[None])[0].astype(np.uint8)

    def view_outputs(self, i: int, keys: frozenset[str]) -> dict[str, np.ndarray]:
        """Of body i's view, the keys named among ``segmentation`` (S_t), ``uncertainty`` and ``bald``
        (docs/task.md), from one forward pass of the network; the BALD map's dropout masks come from
        a stream of the network's seed, the step and the body, so an episode stays a function of its
        address and its actions."""
        bald_seed = None
        if "bald" in keys:
            state = np.random.SeedSequence([self.segmenter.seed, self.t, i, 0xBA1D]).generate_state(1)
            bald_seed = int(state[0])
        with self.timed("uncertainty"):
            out = self.segmenter.view_outputs(
                self.bodies[i].frame.rgb, uncertainty="uncertainty" in keys, bald_seed=bald_seed
            )
        obs: dict[str, np.ndarray] = {}
        if "segmentation" in keys:
            obs["segmentation"] = out.segmentation
        if out.uncertainty is not None and "uncertainty" in keys:
            obs["uncertainty"] = out.uncertainty
        if out.bald is not None:
            obs["bald"] = out.bald
        return obs

    # ------------------------------------------------------------------ outputs
    def timed(self, name: str):
        return Timer(self.timing, name)

    def _curve_point(self, step: int | None = None) -> CurvePoint:
        return CurvePoint(
            step=self.t if step is None else step,
            n_ann=self.n_annotations,
            n_coll=self.n_collects,
            miou=self.scores["miou"],
            acc=self.scores["acc"],
        )

    def body_info(self, i: int, with_scores: bool = True) -> dict[str, Any]:
        """Counters and body state; ``with_scores`` adds the network's current reference-view mIoU /
        accuracy (for training curves: the runner never hands step infos to agents)."""
        b = self.bodies[i]
        info = {
            "step": self.t,
            "n_annotations": self.n_annotations,
            "n_collects": self.n_collects,
            "collided": bool(b.collided),
            "unknown_fraction": unknown_fraction(b.propagated),
        }
        if with_scores:
            info.update(miou=self.scores["miou"], acc=self.scores["acc"])
        return info

    def summary(self, privileged: frozenset[str]) -> EpisodeSummary:
        """What the runner stores for the episode (see evl_bench.env.summary)."""
        return EpisodeSummary(
            task_id=self.task.task_id,
            task_hash=self.task.spec_hash(),
            protocol=self.task.protocol,
            split=self.split,
            episode=self.episode,
            house_seed=self.house_seed,
            start_index=self.start_index,
            metrics=Metrics(
                miou=self.scores["miou"], acc=self.scores["acc"], miou_top10=self.scores["miou_top10"]
            ),
            n_annotations=self.n_annotations,
            n_collects=self.n_collects,
            n_steps=self.t,
            curve=list(self.curve),
            privileged=sorted(privileged),
            total_reward=self.total_reward,
            timing=dict(self.timing),
            start_pose=list(self.start_pose),
            actions=list(self.bodies[0].actions),
            poses=[list(p) for p in self.bodies[0].poses],
            annotated_steps=list(self.bodies[0].annotated),
            collected_steps=list(self.bodies[0].collected),
        )


class Timer:
    """``with Timer(sink, name):`` adds the block's wall seconds to ``sink[name]``."""

    def __init__(self, sink: dict[str, float], name: str) -> None:
        self.sink, self.name = sink, name

    def __enter__(self) -> None:
        self.t0 = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        self.sink[self.name] += time.perf_counter() - self.t0
