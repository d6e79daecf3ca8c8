"""Are a challenge round's episodes drawn like the public splits'? House, start and reference-view
statistics of the public evaluation episodes against a round's, with two-sample tests.

    .venv/bin/python benchmarks/analyses/round_distribution.py [--task evl/FixedSteps-v0] [--houses 29] [--starts 4]

A round's houses come from seeds derived from its secret (at least 10**12; the public splits' are
below 10,000) and its starts from 31-bit indices, through the same generator, navigation grid and
seeded streams as the public episodes. This checks that nothing about those seeds shifts what an
episode looks like. Public: every val and test episode of the task. Round: revealed round 1's houses
and starts plus a made-up round (a fixed secret, ``--houses`` x ``--starts``). Per house: rooms,
footprint, navigable area, furniture pieces, doors, windows; per episode: the start pose's clearance,
the reference views' mean and largest geodesic distance from the start, and the share of them in the
start's room. Printed: the two means and the Kolmogorov-Smirnov two-sample p-value of each statistic.
Takes: ~1-2 min (every house is generated and its grid built; nothing is rendered).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable

import numpy as np
from scipy import stats

from evl_bench.challenge.rounds import Round, derive_house_seed, derive_start_index, load_round
from evl_bench.env.reference import episode_views
from evl_bench.env.tasks import TaskSpec, get_task
from evl_bench.world.house import generate_house
from evl_bench.world.navigation import NavGrid

#: The made-up round's secret (any fixed 32 bytes: its houses are not a real round's).
PROBE_SECRET = bytes(range(100, 132))
PROBE_ROUND = "distribution-probe"

HOUSE_STATS = ("rooms", "footprint_m2", "navigable_m2", "furniture", "doors", "windows")
EPISODE_STATS = ("start_clearance_m", "ref_geodesic_mean_m", "ref_geodesic_max_m", "ref_in_start_room")


def house_stats(seed: int, size: str) -> tuple[dict[str, float], NavGrid, object]:
    """(statistics, navigation grid, spec) of the house ``seed``."""
    spec = generate_house(seed, size)
    nav = NavGrid.from_house(spec)
    cells = int(nav.largest_component().sum())
    out = {
        "rooms": float(len(spec.rooms)),
        "footprint_m2": spec.width * spec.depth,
        "navigable_m2": cells * nav.cell**2,
        "furniture": float(len(spec.groups)),
        "doors": float(len(spec.doors)),
        "windows": float(len(spec.windows)),
    }
    return out, nav, spec


def _room_of(spec: object, xy: Iterable[float]) -> int:
    x, y = xy
    for i, room in enumerate(spec.rooms):  # type: ignore[attr-defined]
        x0, y0, x1, y1 = room.rect
        if x0 <= x <= x1 and y0 <= y <= y1:
            return i
    return -1


def episode_stats(
    task: TaskSpec, split: str, house_seed: int, start: int, nav: NavGrid, spec: object
) -> dict:
    """Statistics of one episode's start pose and reference views."""
    pose, refs = episode_views(
        task.episode_seed, split, house_seed, start, nav, task.reference_radius_m, task.n_reference
    )
    field = nav.geodesic_from(pose.xy)
    dists = [nav.field_at(field, r.xy) for r in refs]
    room = _room_of(spec, pose.xy)
    return {
        "start_clearance_m": float(nav.clearance[tuple(nav.world_to_cell(pose.xy))]),
        "ref_geodesic_mean_m": float(np.mean(dists)),
        "ref_geodesic_max_m": float(np.max(dists)),
        "ref_in_start_room": float(np.mean([_room_of(spec, r.xy) == room for r in refs])),
    }


def collect(task: TaskSpec, episodes: list[tuple[str, int, int]]) -> tuple[list[dict], list[dict]]:
    """(house statistics, one per distinct house; episode statistics) of ``(split, house seed, start)``."""
    houses: dict[int, tuple[dict, NavGrid, object]] = {}
    per_episode = []
    for split, seed, start in episodes:
        if seed not in houses:
            houses[seed] = house_stats(seed, task.house_size)
        _, nav, spec = houses[seed]
        per_episode.append(episode_stats(task, split, seed, start, nav, spec))
    return [h[0] for h in houses.values()], per_episode


def public_episodes(task: TaskSpec) -> list[tuple[str, int, int]]:
    return [
        (split, *task.episode_address(split, e))
        for split in ("val", "test")
        for e in range(task.num_episodes(split))
    ]


def round_episodes(rnd: Round) -> list[tuple[str, int, int]]:
    return [(rnd.split, *rnd.episode_address(e)) for e in range(rnd.num_episodes())]


def probe_episodes(houses: int, starts: int) -> list[tuple[str, int, int]]:
    split = "challenge:" + PROBE_ROUND
    return [
        (
            split,
            derive_house_seed(PROBE_SECRET, PROBE_ROUND, h),
            derive_start_index(PROBE_SECRET, PROBE_ROUND, h, s),
        )
        for h in range(houses)
        for s in range(starts)
    ]


def compare(
    public: list[dict], hidden: list[dict], names: Iterable[str]
) -> dict[str, tuple[float, float, float]]:
    """{statistic: (public mean, hidden mean, KS two-sample p-value)}; statistics that are NaN skipped."""
    out = {}
    for name in names:
        a = np.array([s[name] for s in public], dtype=float)
        b = np.array([s[name] for s in hidden], dtype=float)
        if np.isnan(a).any() or np.isnan(b).any():
            continue
        out[name] = (float(a.mean()), float(b.mean()), float(stats.ks_2samp(a, b).pvalue))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="evl/FixedSteps-v0")
    p.add_argument(
        "--houses", type=int, default=29, help="houses of the made-up round (default 29: val + test)"
    )
    p.add_argument("--starts", type=int, default=4)
    args = p.parse_args()
    task = get_task(args.task)
    hidden_eps = probe_episodes(args.houses, args.starts)
    rnd = load_round("round-1")
    if rnd.task_id == args.task and rnd.secret is not None:
        hidden_eps += round_episodes(rnd)
    pub_h, pub_e = collect(task, public_episodes(task))
    hid_h, hid_e = collect(task, hidden_eps)
    print(f"{args.task}: public val + test {len(pub_h)} houses / {len(pub_e)} episodes; "
          f"hidden {len(hid_h)} houses / {len(hid_e)} episodes")  # fmt: skip
    print(f"{'statistic':>22} {'public':>9} {'hidden':>9} {'KS p':>7}")
    for name, (a, b, pv) in {
        **compare(pub_h, hid_h, HOUSE_STATS),
        **compare(pub_e, hid_e, EPISODE_STATS),
    }.items():
        print(f"{name:>22} {a:9.3f} {b:9.3f} {pv:7.3f}")


if __name__ == "__main__":
    main()
