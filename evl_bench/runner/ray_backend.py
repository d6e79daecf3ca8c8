"""The Ray backend: one actor per worker loads the agent once and runs many episodes.

``ray.init()`` starts Ray on this machine (``num_cpus=workers``) or, with ``address``, joins an
existing cluster (every node needs evl-bench and the agent installed; an agent given as a file path
must exist at that path on every node). Ray is imported only here, so it stays optional.

Ray puts the driver's working folder on every worker's ``sys.path`` (its ``py_driver_sys_path``); an
actor takes it off again before it loads anything (``without_folder``), so that an agent's
``PYTHONPATH`` and mounts (``agents.sandbox.python_paths``) never hold the folder the operator ran
``evl-bench`` from.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

from evl_bench.runner.episode import EpisodeWorker, Job, StepCallback
from evl_bench.runner.local import (
    InOrder,
    RecordCallback,
    StartCallback,
    house_of,
    limited_threads,
    next_episode,
)

_POLL_S = 0.5  # how often running episodes are asked for their step


def without_folder(path: Sequence[str], folder: str) -> list[str]:
    """``path`` (a ``sys.path``) without ``folder`` and without ``''`` (the working folder)."""
    real = os.path.realpath(folder)
    return [p for p in path if p and os.path.realpath(p) != real]


class _RayWorker:
    """An EpisodeWorker behind a threaded actor, so that ``progress()`` answers mid-episode;
    ``driver_folder`` (the driver's working folder) leaves the actor's ``sys.path`` first."""

    def __init__(self, job: Job, driver_folder: str):
        sys.path[:] = without_folder(sys.path, driver_folder)
        self.worker = EpisodeWorker(job)
        self.now: tuple[int, int] | None = None

    def run(self, split: str, episode: int) -> dict[str, Any]:
        try:
            with limited_threads():  # one torch thread per episode, here and in the agent process
                return self.worker.run(split, episode, self._step)
        finally:
            self.now = None

    def _step(self, episode: int, step: int) -> None:
        self.now = (episode, step)

    def progress(self) -> tuple[int, int] | None:
        return self.now

    def close(self) -> None:
        self.worker.close()


def init_ray(workers: int, address: str | None = None, temp_dir: str | os.PathLike | None = None) -> bool:
    """Start or join Ray unless it is already initialised; True if this call initialised it."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray backend needs Ray: pip install 'evl-bench[ray]'") from None
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": True}
    if address is None:
        kwargs["num_cpus"] = workers
        if temp_dir is not None:
            kwargs["_temp_dir"] = os.path.abspath(temp_dir)
    ray.init(**kwargs)
    return True


def run_ray(
    job: Job,
    episodes: Sequence[tuple[str, int]],
    on_record: RecordCallback,
    workers: int = 1,
    on_step: StepCallback | None = None,
    address: str | None = None,
    temp_dir: str | os.PathLike | None = None,
    on_start: StartCallback | None = None,
) -> None:
    """Run ``episodes`` on ``workers`` Ray actors, calling ``on_record`` with each finished record in
    the order of ``episodes`` (and ``on_start`` here just before an episode goes to an actor); an actor that finishes an episode gets the next start of its house
    where one is left (``local.next_episode``)."""
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    started = init_ray(workers, address, temp_dir)
    import ray

    # ray's stubs omit the actor options (max_concurrency) of the decorator form, which Ray accepts
    actor_class = ray.remote(num_cpus=1, max_concurrency=2)(_RayWorker)  # type: ignore[call-overload]
    actors = [actor_class.remote(job, os.getcwd()) for _ in range(min(workers, len(episodes)))]
    todo = list(episodes)
    houses = {item: house_of(job, *item) for item in episodes}
    ordered = InOrder(list(episodes), on_record)
    running: dict[Any, tuple[Any, tuple[str, int]]] = {}  # result ref -> (actor, episode)

    def submit(actor: Any, freed: Any) -> None:
        item = next_episode(todo, freed, [houses[i] for _, i in running.values()], houses)
        todo.remove(item)
        if on_start is not None:
            on_start(*item)
        running[actor.run.remote(*item)] = (actor, item)

    try:
        for actor in actors:
            if todo:
                submit(actor, None)
        while running:
            ready, _ = ray.wait(list(running), num_returns=1, timeout=_POLL_S)
            if on_step is not None:
                for now in ray.get([a.progress.remote() for a, _ in running.values()]):
                    if now is not None:
                        on_step(*now)
            for ref in ready:
                actor, item = running.pop(ref)
                ordered.add(item, ray.get(ref))
                if todo:
                    submit(actor, houses[item])
        ray.get([a.close.remote() for a in actors])
    except BaseException:
        ordered.flush()
        raise
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()
