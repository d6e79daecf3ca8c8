"""What the opt-in uncertainty observations cost per step, and what each acquisition agent costs per
episode next to bounce, on the same episodes, in one run.

    nice -n 10 .venv/bin/python benchmarks/costs/acquisition.py [--steps 64] [--seeds 0] [--rounds 1] [--tables 1,2]

One process, one torch thread (as every episode computes); CPU seconds of this process (the env's
component timer is pointed at the process clock). Episodes are train episodes of FixedSteps-v0
(``reset(seed=s)``, s in ``--seeds``), cut to ``--steps`` actions (a task override: the cost per step
is what is measured; the full task has 256). It prints two tables:

1. bounce's episode with the observation keys it declares, then with ``uncertainty`` added, then with
   ``bald`` added too (the same actions: the keys change nothing else; checked), per step;
2. each agent of ``--agents`` (bounce first) on the same episodes: CPU seconds per episode, split into
   the env's components and the agent's ``act``, and its Annotates.

Takes: (3 + number of agents) x seeds x rounds episodes of ``--steps`` actions, each about 0.2-0.3 CPU
seconds per step on the cpu preset (2-6 minutes of wall time for the defaults on 2 shared cores), after
one fresh process's first render (10-35 s).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import types
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO)]

COMPONENTS = ("refine", "evaluate", "uncertainty", "render", "flow", "agent", "rest")
AGENTS = ("bounce", "bounce-entropy", "bounce-least-confidence", "bounce-margin", "bounce-bald",
          "bounce-coreset", "frontier-entropy")  # fmt: skip


def run_episode(task: str, agent_name: str, seed: int, steps: int, extra: frozenset[str] = frozenset()) -> dict[str, Any]:  # fmt: skip
    """One train episode in this process: CPU seconds per component, actions, curve and metrics."""
    import evl_bench.env as evl
    import evl_bench.env.episode as env_episode
    from evl_bench.agents.plugins import load_agent

    env_episode.time = types.SimpleNamespace(perf_counter=time.process_time)  # components in CPU seconds
    agent = load_agent(agent_name)
    keys = frozenset(agent.observation_keys) | extra
    env = evl.make(task, privileged=agent.privileged, observation_keys=keys, max_steps=steps)
    cpu_started = time.process_time()
    obs, info = env.reset(seed=seed, options={"split": "train"})
    agent_s, t0 = 0.0, time.process_time()
    agent.reset(obs, {**info, "seed": seed})
    agent_s += time.process_time() - t0
    actions, done = [], False
    while not done:
        t0 = time.process_time()
        actions.append(agent.act(obs))
        agent_s += time.process_time() - t0
        obs, _, terminated, truncated, info = env.step(actions[-1])
        done = terminated or truncated
    cpu = time.process_time() - cpu_started
    s = info["episode_summary"]
    timing = {k: float(s.timing.get(k, 0.0)) for k in COMPONENTS if k not in ("agent", "rest")}
    timing["agent"] = agent_s
    timing["rest"] = cpu - sum(timing.values())
    timing["episode"] = cpu
    env.close()
    return {
        "timing": timing,
        "actions": actions,
        "curve": s.curve,
        "metrics": s.metrics,
        "n_ann": s.n_annotations,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="evl/FixedSteps-v0")
    p.add_argument("--steps", type=int, default=64, help="actions per episode (default 64)")
    p.add_argument("--seeds", default="0", help="train episode seeds, comma-separated (default 0)")
    p.add_argument("--rounds", type=int, default=1, help="repetitions (medians are printed; default 1)")
    p.add_argument("--agents", default=",".join(AGENTS), help="agents of table 2, bounce first")
    p.add_argument("--tables", default="1,2", help="which tables to measure (default 1,2)")
    args = p.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]

    import torch

    torch.set_num_threads(1)
    import evl_bench.env as evl

    for seed in seeds:  # the houses, loaded once (a warm worker keeps its house), and the first render
        evl.make(args.task, max_steps=args.steps).reset(seed=seed, options={"split": "train"})

    if "1" in args.tables.split(","):
        keys_table(args.task, seeds, args.steps, args.rounds)
    if "2" in args.tables.split(","):
        agents_table(args.task, seeds, args.steps, args.rounds, args.agents.split(","))


def keys_table(task: str, seeds: list[int], steps: int, rounds: int) -> None:
    """Table 1: bounce's episodes with and without the uncertainty keys."""
    configs = {"declared": frozenset(), "+uncertainty": frozenset({"uncertainty"}),
               "+uncertainty+bald": frozenset({"uncertainty", "bald"})}  # fmt: skip
    per_step: dict[str, list[float]] = {c: [] for c in configs}
    parts: dict[str, list[float]] = {c: [] for c in configs}
    reference: dict[int, Any] = {}
    for _ in range(rounds):
        for seed in seeds:
            for name, extra in configs.items():
                x = run_episode(task, "bounce", seed, steps, extra)
                per_step[name].append(x["timing"]["episode"] / steps * 1000)
                parts[name].append(x["timing"]["uncertainty"] / steps * 1000)
                same = (x["actions"], x["curve"], x["metrics"])
                if reference.setdefault(seed, same) != same:
                    raise SystemExit(f"seed {seed}: {name} changed the episode (it must not)")
    print(f"1. bounce, {task} train seeds {seeds}, {steps} steps, {rounds} round(s): "
          "CPU ms per step (medians); the episodes were identical")  # fmt: skip
    base = statistics.median(per_step["declared"])
    for name in configs:
        m = statistics.median(per_step[name])
        print(f"   {name:20} {m:8.1f} ms/step  (the maps' pass {statistics.median(parts[name]):6.1f} ms; "
              f"{m / base:5.2f}x)")  # fmt: skip


def agents_table(task: str, seeds: list[int], steps: int, rounds: int, agents: list[str]) -> None:
    """Table 2: each agent's CPU seconds per episode, on the same episodes."""
    rows: dict[str, list[dict[str, Any]]] = {a: [] for a in agents}
    for _ in range(rounds):
        for seed in seeds:
            for a in agents:
                rows[a].append(run_episode(task, a, seed, steps))
                print(f"   {a} seed {seed}: {rows[a][-1]['timing']['episode']:.1f} s CPU", flush=True)
    print(f"\n2. CPU seconds per {steps}-step episode (medians over {len(seeds) * rounds})")
    print(
        f"{'agent':24} "
        + " ".join(f"{c:>8}" for c in (*COMPONENTS, "episode"))
        + f" {'x bounce':>8} {'#Ann':>5}"
    )
    first = statistics.median(r["timing"]["episode"] for r in rows[agents[0]])
    for a in agents:
        med = {c: statistics.median(r["timing"][c] for r in rows[a]) for c in (*COMPONENTS, "episode")}
        n_ann = statistics.mean(r["n_ann"] for r in rows[a])
        print(f"{a:24} " + " ".join(f"{med[c]:8.2f}" for c in (*COMPONENTS, "episode"))
              + f" {med['episode'] / first:8.2f} {n_ann:5.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
