"""Cheap checks of records, without replaying them: what a record must satisfy to be scored at all.

``evl-bench leaderboard`` (and ``score``) run them on every input, results folders and bundles alike;
a record that breaks one is an error naming the file, the line and the check
(``check_results_data``). They catch records that are inconsistent in themselves or with their
task: an edited metric (it no longer equals the curve's last point), counts beyond the protocol's
limits, an episode outside its split or at another house, a bool or float where an int belongs, a
v2 record whose actions do not give its annotated and collected steps. They cannot catch a
consistent fabrication: that needs ``evl-bench verify`` (replay) or an official, host-run round
(docs/leaderboard.md).

Each check is a small pure function of one record (and the task version it names, where known)
returning a list of :class:`Problem`; ``completeness`` says whether a results file holds every
episode of its split.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise
from typing import Any, TypeGuard

from evl_bench.actions import ANNOTATE, COLLECT, NUM_ACTIONS
from evl_bench.agents.base import id_problem
from evl_bench.env.actions import PRIVILEGED
from evl_bench.env.tasks import FIXED_BUDGET, FIXED_STEPS, TaskSpec, get_task
from evl_bench.runner.episode import EPISODE_THREADS
from evl_bench.runner.records import SCORED, RecordError, numbered_records

IDENTITY_SOURCES = ("file", "distribution", "module", "submission")
TAG_PREFIX = "hmac-sha256:"
CHALLENGE_PREFIX = "challenge:"


@dataclass(frozen=True)
class Problem:
    """One broken invariant: the check's name and what is wrong."""

    check: str
    message: str

    def __str__(self) -> str:
        return f"{self.check}: {self.message}"


def is_int(v: Any) -> TypeGuard[int]:
    """An exact JSON integer (a bool is not one, nor is a float with an integral value)."""
    return type(v) is int


def is_number(v: Any) -> bool:
    """A finite JSON number (int or float, not bool)."""
    return type(v) in (int, float) and math.isfinite(v)


def is_rate(v: Any) -> bool:
    return is_number(v) and 0.0 <= v <= 1.0


def challenge_round_id(split: Any) -> str | None:
    """The round id of a ``challenge:<round_id>`` split, else None."""
    return (
        split[len(CHALLENGE_PREFIX) :]
        if isinstance(split, str) and split.startswith(CHALLENGE_PREFIX)
        else None
    )


# ---- one record ----------------------------------------------------------------------------------


def check_types(d: dict[str, Any]) -> list[Problem]:
    """Exact field types: strings, ints (no bool, no float) for counts and steps, numbers for metrics."""
    out = []
    for k in ("task_id", "task_hash", "split", "agent"):
        if not isinstance(d.get(k), str) or not d[k]:
            out.append(Problem("types", f"{k} must be a non-empty string, got {d.get(k)!r}"))
    for k in ("episode", "n_annotations", "n_collects", "n_steps"):
        if not is_int(d.get(k)) or d[k] < 0:
            out.append(Problem("types", f"{k} must be a non-negative int, got {d.get(k)!r}"))
    for k in ("house_seed", "start_index"):
        if d.get(k) is not None and (not is_int(d[k]) or d[k] < 0):
            out.append(Problem("types", f"{k} must be a non-negative int, got {d[k]!r}"))
    if "wall_time_s" in d and not (is_number(d["wall_time_s"]) and d["wall_time_s"] >= 0):
        out.append(Problem("types", f"wall_time_s must be a non-negative number, got {d['wall_time_s']!r}"))
    if not isinstance(d.get("metrics"), dict):
        out.append(Problem("types", f"metrics must be an object, got {d.get('metrics')!r}"))
    elif d.get("status") in SCORED:
        for k in ("miou", "acc", "miou_top10"):
            if k in d["metrics"] or k != "miou_top10":
                v = d["metrics"].get(k)
                if not is_rate(v):
                    out.append(Problem("range", f"metrics.{k} must be a number in [0, 1], got {v!r}"))
    priv = d.get("privileged")
    if isinstance(priv, list):
        unknown = sorted({p for p in priv if p not in PRIVILEGED}, key=str)
        if unknown:
            out.append(Problem("range", f"privileged names {unknown} unknown; known: {sorted(PRIVILEGED)}"))
        if priv != sorted(set(priv), key=str):
            out.append(Problem("types", f"privileged must be sorted and without repeats, got {priv!r}"))
    return out


_CREATED = re.compile(r"([0-9][0-9T:.+Z-]{0,39})?")  # 2026-12-15T01:21:24+00:00
_HASH = re.compile(r"[A-Za-z0-9][A-Za-z0-9:._-]{0,127}")  # sha256:32df440e45f065d8


def check_ids(d: dict[str, Any]) -> list[Problem]:
    """Every name and id a table, a heading, a folder or a terminal shows is one in full
    (``agents.base.ID_KINDS``): the agent, the task, the split (``val``, ``challenge:<round>``), the
    agent identity's name and version, the isolation mode; hashes and dates have their own form."""
    rid = challenge_round_id(d.get("split"))
    ident: dict[str, Any] = d["agent_identity"] if isinstance(d.get("agent_identity"), dict) else {}
    iso: dict[str, Any] = d["isolation"] if isinstance(d.get("isolation"), dict) else {}
    wanted = [("name", d.get("agent"), "agent"), ("task", d.get("task_id"), "task_id"),
              ("round", rid, "split's round") if rid is not None else ("name", d.get("split"), "split")]  # fmt: skip
    wanted += [(kind, ident[k], f"agent_identity.{k}") for kind, k in (("name", "name"), ("version", "version"))
               if k in ident]  # fmt: skip
    if "mode" in iso:
        wanted.append(("name", iso["mode"], "isolation.mode"))
    out = [Problem("ids", p) for kind, v, what in wanted if (p := id_problem(kind, v, what)) is not None]
    for k, pattern in (("task_hash", _HASH), ("created", _CREATED)):
        v = d.get(k)
        if k in d and not (isinstance(v, str) and pattern.fullmatch(v)):
            out.append(Problem("ids", f"{k} {str(v)[:40]!r} is not of the form the runner writes"))
    if isinstance(ident.get("sha256"), str) and not _HASH.fullmatch(ident["sha256"]):
        out.append(
            Problem(
                "ids", f"agent_identity.sha256 {ident['sha256'][:40]!r} is not of the form the runner writes"
            )
        )
    return out


def check_curve(d: dict[str, Any]) -> list[Problem]:
    """A scored record's curve: typed points, steps in 0..n_steps and nondecreasing, counts nondecreasing,
    the last point at the record's step and counts, and the metrics equal to the last point (exactly)."""
    if d.get("status") not in SCORED:
        return []
    curve = d.get("curve")
    if not isinstance(curve, list) or not curve:
        return [Problem("curve", "a scored record needs a curve with at least its last point")]
    out = []
    for i, p in enumerate(curve):
        if not isinstance(p, dict):
            return [Problem("curve", f"point {i} is not an object")]
        bad = [k for k in ("step", "n_ann", "n_coll") if not is_int(p.get(k)) or p[k] < 0]
        bad += [k for k in ("miou", "acc") if not is_rate(p.get(k))]
        if bad:
            return [Problem("curve", f"point {i} has bad {', '.join(bad)}: {p!r}")]
    n_steps = d.get("n_steps")
    for k in ("step", "n_ann", "n_coll"):
        values = [p[k] for p in curve]
        if any(b < a for a, b in pairwise(values)):
            out.append(Problem("curve", f"curve {k} decreases: {values}"))
    if is_int(n_steps) and any(p["step"] > n_steps for p in curve):
        out.append(Problem("curve", f"a curve point lies beyond n_steps {n_steps}"))
    last = curve[-1]
    for k, field in (("step", "n_steps"), ("n_ann", "n_annotations"), ("n_coll", "n_collects")):
        if last[k] != d.get(field):
            out.append(
                Problem(
                    "curve", f"the last curve point has {k} {last[k]}, the record {field} {d.get(field)!r}"
                )
            )
    metrics: dict[str, Any] = d["metrics"] if isinstance(d.get("metrics"), dict) else {}
    for k in ("miou", "acc"):
        if metrics.get(k) != last[k]:
            out.append(
                Problem(
                    "metrics",
                    f"metrics.{k} {metrics.get(k)!r} differs from the last curve point's {last[k]!r}",
                )
            )
    return out


def check_counts(d: dict[str, Any]) -> list[Problem]:
    """Annotations and collects are one step each."""
    ann, coll, steps = (d.get(k) for k in ("n_annotations", "n_collects", "n_steps"))
    if is_int(ann) and is_int(coll) and is_int(steps) and ann + coll > steps:
        return [Problem("counts", f"n_annotations + n_collects ({ann} + {coll}) exceed n_steps {steps}")]
    return []


def check_protocol(d: dict[str, Any], task: TaskSpec) -> list[Problem]:
    """The task version's limits: steps and annotations within them, the protocol's, and an ok episode
    ended where the protocol ends it (fixed steps: at max_steps; fixed budget: at the budget or max_steps)."""
    out = []
    if d.get("protocol") is not None and d["protocol"] != task.protocol:
        out.append(Problem("protocol", f"protocol {d['protocol']!r}, the task's is {task.protocol!r}"))
    steps, ann = d.get("n_steps"), d.get("n_annotations")
    if not (is_int(steps) and is_int(ann)) or d.get("status") not in SCORED:
        return out
    if steps > task.max_steps:
        out.append(Problem("limits", f"n_steps {steps} exceeds the task's max_steps {task.max_steps}"))
    budget = task.max_annotations
    if task.protocol == FIXED_BUDGET and budget is not None and ann > budget:
        out.append(Problem("limits", f"n_annotations {ann} exceeds the task's budget {budget}"))
    if d["status"] == "ok":
        if task.protocol == FIXED_STEPS and steps != task.max_steps:
            out.append(
                Problem(
                    "limits", f"an ok fixed-steps episode ends at step {task.max_steps}, this one at {steps}"
                )
            )
        if task.protocol == FIXED_BUDGET and steps != task.max_steps and ann != budget:
            out.append(Problem("limits", f"an ok fixed-budget episode ends at {budget} annotations or step "
                                         f"{task.max_steps}, this one at {ann} and {steps}"))  # fmt: skip
    return out


def check_address(d: dict[str, Any], task: TaskSpec) -> list[Problem]:
    """A public split's episode lies inside the split and at the house and start its index names."""
    split, episode = d["split"], d["episode"]
    if challenge_round_id(split) is not None or not is_int(episode):
        return []
    try:
        n = task.num_episodes(split)
    except (KeyError, ValueError) as e:
        return [Problem("address", f"split {split!r} has no evaluation episodes ({e.args[0]})")]
    if episode >= n:
        return [Problem("address", f"episode {episode} lies outside split {split} (episodes 0..{n - 1})")]
    want = task.episode_address(split, episode)
    got = (d.get("house_seed"), d.get("start_index"))
    if got != (None, None) and got != want:
        return [Problem("address", f"(house_seed, start_index) {got} but episode {episode} is {want}")]
    return []


def _steps(v: Any, n_steps: int, name: str) -> tuple[list[int] | None, list[Problem]]:
    if not isinstance(v, list) or not all(is_int(s) for s in v):
        return None, [Problem("trajectory", f"{name} must be a list of ints")]
    if any(not 1 <= s <= n_steps for s in v) or any(b <= a for a, b in pairwise(v)):
        return None, [Problem("trajectory", f"{name} must be increasing steps in 1..{n_steps}")]
    return v, []


def _pose(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 3 and all(is_number(x) for x in v)


def check_trajectory(d: dict[str, Any]) -> list[Problem]:
    """A v2 record's trajectory: one valid action id and one pose per step, annotated / collected steps
    that are exactly the steps whose action was Annotate / Collect, in number the record's counts, and
    a curve whose counts follow from them."""
    if (
        not isinstance(d.get("schema_version"), int)
        or d["schema_version"] < 2
        or d.get("status") not in SCORED
    ):
        return []  # a benchmark error has no trajectory to check
    n = d.get("n_steps")
    if not is_int(n):
        return []
    actions, poses = d.get("actions"), d.get("poses")
    out = []
    if not isinstance(actions, list) or not all(is_int(a) and 0 <= a < NUM_ACTIONS for a in actions):
        return [Problem("trajectory", f"actions must be a list of action ids 0..{NUM_ACTIONS - 1}")]
    if len(actions) != n:
        out.append(Problem("trajectory", f"{len(actions)} actions for n_steps {n}"))
    if not isinstance(poses, list) or len(poses) != n or not all(_pose(p) for p in poses):
        out.append(Problem("trajectory", f"poses must be n_steps ({n}) [x, y, yaw] triples"))
    if not _pose(d.get("start_pose")):
        out.append(Problem("trajectory", f"start_pose must be [x, y, yaw], got {d.get('start_pose')!r}"))
    for name, action, count in (("annotated_steps", ANNOTATE, "n_annotations"),
                                ("collected_steps", COLLECT, "n_collects")):  # fmt: skip
        steps, bad = _steps(d.get(name), n, name)
        out += bad
        if steps is None:
            continue
        if len(steps) != d.get(count):
            out.append(Problem("trajectory", f"{len(steps)} {name} but {count} {d.get(count)!r}"))
        taken = [i + 1 for i, a in enumerate(actions) if a == action]
        if steps != taken:
            out.append(
                Problem("trajectory", f"{name} {steps} are not the steps whose action is {action} ({taken})")
            )
        key = "n_ann" if action == ANNOTATE else "n_coll"
        for p in d.get("curve") or []:
            if (
                isinstance(p, dict)
                and is_int(p.get("step"))
                and p.get(key) != sum(s <= p["step"] for s in steps)
            ):
                out.append(Problem("trajectory", f"curve point at step {p['step']} has {key} {p.get(key)!r}, "
                                                 f"{name} give {sum(s <= p['step'] for s in steps)}"))  # fmt: skip
                break
    return out


def check_identity(d: dict[str, Any]) -> list[Problem]:
    """A v2 record's agent identity, round and tag fields: present and well-formed where they belong."""
    if not isinstance(d.get("schema_version"), int) or d["schema_version"] < 2:
        return []
    out = []
    ident = d.get("agent_identity")
    if not (
        isinstance(ident, dict)
        and all(isinstance(ident.get(k), str) for k in ("name", "version", "sha256", "source"))
    ):
        out.append(
            Problem(
                "identity", f"agent_identity needs name, version, sha256 and source strings, got {ident!r}"
            )
        )
    elif ident["source"] not in IDENTITY_SOURCES or not ident["sha256"].startswith("sha256:"):
        out.append(
            Problem(
                "identity",
                f"agent_identity source must be one of {IDENTITY_SOURCES} and sha256 'sha256:<hex>'",
            )
        )
    rid = challenge_round_id(d.get("split"))
    rnd, tag = d.get("round"), d.get("tag")
    if rid is None:
        if rnd is not None or tag is not None:
            out.append(Problem("identity", "a public-split record carries no round and no tag"))
        return out
    if not (isinstance(rnd, dict) and rnd.get("id") == rid and isinstance(rnd.get("commitment"), str)):
        out.append(
            Problem(
                "identity",
                f"a record of round {rid} needs round {{'id': {rid!r}, 'commitment': ...}}, got {rnd!r}",
            )
        )
    if not (isinstance(tag, str) and tag.startswith(TAG_PREFIX)):
        out.append(Problem("tag", f"a challenge record needs a tag '{TAG_PREFIX}<hex>', got {tag!r}"))
    return out


def check_threads(d: dict[str, Any]) -> list[Problem]:
    """A v2 record computed with the runner's torch thread count (``EPISODE_THREADS``): replay computes
    with the count a record names, so a record claiming another count would replay "exactly" an episode
    the runner never computes that way (and a forger could shop among thread counts for a better float)."""
    versions = d.get("versions")
    if (
        not isinstance(d.get("schema_version"), int)
        or d["schema_version"] < 2
        or not isinstance(versions, dict)
    ):
        return []
    threads = versions.get("torch_threads", EPISODE_THREADS)
    if type(threads) not in (int, str) or str(threads) != str(EPISODE_THREADS):
        return [Problem("threads", f"versions.torch_threads is {threads!r}; the runner computes every episode "
                                   f"with {EPISODE_THREADS} (docs/task.md, Determinism): run it with evl-bench run")]  # fmt: skip
    return []


def record_problems(d: dict[str, Any], task: TaskSpec | None = None) -> list[Problem]:
    """Every broken invariant of one record; ``task`` is the task version it was made with (None when
    unknown: the protocol's limits and the episode address are then not checked)."""
    out = check_types(d) + check_ids(d)
    if out:
        return out  # the other checks assume the types and the ids
    out = check_curve(d) + check_counts(d) + check_trajectory(d) + check_identity(d) + check_threads(d)
    if task is not None:
        out += check_protocol(d, task) + check_address(d, task)
    return out


# ---- a results file ------------------------------------------------------------------------------

TaskLookup = Callable[[str, str], "TaskSpec | None"]


@lru_cache(maxsize=64)
def registered_task(task_id: str, task_hash: str) -> TaskSpec | None:
    """The registered task if it is the version ``task_hash`` names, else None."""
    try:
        task = get_task(task_id)
    except KeyError:
        return None
    return task if task.spec_hash() == task_hash else None


def check_results_data(where: str, data: bytes, task_of: TaskLookup = registered_task) -> None:
    """Raise RecordError naming the file, the line and the check of the first record of ``data`` (a
    results file's bytes) that breaks an invariant, with the number of other problems."""
    found: list[tuple[int, Problem]] = []
    for line, d in numbered_records(data, where):
        found += [(line, p) for p in record_problems(d, task_of(d["task_id"], d["task_hash"]))]
    if found:
        line, p = found[0]
        more = f" (and {len(found) - 1} more problems in this file)" if len(found) > 1 else ""
        raise RecordError(f"{where}:{line}: check {p}{more}")


def episode_count(task_id: str, task_hash: str, split: str) -> int | None:
    """How many episodes the split has: the registered task's (at this hash) for a public split, the
    round file's for a challenge split; None when unknown."""
    rid = challenge_round_id(split)
    if rid is not None:
        from evl_bench.challenge.rounds import RoundError, load_round

        try:
            rnd = load_round(rid)
        except RoundError:
            return None
        return rnd.num_episodes() if rnd.task_hash == task_hash else None
    task = registered_task(task_id, task_hash)
    if task is None:
        return None
    try:
        return task.num_episodes(split)
    except (KeyError, ValueError):
        return None


@dataclass(frozen=True)
class Completeness:
    """How many episodes of its split an agent's records score (``n`` None: the split's size is unknown)."""

    scored: int
    n: int | None

    @property
    def complete(self) -> bool:
        return self.n is None or self.scored >= self.n

    def label(self) -> str:
        return "complete" if self.complete else f"incomplete ({self.scored} of {self.n} episodes)"


def completeness(records: Iterable[dict[str, Any]], n: int | None) -> Completeness:
    """Whether ``records`` (one agent, one task and split) score every episode 0..n-1 (a benchmark
    error leaves its episode missing until ``--resume`` runs it again)."""
    scored = {r["episode"] for r in records if r["status"] in SCORED and (n is None or r["episode"] < n)}
    return Completeness(len(scored), n)


# ---- across sources ------------------------------------------------------------------------------


def outcome_key(d: dict[str, Any]) -> tuple[Any, ...] | None:
    """What an episode's outcome is, apart from who claims it: task version, address, curve (with
    the final metrics in its last point) and, in v2, the actions. None for an unscored record."""
    if d["status"] not in SCORED or not d.get("curve"):
        return None
    curve = tuple(tuple(sorted(p.items())) for p in d["curve"])
    return (d["task_hash"], d["split"], d["episode"], curve, tuple(d.get("actions") or ()))


#: Episodes shorter than this are too short to tell a relabelled copy from two agents that coincide.
RELABEL_MIN_STEPS = 64


def relabel_problems(records: Iterable[dict[str, Any]]) -> list[str]:
    """An agent's records that repeat another agent's episode outcomes exactly (the same curve to the
    last digit, and in v2 the same actions), every one of them, where the agent perceived, while
    declaring other privileged information: one of them was relabelled (e.g. a committed
    floor-plan agent's records resubmitted with ``privileged: []``); and v2 records whose agent code
    (``agent_identity.sha256``) was recorded with two privileged sets."""
    records = list(records)
    by_code: dict[str, dict[str, Any]] = {}
    out = []
    for d in records:
        ident = d.get("agent_identity") if d.get("schema_version", 1) >= 2 else None
        code = ident.get("sha256") if isinstance(ident, dict) else None
        if isinstance(code, str) and code:
            seen = by_code.setdefault(code, d)
            if seen["privileged"] != d["privileged"]:
                out.append(
                    f"{d['agent']} {d['task_id']} {d['split']} episode {d['episode']} declares privileged "
                    f"{d['privileged']}, but {seen['agent']}'s records of the same agent code ({code[:20]}...) "
                    f"declare {seen['privileged']}: a relabelled copy"
                )
    # An agent's results (task version, split) that are, episode for episode, another agent's with
    # another privileged set: a relabelled copy. Two honest agents can coincide on an episode (a
    # frontier agent's opening scan is rotate's first steps), hardly on all of them, and not where the
    # agent perceived: episodes without an Annotate or Collect say nothing, nor short ones (the quick
    # and tiny tasks' 24 and 12 steps are the frontier agent's opening scan, which is rotate's).
    owner: dict[tuple[Any, ...], dict[str, Any]] = {}
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for d in records:
        key = outcome_key(d)
        if key is None:
            continue
        owner.setdefault(key, d)
        groups.setdefault((d["agent"], d["task_hash"], d["split"]), []).append(d)
    for (agent, _, _), group in groups.items():
        others = [owner[outcome_key(d)] for d in group]  # type: ignore[index]
        other = others[0]
        perceived = any(p["n_ann"] + p["n_coll"] > 0 for d in group for p in d["curve"])
        if (
            perceived
            and all(d["n_steps"] >= RELABEL_MIN_STEPS for d in group)
            and other["agent"] != agent
            and other["privileged"] != group[0]["privileged"]
            and all(o["agent"] == other["agent"] and o["privileged"] == other["privileged"] for o in others)
        ):
            d = group[0]
            out.append(
                f"{agent} {d['task_id']} {d['split']} episode {d['episode']} (privileged {d['privileged']}) "
                f"has exactly the outcome of {other['agent']}'s record (privileged {other['privileged']}), "
                f"as have all its {len(group)} episodes: a relabelled copy"
            )
    return out
