"""The local backend: episodes run in this process (one worker) or in a pool of worker processes.

Every worker holds one EpisodeWorker (so it loads the agent once) and its own environment; each
agent lives in a process of its own below its worker. Records come back to the calling process,
which alone writes the results file.

Every episode computes with ``EPISODE_THREADS`` (one) torch intra-op thread, whatever the number of
workers, the core count or ``OMP_NUM_THREADS``: the online refinement's floats depend on the
thread count, so the runner parallelises across episodes only (docs/task.md, "Determinism").
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from queue import Empty
from typing import Any

from evl_bench.agents.isolation import exit_with_parent
from evl_bench.runner.episode import EPISODE_THREADS, EpisodeWorker, Job, StepCallback, env_module

RecordCallback = Callable[[dict[str, Any]], None]
#: ``on_start(split, episode)``: called in the calling process just before an episode is handed to a
#: worker, so before its agent sees it (the run journal's start line is written here).
StartCallback = Callable[[str, int], None]
_STEP_REPORT_S = 0.1  # a pool worker reports its current step at most this often

_worker: EpisodeWorker | None = None
_queue: Any = None
_last_report = 0.0

House = Any  # what identifies an episode's house (its seed), compared for equality only


class WorkerPool:
    """Worker processes that outlive a run: each keeps its renderer (whose first frame costs seconds:
    SAPIEN builds a lookup table on the CPU), its imports and the house it loaded last, so several
    runs in a row (``evl-bench quick``: five agents) pay them once per worker. A context manager; ``run_local(..., pool=...)`` uses it."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        ctx = multiprocessing.get_context("spawn")
        self.workers = workers
        self.queue = ctx.Queue()
        self.executor = ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=_init_worker, initargs=(self.queue,)
        )

    def close(self) -> None:
        self.executor.shutdown()  # each worker's agent process ends with its worker

    def terminate(self) -> None:
        _terminate(self.executor)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, kind: object, *exc: object) -> None:
        if kind is None:
            self.close()
        else:
            self.terminate()


def run_local(
    job: Job,
    episodes: Sequence[tuple[str, int]],
    on_record: RecordCallback,
    workers: int = 1,
    on_step: StepCallback | None = None,
    worker: EpisodeWorker | None = None,
    pool: WorkerPool | None = None,
    on_start: StartCallback | None = None,
) -> None:
    """Run ``episodes`` ((split, episode) pairs), calling ``on_record`` with each finished record, in
    the order of ``episodes`` whatever the order they finish in (a record that waits for an earlier
    one is still handed over if the run fails or is interrupted), and ``on_start`` in this process
    just before each episode is handed to a worker.

    ``worker`` lets a caller hand over an EpisodeWorker whose agent is already loaded (used when
    ``workers == 1``); ``pool`` runs the episodes on a caller's warm WorkerPool (``workers`` is then
    its size). In a pool, a worker that finishes an episode gets the next start of the same house
    where one is left (``next_episode``), so it does not load the house again.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if pool is None and (workers == 1 or len(episodes) <= 1):
        worker = worker or EpisodeWorker(job)
        try:
            with limited_threads():  # as a pool worker computes
                for split, episode in episodes:
                    if on_start is not None:
                        on_start(split, episode)
                    on_record(worker.run(split, episode, on_step))
        finally:
            worker.close()
        return
    if worker is not None:
        worker.close()
    own = pool is None
    pool = pool or WorkerPool(min(workers, len(episodes)))
    houses = {item: house_of(job, *item) for item in episodes}
    ordered = InOrder(list(episodes), on_record)
    try:
        todo = list(episodes)
        running: dict[Any, tuple[str, int]] = {}

        def submit(item: tuple[str, int]) -> None:
            todo.remove(item)
            if on_start is not None:
                on_start(*item)
            running[pool.executor.submit(_run_in_worker, job, *item)] = item

        while todo and len(running) < pool.workers:
            submit(next_episode(todo, None, [houses[i] for i in running.values()], houses))
        while running:
            finished, _ = wait(list(running), timeout=_STEP_REPORT_S, return_when=FIRST_COMPLETED)
            _drain(pool.queue, on_step)
            for future in finished:
                item = running.pop(future)
                ordered.add(item, future.result())
                if todo:
                    submit(next_episode(todo, houses[item], [houses[i] for i in running.values()], houses))
    except BaseException:
        pool.terminate()
        ordered.flush()
        raise
    if own:
        pool.close()


def next_episode(
    todo: Sequence[tuple[str, int]],
    freed: House | None,
    busy: Sequence[House],
    houses: dict[tuple[str, int], House],
) -> tuple[str, int]:
    """The episode to give the worker that just finished one of house ``freed`` (None: a worker
    that holds no house yet), while the other workers run episodes of the houses ``busy``: the
    first of ``todo`` in that house (no house load), else the first in a house no worker is on,
    else the first."""
    if not todo:
        raise ValueError("no episode left to choose from")
    same = [i for i in todo if freed is not None and houses[i] == freed]
    fresh = [i for i in todo if houses[i] not in busy]
    return (same or fresh or list(todo))[0]


def house_of(job: Job, split: str, episode: int) -> House:
    """The house of an episode (its seed, from the task's episode address), or the episode itself
    for an environment whose tasks do not say. A challenge round's episodes: the round's own house."""
    if job.challenge is not None and split == job.challenge.split:
        return job.challenge.episode_address(episode)[0]
    task = env_module(job.env_module).get_task(job.task_id)
    address = getattr(task, "episode_address", None)
    return address(split, episode)[0] if address is not None else (split, episode)


class InOrder:
    """Hands records to ``on_record`` in the order of ``items``, holding back those that finish early."""

    def __init__(self, items: list[tuple[str, int]], on_record: RecordCallback) -> None:
        self.items, self.on_record = items, on_record
        self.done: dict[tuple[str, int], dict[str, Any]] = {}

    def add(self, item: tuple[str, int], record: dict[str, Any]) -> None:
        self.done[item] = record
        while self.items and self.items[0] in self.done:
            self.on_record(self.done.pop(self.items.pop(0)))

    def flush(self) -> None:
        """Hand over every finished record still held back (a run that ends early)."""
        for item in list(self.items):
            if item in self.done:
                self.on_record(self.done.pop(item))


@contextlib.contextmanager
def limited_threads(threads: int = EPISODE_THREADS) -> Iterator[None]:
    """Compute in this process with ``threads`` torch threads, as a pool worker does, so that an
    episode's numbers do not depend on whether it ran alone (a resumed chunk with one episode left)
    or in a pool; agent processes started inside inherit the setting (``OMP_NUM_THREADS``). The
    previous setting is put back afterwards."""
    torch = sys.modules.get("torch")  # imported by the env; the runner never imports it
    env_before = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = str(threads)  # for a torch imported later, and agent processes
    before = torch.get_num_threads() if torch is not None else None
    if torch is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        if env_before is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = env_before
        if torch is not None:
            torch.set_num_threads(before)


def _init_worker(queue: Any) -> None:
    global _queue
    os.environ["OMP_NUM_THREADS"] = str(EPISODE_THREADS)  # read by torch at import; agents inherit it
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool
    exit_with_parent()
    _queue = queue


def _report_step(episode: int, step: int) -> None:
    global _last_report
    now = time.monotonic()
    if now - _last_report >= _STEP_REPORT_S:
        _last_report = now
        _queue.put((episode, step))


def _run_in_worker(job: Job, split: str, episode: int) -> dict[str, Any]:
    """One episode in a pool worker, which keeps one EpisodeWorker (one agent process) per job."""
    global _worker
    if _worker is None or _worker.job != job:
        _close_worker()
        _worker = EpisodeWorker(job)
    with limited_threads():
        return _worker.run(split, episode, _report_step)


def _close_worker() -> None:
    global _worker
    if _worker is not None:
        _worker.close()
        _worker = None


def _drain(queue: Any, on_step: StepCallback | None) -> None:
    while True:
        try:
            episode, step = queue.get_nowait()
        except Empty:
            return
        if on_step is not None:
            on_step(episode, step)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the pool now, running episodes included (their agents exit with their worker)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # no public API before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.kill()
    for p in processes:
        p.join()
