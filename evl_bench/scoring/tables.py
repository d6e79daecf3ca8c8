"""The paper's result tables from episode records, with bootstrap intervals.

- Table 1 (fixed steps): Method, mIoU, Acc, #Annotate, #Collect.
- Table 2 (fixed budget): Method, mIoU, Acc, #Steps, #Collect.

The protocol, and so the format, comes from the record's ``protocol`` field (the task spec's), and
for records made before that field existed from the task registry (``protocol_of``); never from a name.
Both tables also carry the collisions (``#Collisions``, counted from the path of schema-2 records:
:func:`n_collisions`), the area under the mIoU-vs-annotations curve up to the protocol's fixed horizon
(``AUC@N``, :func:`episode_auc`, the one AUC of ``score`` and the leaderboard), the episodes counted
(``ok`` / ``errors``, ``agent_errors`` among the ok ones), the privileged information and the
isolation the agent ran under. Episodes whose agent failed (status ``"agent_error"``) were scored as
they stood and count in every mean like ok ones; episodes with status ``"error"`` (the benchmark
failed) are counted but excluded from every mean.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from evl_bench.actions import MOVEMENT_ACTIONS
from evl_bench.env.tasks import FIXED_BUDGET, FIXED_STEPS, get_task
from evl_bench.runner.records import SCORED, RecordError, isolation_mode
from evl_bench.runner.selection import parse_episodes
from evl_bench.scoring import stats

# protocol -> (column name, record field) of the third column; the others are shared.
PROTOCOLS: dict[str, tuple[str, str]] = {
    FIXED_STEPS: ("#Annotate", "n_annotations"),
    FIXED_BUDGET: ("#Steps", "n_steps"),
}
METRICS = (("mIoU", "miou"), ("Acc", "acc"), ("mIoU@10", "miou_top10"))
#: The leaderboard's fixed AUC horizon per protocol, so that no agent's AUC depends on which other
#: agents are in the table: 20 annotations (about what the paper's agents used in 256 steps) for fixed
#: steps, the whole 100-annotation budget for fixed budget (the paper's figure 5).
AUC_HORIZON = {FIXED_STEPS: 20, FIXED_BUDGET: 100}
Section = tuple[str, str]  # (task_id, split)
#: What a bootstrap interval resamples: whole houses (the default, the leaderboard's), or episodes.
RESAMPLE = ("house", "episode")
DEFAULT_RESAMPLE = "house"
#: The words every table, frame and page shows for a record's ``isolation.mode`` (records keep the
#: stored value): ``"bwrap"`` ran in the bubblewrap sandbox, ``"process"`` in a plain child process.
ISOLATION_WORDS = {"bwrap": "sandbox", "process": "no sandbox"}


def isolation_words(records: Iterable[dict[str, Any]]) -> str:
    """How the agent of ``records`` ran, in the words users read (:data:`ISOLATION_WORDS`; a mode
    this evl-bench does not know is shown as stored): ``"sandbox"``, ``"no sandbox"``, or for records
    that ran both ways each word with its number of records, e.g. ``"no sandbox (58), sandbox (14)"``."""
    counts: dict[str, int] = {}
    for r in records:
        mode = isolation_mode(r)
        word = ISOLATION_WORDS.get(mode, mode)
        counts[word] = counts.get(word, 0) + 1
    if len(counts) == 1:
        return next(iter(counts))
    return ", ".join(f"{w} ({n})" for w, n in sorted(counts.items())) or "–"


def protocol_of(task_id: str, protocol: str | None = None) -> str:
    """``"fixed_steps"`` or ``"fixed_budget"``: a record's own ``protocol`` field if it has one, else
    (a record made before the field existed) the protocol of its task in the task registry."""
    if protocol is None:
        try:
            protocol = get_task(task_id).protocol
        except KeyError:
            raise ValueError(
                f"cannot tell the protocol of task {task_id!r}: its records carry no 'protocol' field "
                "and it is not a registered task (see `evl-bench tasks`)"
            ) from None
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}")
    return protocol


def keep_episodes(records: list[dict[str, Any]], episodes: str | None) -> list[dict[str, Any]]:
    """The records whose episode index is in ``episodes`` (``"0-11,20"``, the runner's syntax); None: all.

    Raises ValueError with the runner's message on a bad list.
    """
    if episodes is None:
        return records
    keep = set(parse_episodes(episodes, sys.maxsize))
    return [r for r in records if r["episode"] in keep]


def sections(records: Iterable[dict[str, Any]]) -> dict[Section, list[dict[str, Any]]]:
    """Group records by (task_id, split), in sorted order."""
    out: dict[Section, list[dict[str, Any]]] = {}
    for r in records:
        out.setdefault((r["task_id"], r["split"]), []).append(r)
    return {k: out[k] for k in sorted(out)}


def _section_info(records: list[dict[str, Any]]) -> tuple[str, str, str, str]:
    """(task_id, split, task_hash, protocol) shared by all records of one section, else RecordError."""
    if not records:
        raise ValueError("no records to score")
    keys = {(r["task_id"], r["split"]) for r in records}
    if len(keys) != 1:
        raise ValueError(f"records of one table must share task and split, got {sorted(keys)}")
    ((task_id, split),) = keys
    hashes = sorted({r["task_hash"] for r in records})
    if len(hashes) != 1:
        by_hash = {h: sorted({r["agent"] for r in records if r["task_hash"] == h}) for h in hashes}
        raise RecordError(
            f"{task_id} {split}: results were made with different task specs {by_hash}; "
            "episodes of different task versions are not comparable"
        )
    protocols = sorted({protocol_of(task_id, r.get("protocol")) for r in records})
    if len(protocols) != 1:
        raise RecordError(f"{task_id} {split}: records disagree on the protocol: {protocols}")
    return task_id, split, hashes[0], protocols[0]


def by_agent(records: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Records per agent (agents sorted by name, episodes by index)."""
    out: dict[str, list[dict[str, Any]]] = {}
    for r in sorted(records, key=lambda r: (r["agent"], r["episode"])):
        out.setdefault(r["agent"], []).append(r)
    return out


def house_of(record: dict[str, Any]) -> int:
    """The house an episode ran in (its ``house_seed``), the unit a ``resample="house"`` interval draws."""
    house = record.get("house_seed")
    if house is None:
        raise RecordError(
            f"{record.get('agent')} episode {record.get('episode')} has no house_seed: "
            "house-level intervals (the default) need it: rerun the episode, or use `score --resample episode`"
        )
    return int(house)


def _check_resample(resample: str) -> None:
    if resample not in RESAMPLE:
        raise ValueError(f"resample must be one of {', '.join(RESAMPLE)}, got {resample!r}")


def ann_curve(record: dict[str, Any], y: str = "miou") -> tuple[np.ndarray, np.ndarray]:
    """The record's (n_ann, y) points in measurement (step) order."""
    pts = sorted(record["curve"], key=lambda p: p["step"])
    return np.array([p["n_ann"] for p in pts], dtype=float), np.array([p[y] for p in pts], dtype=float)


def auc_horizon(protocol: str) -> int:
    """The annotation count N the AUC runs to, fixed per protocol (:data:`AUC_HORIZON`)."""
    return AUC_HORIZON[protocol_of("", protocol)]


def episode_auc(record: dict[str, Any], protocol: str) -> float:
    """The episode's AUC@N (N = :func:`auc_horizon`): the area under its mIoU-vs-annotations step
    curve on [0, N] divided by N, the curve 0 before its first measurement and held after its last."""
    return stats.step_auc(*ann_curve(record), auc_horizon(protocol))


def has_path(record: dict[str, Any]) -> bool:
    """Whether the record holds its path (schema 2: ``start_pose``, ``actions`` and ``poses``)."""
    return record.get("schema_version", 1) >= 2 and bool(record.get("start_pose"))


def n_collisions(record: dict[str, Any]) -> int | None:
    """The movement actions after which the pose did not change (a blocked move leaves the body where
    it was), counted from a schema-2 record's path; None for a record that holds no path (schema 1)."""
    if not has_path(record):
        return None
    before = [list(record["start_pose"]), *record["poses"][:-1]]
    return sum(
        a in MOVEMENT_ACTIONS and list(p) == list(q)
        for a, p, q in zip(record["actions"], record["poses"], before, strict=True)
    )


def summarize(
    records: list[dict[str, Any]],
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    resample: str = DEFAULT_RESAMPLE,
) -> pd.DataFrame:
    """One row per agent for one (task, split): the paper's table for its protocol, with intervals.

    Columns: ``Method``; for each of mIoU, Acc, mIoU@10, the protocol's count (#Annotate or #Steps),
    #Collect, #Collisions and ``AUC@N`` the mean and ``<col>_lo`` / ``<col>_hi``; ``ok`` (scored:
    status ok or agent_error), ``errors`` (benchmark errors, excluded), ``agent_errors``;
    ``privileged`` (a sorted tuple); ``isolation`` (how its records ran, :func:`isolation_words`: e.g. "sandbox").
    ``AUC@N`` is the mean of :func:`episode_auc` over episodes, N = :func:`auc_horizon` of the
    protocol (``df.attrs["auc_n"]``). ``#Collisions`` (:func:`n_collisions`) is NaN for a row with a
    scored record that holds no path (schema 1). Rows are sorted by mIoU (best first), then name.
    ``df.attrs`` holds task_id, split, task_hash, protocol, auc_n, resample and n_houses (the houses
    resampled, None by episode).

    ``resample`` picks what the intervals resample (:data:`RESAMPLE`): ``"house"`` (the default, the
    leaderboard's: whole houses with all their episodes, which includes the variation between houses)
    or ``"episode"``.
    """
    _check_resample(resample)
    task_id, split, task_hash, protocol = _section_info(records)
    count_col, count_field = PROTOCOLS[protocol]
    n_auc = auc_horizon(protocol)
    auc_col = f"AUC@{n_auc}"
    columns = [*(m for m, _ in METRICS), count_col, "#Collect", "#Collisions", auc_col]
    rows = []
    all_houses: set[int] = set()
    for agent, recs in by_agent(records).items():
        ok = [r for r in recs if r["status"] in SCORED]
        paths = [n_collisions(r) for r in ok]
        values = {
            **{col: [r["metrics"][f] for r in ok] for col, f in METRICS},
            count_col: [r[count_field] for r in ok],
            "#Collect": [r["n_collects"] for r in ok],
            "#Collisions": paths if None not in paths else [],
            auc_col: [episode_auc(r, protocol) for r in ok],
        }
        row: dict[str, Any] = {"Method": agent}
        houses = [house_of(r) for r in ok] if resample == "house" else None
        all_houses.update(houses or ())
        for col in columns:
            x = values[col]
            est = stats.bootstrap_ci(x, n_boot=n_boot, seed=seed, clusters=houses if x else None)
            row.update({col: est.value, f"{col}_lo": est.lo, f"{col}_hi": est.hi})
        row.update(
            ok=len(ok),
            errors=len(recs) - len(ok),
            agent_errors=sum(r["status"] == "agent_error" for r in ok),
            isolation=isolation_words(recs),
            privileged=tuple(sorted({p for r in recs for p in r["privileged"]})),
        )
        rows.append(row)
    df = pd.DataFrame(rows)
    df = df.sort_values(["mIoU", "Method"], ascending=[False, True], na_position="last", kind="mergesort")
    df = df.reset_index(drop=True)
    df.attrs.update(
        task_id=task_id,
        split=split,
        task_hash=task_hash,
        protocol=protocol,
        auc_n=n_auc,
        resample=resample,
        n_houses=len(all_houses) if resample == "house" else None,
    )
    return df


def episode_houses(records: Iterable[dict[str, Any]]) -> dict[int, int]:
    """Episode index -> house (:func:`house_of`) of the scored records (one section: an episode index
    names the same house for every agent)."""
    return {r["episode"]: house_of(r) for r in records if r["status"] in SCORED}


def tie_ranks(
    records: list[dict[str, Any]],
    agents: Sequence[str],
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    resample: str = DEFAULT_RESAMPLE,
) -> dict[str, int]:
    """Each of ``agents``' rank by final mIoU among ``agents``, statistical ties shared
    (:func:`stats.dominance_ranks`): 1 + the number of them whose paired bootstrap interval (over
    houses by default) of the mIoU difference to it lies entirely above 0."""
    _check_resample(resample)
    scores = {
        a: {r["episode"]: r["metrics"]["miou"] for r in recs if r["status"] in SCORED}
        for a, recs in by_agent(records).items()
        if a in agents
    }
    missing = [a for a in agents if a not in scores]
    if missing:
        raise ValueError(f"no records of agent(s) {missing}")
    clusters = episode_houses(records) if resample == "house" else None
    return stats.dominance_ranks({a: scores[a] for a in agents}, n_boot=n_boot, seed=seed, clusters=clusters)


def paired_table(
    records: list[dict[str, Any]],
    reference: str,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    resample: str = DEFAULT_RESAMPLE,
) -> pd.DataFrame:
    """Per agent, the mean paired difference (agent - reference) in mIoU and Acc on shared episodes.

    Only episodes that both agents finished ok are paired (by episode index); the others are
    dropped and counted in ``dropped``. Columns: Method, ``d_mIoU``, ``d_mIoU_lo``, ``d_mIoU_hi``,
    the same for Acc, ``pairs``, ``dropped``; same row order as ``summarize``. ``resample="house"``
    (the default): the intervals resample whole houses (an episode index names the same house for
    every agent).
    """
    _check_resample(resample)
    _section_info(records)
    agents = by_agent(records)
    if reference not in agents:
        raise ValueError(f"reference agent {reference!r} has no results here; agents: {', '.join(agents)}")
    houses = episode_houses(records) if resample == "house" else None

    def scores(agent: str, field: str) -> dict[int, float]:
        return {r["episode"]: r["metrics"][field] for r in agents[agent] if r["status"] in SCORED}

    order = [
        m for m in summarize(records, n_boot=1, seed=seed, resample="episode")["Method"] if m != reference
    ]
    columns = ["Method", *(f"d_{c}{s}" for c, _ in METRICS for s in ("", "_lo", "_hi")), "pairs", "dropped"]
    rows = []
    for agent in order:
        row: dict[str, Any] = {"Method": agent}
        for col, field in METRICS:  # every metric is present in every ok episode: same pairs for all
            diff = stats.paired_difference(
                scores(agent, field), scores(reference, field), n_boot=n_boot, seed=seed, clusters=houses
            )
            e = diff.diff
            row.update({f"d_{col}": e.value, f"d_{col}_lo": e.lo, f"d_{col}_hi": e.hi})
            row.update(pairs=diff.n_pairs, dropped=diff.n_dropped)
        rows.append(row)
    df = pd.DataFrame(rows, columns=columns)
    df.attrs.update(reference=reference, resample=resample)
    return df


def fmt_interval(value: float, lo: float, hi: float, digits: int) -> str:
    """``"0.439 [0.412, 0.466]"``; ``"-"`` when there is no estimate, ``"0.439 [-]"`` when it has no
    interval (a house-level interval over fewer than two houses)."""
    if np.isnan(value):
        return "-"
    if np.isnan(lo) or np.isnan(hi):
        return f"{value:.{digits}f} [-]"
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def format_table(df: pd.DataFrame) -> pd.DataFrame:
    """The display form of a ``summarize`` or ``paired_table`` frame: one string per cell.

    Rates (mIoU, Acc, AUC and their differences) get 3 decimals, counts 1; intervals in brackets.
    """
    out: dict[str, list[str]] = {"Method": list(df["Method"])}
    for col in df.columns:
        if col == "Method" or col.endswith(("_lo", "_hi")):
            continue
        if f"{col}_lo" in df.columns:
            digits = 1 if col.startswith("#") else 3
            out[col] = [
                fmt_interval(v, lo, hi, digits)
                for v, lo, hi in zip(df[col], df[f"{col}_lo"], df[f"{col}_hi"], strict=True)
            ]
        elif col == "privileged":
            out[col] = [", ".join(p) if p else "none" for p in df[col]]
        else:
            out[col] = [str(v) for v in df[col]]
    return pd.DataFrame(out)
