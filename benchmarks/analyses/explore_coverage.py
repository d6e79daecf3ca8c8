"""How far does a movement-only pretraining (``explore_pretrain``, route (a) of issue 40) get around a
house, against bounce's and frontier's movement policies and uniform random movements, on the same
evaluation starts, without any refinement (the explore env: movements only, no network).

    PYTHONPATH=. python benchmarks/analyses/explore_coverage.py --policy /work/rl-runs/explore-pilot \
        [--task evl/FixedSteps-v0] [--split val] [--episodes 0-7] [--steps 256] \
        [--agents policy-sampled policy-argmax bounce frontier random]

The policy (a run folder or an export of ``train-rl --variant explore_pretrain``) reads what it was
trained on (I_t, S_t all unknown, P_t, F_t with the run's backbone); ``policy-sampled`` samples its
actions as in training (torch seeded by the episode), ``policy-argmax`` takes the most likely one.
bounce and frontier follow their movement policy alone (``next_move``: their perception rule is never
asked; frontier gets pose and depth as it declares), seeded by the episode as the runner seeds them.
Per episode and agent it measures over ``--steps`` movements: ``cells``, the distinct 0.25 m cells
of the floor the agent stood in; ``floor_m2``, the floor area (10 cm cells) it saw in its views
(``evl_bench.env.coverage``'s voxels); ``r_exp``, the exploration reward summed (eq. 4: what the
first pretraining maximises); ``ref_seen``, the share of the episode's 32 hidden reference views'
pixels (as voxels) seen by the end (what ``--explore-reward reference_seen`` maximises, and what the
scored network has to segment); ``path_m`` and ``collisions``. Prints one JSON line per (agent, episode), then the means
per agent and each agent's paired difference from bounce (bootstrap over episodes). ``--from-log``
adds the per-episode lines of earlier runs (same task, split, episodes and steps) for agents not run
now (e.g. the baselines walked once, the policy at each checkpoint).
Takes: ~10-20 s per agent-episode here (rendering, flow, F_t; no refinement): ~8 min for the defaults.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from evl_bench.env.coverage import ReferenceCoverage, voxels
from evl_bench.env.explore import make as make_explore
from evl_bench.env.reference import episode_views
from evl_bench.rl.mover import PretrainedMover
from evl_bench.runner.episode import episode_seed
from evl_bench.runner.selection import parse_episodes
from evl_bench.scoring import stats

CELL_M = 0.25
KEYS = ("cells", "floor_m2", "r_exp", "ref_seen", "path_m", "collisions")
AGENTS = ("policy-sampled", "policy-argmax", "bounce", "frontier", "random")


class RandomMover:
    """Uniform random movements, seeded by the episode."""

    def reset(self, observation: dict, info: dict) -> None:
        self.rng = np.random.default_rng(info["seed"])

    def next_move(self, observation: dict) -> int:
        return int(self.rng.integers(5))


def make_mover(name: str, policy: str | None):
    if name.startswith("policy-"):
        if policy is None:
            raise SystemExit("--policy RUN is needed for the policy-* agents")
        try:
            return PretrainedMover(policy, deterministic=name == "policy-argmax")
        except ValueError as e:
            raise SystemExit(str(e)) from None
    if name == "bounce":
        from baselines.bounce import BounceAgent

        return BounceAgent()
    if name == "frontier":
        from baselines.frontier import FrontierAgent

        return FrontierAgent()
    if name == "random":
        return RandomMover()
    raise SystemExit(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")


def walk(mover, env, task_id: str, split: str, episode: int, steps: int) -> dict:
    """One episode of ``steps`` movements; coverage measures of the path."""
    obs, info = env.reset(options={"split": split, "episode": episode})
    info["seed"] = episode_seed(task_id, split, episode)
    torch.manual_seed(info["seed"])  # a policy samples from torch's generator, seeded as the runner does
    mover.reset(obs, info)
    body = env.body
    _, refs = episode_views(
        env.task.episode_seed, split, env.house_seed, env.start_index, env.world.nav,
        env.task.reference_radius_m, env.task.n_reference,
    )  # fmt: skip
    ref_seen = ReferenceCoverage(env.world.scene.render(p) for p in refs)  # the hidden references
    ref_seen.see(body.frame)
    cells = {tuple(np.floor(np.asarray(body.pose.xy) / CELL_M).astype(int))}
    floor = {(x, y) for x, y, z in voxels(body.frame) if z <= 0}
    r_exp = path = 0.0
    collisions = 0
    for _ in range(steps):
        before = np.asarray(body.pose.xy)
        obs, reward, terminated, _, step_info = env.step(mover.next_move(obs))
        r_exp += reward
        collisions += int(step_info["collided"])
        path += float(np.hypot(*(np.asarray(body.pose.xy) - before)))
        cells.add(tuple(np.floor(np.asarray(body.pose.xy) / CELL_M).astype(int)))
        floor |= {(x, y) for x, y, z in voxels(body.frame) if z <= 0}
        ref_seen.see(body.frame)
        if terminated:
            break
    return {
        "episode": episode,
        "cells": len(cells),
        "floor_m2": round(len(floor) * 0.01, 2),
        "r_exp": round(r_exp, 4),
        "ref_seen": round(ref_seen.share, 4),
        "path_m": round(path, 2),
        "collisions": collisions,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", help="explore_pretrain run folder or export")
    ap.add_argument("--task", default="evl/FixedSteps-v0")
    ap.add_argument("--split", default="val")
    ap.add_argument("--episodes", default="0-7")
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--agents", nargs="+", default=list(AGENTS), choices=AGENTS)
    ap.add_argument("--from-log", nargs="+", type=Path, default=[], help="earlier output to include")
    args = ap.parse_args()
    torch.set_num_threads(1)
    import evl_bench.env as evl

    episodes = parse_episodes(args.episodes, evl.get_task(args.task).num_episodes(args.split))
    rows: dict[str, list[dict]] = {}
    for name in args.agents:
        mover = make_mover(name, args.policy)
        fx = getattr(mover, "features", None)
        privileged = getattr(mover, "privileged", frozenset())
        env = make_explore(
            args.task,
            privileged=privileged,
            features=fx is not None,
            feature_extractor=fx,
            max_steps=args.steps,
        )
        rows[name] = []
        for e in episodes:
            row = walk(mover, env, args.task, args.split, e, args.steps)
            rows[name].append(row)
            print(json.dumps({"agent": name, **row}), flush=True)
        env.close()
    for path in args.from_log:
        for line in path.read_text().splitlines():
            row = json.loads(line) if line.startswith('{"agent"') else None
            if row and row["agent"] not in args.agents and row["episode"] in episodes:
                rows.setdefault(row.pop("agent"), []).append(row)
    for rs in rows.values():
        rs.sort(key=lambda r: r["episode"])
        if [r["episode"] for r in rs] != list(episodes):
            raise SystemExit(f"an agent lacks some of episodes {args.episodes}: {[r['episode'] for r in rs]}")
    keys = [k for k in KEYS if all(k in r for rs in rows.values() for r in rs)]  # older logs: no ref_seen
    means = {a: {k: round(float(np.mean([r[k] for r in rs])), 3) for k in keys} for a, rs in rows.items()}
    out: dict = {"episodes": len(episodes), "steps": args.steps, "means": means}
    if "bounce" in rows:
        for a, rs in rows.items():
            if a == "bounce":
                continue
            out[f"{a} - bounce"] = {}
            for k in ("cells", "floor_m2", "r_exp", "ref_seen"):
                if k not in keys:
                    continue
                est = stats.bootstrap_ci([r[k] - b[k] for r, b in zip(rs, rows["bounce"], strict=True)])
                out[f"{a} - bounce"][k] = [round(est.value, 3), round(est.lo, 3), round(est.hi, 3)]
    for key, value in out.items():  # one line each
        print(json.dumps({key: value}))


if __name__ == "__main__":
    main()
