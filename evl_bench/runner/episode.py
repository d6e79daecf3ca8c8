"""One episode: make the environment, reset it, let the agent act until the episode ends, and turn
the environment's final summary into an EpisodeRecord.

The environment lives in this process, the agent in its own (``evl_bench.agents.isolation``). An
agent that raises, hangs or returns an invalid action fails its own episode only: the episode is
recorded with ``status="error"`` and the agent process is restarted for the next one. Errors of
the environment itself are bugs of the benchmark and propagate.
"""

from __future__ import annotations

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
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from evl_bench.agents.isolation import AgentError, AgentFailure, AgentProcess
from evl_bench.agents.plugins import AgentRef
from evl_bench.runner.records import EpisodeRecord

DEFAULT_ENV_MODULE = "evl_bench.env"
_VERSIONED = ("evl-bench", "numpy", "torch", "sapien", "gymnasium", "opencv-python-headless")
# Caps on the instruction set that oneDNN (torch's CPU convolutions) may use; the network's floats
# depend on it (docs/submitting.md), so a record that ran under a cap says so.
_ISA_CAPS = ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA")

#: ``on_step(episode, step)``: called after every environment step (for progress displays).
StepCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class Job:
    """Everything a worker needs to run episodes of one agent on one task (picklable).

    ``env_module`` names a module with ``make(task_id, privileged=...)`` and ``get_task(task_id)``:
    ``evl_bench.env`` unless a test substitutes a fake.
    """

    agent: AgentRef
    agent_name: str
    task_id: str
    task_hash: str
    privileged: frozenset[str]
    env_module: str = DEFAULT_ENV_MODULE
    step_timeout: float = 60.0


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
    job: Job, split: str, episode: int, agent: AgentProcess, on_step: StepCallback | None = None
) -> EpisodeRecord:
    """Run one episode with a started agent process and return its record."""
    started = time.perf_counter()
    env = env_module(job.env_module).make(job.task_id, privileged=job.privileged)
    record = EpisodeRecord(
        task_id=job.task_id,
        task_hash=job.task_hash,
        split=split,
        episode=episode,
        agent=job.agent_name,
        agent_ref=job.agent.spec,
        privileged=sorted(job.privileged),
        versions=package_versions(),
    )
    step, agent_s, info, where = 0, 0.0, {}, "reset"
    try:
        obs, reset_info = env.reset(options={"split": split, "episode": episode})
        t0 = time.perf_counter()
        agent.reset(obs, reset_info, seed=episode_seed(job.task_id, split, episode))
        agent_s += time.perf_counter() - t0
        done = False
        while not done:
            where = f"step {step + 1}"
            t0 = time.perf_counter()
            action = agent.act(obs)
            agent_s += time.perf_counter() - t0
            obs, _, terminated, truncated, info = env.step(action)
            step += 1
            done = terminated or truncated
            if on_step is not None:
                on_step(episode, step)
    except AgentFailure as e:
        record.status = "error"
        record.error = f"{type(e).__name__} ({where}): {e}"
        record.n_steps = step
        record.n_annotations = int(info.get("n_annotations", 0))
        record.n_collects = int(info.get("n_collects", 0))
    else:
        _fill_from_summary(record, info)
    finally:
        env.close()
    record.wall_time_s = time.perf_counter() - started
    record.timing = {**record.timing, "agent_s": agent_s, **_torch_threads()}
    record.created = datetime.now(timezone.utc).isoformat(timespec="seconds")
    return record


def _torch_threads() -> dict[str, float]:
    """The CPU threads torch computed the episode with, when the env uses torch: the online
    refinement's results depend on it (float sums in another order; see docs/submitting.md)."""
    torch = sys.modules.get("torch")  # imported by the env's perception, never by the runner
    return {"torch_threads": float(torch.get_num_threads())} if torch is not None else {}


def _fill_from_summary(record: EpisodeRecord, info: dict[str, Any]) -> None:
    if "episode_summary" not in info:
        raise RuntimeError(
            f"the environment ended episode {record.episode} without an episode_summary in its info"
        )
    s = info["episode_summary"]
    record.house_seed = int(s["house_seed"])
    record.start_index = int(s["start_index"])
    record.metrics = {k: float(v) for k, v in s["metrics"].items()}
    record.n_annotations = int(s["n_annotations"])
    record.n_collects = int(s["n_collects"])
    record.n_steps = int(s["n_steps"])
    record.curve = [dict(p) for p in s["curve"]]
    record.privileged = sorted(s.get("privileged", record.privileged))
    record.timing = {k: float(v) for k, v in s.get("timing", {}).items()}


class EpisodeWorker:
    """Runs many episodes of one Job, loading the agent once (and again only after a failure).

    The same class serves every backend: inline, a process-pool worker, a Ray actor.
    """

    def __init__(self, job: Job, agent: AgentProcess | None = None):
        self.job = job
        self._agent = agent  # an already started agent process may be handed over

    def _ready_agent(self) -> AgentProcess:
        if self._agent is None or not self._agent.alive:
            agent = AgentProcess(self.job.agent, step_timeout=self.job.step_timeout)
            info = agent.start()
            if info.privileged != self.job.privileged:
                agent.close()
                raise AgentError(
                    f"the agent now declares privileged {sorted(info.privileged)}, at the start of the run {sorted(self.job.privileged)}"
                )
            self._agent = agent
        return self._agent

    def run(self, split: str, episode: int, on_step: StepCallback | None = None) -> dict[str, Any]:
        """Run one episode and return its record as a dict."""
        try:
            agent = self._ready_agent()
        except AgentFailure as e:
            return _failed_start(self.job, split, episode, e).to_dict()
        record = run_episode(self.job, split, episode, agent, on_step)
        if record.status == "error":
            self.close()  # a fresh process for the next episode: no state survives a failure
        return record.to_dict()

    def close(self) -> None:
        if self._agent is not None:
            self._agent.close()
            self._agent = None


def _failed_start(job: Job, split: str, episode: int, e: AgentFailure) -> EpisodeRecord:
    return EpisodeRecord(
        task_id=job.task_id, task_hash=job.task_hash, split=split, episode=episode, agent=job.agent_name,
        status="error", error=f"{type(e).__name__} (start): {e}", agent_ref=job.agent.spec,
        privileged=sorted(job.privileged), versions=package_versions(),
        created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
    )  # fmt: skip
