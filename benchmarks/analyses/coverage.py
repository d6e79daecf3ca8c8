"""How much of what is scored did each agent label? A test of docs/baselines.md's ordering hypothesis.

    PYTHONPATH=. python benchmarks/analyses/coverage.py [--agents frontier space-filler bounce] \
        [--task evl/FixedSteps-v0] [--split test] [--episodes 0-11] [--against bounce] \
        [--from-log earlier-output.jsonl ...]

Replays each agent's episodes exactly as the runner does (same agent process, seed and task), but
with the segmentation network switched off: the baselines' actions depend only on P_t's unknown
fraction, which comes from flow and propagation, never from the network, so their trajectories and
#Ann/#Coll are those of the committed runs (checked against the results file when it has the
episode). Per episode it measures, on 10 cm voxels of the house:
- ``ref_labelled``: the fraction of the 32 reference views' pixels whose voxel appears in an
  annotated view (ground truth) or in the labelled pixels of a collected view (P_t);
- ``ref_seen``: the same for every view the agent saw, labelled or not;
- ``floor_m2``: floor area (10 cm cells) seen, and ``path_m``: distance walked.
It prints one JSON line per episode and the means per agent, then how coverage goes with the
committed mIoU: Spearman over all agent-episodes, and with ``--against REF`` per other agent the
paired (agent - REF) differences of ``ref_labelled`` and of mIoU (bootstrap over episodes,
``evl_bench.scoring.stats``) and the Spearman correlation of the two differences episode by episode.
``--from-log`` reads the per-episode lines of earlier runs (of the same task and split) instead of
replaying, keeping those of ``--agents`` and ``--episodes``: the summary alone, in a second.
Takes: rendering and flow only (~10-20 s a fixed-steps episode here, ~20-60 s a fixed-budget one).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy import stats as scipy_stats

import evl_bench.env as evl
from evl_bench.actions import ANNOTATE, COLLECT
from evl_bench.agents.isolation import AgentProcess
from evl_bench.agents.plugins import resolve
from evl_bench.env.coverage import VOXEL_M, points, voxels
from evl_bench.env.episode import Episode
from evl_bench.env.tasks import registry_task_hash
from evl_bench.runner.episode import episode_seed
from evl_bench.runner.selection import parse_episodes
from evl_bench.scoring import stats
from evl_bench.scoring.leaderboard import load_results
from evl_bench.taxonomy import UNKNOWN


def ref_fraction(refs: list, seen: set) -> float:
    """Fraction of the reference views' pixels whose voxel is in ``seen``."""
    hit = total = 0
    for frame in refs:
        vox = np.floor(points(frame) / VOXEL_M).astype(np.int64).tolist()
        total += len(vox)
        hit += sum(tuple(p) in seen for p in vox)
    return hit / max(total, 1)


def no_network() -> None:
    """Switch the segmentation network off (benchmark-only patch): actions stay the same."""
    Episode._refine = lambda self, image, labels: None
    Episode._evaluate = lambda self: {"miou": 0.0, "acc": 0.0, "miou_top10": 0.0}
    Episode.predict = lambda self, image: np.zeros(image.shape[:2], np.uint8)


def replay(agent_name: str, task_id: str, split: str, episode: int) -> dict:
    proc = AgentProcess(resolve(agent_name), step_timeout=120)
    info_agent = proc.start()
    env = evl.make(task_id, privileged=info_agent.privileged)
    obs, info = env.reset(options={"split": split, "episode": episode})
    proc.reset(obs, info, seed=episode_seed(task_id, split, episode))
    ep = env.unwrapped.episode
    refs = [ep.world.scene.render(p) for p in ep.reference_poses]
    body = ep.bodies[0]
    labelled = voxels(body.frame)  # the first view comes with its ground truth
    seen = set(labelled)
    floor: set[tuple[int, int]] = set()
    path, done, n_ann, n_coll = 0.0, False, 0, 0
    while not done:
        action = proc.act(obs)
        before = body.pose.xy
        if action in (ANNOTATE, COLLECT):
            mask = None if action == ANNOTATE else body.propagated != UNKNOWN
            labelled |= voxels(body.frame, mask)
            n_ann += action == ANNOTATE
            n_coll += action == COLLECT
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
        path += float(np.hypot(*(np.asarray(body.pose.xy) - np.asarray(before))))
        vox = voxels(body.frame)
        seen |= vox
        floor |= {(x, y) for x, y, z in vox if z <= 0}
    proc.close()
    env.close()
    return {
        "agent": agent_name,
        "episode": episode,
        "n_annotations": n_ann,
        "n_collects": n_coll,
        "ref_labelled": round(ref_fraction(refs, labelled), 4),
        "ref_seen": round(ref_fraction(refs, seen), 4),
        "floor_m2": round(len(floor) * VOXEL_M**2, 2),
        "path_m": round(path, 2),
    }


def committed(results: Path, task_id: str, split: str) -> dict[tuple[str, int], dict]:
    """The committed finished records of one task and split, by (agent, episode), loaded as
    ``evl-bench score`` loads them (one file per agent, task versions checked against the registry)."""
    records, _ = load_results(results, task_hash=registry_task_hash)
    return {
        (r["agent"], r["episode"]): r
        for r in records
        if r["task_id"] == task_id and r["split"] == split and r["status"] == "ok"
    }


def read_rows(paths: list[Path]) -> list[dict]:
    """The per-episode lines of earlier runs' output (the means block and other lines are skipped);
    an (agent, episode) found twice keeps its last line."""
    rows: dict[tuple[str, int], dict] = {}
    for path in paths:
        for line in path.read_text().splitlines():
            if line.startswith('{"agent"'):
                r = json.loads(line)
                rows[(r["agent"], r["episode"])] = r
    return list(rows.values())


def _spearman(x: list[float], y: list[float]) -> float:
    return round(float(scipy_stats.spearmanr(x, y)[0]), 3) if len(x) > 2 else float("nan")


def _mean_ci(x: list[float]) -> list[float]:
    est = stats.bootstrap_ci(x)
    return [round(est.value, 3), round(est.lo, 3), round(est.hi, 3)]


def summarise(rows: list[dict], miou: dict[tuple[str, int], float], against: str | None = None) -> dict:
    """How labelled coverage goes with mIoU. ``rows``: per-episode replay rows; ``miou``: the committed
    mIoU by (agent, episode). Pooled Spearman over every row with a committed mIoU; with ``against``,
    per other agent the paired differences (agent - against) over the episodes both have."""
    lab = {(r["agent"], r["episode"]): r["ref_labelled"] for r in rows}
    keys = sorted(k for k in lab if k in miou)
    out: dict = {
        "pooled": {
            "agent_episodes": len(keys),
            "spearman_labelled_miou": _spearman([lab[k] for k in keys], [miou[k] for k in keys]),
        }
    }
    if against is None:
        return out
    ref_eps = {e for a, e in keys if a == against}
    for agent in sorted({a for a, _ in keys} - {against}):
        eps = sorted(e for a, e in keys if a == agent and e in ref_eps)
        d_lab = [lab[(agent, e)] - lab[(against, e)] for e in eps]
        d_miou = [miou[(agent, e)] - miou[(against, e)] for e in eps]
        out[f"{agent} - {against}"] = {
            "episodes": len(eps),
            "ref_labelled": _mean_ci(d_lab),
            "miou": _mean_ci(d_miou),
            "labelled_higher_in": sum(v > 0 for v in d_lab),
            "spearman_of_differences": _spearman(d_lab, d_miou),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", nargs="+", default=["frontier", "space-filler", "bounce"])
    ap.add_argument("--task", default="evl/FixedSteps-v0")
    ap.add_argument("--split", default="test")
    ap.add_argument("--episodes", default="0-11")
    ap.add_argument("--results", default="results")
    ap.add_argument("--against", default=None, help="an agent of --agents to pair the others with")
    ap.add_argument("--from-log", nargs="+", type=Path, default=None, help="earlier output to summarise")
    args = ap.parse_args()
    if args.against is not None and args.against not in args.agents:
        ap.error(f"--against {args.against} is not one of --agents")
    episodes = parse_episodes(args.episodes, evl.get_task(args.task).num_episodes(args.split))
    logged = read_rows(args.from_log) if args.from_log else None
    if logged is None:
        no_network()
    records = committed(Path(args.results), args.task, args.split)
    miou = {k: r["metrics"]["miou"] for k, r in records.items()}
    means, all_rows = {}, []
    for agent in args.agents:
        if logged is not None:
            rows = [r for r in logged if r["agent"] == agent and r["episode"] in episodes]
        else:
            rows = []
            for e in episodes:
                row = replay(agent, args.task, args.split, e)
                if (agent, e) in records:
                    counts = (records[agent, e]["n_annotations"], records[agent, e]["n_collects"])
                    row["matches_committed_counts"] = counts == (row["n_annotations"], row["n_collects"])
                rows.append(row)
                print(json.dumps(row), flush=True)
        if not rows:
            continue
        keys = ("ref_labelled", "ref_seen", "floor_m2", "path_m", "n_annotations", "n_collects")
        means[agent] = {k: round(float(np.mean([r[k] for r in rows])), 3) for k in keys}
        means[agent]["episodes"] = len(rows)
        means[agent]["all_match_committed"] = all(r.get("matches_committed_counts", True) for r in rows)
        all_rows += rows
    print(json.dumps({"means": means, "vs_miou": summarise(all_rows, miou, args.against)}, indent=1))


if __name__ == "__main__":
    main()
