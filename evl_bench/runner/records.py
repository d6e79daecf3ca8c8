"""Episode records: the one file format that the runner writes and the scorer reads.

One JSON object per line, one line per finished episode, under
``results/<task slug>/<agent>/<split>.jsonl``. Lines are appended atomically (a single ``write`` of
the whole line followed by ``fsync``), so an interrupted run never leaves a half-written line that
is taken for a record; a torn last line is reported and ignored, any other bad line is an error.

Fields (``schema_version`` 2; records of schema 1 still load: they lack the trajectory and the agent
identity, and ``replayable`` says they cannot be replayed):
- ``task_id``, ``task_hash``, ``split``, ``episode``: the episode address and the task spec's hash.
- ``house_seed``, ``start_index``: what the address resolves to.
- ``protocol``: the task spec's protocol (``"fixed_steps"`` or ``"fixed_budget"``); records made
  before it was added lack it, and the scorer looks their task up (``evl_bench.scoring.tables``).
- ``agent``: the name the agent was run under; ``agent_ref``: how it was loaded.
- ``status``: ``"ok"``; ``"agent_error"`` when the agent failed (raised, hung, hit a limit, broke the
  protocol): the episode ended there and was scored as it stood, and it counts like an ok one;
  ``"error"`` when the benchmark itself failed: no scores, excluded, run again by ``--resume``.
  ``error``: the error text of failed episodes.
- ``metrics``: final ``miou``, ``acc`` and ``miou_top10`` on the reference views.
- ``n_annotations``, ``n_collects``, ``n_steps``.
- ``curve``: list of points ``{"step", "n_ann", "n_coll", "miou", "acc"}`` measured after every
  perception action and at the task's step checkpoints.
- ``privileged``: the privileged information the agent used.
- ``wall_time_s``, ``timing`` (seconds per component), ``created``: timing fields, excluded from
  identity comparisons (``identity_view``).
- ``isolation``: how the agent ran: ``mode`` (``"bwrap"``: the sandbox, ``"process"``: a plain child
  process, ``--no-sandbox``), its limits, ``step_timeout_s``, ``episode_budget_s``, ``process_limit``
  (``"cgroup2"``, ``"cgroup-v1"``, ``"rlimit"`` or ``"none"``), ``cpu_limit``, ``seccomp``, the memory
  budget (``memory_budget_bytes``) and what holds it (``memory_limit``: ``"cgroup2"``, ``"cgroup-v1"`` or
  ``"watcher"``), and ``landlock`` (whether the agent ran in a Landlock domain of its own). Records made
  before it existed have none; they ran as plain child processes (``ISOLATION_BEFORE``).
- ``versions``: Python and package versions, ``cpu`` (model and a hash of its feature flags),
  ``cpu_caches``, ``torch_threads`` (always "1" since the runner fixed it; older records may hold
  ``timing.torch_threads`` instead) and, where set, ``onednn_max_cpu_isa`` (what decides the
  network's float results).
- v2: ``start_pose`` ([x, y, yaw]), ``actions`` (the action id of every step), ``poses`` (the pose
  after every step), ``annotated_steps`` / ``collected_steps`` (1-based steps whose Annotate /
  Collect took effect): what ``evl-bench verify`` replays. ``agent_identity``: ``name``, ``version``,
  ``sha256`` of the agent's code (the plugin file, the installed distribution's files, or the
  submission's members) and its ``source``.
- challenge rounds: ``split`` is ``challenge:<round id>`` (the file ``challenge-<round id>.jsonl``),
  ``round`` holds its ``id`` and ``commitment``, and ``tag`` an HMAC-SHA256 under the round's secret
  over the canonical record (``evl_bench.challenge.tags``).
- optional, present only where they apply: ``status_reason`` (``"runner_ended"``: an agent-failure
  record written by ``--resume`` for an episode whose runner ended after the agent had seen its first
  observation and before its record was written; scored as the episode stood at that observation,
  step 0; on a ``status="error"`` record, that scoring failed, and the next ``--resume`` tries it
  again, never running the agent) and ``rerun_reason`` (the host's reason for running such an episode again, ``--rerun``).
  Both are covered by a challenge record's tag like every other field.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from evl_bench.env.summary import CurvePoint
from evl_bench.env.tasks import PROTOCOLS, task_slug

SCHEMA_VERSION = 2
#: The schema versions this evl-bench reads (1: before the trajectory and agent identity).
READABLE_SCHEMAS = (1, 2)
TIMING_FIELDS = ("wall_time_s", "timing", "created")
STATUSES = ("ok", "agent_error", "error")
#: ``status_reason`` of the agent-failure record of an episode whose runner ended during it.
RUNNER_ENDED = "runner_ended"
STATUS_REASONS = (RUNNER_ENDED,)
#: Optional fields, left out of a record where they do not apply.
OPTIONAL = ("isolation", "round", "tag", "status_reason", "rerun_reason")
#: The statuses whose episodes are scored and count in every mean.
SCORED = ("ok", "agent_error")
#: How records without an ``isolation`` field ran (a plain child process, before the sandbox).
ISOLATION_BEFORE = "process"
REQUIRED = (
    "schema_version", "task_id", "task_hash", "split", "episode", "agent", "status", "metrics",
    "n_annotations", "n_collects", "n_steps", "curve", "privileged",
)  # fmt: skip
CURVE_KEYS = ("step", "n_ann", "n_coll", "miou", "acc")
#: Fields every schema-2 record has (besides ``REQUIRED``).
REQUIRED_V2 = ("start_pose", "actions", "poses", "annotated_steps", "collected_steps", "agent_identity")
IDENTITY_KEYS = ("name", "version", "sha256", "source")


class RecordError(ValueError):
    """A results file or record that cannot be trusted (corrupt, wrong schema, wrong task)."""


@dataclass
class EpisodeRecord:
    task_id: str
    task_hash: str
    split: str
    episode: int
    agent: str
    status: str = "ok"
    error: str | None = None
    house_seed: int | None = None
    start_index: int | None = None
    protocol: str | None = None
    agent_ref: str | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    n_annotations: int = 0
    n_collects: int = 0
    n_steps: int = 0
    curve: list[CurvePoint] = field(default_factory=list)
    privileged: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0
    timing: dict[str, float] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    isolation: dict[str, Any] | None = None
    created: str = ""
    schema_version: int = SCHEMA_VERSION
    start_pose: list[float] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    poses: list[list[float]] = field(default_factory=list)
    annotated_steps: list[int] = field(default_factory=list)
    collected_steps: list[int] = field(default_factory=list)
    agent_identity: dict[str, str] = field(default_factory=dict)
    round: dict[str, str] | None = None  # challenge rounds: {"id", "commitment"}
    tag: str | None = None  # challenge rounds: HMAC under the round's secret
    status_reason: str | None = None  # RUNNER_ENDED: recorded by --resume after the runner ended
    rerun_reason: str | None = None  # the host's reason for running the episode again (--rerun)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in OPTIONAL:
            if d[k] is None:
                del d[k]  # absent, as in records made before the field existed / of public splits
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeRecord:
        validate(d)
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in known})

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.task_id, self.split, self.episode)


def validate(d: Any, where: str = "record") -> None:
    """Raise RecordError unless ``d`` is a well-formed schema-1 record."""
    if not isinstance(d, dict):
        raise RecordError(f"{where}: expected a JSON object, got {type(d).__name__}")
    missing = [k for k in REQUIRED if k not in d]
    if missing:
        raise RecordError(f"{where}: missing fields {missing}")
    version = d["schema_version"]
    if isinstance(version, bool) or version not in READABLE_SCHEMAS:
        raise RecordError(
            f"{where}: schema_version {version!r}, this evl-bench reads {' and '.join(map(str, READABLE_SCHEMAS))}"
        )
    if version >= 2:
        _validate_v2(d, where)
    if d.get("protocol") is not None and d["protocol"] not in PROTOCOLS:
        raise RecordError(f"{where}: protocol must be one of {PROTOCOLS}, got {d['protocol']!r}")
    if d["status"] not in STATUSES:
        raise RecordError(f"{where}: status must be one of {', '.join(STATUSES)}, got {d['status']!r}")
    if not isinstance(d["episode"], int) or d["episode"] < 0:
        raise RecordError(f"{where}: episode must be a non-negative integer")
    for k in ("n_annotations", "n_collects", "n_steps"):
        if not isinstance(d[k], int) or isinstance(d[k], bool) or d[k] < 0:
            raise RecordError(f"{where}: {k} must be a non-negative integer, got {d[k]!r}")
    if not isinstance(d["curve"], list):
        raise RecordError(f"{where}: curve must be a list of points, got {type(d['curve']).__name__}")
    if not isinstance(d["privileged"], list) or not all(isinstance(p, str) for p in d["privileged"]):
        raise RecordError(f"{where}: privileged must be a list of names, got {d['privileged']!r}")
    if "isolation" in d and not (
        isinstance(d["isolation"], dict) and isinstance(d["isolation"].get("mode"), str)
    ):
        raise RecordError(f"{where}: isolation must be an object with a mode, got {d['isolation']!r}")
    if "status_reason" in d and not (d["status_reason"] in STATUS_REASONS and d["status"] != "ok"):
        raise RecordError(
            f"{where}: status_reason must be one of {', '.join(STATUS_REASONS)} on a failed record, "
            f"got {d['status_reason']!r}"
        )
    if "rerun_reason" in d and not (isinstance(d["rerun_reason"], str) and d["rerun_reason"].strip()):
        raise RecordError(f"{where}: rerun_reason must be a non-empty string, got {d['rerun_reason']!r}")
    if d["status"] in SCORED:
        for m in ("miou", "acc"):
            v = d["metrics"].get(m) if isinstance(d["metrics"], dict) else None
            if not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise RecordError(f"{where}: metrics.{m} must be a number in [0, 1], got {v!r}")
        for p in d["curve"]:
            if not isinstance(p, dict) or any(k not in p for k in CURVE_KEYS):
                raise RecordError(f"{where}: curve points need keys {CURVE_KEYS}")


def _int_list(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, int) and not isinstance(x, bool) for x in v)


def _pose(v: Any) -> bool:
    return (
        isinstance(v, list) and len(v) == 3
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
    )  # fmt: skip


def _validate_v2(d: dict[str, Any], where: str) -> None:
    missing = [k for k in REQUIRED_V2 if k not in d]
    if missing:
        raise RecordError(f"{where}: a schema-2 record needs fields {missing}")
    for k in ("actions", "annotated_steps", "collected_steps"):
        if not _int_list(d[k]):
            raise RecordError(f"{where}: {k} must be a list of integers")
    if not isinstance(d["poses"], list) or not all(_pose(p) for p in d["poses"]):
        raise RecordError(f"{where}: poses must be a list of [x, y, yaw]")
    if d["start_pose"] != [] and not _pose(d["start_pose"]):
        raise RecordError(f"{where}: start_pose must be [x, y, yaw]")
    ident = d["agent_identity"]
    if not isinstance(ident, dict) or not all(isinstance(ident.get(k), str) for k in IDENTITY_KEYS):
        raise RecordError(f"{where}: agent_identity must be an object with string fields {IDENTITY_KEYS}")
    if "round" in d and not (
        isinstance(d["round"], dict) and all(isinstance(d["round"].get(k), str) for k in ("id", "commitment"))
    ):
        raise RecordError(f"{where}: round must be an object with string id and commitment")
    if "tag" in d and not isinstance(d["tag"], str):
        raise RecordError(f"{where}: tag must be a string")


def replayable(d: dict[str, Any]) -> bool:
    """True for a record that holds its trajectory (schema 2, the episode ran): ``evl-bench verify``
    can replay it. Schema-1 records hold no actions: they are marked "not replayable"."""
    return d.get("schema_version", 1) >= 2 and d.get("status") != "error" and "actions" in d


def isolation_mode(d: dict[str, Any]) -> str:
    """How the record's agent ran (``ISOLATION_BEFORE`` for records older than the field)."""
    iso = d.get("isolation")
    return iso["mode"] if isinstance(iso, dict) else ISOLATION_BEFORE


def identity_view(d: dict[str, Any]) -> dict[str, Any]:
    """The record without its timing fields, its isolation (how the agent ran, not what it did) and
    its tag (which covers the timing): two runs of the same episode must agree on this."""
    return {k: v for k, v in d.items() if k not in TIMING_FIELDS and k not in ("isolation", "tag")}


def results_path(root: str | os.PathLike, task_id: str, agent: str, split: str) -> Path:
    """``<root>/<task slug>/<agent>/<split>.jsonl``; the slug replaces '/' in the id with '__'
    (``evl_bench.env.tasks.task_slug``), and a challenge split ``challenge:<round>`` is the file
    ``challenge-<round>.jsonl``."""
    return Path(root) / task_slug(task_id) / agent / f"{split.replace(':', '-')}.jsonl"


def append(path: str | os.PathLike, record: EpisodeRecord | dict[str, Any]) -> None:
    """Append one record as one line, atomically: one write() call, then fsync.

    A torn last line left by an interrupted append is removed first.
    """
    d = record.to_dict() if isinstance(record, EpisodeRecord) else record
    validate(d)
    line = (json.dumps(d, sort_keys=True, separators=(",", ":")) + "\n").encode()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        # A previous run killed mid-write can leave a torn last line. Cut it off (it was never a
        # record, and left in place it would become a corrupt middle line); a complete record that
        # merely lacks its newline is kept and the new record starts on a fresh line.
        size = os.fstat(fd).st_size
        tail = b""
        if size > 0:
            with open(path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    f.seek(0)
                    tail = f.read().rsplit(b"\n", 1)[-1]
        if tail:
            try:
                json.loads(tail)
                line = b"\n" + line
            except (json.JSONDecodeError, UnicodeDecodeError):
                os.ftruncate(fd, size - len(tail))
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def iter_records(path: str | os.PathLike) -> Iterator[dict[str, Any]]:
    """Yield the records of one results file.

    A torn line (no trailing newline, unparsable) is skipped with a warning: it is what an
    interrupted append leaves. Any other unparsable or invalid line raises RecordError naming the
    file and line.
    """
    path = Path(path)
    for _, d in numbered_records(path.read_bytes(), str(path)):
        yield d


def numbered_records(data: bytes, where: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """``(line number, record)`` for the records in ``data`` (the bytes of a results file named ``where``).

    The parsing rules of ``iter_records``; used directly for files read from a bundle archive.
    """
    import warnings

    lines = data.split(b"\n")
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        torn = i == len(lines) - 1  # no newline after it
        try:
            d = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            if torn:
                warnings.warn(f"{where}:{i + 1}: ignoring a torn last line (interrupted write)", stacklevel=3)
                continue
            msg = e.msg if isinstance(e, json.JSONDecodeError) else "not UTF-8"
            raise RecordError(f"{where}:{i + 1}: corrupt line ({msg}); fix or delete this line") from None
        validate(d, where=f"{where}:{i + 1}")
        yield i + 1, d


FILE_KEYS = ("task_id", "task_hash", "split", "agent")


def read_results_file(path: str | os.PathLike, data: bytes | None = None) -> list[dict[str, Any]]:
    """All records of one results file, checked to belong together.

    Every record must share the first one's ``task_id``, ``task_hash``, ``split`` and ``agent``, and
    no episode may appear twice, except that a later record replaces one with status ``"error"``
    (a benchmark failure that ``--resume`` ran again); otherwise RecordError names the file, the line and the field.
    ``data`` gives the file's bytes when they do not come from disk (a bundle archive).
    """
    where = str(path)
    raw = Path(path).read_bytes() if data is None else data
    out: list[dict[str, Any]] = []
    seen: dict[int, tuple[int, int]] = {}  # episode -> (line, index in out)
    for line, d in numbered_records(raw, where):
        if out:
            for k in FILE_KEYS:
                if d[k] != out[0][k]:
                    raise RecordError(
                        f"{where}:{line}: {k} is {d[k]!r} but the file's first record has {out[0][k]!r}; "
                        "one results file holds one task version, split and agent"
                    )
        if d["episode"] in seen:
            earlier = out[seen[d["episode"]][1]]
            if earlier["status"] != "error":  # only a benchmark error is run again (--resume)
                raise RecordError(
                    f"{where}:{line}: episode {d['episode']} already recorded on line {seen[d['episode']][0]}"
                )
            out[seen[d["episode"]][1]] = d
            seen[d["episode"]] = (line, seen[d["episode"]][1])
            continue
        seen[d["episode"]] = (line, len(out))
        out.append(d)
    return out


#: Top-level folders of a results directory that hold no results files: the submission ledgers
#: (``evl_bench.challenge.submission.ledger_path``) and superseded records kept as data
#: (``archive/<reason>/<task slug>/<agent>/<split>.jsonl``, e.g. records made before the one-thread
#: rule; ``evl-bench leaderboard --results results/archive/<reason>`` reads them on their own).
NOT_RESULTS = ("challenges", "archive")


def find_results_files(root: str | os.PathLike) -> list[Path]:
    """Every ``*.jsonl`` results file under ``root``, sorted by relative path (a stable order); not
    the files under :data:`NOT_RESULTS`."""
    root = Path(root)
    if not root.is_dir():
        raise RecordError(f"{root}: no such results directory")
    found = (
        p for p in root.rglob("*.jsonl") if p.is_file() and p.relative_to(root).parts[0] not in NOT_RESULTS
    )
    return sorted(found, key=lambda p: p.relative_to(root).as_posix())


def load_records(paths: Iterable[str | os.PathLike]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for p in paths:
        out.extend(iter_records(p))
    return out


def finished_keys(path: str | os.PathLike, task_hash: str | None = None) -> set[tuple[str, int]]:
    """(split, episode) pairs already finished in ``path`` (for --resume); an episode whose last
    record is a benchmark error (status ``"error"``) is not finished.

    Raises RecordError if a record was made with a different task spec (``task_hash``): results of
    two task versions must never be mixed in one file.
    """
    path = Path(path)
    if not path.exists():
        return set()
    done = set()
    for d in iter_records(path):
        if task_hash is not None and d["task_hash"] != task_hash:
            raise RecordError(
                f"{path}: holds episodes of task hash {d['task_hash']}, but the task now hashes to {task_hash}; "
                "move the old file away or run under a new task version"
            )
        key = (d["split"], d["episode"])
        if d["status"] == "error":
            done.discard(key)
        else:
            done.add(key)
    return done
