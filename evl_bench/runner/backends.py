"""Where a run's episodes execute: the ``Backend`` protocol and its two implementations.

A backend runs ``(split, episode)`` pairs of one ``Job`` and hands each finished record (a dict) to
``on_record`` in the calling process, which alone writes the results file; ``on_start(split,
episode)`` runs there just before an episode is handed to a worker (the run journal's start line);
``on_step(episode, step)`` reports progress. ``LocalBackend`` runs them in this process or in a pool of worker processes
(``runner/local.py``), ``RayBackend`` on Ray actors, on this machine or a cluster
(``runner/ray_backend.py``; Ray is imported only when it runs).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from evl_bench.runner.episode import EpisodeWorker, Job, StepCallback
from evl_bench.runner.local import RecordCallback, StartCallback, WorkerPool

BACKENDS = ("local", "ray")


class Backend(Protocol):
    """Runs episodes of one job; every record reaches ``on_record`` exactly once."""

    def run(
        self,
        job: Job,
        episodes: Sequence[tuple[str, int]],
        on_record: RecordCallback,
        on_step: StepCallback | None = None,
        on_start: StartCallback | None = None,
    ) -> None: ...


@dataclass
class LocalBackend:
    """``workers`` processes on this machine (inline for one); ``worker`` hands over an EpisodeWorker
    whose agent is already loaded (used when one worker runs everything); ``pool``: a caller's warm
    WorkerPool to run on (several runs in a row)."""

    workers: int = 1
    worker: EpisodeWorker | None = None
    pool: WorkerPool | None = None

    def run(
        self,
        job: Job,
        episodes: Sequence[tuple[str, int]],
        on_record: RecordCallback,
        on_step: StepCallback | None = None,
        on_start: StartCallback | None = None,
    ) -> None:
        from evl_bench.runner.local import run_local

        run_local(job, episodes, on_record, self.workers, on_step, worker=self.worker, pool=self.pool,
                  on_start=on_start)  # fmt: skip


@dataclass
class RayBackend:
    """``workers`` Ray actors; ``address`` joins a running cluster, else Ray starts here (its files in
    ``temp_dir``)."""

    workers: int = 1
    address: str | None = None
    temp_dir: str | os.PathLike[str] | None = None

    def run(
        self,
        job: Job,
        episodes: Sequence[tuple[str, int]],
        on_record: RecordCallback,
        on_step: StepCallback | None = None,
        on_start: StartCallback | None = None,
    ) -> None:
        from evl_bench.runner.ray_backend import run_ray

        run_ray(job, episodes, on_record, self.workers, on_step, self.address, self.temp_dir, on_start)
