"""The host's side of a submission: ``evaluate(archive, round_id, secret_file)`` opens the archive
under its limits, checks it, counts it against the round's submission limit, installs it into a
fresh virtual environment and runs it, sandboxed, on the round's hidden episodes; the runner writes
tagged records under ``<results>/<task>/<name>/challenge-<round>.jsonl``.

The venv lives in a work folder outside the results folder (the sandbox hides that folder from the
agent), by default a temporary one removed afterwards.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evl_bench.challenge.rounds import Round, load_round, round_task
from evl_bench.challenge.submission import (
    DEFAULT_LIMITS,
    InstalledAgent,
    Manifest,
    SubmissionError,
    SubmissionLimits,
    install,
    last_submission,
    ledger_path,
    open_submission,
    record_submission,
)
from evl_bench.runner.journal import journal_path
from evl_bench.runner.journal import read as read_journal
from evl_bench.runner.records import RecordError, read_results_file, results_path
from evl_bench.runner.run import RunConfig, RunSummary, check_reason, run


@dataclass(frozen=True)
class Evaluation:
    manifest: Manifest
    agent: InstalledAgent
    ledger_entry: dict[str, Any]
    summary: RunSummary


def _load_round(round_id: str, secret_file: str | os.PathLike[str]) -> Round:
    """The round with its secret, checked against its commitment and against the task version."""
    rnd = load_round(round_id, secret_file)
    round_task(rnd)
    return rnd


def check_results_file(path: Path, sha256: str, resume: bool) -> None:
    """SubmissionError (before the submission counts) where the agent's results file of the round
    already holds records: of another submission (an official row holds one submission's records),
    or of this one without ``resume``; the episode starts in its journal count as records here (an
    evaluation whose runner ended during its first episode has a start and no record)."""
    jpath = journal_path(path)
    if not path.exists() and not jpath.exists():
        return
    try:
        recs = read_results_file(path) if path.exists() else []
        starts = read_journal(jpath)
    except RecordError as e:
        raise SubmissionError(str(e)) from None
    codes = {str((d.get("agent_identity") or {}).get("sha256")) for d in recs + starts}
    other = sorted(codes - {sha256})
    if other:
        raise SubmissionError(
            f"{path} holds records of another submission ({other[0][:20]}...); an official row holds one "
            "submission's records: move that file away before evaluating this one"
        )
    if recs and not resume:
        raise SubmissionError(
            f"{path} already holds {len(recs)} records of this submission; finish it with --resume"
        )
    if starts and not resume:
        raise SubmissionError(
            f"{jpath} holds {len(starts)} episode starts of this submission; finish it with --resume"
        )


def evaluate(
    archive: str | os.PathLike[str],
    round_id: str,
    secret_file: str | os.PathLike[str],
    results_dir: str | os.PathLike[str] = "results",
    workers: int = 1,
    *,
    limits: SubmissionLimits = DEFAULT_LIMITS,
    work_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    sandbox: bool = True,
    console: Any = None,
    get_round: Callable[[str, str | os.PathLike[str]], Any] = _load_round,
    run_fn: Callable[..., RunSummary] = run,
    resume: bool = False,
    rerun: str | None = None,
    reason: str | None = None,
) -> Evaluation:
    """Open, check, count, install and run one submission on round ``round_id`` (see the module
    docstring). SubmissionError for the archive or the limit, RoundError for a missing round or a
    wrong secret (before the submission counts), RunError for the run. ``get_round`` and ``run_fn``
    stand in for the round loader and ``run`` in tests. ``resume``: finish an interrupted evaluation
    of the same submission (the agent's last ledger entry has its sha256): it does not count again,
    and only the episodes missing from its results file run; an episode whose run ended during it
    is recorded as an agent failure at its first observation unless ``rerun`` (an episode list, with
    the host's ``reason``) runs it again, which implies ``resume``."""
    check_reason(reason, rerun)  # before anything is opened or counted
    resume = resume or rerun is not None
    with tempfile.TemporaryDirectory(prefix="evl-evaluate-") as tmp:
        work = Path(work_dir) if work_dir is not None else Path(tmp)
        manifest = open_submission(archive, work / "submission", limits)
        rnd = get_round(round_id, secret_file)  # a wrong secret fails before the submission counts
        ledger = ledger_path(results_dir, round_id)
        check_results_file(results_path(results_dir, rnd.task_id, manifest.name, f"challenge:{round_id}"),
                           "sha256:" + manifest.code_sha256, resume)  # fmt: skip
        if resume:
            entry = last_submission(ledger, manifest.name)
            if entry is None or entry["sha256"] != "sha256:" + manifest.code_sha256:
                raise SubmissionError(
                    f"--resume: the last evaluation of {manifest.name!r} in round {round_id} was not this "
                    "submission; evaluate it without --resume"
                )
        else:
            entry = record_submission(ledger, round_id, manifest, rnd.submission_limit)
        agent = install(manifest, work)
        config = RunConfig(
            agent=agent.agent_spec, task_id=rnd.task_id, split=f"challenge:{round_id}",
            secret_file=str(secret_file), identity=agent.identity, agent_python=agent.python,
            name=manifest.name, workers=workers, results_dir=results_dir, progress=progress, sandbox=sandbox,
            resume=resume, rerun=rerun, reason=reason,
        )  # fmt: skip
        summary = run_fn(config, console=console) if console is not None else run_fn(config)
        return Evaluation(manifest, agent, entry, summary)
