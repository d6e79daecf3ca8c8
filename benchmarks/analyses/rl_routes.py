"""The training routes of issue 40 side by side, against training compute: the full-reward training
curves of each route (training-episode mIoU, #Annotate) and its exports' mIoU on FixedSteps-v0 val
against wall hours and against environment steps, with each route's first phase (a movement
pretraining) counted in its compute.

    PYTHONPATH=. python benchmarks/analyses/rl_routes.py \
        --route "from scratch=results/rl-training/rl-full-51k" \
        --route "(a) explore 33k=RUN_A:results/rl-training/explore-pilot" \
        --route "(b) BC frontier=RUN_B:results/rl-training/bc-frontier-pilot" \
        [--val "from scratch=rl-full-51k-sampled,rl-full-29k-sampled"] [--window 20] [--out routes.png]

A route is ``NAME=FULL_RUN[:PRETRAINING]``: FULL_RUN the full-reward run (a ``train-rl`` run folder or
export, its ``curves.csv``), PRETRAINING the movement pretraining it was initialised from (an
``explore_pretrain`` run, PPO on R^exp, its compute the last ``wall_s`` of its curves; or a
behaviour-cloning run, ``train-bc``, its compute the expert's walks plus the epochs). ``--val
NAME=AGENT,...`` adds those agents' FixedSteps-v0 val means (all episodes they finished, from
``results/`` and, marked, ``results/archive/``) at their export's training compute (its
``curves.csv``'s last row plus the route's pretraining). Prints, per route, the pretraining's compute
and, at each of a few equal budgets of hours, the training means over the ``--window`` episodes
before it. Wall hours depend on the machine's load (each run's conditions are in its README); steps
are printed beside them.
Takes: a few seconds (it reads CSV and JSONL files; no episode runs).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from evl_bench.rl.checkpoints import META_FILE
from evl_bench.rl.report import read_curves
from evl_bench.runner.records import iter_records

RESULTS = Path("results")
TASK_DIR = "evl__FixedSteps-v0"


def pretraining_cost(path: Path) -> tuple[float, int, str]:
    """(hours, environment steps, what) of a movement pretraining run or export."""
    meta = json.loads((path / META_FILE).read_text())
    bc = meta.get("imitation")
    if bc:
        with (path / "bc_curves.csv").open() as f:
            rows = list(csv.DictReader(f))
        train_s = float(rows[-1]["wall_s"]) if rows else 0.0
        collect_s = float(bc.get("collect_s", "nan"))
        if not collect_s == collect_s:  # NaN: demonstrations written without their wall time
            raise SystemExit(
                f"{path}: the demonstrations' wall time is unknown (collect_s); set it in {META_FILE}"
            )
        return (collect_s + train_s) / 3600, int(bc["demo_steps"]), f"BC of {bc['expert_name']}"
    df = read_curves(path)
    return float(df["wall_s"].iloc[-1]) / 3600, int(df["timesteps"].iloc[-1]), "PPO on R^exp"


def val_mean(agent: str) -> tuple[float, int, str] | None:
    """(mean val mIoU, episodes, where) of an agent's FixedSteps-v0 val records, or None."""
    for root, where in ((RESULTS, "results"), (RESULTS / "archive" / "two-threads", "archived: two threads")):
        path = root / TASK_DIR / agent / "val.jsonl"
        if path.is_file():
            m = [r["metrics"]["miou"] for r in iter_records(path) if r.get("status") == "ok"]
            return float(np.mean(m)), len(m), where
    return None


def export_hours(agent: str) -> tuple[float, int] | None:
    """(hours, steps) of training behind an export ``results/rl-training/<agent without -sampled>``."""
    folder = RESULTS / "rl-training" / agent.removesuffix("-sampled")
    if not (folder / "curves.csv").is_file():
        return None
    df = read_curves(folder)
    return float(df["wall_s"].iloc[-1]) / 3600, int(df["timesteps"].iloc[-1])


def parse_route(text: str) -> tuple[str, Path, Path | None]:
    name, sep, rest = text.partition("=")
    if not sep:
        raise SystemExit(f"--route {text!r}: write NAME=FULL_RUN[:PRETRAINING]")
    full, _, pre = rest.partition(":")
    return name, Path(full), Path(pre) if pre else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--route", action="append", required=True, help="NAME=FULL_RUN[:PRETRAINING]")
    ap.add_argument("--val", action="append", default=[], help="NAME=AGENT[,AGENT...] (val records)")
    ap.add_argument("--window", type=int, default=20)
    ap.add_argument("--budgets", default="", help="hours to compare at, comma-separated (default: a few)")
    ap.add_argument("--out", help="PNG to write")
    args = ap.parse_args()
    routes: dict[str, tuple[pd.DataFrame, float, int, str]] = {}
    for text in args.route:
        name, full, pre = parse_route(text)
        for p in (full, pre):
            if p is not None and not p.is_dir():
                raise SystemExit(f"--route {name}: no folder {p}")
        hours0, steps0, how = pretraining_cost(pre) if pre else (0.0, 0, "none")
        df = read_curves(full).copy()
        df["hours"] = hours0 + df["wall_s"] / 3600
        routes[name] = (df, hours0, steps0, how)
        print(json.dumps({
            "route": name, "pretraining": how, "pretraining_hours": round(hours0, 2),
            "pretraining_steps": steps0, "full_reward_episodes": len(df),
            "full_reward_steps": int(df["timesteps"].iloc[-1]), "hours": round(float(df["hours"].iloc[-1]), 2),
        }))  # fmt: skip
    ends = [float(df["hours"].iloc[-1]) for df, *_ in routes.values()]
    budgets = (
        [float(b) for b in args.budgets.split(",") if b]
        if args.budgets
        else sorted({round(f * min(ends), 2) for f in (0.5, 1.0)})
    )
    cols = ["miou", "n_annotate", "n_collect", "reward", "r_exploration"]
    for h in budgets:
        for name, (df, *_rest) in routes.items():
            seen = df[df["hours"] <= h].tail(args.window)
            if len(seen):
                means = {c: round(float(seen[c].mean()), 3) for c in cols if c in seen}
                print(json.dumps({"at_hours": h, "route": name, "episodes": len(seen), **means}))
    vals: dict[str, list[tuple[float, int, float, int, str, str]]] = {}
    for text in args.val:
        name, _, agents = text.partition("=")
        if name not in routes:
            raise SystemExit(f"--val {text!r}: {name!r} is none of the routes ({', '.join(routes)})")
        hours0, steps0 = routes[name][1], routes[name][2]
        for agent in agents.split(","):
            v, cost = val_mean(agent), export_hours(agent)
            if v is None or cost is None:
                print(f"{agent}: no val records or no export under results/rl-training", file=sys.stderr)
                continue
            vals.setdefault(name, []).append((hours0 + cost[0], steps0 + cost[1], v[0], v[1], v[2], agent))
            print(json.dumps({"route": name, "agent": agent, "hours": round(hours0 + cost[0], 2),
                              "steps": cost[1], "steps_with_pretraining": steps0 + cost[1], "val_miou": round(v[0], 4), "episodes": v[1], "from": v[2]}))  # fmt: skip
    if args.out:
        plot(routes, vals, args.window, Path(args.out))


def plot(routes, vals, window: int, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(20, 4.2))
    for ax in axes[1:3]:
        ax.sharex(axes[0])
    for (name, (df, hours0, steps0, _h)), colour in zip(
        routes.items(), plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False
    ):
        for ax, col in zip(axes[:2], ("miou", "n_annotate"), strict=True):
            ax.plot(df["hours"], df[col].rolling(window, min_periods=1).mean(), color=colour, label=name)
        for h, steps, m, n, where, agent in vals.get(name, []):
            for ax, x in ((axes[2], h), (axes[3], steps / 1000)):
                ax.scatter([x], [m], color=colour, marker="o" if where == "results" else "x")
                label = ax.annotate(f"{agent.removesuffix('-sampled')} ({n})", (x, m), fontsize=7)
                label.set_in_layout(False)  # long names must not squeeze the panels
                label.set_clip_on(True)
        if hours0 > 0:  # the pretraining's end, in hours on three panels and in steps on the last
            for ax, x in ((axes[0], hours0), (axes[1], hours0), (axes[2], hours0), (axes[3], steps0 / 1000)):
                ax.axvline(x, color=colour, lw=0.6, ls=":")
    for agent, ls in (("bounce", "--"), ("frontier", ":")):
        ref = val_mean(agent)
        if ref is not None:
            for ax in axes[2:]:
                ax.axhline(ref[0], color="grey", ls=ls, lw=0.8, label=f"{agent} ({ref[0]:.3f})")
    axes[2].legend(fontsize=8)
    axes[0].set_ylabel(f"training-episode mIoU (mean of {window})")
    axes[1].set_ylabel(f"#Annotate per training episode (mean of {window})")
    axes[2].set_ylabel("FixedSteps-v0 val mIoU (x: archived, two threads)")
    axes[3].set_ylabel("FixedSteps-v0 val mIoU")
    for ax in axes[:3]:
        ax.set_xlabel("training wall hours (pretraining included; dotted: its end)")
    axes[3].set_xlabel("training steps, thousands (pretraining included; dotted: its end)")
    # room on the right for the exports' names (the three hour panels share axes[0]'s limits)
    hours = [float(df["hours"].iloc[-1]) for df, *_ in routes.values()]
    hours += [h for points in vals.values() for h, *_ in points]
    ksteps = [steps / 1000 for points in vals.values() for _, steps, *_ in points]
    axes[0].set_xlim(0, 1.3 * max(hours))
    axes[3].set_xlim(0, 1.5 * max(ksteps) if ksteps else None)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
