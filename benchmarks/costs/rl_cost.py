"""What training the RL agent costs here, measured in one run (1 torch thread per process).

    PYTHONPATH=. python benchmarks/costs/rl_cost.py [--steps 256] [--task evl/FixedSteps-v0] [--preset cpu]

Prints (1) real-env steps/s with the RL agent's training observation (F_t on, simulator flow), the
actions chosen by an untrained policy (so ~2/7 are perception actions, each refining the network),
split into movement and perception steps; (2) seconds per PPO update of a 512-step batch (4 epochs
of 128-step minibatches), timed on the fake env with the same observation shapes (the update does
not depend on where the observations came from); (3) the wall-time estimates of the paper's
training (4000 episodes) and of the ``cpu`` scale with those numbers.
Takes: ~6-7 minutes with the defaults here: the first reset (~20 s), the 256-step real-env episode
(330 s measured, docs/rl-agent.md) and two PPO updates (~12 s each).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from evl_bench.rl.features import FeatureExtractor
from evl_bench.rl.train import SCALES, TrainConfig, make_config, make_model, make_vec_env

PERCEPTION = (5, 6)


def timed_rollout(cfg: TrainConfig, steps: int) -> tuple[float, list[tuple[int, float, float, dict | None]]]:
    """A fresh training env of ``cfg`` driven ``steps`` steps by its untrained policy, sampling: the
    reset's seconds and, per step, (action, policy seconds, env seconds, the info of an episode's last
    step or None)."""
    venv = make_vec_env(cfg)
    model = make_model(cfg, venv)
    t = time.perf_counter()
    obs = venv.reset()
    reset_s = time.perf_counter() - t
    state, start = None, np.ones(1, bool)
    rows: list[tuple[int, float, float, dict | None]] = []
    for _ in range(steps):
        t = time.perf_counter()
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=False)
        policy_s = time.perf_counter() - t
        t = time.perf_counter()
        obs, _, start, infos = venv.step(action)
        rows.append((int(action[0]), policy_s, time.perf_counter() - t, infos[0] if start[0] else None))
    venv.close()
    return reset_s, rows


def env_rate(task: str, preset: str, steps: int, seed: int) -> dict:
    """Steps/s of the real env driven by an untrained policy; per-step times by action kind."""
    cfg = make_config(
        "cpu", task_id=task, env_preset=preset, n_envs=1, vec_env="dummy", seed=seed, device="cpu"
    )
    reset_s, rows = timed_rollout(cfg, steps)
    times: dict[str, list[float]] = {"move": [], "perception": []}
    policy_s, timing = 0.0, {}
    for action, policy_step_s, env_step_s, last in rows:
        policy_s += policy_step_s
        times["perception" if action in PERCEPTION else "move"].append(env_step_s)
        if last is not None:
            summary = last.get("episode_summary")
            timing = summary.timing if summary is not None else {}
    env_s = sum(map(sum, times.values()))
    return {
        "steps": steps,
        "first_reset_s": round(reset_s, 2),
        "steps_per_s": round(steps / (env_s + policy_s), 3),
        "policy_ms_per_step": round(1000 * policy_s / steps, 1),
        "move_steps": len(times["move"]),
        "move_ms_mean": round(1000 * float(np.mean(times["move"])), 1),
        "perception_steps": len(times["perception"]),
        "perception_s_mean": round(float(np.mean(times["perception"])), 3) if times["perception"] else None,
        "perception_s_median": round(float(np.median(times["perception"])), 3)
        if times["perception"]
        else None,
        "episode_timing_s": {k: round(v, 2) for k, v in timing.items()},
    }


class UpdateTimer(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.rollout_end: list[float] = []
        self.rollout_start: list[float] = []

    def _on_rollout_start(self) -> None:
        self.rollout_start.append(time.perf_counter())

    def _on_rollout_end(self) -> None:
        self.rollout_end.append(time.perf_counter())

    def _on_step(self) -> bool:
        return True


def update_seconds(image_size: int, updates: int) -> dict:
    """Seconds per PPO update (batch 512) with the real observation shapes, on the fake env."""
    import tests.rl_fake_env  # noqa: F401 (the cheap env with the env contract)

    fx = FeatureExtractor()
    cfg = make_config(
        "cpu", env_factory="tests.rl_fake_env:make", vec_env="dummy", device="cpu", out_dir="/tmp/rl-cost",
        env_overrides={"image_size": image_size},
    )  # fmt: skip
    venv = make_vec_env(cfg)
    model = make_model(cfg, venv)
    timer = UpdateTimer()
    t0 = time.perf_counter()
    model.learn(cfg.batch_size * updates, callback=timer)
    end = time.perf_counter()
    starts = timer.rollout_start[1:] + [end]
    train_s = [s - e for s, e in zip(starts, timer.rollout_end, strict=True)]
    venv.close()
    return {
        "batch": cfg.batch_size,
        "n_epochs": cfg.n_epochs,
        "minibatch": cfg.minibatch_size,
        "feature_shape": list(fx.output_shape((image_size, image_size))),
        "update_s": [round(s, 2) for s in train_s],
        "update_s_mean": round(float(np.mean(train_s)), 2),
        "total_s": round(end - t0, 1),
    }


def estimate(steps_per_s: float, update_s: float, steps: int, batch: int, parallel_envs: int) -> dict:
    """Wall time of ``steps`` env steps: env stepping (``parallel_envs`` processes at once) plus updates."""
    env_h = steps / steps_per_s / parallel_envs / 3600
    upd_h = steps / batch * update_s / 3600
    return {"env_h": round(env_h, 1), "update_h": round(upd_h, 1), "total_h": round(env_h + upd_h, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="evl/FixedSteps-v0")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--updates", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-env", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from evl_bench.perception.presets import get_preset

    size = get_preset(args.preset).image_size
    out: dict = {"update": update_seconds(size, args.updates)}
    print(json.dumps(out), flush=True)
    if not args.skip_env:
        out["env"] = env_rate(args.task, args.preset, args.steps, args.seed)
        print(json.dumps(out["env"]), flush=True)
        rate, upd = out["env"]["steps_per_s"], out["update"]["update_s_mean"]
        for name in ("paper", "cpu"):
            s = SCALES[name]
            for par in (1, 2):
                out[f"estimate_{name}_{par}env"] = estimate(rate, upd, s.total_timesteps, 512, par)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
