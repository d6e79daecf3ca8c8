"""The acquisition strategies' Annotate thresholds, chosen on train houses only at bounce's annotation rate.

    nice -n 10 .venv/bin/python benchmarks/analyses/acquisition_thresholds.py [--seeds 0,1,2,3] [--out FILE]
    .venv/bin/python benchmarks/analyses/acquisition_thresholds.py --from-logs FILE [FILE ...]

Runs bounce (its movements and its threshold perception rule, unchanged) on random-start train
episodes of FixedSteps-v0 (``reset(seed=s)`` for s in ``--seeds``: train houses, never val or test),
with the opt-in ``uncertainty`` and ``bald`` observations and the image, and logs every step's score of
the current view for each acquisition function of baselines/acquisition.py (the coreset distance
against bounce's own annotated views, the first view included). For each score it then picks, among
every distinct logged value as a candidate, the threshold whose share of steps at or above it is
closest to bounce's rate on FixedSteps-v0 val (852 Annotates in 33 x 256 steps, 0.1009 per step): a
matched annotation budget. Printed: per strategy the threshold, the share of logged steps it
annotates, the number of candidates compared, and the score's quantiles; bounce's own train rate; the
wall time of the components per step. ``--out`` appends each episode's log (its scores, actions and
timing) as a JSON line when it ends; ``--from-logs`` makes the choice from such files alone (seeds run
in separate processes, then combined).
Takes: about 1-3 minutes of one core per episode (cpu preset, 256 steps); ``--from-logs`` a second.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO)]

#: bounce on FixedSteps-v0 val: 852 Annotates over 33 episodes of 256 steps (results/, docs/baselines.md).
TARGET_RATE = 852 / (33 * 256)


def matched_threshold(scores: np.ndarray, rate: float) -> tuple[float, float, int]:
    """(threshold, its rate, candidates compared): the distinct value c of ``scores`` whose share of
    scores >= c is closest to ``rate`` (the larger c on a tie)."""
    values = np.unique(np.asarray(scores, np.float64))
    if values.size == 0:
        raise ValueError("no scores to choose a threshold from")
    shares = np.array([(scores >= c).mean() for c in values])
    gap = np.abs(shares - rate)
    best = int(np.flatnonzero(gap == gap.min())[-1])
    return float(values[best]), float(shares[best]), int(values.size)


def log_episode(task: str, seed: int) -> dict:
    """Bounce on the train episode of ``reset(seed=seed)``: every step's scores and its action."""
    import evl_bench.env as evl
    from baselines import BounceAgent
    from baselines.acquisition import (
        descriptor,
        least_confidence,
        margin_score,
        mean_bald,
        mean_entropy,
        nearest_distance,
    )
    from evl_bench.actions import ANNOTATE

    agent = BounceAgent(seed=0)
    keys = agent.observation_keys | {"uncertainty", "bald", "image"}
    env = evl.make(task, privileged=agent.privileged, observation_keys=keys)
    obs, info = env.reset(seed=seed, options={"split": "train"})
    agent.reset(obs, {**info, "seed": seed})
    annotated = [descriptor(obs["image"])]
    rows: dict[str, list[float]] = {
        k: [] for k in ("entropy", "least-confidence", "margin", "bald", "coreset")
    }
    actions: list[int] = []
    done = False
    while not done:
        d = descriptor(obs["image"])
        rows["entropy"].append(mean_entropy(obs))
        rows["least-confidence"].append(least_confidence(obs))
        rows["margin"].append(margin_score(obs))
        rows["bald"].append(mean_bald(obs))
        rows["coreset"].append(nearest_distance(d, annotated))
        action = agent.act(obs)
        if action == ANNOTATE:
            annotated.append(d)
        actions.append(int(action))
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    timing = dict(info["episode_summary"].timing)
    env.close()
    return {"seed": seed, "scores": rows, "actions": actions, "timing": timing}


def choose(logs: list[dict]) -> dict[str, dict[str, float]]:
    """Print and return each strategy's matched threshold over the episodes of ``logs``."""
    steps = sum(len(x["actions"]) for x in logs)
    bounce_rate = sum(x["actions"].count(5) for x in logs) / steps
    seeds = [x["seed"] for x in logs]
    print(f"\n{len(logs)} train episodes (seeds {seeds}), {steps} steps; bounce's own rate here "
          f"{bounce_rate:.4f}, target (val) {TARGET_RATE:.4f} per step")  # fmt: skip
    choice = {}
    print(f"{'strategy':18} {'threshold':>12} {'rate':>7} {'candidates':>10}   q10 / q50 / q90")
    for name in logs[0]["scores"]:
        s = np.concatenate([np.asarray(x["scores"][name], np.float64) for x in logs])
        c, rate, n = matched_threshold(s, TARGET_RATE)
        choice[name] = {"threshold": c, "rate": rate, "candidates": n}
        q = np.quantile(s, [0.1, 0.5, 0.9])
        print(f"{name:18} {c!r:>12} {rate:7.4f} {n:10d}   {q[0]:.4f} / {q[1]:.4f} / {q[2]:.4f}")
    per_step = {
        k: sum(x["timing"].get(k, 0.0) for x in logs) / steps * 1000
        for k in ("uncertainty", "refine", "flow", "render")
    }
    print("wall ms per step: " + ", ".join(f"{k} {v:.1f}" for k, v in per_step.items()))
    return choice


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="evl/FixedSteps-v0")
    p.add_argument(
        "--seeds", default="0,1,2,3", help="train episode seeds, comma-separated (default 0,1,2,3)"
    )
    p.add_argument("--out", type=Path, default=None, help="append each episode's log (a JSON line)")
    p.add_argument("--from-logs", type=Path, nargs="+", default=None, help="choose from these logs only")
    args = p.parse_args()

    if args.from_logs:
        logs = [json.loads(line) for f in args.from_logs for line in f.read_text().splitlines()]
        choose(sorted(logs, key=lambda x: x["seed"]))
        return
    import torch

    torch.set_num_threads(1)  # as every episode computes
    logs = []
    for seed in (int(v) for v in args.seeds.split(",")):
        t0 = time.perf_counter()
        logs.append(log_episode(args.task, seed))
        n_ann = logs[-1]["actions"].count(5)
        print(f"train seed {seed}: {n_ann} Annotates in {len(logs[-1]['actions'])} steps, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
        if args.out is not None:
            with args.out.open("a") as f:
                f.write(json.dumps(logs[-1]) + "\n")
    choose(logs)


if __name__ == "__main__":
    main()
