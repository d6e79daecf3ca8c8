"""One episode: make the environment, reset it, start the agent in a fresh sandbox, let it act until
the episode ends, and turn the environment's final summary into an EpisodeRecord.

The environment lives in this process, the agent in its own sandboxed process
(``evl_bench.agents.isolation``), started for this episode and torn down with everything in it at
its end. An agent that raises, hangs, exceeds a limit or its time budget, breaks the wire protocol
or returns an invalid action ends its episode there: the episode is scored as it stands (the
network trained so far, on the reference views, exactly as at a normal end) and recorded with
``status="agent_error"``; it counts in every mean. A failure of the environment itself (a bug or
crash of the benchmark) is recorded with ``status="error"``: excluded from the means and run again
by ``--resume``. An episode whose runner ended after its agent had seen the first observation (the
run journal, ``runner.journal``) is recorded by ``record_runner_ended``: scored as it stood at that
observation, step 0, with ``status="agent_error"`` and ``status_reason="runner_ended"``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evl_bench.agents.isolation import AgentError, AgentFailure, AgentProcess
from evl_bench.agents.plugins import AgentRef
from evl_bench.agents.sandbox import DEFAULT_EPISODE_BUDGET_S, SandboxConfig
from evl_bench.challenge.rounds import Round
from evl_bench.challenge.tags import make_tag
from evl_bench.env.summary import EpisodeSummary
from evl_bench.runner.records import RUNNER_ENDED, EpisodeRecord

DEFAULT_ENV_MODULE = "evl_bench.env"
_VERSIONED = ("evl-bench", "numpy", "torch", "sapien", "gymnasium", "opencv-python")
# Caps on the instruction set that oneDNN (torch's CPU convolutions) may use; the network's floats
# depend on it (docs/submitting.md), so a record that ran under a cap says so.
_ISA_CAPS = ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA")

#: torch intra-op threads of every episode, in the environment's and the agent's process: the
#: online refinement's floats depend on the count, so it is fixed (docs/task.md, "Determinism").
EPISODE_THREADS = 1

#: ``on_step(episode, step)``: called after every environment step (for progress displays).
StepCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class Job:
    """Everything a worker needs to run episodes of one agent on one task (picklable).

    ``env_module`` names a module with ``make(task_id, privileged=...)`` and ``get_task(task_id)``:
    ``evl_bench.env`` unless a test substitutes a fake. ``observation_keys``: what the agent declared
    it reads (None: all), passed to ``make`` so that the env computes nothing else.
    """

    agent: AgentRef
    agent_name: str
    task_id: str
    task_hash: str
    privileged: frozenset[str]
    protocol: str | None = None
    env_module: str = DEFAULT_ENV_MODULE
    step_timeout: float = 60.0
    episode_budget: float | None = DEFAULT_EPISODE_BUDGET_S
    sandbox: SandboxConfig = SandboxConfig()
    log_dir: str | None = None  # the agents' output: <log_dir>/<split>-<episode>.log
    observation_keys: frozenset[str] | None = None  # what the agent declared it reads; None: all
    #: The agent's identity in every record: name, version, sha256 of its code, source.
    identity: dict[str, str] = dataclasses.field(default_factory=dict)
    #: A challenge round with its secret: episodes of its split come from it, records are tagged.
    challenge: Round | None = dataclasses.field(default=None, repr=False)
    #: Episodes the host runs again (``--rerun``) after their runner ended, and the host's reason,
    #: which their records carry (``rerun_reason``).
    reruns: frozenset[tuple[str, int]] = frozenset()
    rerun_reason: str | None = None

    def agent_seed(self, split: str, episode: int) -> int:
        """The seed the agent gets at reset: secret-derived on the round's split, else public."""
        if self.challenge is not None and split == self.challenge.split:
            return self.challenge.agent_seed(episode)
        return episode_seed(self.task_id, split, episode)

    def isolation(self) -> dict[str, Any]:
        """What a record says about how its agent was isolated and limited."""
        return {**self.sandbox.as_record(), "step_timeout_s": self.step_timeout,
                "episode_budget_s": self.episode_budget}  # fmt: skip

    def agent_process(self, split: str, episode: int) -> AgentProcess:
        """A (not yet started) agent process for one episode."""
        log = os.path.join(self.log_dir, f"{split.replace(':', '-')}-{episode}.log") if self.log_dir else None
        return AgentProcess(self.agent, step_timeout=self.step_timeout, sandbox=self.sandbox,
                            episode_budget=self.episode_budget, log_path=log)  # fmt: skip


def episode_seed(task_id: str, split: str, episode: int) -> int:
    """The agent's seed for one episode: a fixed 32-bit function of the episode address."""
    return int(hashlib.sha256(f"{task_id}|{split}|{episode}".encode()).hexdigest()[:8], 16)


def cpu_fingerprint() -> str:
    """The CPU model and a hash of its feature flags (Linux), else the platform's machine name.

    Float results (the online refinement; llvmpipe's JIT-compiled rendering) may depend on the
    instruction set the host offers, so a record says which CPU it came from."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    fields = dict(
        (k.strip(), v.strip()) for k, _, v in (line.partition(":") for line in info.splitlines()) if v
    )
    flags = hashlib.sha256(fields.get("flags", "").encode()).hexdigest()[:8]
    return f"{fields.get('model name', platform.machine())} (flags {flags})"


def cpu_caches() -> str:
    """The cache sizes the OS reports for CPU 0 (Linux sysfs), e.g. ``L1d 48K, L1i 64K, L2 2048K,
    L3 491520K``; empty where unknown. oneDNN sizes its convolution blocking by them, and a VM's
    reported caches may change where its model name and feature flags do not."""
    suffix = {"Data": "d", "Instruction": "i"}
    out = []
    for d in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        try:
            level, kind, size = ((d / f).read_text().strip() for f in ("level", "type", "size"))
        except OSError:
            continue
        out.append(f"L{level}{suffix.get(kind, '')} {size}")
    return ", ".join(out)


@functools.cache
def _versions() -> tuple[tuple[str, str], ...]:
    out = {"python": platform.python_version(), "cpu": cpu_fingerprint(), "cpu_caches": cpu_caches()}
    out.update({name.lower(): os.environ[name] for name in _ISA_CAPS if os.environ.get(name)})
    for name in _VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return tuple(out.items())


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages that decide an episode's outcome, the CPU and its
    caches, and oneDNN's instruction-set cap (``onednn_max_cpu_isa``) where one is set."""
    return dict(_versions())


def env_module(name: str) -> Any:
    return importlib.import_module(name)


def run_episode(
    job: Job, split: str, episode: int, agent: AgentProcess | None = None, on_step: StepCallback | None = None
) -> EpisodeRecord:
    """Run one episode and return its record. The agent process is started here (unless a started
    one is given) and always torn down at the end."""
    started = time.perf_counter()
    record = _new_record(job, split, episode)
    agent = agent if agent is not None else job.agent_process(split, episode)
    step, where, env, start_s = 0, "start", None, 0.0
    try:
        env = env_module(job.env_module).make(job.task_id, privileged=job.privileged, **_make_keys(job))
        space = getattr(env, "observation_space", None)
        obs, reset_info = env.reset(options={"split": split, "episode": episode})
        summary = None
        try:
            if agent.info is None:
                t0 = time.perf_counter()
                _start(agent, job)
                start_s = time.perf_counter() - t0
            where = "reset"
            agent.reset(obs, reset_info, seed=job.agent_seed(split, episode), space=space)
            done = False
            while not done:
                where = f"step {step + 1}"
                action = agent.act(obs, space)
                obs, _, terminated, truncated, info = env.step(action)
                step += 1
                done = terminated or truncated
                if on_step is not None:
                    on_step(episode, step)
            summary = _summary_of(info, episode)
        except AgentFailure as e:
            record.status = "agent_error"
            record.error = f"{type(e).__name__} ({where}): {e}"
            summary = env.unwrapped.end_episode()  # scored as it stands
        finally:
            agent.close()  # the sandbox and everything in it end with the episode
        _fill_from_summary(record, summary)
    except Exception as e:  # the benchmark failed, not the agent: excluded, re-run by --resume
        agent.close()
        record.status, record.metrics, record.curve = "error", {}, []
        record.error = f"benchmark error ({where}): {type(e).__name__}: {e}"
    finally:
        if env is not None:
            env.close()
    record.timing = {**record.timing, "agent_s": agent.used_s, "agent_start_s": start_s}
    return _finish(record, job, started)


#: The error text of an episode whose runner ended after its agent had seen the first observation.
RUNNER_ENDED_ERROR = (
    "the runner ended during this episode, after the agent had seen its first observation, and no "
    "record was written; it is scored as it stood when the agent first saw it (step 0)"
)


def record_runner_ended(job: Job, split: str, episode: int) -> EpisodeRecord:
    """The record of an episode whose runner ended during it (a journal start without a record): the
    environment is reset to the episode and ended at once, so it is scored as it stood at the first
    observation, ``status="agent_error"``, ``status_reason="runner_ended"``; no agent runs. A failure
    of the environment gives a ``status="error"`` record with the same ``status_reason``: the episode
    stays one whose runner ended, scored (not run) by the next ``--resume``."""
    started = time.perf_counter()
    record = _new_record(job, split, episode)
    record.status_reason = RUNNER_ENDED
    env = None
    try:
        env = env_module(job.env_module).make(job.task_id, privileged=job.privileged, **_make_keys(job))
        env.reset(options={"split": split, "episode": episode})
        record.status, record.error = "agent_error", RUNNER_ENDED_ERROR
        _fill_from_summary(record, env.unwrapped.end_episode())
    except Exception as e:  # still the runner-ended episode: --resume scores it again, never runs it
        record.status, record.metrics, record.curve = "error", {}, []
        record.error = f"benchmark error (scoring at the first observation): {type(e).__name__}: {e}"
    finally:
        if env is not None:
            env.close()
    record.timing = {**record.timing, "agent_s": 0.0, "agent_start_s": 0.0}
    return _finish(record, job, started)


def _new_record(job: Job, split: str, episode: int) -> EpisodeRecord:
    """The record of one episode before it runs: what the runner knows of it."""
    return EpisodeRecord(
        task_id=job.task_id,
        task_hash=job.task_hash,
        protocol=job.protocol,
        split=split,
        episode=episode,
        agent=job.agent_name,
        agent_ref=job.agent.spec,
        privileged=sorted(job.privileged),
        versions=package_versions(),
        isolation=job.isolation(),
        agent_identity=dict(job.identity),
        rerun_reason=job.rerun_reason if (split, episode) in job.reruns else None,
    )


def _make_keys(job: Job) -> dict[str, Any]:
    """The keyword arguments of the env's ``make`` beyond the task and the privileged set."""
    keys: dict[str, Any] = {} if job.observation_keys is None else {"observation_keys": job.observation_keys}
    if job.challenge is not None:
        keys["challenge"] = job.challenge
    return keys


def _finish(record: EpisodeRecord, job: Job, started: float) -> EpisodeRecord:
    """Add the wall time, the thread count and the creation time; tag a challenge record."""
    record.wall_time_s = time.perf_counter() - started
    record.versions.update(_torch_threads())
    record.created = datetime.now(UTC).isoformat(timespec="seconds")
    if job.challenge is not None and record.split == job.challenge.split:
        assert job.challenge.secret is not None
        record.round = {"id": job.challenge.round_id, "commitment": job.challenge.commitment}
        record.tag = make_tag(job.challenge.secret, record.to_dict())
    return record


def _start(agent: AgentProcess, job: Job) -> None:
    info = agent.start()
    if info.privileged != job.privileged:
        raise AgentError(
            f"the agent now declares privileged {sorted(info.privileged)}, at the start of the run {sorted(job.privileged)}"
        )
    if job.observation_keys is not None and info.observation_keys != job.observation_keys:
        raise AgentError(
            f"the agent now declares observation_keys {sorted(info.observation_keys)}, at the start of the run {sorted(job.observation_keys)}"
        )


def _torch_threads() -> dict[str, str]:
    """``{"torch_threads": n}``: the intra-op threads torch computed the episode with (the runner's
    ``EPISODE_THREADS``; read back from torch where this process has imported it). The online
    refinement's floats depend on it, so it belongs with the versions, not the timing."""
    torch = sys.modules.get("torch")  # imported by the env's perception, never by the runner
    return {"torch_threads": str(torch.get_num_threads() if torch is not None else EPISODE_THREADS)}


def _summary_of(info: dict[str, Any], episode: int) -> EpisodeSummary:
    s = info.get("episode_summary")
    if not isinstance(s, EpisodeSummary):
        raise RuntimeError(
            f"the environment ended episode {episode} without an EpisodeSummary in its info "
            f"(info['episode_summary'] is {type(s).__name__})"
        )
    return s


def _fill_from_summary(record: EpisodeRecord, s: EpisodeSummary) -> None:
    if (s.task_id, s.task_hash, s.split, s.episode) != (
        record.task_id,
        record.task_hash,
        record.split,
        record.episode,
    ):
        raise RuntimeError(
            f"the environment summarised episode {s.task_id} {s.task_hash} {s.split} {s.episode}, "
            f"the runner asked for {record.task_id} {record.task_hash} {record.split} {record.episode}"
        )
    record.house_seed = int(s.house_seed)
    record.start_index = int(s.start_index)
    record.protocol = s.protocol
    record.metrics = {k: float(s.metrics[k]) for k in ("miou", "acc", "miou_top10")}
    record.n_annotations = int(s.n_annotations)
    record.n_collects = int(s.n_collects)
    record.n_steps = int(s.n_steps)
    record.curve = [p.copy() for p in s.curve]
    record.privileged = sorted(s.privileged)
    record.timing = {k: float(v) for k, v in s.timing.items()}
    record.start_pose = [float(v) for v in s.start_pose]
    record.actions = [int(a) for a in s.actions]
    record.poses = [[float(v) for v in p] for p in s.poses]
    record.annotated_steps = [int(t) for t in s.annotated_steps]
    record.collected_steps = [int(t) for t in s.collected_steps]


class EpisodeWorker:
    """Runs episodes of one Job, each with its agent in a fresh sandbox.

    The same class serves every backend: inline, a process-pool worker, a Ray actor.
    """

    def __init__(self, job: Job, agent: AgentProcess | None = None):
        self.job = job
        self._agent = agent  # an already started agent process may be handed over for one episode

    def run(self, split: str, episode: int, on_step: StepCallback | None = None) -> dict[str, Any]:
        """Run one episode and return its record as a dict."""
        agent, self._agent = self._agent, None
        return run_episode(self.job, split, episode, agent, on_step).to_dict()

    def close(self) -> None:
        if self._agent is not None:
            self._agent.close()
            self._agent = None
