"""What a step of the movement-only pretraining (route (a) of issue 40) costs against a step of full
training, measured interleaved in one run (1 torch thread, one env process, cpu preset, F_t on).

    PYTHONPATH=. python benchmarks/costs/rl_explore_cost.py [--rounds 3] [--explore-steps 128] \
        [--full-steps 32] [--update-s 11.7]

Each round runs, one after the other, (1) a fresh episode of the pretraining env
(``train-rl --variant explore_pretrain``: the explore env, movements only, an untrained 5-way policy
sampling) for ``--explore-steps`` steps and (2) a fresh episode of the full training env (the task's
env, an untrained 7-way policy sampling, ~2/7 perception actions) for ``--full-steps`` steps, timing
each reset, each env step by kind (movement / perception) and each policy forward. Prints one JSON
line per block, then the means and what they give per 256-step training episode: pretraining, and
full training at three perception rates (the untrained policy's 2/7, bounce's 0.197 = the fine-tuning's
start, the 51k policy's 0.078), each with the PPO update (``--update-s`` per 512 steps: default
docs/rl-agent.md's measured 11.7 s, the same network for both) added; and the ratio.
Takes: ~4-6 minutes with the defaults here (the full env's first reset ~20 s, a perception step ~3 s).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from rl_cost import PERCEPTION, timed_rollout  # noqa: E402

from evl_bench.rl.train import make_config  # noqa: E402

EPISODE = 256


def block(variant: str, steps: int, seed: int) -> dict:
    """One fresh training-env episode of ``steps`` steps with an untrained ``variant`` policy sampling."""
    cfg = make_config("cpu", variant=variant, n_envs=1, vec_env="dummy", seed=seed, device="cpu")
    reset_s, rows = timed_rollout(cfg, steps)
    move, perception, policy = [], [], []
    for action, policy_s, env_s, _ in rows:
        policy.append(policy_s)
        (perception if variant != "explore_pretrain" and action in PERCEPTION else move).append(env_s)
    return {
        "variant": variant,
        "reset_s": round(reset_s, 2),
        "move_ms": round(1000 * float(np.mean(move)), 1),
        "moves": len(move),
        "perception_s": round(float(np.mean(perception)), 3) if perception else None,
        "perceptions": len(perception),
        "policy_ms": round(1000 * float(np.mean(policy)), 1),
    }


def episode_s(
    reset_s: float, move_s: float, perception_s: float, policy_s: float, rate: float, update_s: float
) -> float:
    """Seconds of one 256-step training episode: reset, steps at perception ``rate``, forwards, updates."""
    steps = EPISODE * ((1 - rate) * move_s + rate * perception_s + policy_s)
    return reset_s + steps + EPISODE / 512 * update_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--explore-steps", type=int, default=128)
    ap.add_argument("--full-steps", type=int, default=32)
    ap.add_argument("--update-s", type=float, default=11.7, help="seconds per PPO update of 512 steps")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows: dict[str, list[dict]] = {"explore_pretrain": [], "full": []}
    for r in range(args.rounds):
        for variant, steps in (("explore_pretrain", args.explore_steps), ("full", args.full_steps)):
            row = block(variant, steps, seed=r)
            print(json.dumps({"round": r, **row}), flush=True)
            rows[variant].append(row)

    def mean(variant: str, key: str, skip_first: bool = False) -> float:
        vals = [row[key] for row in rows[variant][int(skip_first) :] if row[key] is not None]
        return float(np.mean(vals))

    ex, fu = "explore_pretrain", "full"
    skip = args.rounds > 1  # the first reset of a process compiles shaders and loads models
    pre = episode_s(
        mean(ex, "reset_s", skip),
        mean(ex, "move_ms") / 1000,
        0.0,
        mean(ex, "policy_ms") / 1000,
        0.0,
        args.update_s,
    )
    out: dict = {
        "explore_pretrain": {k: round(mean(ex, k), 3) for k in ("reset_s", "move_ms", "policy_ms")},
        "full": {k: round(mean(fu, k), 3) for k in ("reset_s", "move_ms", "perception_s", "policy_ms")},
        "update_s_per_512": args.update_s,
        "episode_s": {"explore_pretrain": round(pre, 1)},
        "steps_per_s": {"explore_pretrain": round(EPISODE / pre, 2)},
    }
    for name, rate in (
        ("full_untrained_2_7", 2 / 7),
        ("full_bounce_rates", 0.197),
        ("full_51k_rates", 0.078),
    ):
        s = episode_s(
            mean(fu, "reset_s", skip), mean(fu, "move_ms") / 1000, mean(fu, "perception_s"), mean(fu, "policy_ms") / 1000,
            rate, args.update_s,
        )  # fmt: skip
        out["episode_s"][name] = round(s, 1)
        out["steps_per_s"][name] = round(EPISODE / s, 3)
        out[f"ratio_pretrain_vs_{name}"] = round(s / pre, 1)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
