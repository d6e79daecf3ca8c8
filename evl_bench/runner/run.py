"""A run: one agent on chosen episodes of one task and split, on a backend, into one results file.

``run(RunConfig(...))`` is what ``evl-bench run`` calls. It resolves the task and the agent (the
agent is loaded once in its own process to learn its name and privileged information), works out
which episodes remain (``resume``), runs them on the chosen backend and appends one record per
finished episode. Before an episode is handed to a worker its start goes into the run journal
(``runner.journal``); an episode that started in an earlier run and has no record (that run ended
during it) is recorded by ``--resume`` as an agent failure scored at its first observation, never
run again, unless the host asks for it with ``rerun`` and a ``reason``. Scripts that call it must
guard their entry point with ``if __name__ == "__main__":`` (workers are started with the spawn
method).
"""

from __future__ import annotations

import dataclasses
import os
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from evl_bench.agents.base import valid_name
from evl_bench.agents.isolation import AgentFailure, AgentProcess
from evl_bench.agents.plugins import PluginError, code_identity, resolve
from evl_bench.agents.sandbox import (
    DEFAULT_EPISODE_BUDGET_S,
    SandboxConfig,
    SandboxUnavailable,
    sandbox_problem,
)
from evl_bench.challenge.rounds import (
    Round,
    RoundError,
    default_secret_file,
    load_round,
    parse_challenge_split,
    round_task,
)
from evl_bench.runner import journal, records
from evl_bench.runner.backends import BACKENDS, Backend, LocalBackend, RayBackend
from evl_bench.runner.episode import DEFAULT_ENV_MODULE, Job, env_module, record_runner_ended
from evl_bench.runner.local import limited_threads
from evl_bench.runner.progress import RunProgress
from evl_bench.runner.selection import parse_episodes

if TYPE_CHECKING:
    from evl_bench.runner.local import WorkerPool


class RunError(ValueError):
    """A run that cannot start as asked; the message says why and what to do."""


@dataclass(frozen=True)
class RunConfig:
    agent: str
    task_id: str
    split: str
    episodes: str | None = None  # "0-3,7"; None: all episodes of the split
    workers: int = 1
    backend: str = "local"
    address: str | None = None  # Ray cluster address
    resume: bool = False
    results_dir: str | os.PathLike = "results"
    step_timeout: float = 60.0
    name: str | None = None  # file the records under this name instead of the agent's own
    progress: bool = True
    ray_temp_dir: str | os.PathLike | None = None
    env_module: str = DEFAULT_ENV_MODULE
    sandbox: bool = True  # False: --no-sandbox (a plain child process; records say "process")
    episode_budget: float | None = DEFAULT_EPISODE_BUDGET_S  # agent seconds per episode
    agent_env: tuple[str, ...] = ()  # more environment variables the agent gets (names)
    agent_paths: tuple[str, ...] = ()  # more paths the agent may read
    secret_file: str | os.PathLike | None = None  # a challenge round's secret (split challenge:<id>)
    identity: dict[str, str] | None = None  # the agent's identity in the records (evaluate: the submission's)
    agent_python: str | None = None  # the agent's interpreter (evaluate: the submission's venv)
    rerun: str | None = None  # "3,5": run these again although their runner ended during them
    reason: str | None = None  # the host's reason for ``rerun`` (in the records and on the leaderboard)


@dataclass
class RunSummary:
    path: Path
    agent: str
    n_ok: int = 0
    n_error: int = 0
    n_skipped: int = 0
    n_agent_error: int = 0  # of n_error: the agent failed (scored as it stood); the rest: the benchmark
    n_ended: int = 0  # of n_agent_error: episodes whose runner had ended during them (from the journal)
    seconds: float = 0.0
    errors: list[str] = field(default_factory=list)

    @property
    def n_run(self) -> int:
        return self.n_ok + self.n_error


def check_results_dir(results_dir: str | os.PathLike) -> None:
    """RunError unless ``results_dir`` is a folder or can become one (checked before any episode runs)."""
    path = Path(results_dir)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise RunError(f"--results {results_dir}: {p} is a file, not a folder; give a folder")
            return


def sandbox_config(config: RunConfig) -> SandboxConfig:
    """The isolation of the run's agent processes; RunError where no sandbox can be made."""
    if config.sandbox:
        problem = sandbox_problem()
        if problem is not None:
            raise RunError(f"cannot sandbox the agent: {problem}; or pass --no-sandbox to run it unsandboxed")
    hidden = [str(Path(config.results_dir).resolve())]
    try:
        ref = resolve(config.agent)
    except ImportError as e:
        raise RunError(str(e)) from None
    if ref.kind == "file" and Path(hidden[0]) in Path(ref.target).parents:
        raise RunError(
            f"the agent {config.agent} lies inside the results folder; move it out (the agent never sees that folder)"
        )
    if config.ray_temp_dir is not None:
        hidden.append(str(Path(config.ray_temp_dir).resolve()))
    if config.secret_file is not None:  # a round's secret: its whole folder stays out of sight
        hidden.append(str(Path(config.secret_file).resolve().parent))
    hidden.append(str(default_secret_file("x").parent.resolve()))  # and the host's other rounds' secrets
    for p in config.agent_paths:
        if not Path(p).exists():
            raise RunError(f"--agent-path {p}: no such file or folder")
    if config.agent_python is not None and not Path(config.agent_python).is_file():
        raise RunError(f"agent interpreter {config.agent_python}: no such file")
    return SandboxConfig(
        mode="bwrap" if config.sandbox else "process", env_pass=tuple(config.agent_env),
        ro_paths=tuple(str(Path(p).resolve()) for p in config.agent_paths), hidden=tuple(hidden),
        results=hidden[0], python=config.agent_python,
    )  # fmt: skip


def _probe_agent(config: RunConfig, sandbox: SandboxConfig) -> AgentProcess:
    """Load the agent once in its own process, to learn its name and privileged information."""
    try:
        ref = resolve(config.agent)
    except ImportError as e:
        raise RunError(str(e)) from None
    agent = AgentProcess(ref, step_timeout=config.step_timeout, sandbox=sandbox)
    try:
        with limited_threads():  # the first worker may keep this process: it computes as theirs do
            agent.start()
    except AgentFailure as e:
        raise RunError(f"cannot load agent {config.agent!r}: {e}") from None
    except SandboxUnavailable as e:
        raise RunError(f"cannot sandbox the agent: {e}; or pass --no-sandbox to run it unsandboxed") from None
    return agent


def challenge_of(config: RunConfig) -> Round | None:
    """The round of a ``challenge:<id>`` split, with its secret (from ``secret_file``, or the round
    file once revealed), checked to be a round of the run's task version; None for a public split."""
    round_id = parse_challenge_split(config.split)
    if round_id is None:
        return None
    try:
        rnd = load_round(round_id, config.secret_file)
        if rnd.task_id != config.task_id:
            raise RunError(f"round {round_id} is a round of {rnd.task_id}; run it with --task {rnd.task_id}")
        round_task(rnd)
    except RoundError as e:
        raise RunError(str(e)) from None
    if rnd.secret is None:
        raise RunError(
            f"round {round_id} is not revealed: give its secret with --secret-file FILE (the host's)"
        )
    return rnd


@dataclass
class Plan:
    """What a run will do: the job, where its records go, which episodes remain, which are done."""

    job: Job
    path: Path
    todo: list[int]
    done: list[int]
    ended: list[int] = field(default_factory=list)  # started, no record: recorded as agent failures


#: The longest ``--reason`` (it is shown in the leaderboard).
MAX_REASON = 200


def check_reason(reason: str | None, rerun: str | None) -> None:
    """RunError unless ``--rerun`` and ``--reason`` come together and the reason is one short line."""
    if rerun is not None and reason is None:
        raise RunError(
            '--rerun needs --reason "why" (the host\'s reason, kept in the records and on the leaderboard)'
        )
    if reason is not None and rerun is None:
        raise RunError("--reason is for --rerun EPISODES; drop it or name the episodes to run again")
    if reason is not None and (not reason.strip() or len(reason) > MAX_REASON or not reason.isprintable()):
        raise RunError(f"--reason: give one line of at most {MAX_REASON} printable characters")


def select(config: RunConfig, n_episodes: int) -> tuple[list[int], list[int]]:
    """The requested episodes and those of them to run again (``--rerun``): without ``--episodes``,
    ``--rerun`` alone asks for its episodes only (with ``--resume``: the whole split)."""
    check_reason(config.reason, config.rerun)
    try:
        reruns = parse_episodes(config.rerun, n_episodes) if config.rerun is not None else []
        if config.episodes is None and reruns and not config.resume:
            return reruns, reruns
        episodes = parse_episodes(config.episodes, n_episodes)
    except ValueError as e:
        raise RunError(str(e)) from None
    outside = [e for e in reruns if e not in episodes]
    if outside:
        raise RunError(
            f"--rerun {outside[0]}: not among the requested episodes (--episodes {config.episodes})"
        )
    return episodes, reruns


def classify(
    path: Path, split: str, episodes: list[int], reruns: list[int], task_hash: str, resume: bool
) -> tuple[list[int], list[int]]:
    """``(done, ended)``: the requested episodes that hold a record, and those whose runner ended
    during them (a journal start, no record) and are not re-run; RunError where the request does
    not fit the results file and its journal."""
    jpath = journal.journal_path(path)
    try:
        finished = records.finished_keys(path, task_hash)
        starts = journal.read(jpath, task_hash)
        recs = list(records.iter_records(path)) if path.exists() else []
    except records.RecordError as err:
        raise RunError(str(err)) from None
    interrupted = {e for s, e in journal.interrupted(starts, recs) if s == split}
    for e in reruns:
        if (split, e) in finished:
            raise RunError(
                f"--rerun {e}: episode {e} already has a record in {path}; a recorded episode is not run "
                "again (move the file and its journal away to start over)"
            )
        if e not in interrupted:
            raise RunError(
                f"--rerun {e}: episode {e} has no start without a record in {jpath}; --rerun is for an "
                "episode whose run ended during it"
            )
    done = [e for e in episodes if (split, e) in finished]
    ended = [e for e in episodes if e in interrupted and e not in reruns]
    if done and not resume:
        raise RunError(
            f"{path} already holds {len(done)} of the requested episodes; pass --resume to run only the "
            "missing ones, or move the file and its journal away to start over"
        )
    if ended and not resume:
        raise RunError(
            f"{jpath}: episode{'s' if len(ended) > 1 else ''} {', '.join(map(str, ended))} started in a run that "
            "ended before their records were written; pass --resume to record them as agent failures scored "
            'as they stood at their first observation, or --rerun EPISODES --reason "why" to run them again'
        )
    return done, ended


def prepare(config: RunConfig) -> Plan:
    """Check the config against the task, the agent and the results file (see RunError)."""
    if config.backend not in BACKENDS:
        raise RunError(f"unknown backend {config.backend!r}; choose one of {', '.join(BACKENDS)}")
    if config.address is not None and config.backend != "ray":
        raise RunError("--address is for the ray backend; add --backend ray")
    if config.workers < 1:
        raise RunError(f"workers must be at least 1, got {config.workers}")
    try:
        task = env_module(config.env_module).get_task(config.task_id)
    except (KeyError, ValueError) as e:
        raise RunError(str(e.args[0]) if e.args else str(e)) from None
    challenge = challenge_of(config)
    if challenge is not None and not config.sandbox and not challenge.revealed:
        raise RunError(
            f"round {challenge.round_id} is not revealed: its agent runs only in the sandbox (unsandboxed it "
            "could read the round's secret and send it anywhere); drop --no-sandbox"
        )
    if challenge is not None:
        n_episodes = challenge.num_episodes()
    elif config.split not in task.splits:
        raise RunError(
            f"task {config.task_id} has no split {config.split!r}; splits: {', '.join(task.splits)}"
            " (or challenge:<round> with --secret-file)"
        )
    else:
        try:
            n_episodes = task.num_episodes(config.split)
        except ValueError as e:  # a split of random starts (train): no numbered episodes
            raise RunError(f"{e}; run a split with numbered episodes, such as --split val") from None
        if config.secret_file is not None:
            raise RunError("--secret-file is for a challenge split (--split challenge:<round>)")
    episodes, reruns = select(config, n_episodes)
    check_results_dir(config.results_dir)
    if config.episode_budget is not None and config.episode_budget <= 0:
        raise RunError(f"--episode-budget must be positive, got {config.episode_budget}")
    sandbox = sandbox_config(config)
    agent = _probe_agent(config, sandbox)
    try:
        assert agent.info is not None
        name = config.name or agent.info.name
        if not valid_name(name):
            raise RunError(f"--name {name!r}: use letters, digits, '.', '_' or '-' (it names a folder)")
        try:
            identity = (
                dict(config.identity) if config.identity is not None else code_identity(agent.ref, name)
            )
        except PluginError as e:
            raise RunError(str(e)) from None
        job = Job(
            agent=agent.ref,
            agent_name=name,
            task_id=config.task_id,
            task_hash=task.spec_hash(),
            privileged=agent.info.privileged,
            protocol=task.protocol,
            env_module=config.env_module,
            step_timeout=config.step_timeout,
            episode_budget=config.episode_budget,
            sandbox=sandbox,
            observation_keys=agent.info.observation_keys,
            identity=identity,
            challenge=challenge,
        )
        path = records.results_path(config.results_dir, config.task_id, name, config.split)
        job = dataclasses.replace(
            job, log_dir=str(path.parent / "logs"), reruns=frozenset((config.split, e) for e in reruns),
            rerun_reason=config.reason if reruns else None,
        )  # fmt: skip
        done, ended = classify(path, config.split, episodes, reruns, job.task_hash, config.resume)
    finally:
        agent.close()  # every episode starts its own sandbox
    return Plan(job, path, [e for e in episodes if e not in done and e not in ended], done, ended)


def run(config: RunConfig, console: Any = None, pool: WorkerPool | None = None) -> RunSummary:
    """Run the episodes that ``config`` asks for (see the module docstring); ``pool``: a warm
    WorkerPool of the local backend to run them on (several runs in a row)."""
    plan = prepare(config)
    job, path = plan.job, plan.path
    summary = RunSummary(path=path, agent=job.agent_name, n_skipped=len(plan.done))
    started = time.perf_counter()
    desc = f"{job.agent_name} on {job.task_id} {config.split}"
    jpath = journal.journal_path(path)
    total = len(plan.todo) + len(plan.ended)
    with RunProgress(total, desc, enabled=config.progress, console=console) as progress:

        def on_record(d: dict[str, Any]) -> None:
            records.append(path, d)
            progress.done(d)
            if d["status"] == "ok":
                summary.n_ok += 1
            else:
                summary.n_error += 1
                summary.n_agent_error += d["status"] == "agent_error"
                lines = d["error"].splitlines()
                short = lines[0] if len(lines) == 1 else f"{lines[0]} ... {lines[-1].strip()}"
                summary.errors.append(f"episode {d['episode']}: {short}")

        def on_start(split: str, episode: int) -> None:  # before the episode's agent sees it
            reason = job.rerun_reason if (split, episode) in job.reruns else None
            line = journal.start_line(job.task_id, job.task_hash, split, episode, job.agent_name,
                                      job.identity, reason)  # fmt: skip
            journal.append(jpath, line)

        with limited_threads():  # no agent runs: the env's first observation, scored at once
            for e in plan.ended:
                on_record(record_runner_ended(job, config.split, e).to_dict())
                summary.n_ended += 1
        items = [(config.split, e) for e in plan.todo]
        backend: Backend
        if config.backend == "ray":
            backend = RayBackend(config.workers, config.address, config.ray_temp_dir)
        else:
            backend = LocalBackend(pool.workers if pool is not None else config.workers, pool=pool)
        try:
            backend.run(job, items, on_record, progress.step, on_start)
        except BrokenProcessPool:
            raise RunError(
                "a worker process died (killed, or out of memory) while running episodes; the "
                f"{summary.n_ok + summary.n_error} that finished in this run are saved in {path}; "
                "rerun with --resume to run the rest (the episodes that were running are recorded as "
                'agent failures at their first observation, unless you --rerun them with --reason "why")'
            ) from None
    summary.seconds = time.perf_counter() - started
    return summary
