"""Seeded episode set-up: start pose and reference views, derived from the episode address.

Everything random in an evaluation episode comes from one ``numpy.random.SeedSequence`` built from
(task's episode seed, split, house seed, start index), so every agent is scored on the same start and
the same reference views, in every process and on every machine. The two protocols share the episode
seed, hence the same starts and references.
"""

from __future__ import annotations

import hashlib

import numpy as np

from evl_bench.world.geometry import Pose2D


def episode_rng(
    episode_seed: str, split: str, house_seed: int, start_index: int, stream: str
) -> np.random.Generator:
    """An independent generator per (episode, stream); ``stream`` names its use ('start', 'reference', ...)."""
    key = f"{episode_seed}|{split}|{house_seed}|{start_index}|{stream}".encode()
    words = np.frombuffer(hashlib.sha256(key).digest(), dtype=np.uint32)
    return np.random.default_rng(np.random.SeedSequence(words.tolist()))


def sample_start(nav, rng: np.random.Generator, min_clearance_m: float = 0.1) -> Pose2D:
    """A navigable start pose in the grid's largest connected component, not pressed against a wall."""
    return nav.random_pose(rng, min_clearance=min_clearance_m)


def episode_start(episode_seed: str, split: str, house_seed: int, start_index: int, nav) -> Pose2D:
    """The episode's start pose, as every evaluation episode draws it (needs the grid, not the scene)."""
    return sample_start(nav, episode_rng(episode_seed, split, house_seed, start_index, "start"))


def sample_reference_views(
    nav, rng: np.random.Generator, start: Pose2D, radius_m: float, n: int
) -> list[Pose2D]:
    """``n`` navigable views (position and yaw) within ``radius_m`` geodesic distance of the start."""
    poses = nav.sample_poses(rng, start.xy, radius_m, n)
    if len(poses) != n:
        raise RuntimeError(f"could only sample {len(poses)} of {n} reference views")
    return poses


def episode_views(
    episode_seed: str, split: str, house_seed: int, start_index: int, nav, radius_m: float, n: int
) -> tuple[Pose2D, list[Pose2D]]:
    """The start pose and the ``n`` reference views of an evaluation episode, as every episode draws
    them (the env, a round's house check, a trajectory map)."""
    start = episode_start(episode_seed, split, house_seed, start_index, nav)
    rng = episode_rng(episode_seed, split, house_seed, start_index, "reference")
    return start, sample_reference_views(nav, rng, start, radius_m, n)


def sample_near(nav, rng: np.random.Generator, start: Pose2D, n: int, radius_m: float = 1.5) -> list[Pose2D]:
    """Start poses of the other bodies of a multi-agent episode: within ``radius_m`` of the first."""
    return nav.sample_poses(rng, start.xy, radius_m, n) if n > 0 else []
