"""How many hidden episodes a challenge round needs: the spread of paired differences between agents,
measured on the committed records, and the round sizes it implies.

    .venv/bin/python benchmarks/analyses/power.py [--split test] [--pairs bounce:rl-full-explore33k-eps5e-3-51k-sampled]

For each protocol's task (evl/FixedSteps-v0, evl/FixedBudget-v0) and the split: every pair of agents
that ran every episode of the split, their per-episode difference of final mIoU, split by a one-way
random-effects analysis of variance into a between-houses and a within-house standard deviation
(``evl_bench.challenge.power.variance_components``). Printed: the median over pairs (what
``evl_bench.challenge.power.SPREADS`` holds, measured on test), the quartiles of the per-episode
standard deviation, the named pairs, and from the median spread the houses a round needs to resolve
0.02 and 0.03 mIoU with 80 % power at 1, 2 and 4 starts per house, and what a round of 8, 12, 20 and
24 houses resolves.
Takes: ~5 s (reads the committed result files).
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics

from evl_bench.challenge.power import (
    CITED_DIFFERENCES,
    Spread,
    houses_needed,
    resolvable_difference,
    variance_components,
)
from evl_bench.env.tasks import registry_task_hash
from evl_bench.scoring.leaderboard import load_results
from evl_bench.scoring.tables import by_agent

TASKS = {"fixed_steps": "evl/FixedSteps-v0", "fixed_budget": "evl/FixedBudget-v0"}
DEFAULT_PAIRS = ("bounce:rl-full-explore33k-eps5e-3-51k-sampled", "frontier:space-filler")


def pair_components(records: list[dict]) -> dict[tuple[str, str], tuple[float, float, int]]:
    """{(agent a, agent b): (between variance, within variance, houses)} over the pairs of agents that
    scored every episode any agent of ``records`` has (one task, one split)."""
    agents = {a: {r["episode"]: r for r in rs} for a, rs in by_agent(records).items()}
    episodes = set().union(*(set(rs) for rs in agents.values()))
    complete = sorted(a for a, rs in agents.items() if set(rs) == episodes)
    out = {}
    for a, b in itertools.combinations(complete, 2):
        by_house: dict[int, list[float]] = {}
        for e in sorted(episodes):
            ra, rb = agents[a][e], agents[b][e]
            by_house.setdefault(ra["house_seed"], []).append(ra["metrics"]["miou"] - rb["metrics"]["miou"])
        between, within = variance_components(list(by_house.values()))
        out[a, b] = (between, within, len(by_house))
    return out


def median_spread(components: dict[tuple[str, str], tuple[float, float, int]]) -> Spread:
    """The median between- and within-house standard deviations over the pairs."""
    return Spread(
        between_houses=math.sqrt(statistics.median(c[0] for c in components.values())),
        within_house=math.sqrt(statistics.median(c[1] for c in components.values())),
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", default="results")
    p.add_argument("--split", default="test")
    p.add_argument("--pairs", nargs="*", default=list(DEFAULT_PAIRS), metavar="A:B")
    args = p.parse_args()
    records, _ = load_results(args.results, task_hash=registry_task_hash)
    for protocol, task in TASKS.items():
        recs = [
            r
            for r in records
            if r["task_id"] == task and r["split"] == args.split and r["status"] in ("ok", "agent_error")
        ]
        comps = pair_components(recs)
        if not comps:
            print(f"{task} {args.split}: no two agents with every episode\n")
            continue
        spread = median_spread(comps)
        sds = sorted(math.sqrt(b + w) for b, w, _ in comps.values())
        q1, _, q3 = statistics.quantiles(sds, n=4)
        houses = next(iter(comps.values()))[2]
        print(f"{task} ({protocol}) {args.split}: {len(comps)} pairs of agents, {houses} houses")
        print(
            f"  median spread: between houses {spread.between_houses:.4f}, within a house "
            f"{spread.within_house:.4f}; per-episode sd quartiles {q1:.4f} / {q3:.4f}"
        )
        for pair in args.pairs:
            a, _, b = pair.partition(":")
            c = comps.get((a, b)) or comps.get((b, a))
            if c is not None:
                print(f"  {a} - {b}: between {math.sqrt(c[0]):.4f}, within {math.sqrt(c[1]):.4f}")
        for starts in (1, 2, 4):
            need = ", ".join(f"{d:.2f}: {houses_needed(d, spread, starts)} houses" for d in CITED_DIFFERENCES)
            print(f"  houses needed at {starts} start(s) per house (80 % power, alpha 0.05): {need}")
        for starts in (1, 4):
            sizes = ", ".join(
                f"{h} -> {resolvable_difference(spread, h, starts):.3f}" for h in (8, 12, 20, 24)
            )
            print(f"  resolved with {starts} start(s) per house: {sizes}")
        print()


if __name__ == "__main__":
    main()
