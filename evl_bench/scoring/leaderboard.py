"""``results/LEADERBOARD.md``, generated from result files only.

The markdown depends on nothing but the records (and the verified bundles, the round files and the
``verified-*.json`` files of ``evl-bench verify --write``): no time stamps, no paths that differ
between machines, sorted orders everywhere, so that regenerating it from the same files gives the
same bytes. Two kinds of rows, in two parts (docs/leaderboard.md has the threat model):

- *Official*: records of a challenge round (split ``challenge:<id>``) whose tags check with the
  round's revealed secret and whose agents ran in the sandbox.
- *Self-reported*: public-split records, checked by the cheap checks (``scoring.checks``) and marked
  "verified by replay" where ``verify --write`` recorded an exact replay of every current record.

One section per (task, split); within it the agents that use the floor plan (full spatial
knowledge, like the paper's space filler) are ranked apart from the comparable ones, and agents
whose records miss episodes of the split are listed apart, unranked, as incomplete.

The document is built once as a list of blocks (:func:`leaderboard_blocks`: headings, paragraphs,
tables of strings with the agent of each row) and written as markdown here; ``evl-bench report``
writes the same blocks as HTML, so that the two never disagree.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from evl_bench.env.tasks import FIXED_BUDGET, FIXED_STEPS
from evl_bench.runner.records import RecordError, find_results_files, read_results_file
from evl_bench.scoring import checks, stats
from evl_bench.scoring.bundle import MANIFEST, Bundle, check_task_hash, verify_bundle
from evl_bench.scoring.official import partition
from evl_bench.scoring.tables import (
    PROTOCOLS,
    by_agent,
    format_table,
    sections,
    summarize,
    tie_ranks,
)
from evl_bench.scoring.text import markdown, visible
from evl_bench.scoring.verified import verified_rows

MAP_KEYS = frozenset({"floor_plan"})
PROTOCOL_TITLES = {FIXED_STEPS: "fixed episode length (the paper's Table 1)",
                   FIXED_BUDGET: "fixed annotation budget (the paper's Table 2)"}  # fmt: skip
DEFAULT_COMMAND = "evl-bench leaderboard"


def load_results(
    results_dir: str | os.PathLike,
    bundles: Sequence[str | os.PathLike] = (),
    task_hash: Callable[[str], str] | None = None,
) -> tuple[list[dict[str, Any]], list[Bundle]]:
    """All records under ``results_dir`` plus those of the verified ``bundles``.

    Directories that hold a ``manifest.json`` are bundles and are skipped in ``results_dir`` (pass
    them with ``bundles``). Every file passes the cheap checks (``scoring.checks``) first. Raises
    RecordError when a record breaks one (naming the file, line and check), when one (task, split,
    agent) comes from two files, when a record repeats another agent's outcome under another
    privileged set, or, with ``task_hash``, when a file was made with a task version that is no
    longer current.
    """
    root = Path(results_dir)
    records: list[dict[str, Any]] = []
    source: dict[tuple[str, str, str], str] = {}

    def add(recs: list[dict[str, Any]], where: str) -> None:
        for key in sorted({(r["task_id"], r["split"], r["agent"]) for r in recs}):
            if key in source:
                raise RecordError(
                    f"{where}: results of agent {key[2]!r} on {key[0]} {key[1]} also come from {source[key]}"
                )
            source[key] = where
        records.extend(recs)

    for p in find_results_files(root):
        if any((root / d / MANIFEST).is_file() for d in list(p.relative_to(root).parents)[:-1]):
            continue  # inside a bundle directory
        data = p.read_bytes()
        recs = read_results_file(p, data=data)
        checks.check_results_data(str(p), data)
        if recs and task_hash is not None:
            check_task_hash(recs[0]["task_id"], recs[0]["task_hash"], task_hash, str(p))
        add(recs, p.relative_to(root).as_posix())
    verified = []
    for b in bundles:
        bundle = verify_bundle(b, task_hash)
        add(bundle.records, f"bundle {bundle.agent} ({bundle.digest[:12]})")
        verified.append(bundle)
    relabelled = checks.relabel_problems(records)
    if relabelled:
        raise RecordError(
            f"check relabel: {relabelled[0]}"
            + (f" (and {len(relabelled) - 1} more)" if len(relabelled) > 1 else "")
        )
    return records, sorted(verified, key=lambda b: (b.agent, b.digest))


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub markdown table of a frame of strings, each cell plain text (``text.markdown``)."""
    rows = [list(df.columns), ["---"] * len(df.columns), *df.astype(str).values.tolist()]
    return "\n".join("| " + " | ".join(markdown(c) for c in row) + " |" for row in rows) + "\n"


@dataclass(frozen=True)
class Heading:
    """A heading at ``level`` (1: the title); ``section`` is the (task, split) it opens, if any."""

    level: int
    text: str
    section: tuple[str, str] | None = None


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of plain text whose only markup is `code` spans."""

    text: str


@dataclass(frozen=True)
class Comment:
    """A note for whoever opens the file (markdown: an HTML comment)."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table of strings as printed; ``agents``: the agent each row is of (in row order)."""

    frame: pd.DataFrame
    agents: tuple[str, ...]


Block = Heading | Paragraph | Comment | Table


def block_markdown(block: Block) -> str:
    """One block as markdown (ending in a newline; blocks are joined by a blank line)."""
    if isinstance(block, Heading):
        return f"{'#' * block.level} {markdown(block.text)}\n"
    if isinstance(block, Paragraph):  # the host's own text and `code`, with ids checked at intake
        return visible(block.text) + "\n"
    if isinstance(block, Comment):
        return f"<!-- {visible(block.text).replace('-->', '- ->')} -->\n"
    return markdown_table(block.frame)


def blocks_markdown(blocks: Iterable[Block]) -> str:
    """The markdown document of ``blocks``."""
    return "\n".join(block_markdown(b) for b in blocks)


def _split_size_note(n: int | None) -> str:
    """' The split has N episodes ...' where its size is known (agents with fewer are listed apart)."""
    if n is None:
        return ""
    return (
        f" The split has {n} episodes: agents whose records score fewer are listed apart as incomplete and "
        "not ranked; compare them with `evl-bench score --reference --episodes`."
    )


#: A cell the records cannot fill (schema-1 records hold no path and no agent identity).
NOT_RECORDED = "–"


def agent_version(records: Iterable[dict[str, Any]]) -> str:
    """The agent versions and code hashes (schema-2 ``agent_identity``) of one row's records, e.g.
    ``"0.1.0 (34ad4bb2442e)"``, sorted and comma-separated; ``–`` for records of schema 1."""
    cells = set()
    for r in records:
        ident = r.get("agent_identity") if r.get("schema_version", 1) >= 2 else None
        if isinstance(ident, dict) and ident.get("sha256"):
            cells.add(f"{ident['version']} ({ident['sha256'].removeprefix('sha256:')[:12]})")
        else:
            cells.add(NOT_RECORDED)
    return ", ".join(sorted(cells))


def records_date(records: Iterable[dict[str, Any]]) -> str:
    """The ``created`` dates (YYYY-MM-DD, UTC) of one row's records: one date, or the oldest and the
    newest (``2026-12-14 – 2026-12-18``) when they differ; ``–`` when none has one."""
    dates = sorted({r["created"][:10] for r in records if r.get("created")})
    if not dates:
        return NOT_RECORDED
    return dates[0] if len(dates) == 1 else f"{dates[0]} – {dates[-1]}"


def rank_order(ranks: Sequence[int]) -> list[int]:
    """Row positions sorted by rank, rows of one rank kept in their order (mean mIoU, best first, as
    :func:`summarize` sorts them), so that the ranks read in order down a table."""
    return sorted(range(len(ranks)), key=lambda i: ranks[i])


def section_markdown(
    records: list[dict[str, Any]],
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    verified: frozenset[tuple[str, str, str]] = frozenset(),
    level: int = 2,
) -> str:
    """The markdown section of one (task, split), its title at heading ``level``; ``verified`` holds the
    (task, split, agent) whose records a recorded replay verified."""
    return blocks_markdown(section_blocks(records, n_boot, seed, verified, level))


def section_blocks(
    records: list[dict[str, Any]],
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    verified: frozenset[tuple[str, str, str]] = frozenset(),
    level: int = 2,
) -> list[Block]:
    """The blocks of one (task, split)'s section (see :func:`section_markdown`)."""
    r0 = records[0]
    n = checks.episode_count(r0["task_id"], r0["task_hash"], r0["split"])
    agents = by_agent(records)
    complete = {agent: checks.completeness(recs, n) for agent, recs in agents.items()}
    df = summarize(records, n_boot=n_boot, seed=seed, resample="house")
    a = df.attrs
    count_col = PROTOCOLS[a["protocol"]][0]
    auc_col = f"AUC@{a['auc_n']}"
    shown = format_table(df)
    shown["#Collisions"] = [
        NOT_RECORDED if v != v else c for v, c in zip(df["#Collisions"], shown["#Collisions"], strict=True)
    ]
    shown["Episodes (ok / errors)"] = [
        f"{ok} / {err}" + (f" ({ae} agent failure{'s' if ae > 1 else ''})" if ae else "")
        for ok, err, ae in zip(df["ok"], df["errors"], df["agent_errors"], strict=True)
    ]
    shown["Isolation"] = list(df["isolation"])
    shown["Agent version (code)"] = [agent_version(agents[m]) for m in df["Method"]]
    shown["Records date"] = [records_date(agents[m]) for m in df["Method"]]
    shown = shown.rename(columns={"privileged": "Privileged"})
    shown = shown[
        ["Method", "mIoU", "Acc", "mIoU@10", count_col, "#Collect", "#Collisions", auc_col,
         "Episodes (ok / errors)", "Isolation", "Privileged", "Agent version (code)", "Records date"]
    ]  # fmt: skip
    shown["Method"] = [
        m + (" (verified by replay)" if (a["task_id"], a["split"], m) in verified else "")
        for m in df["Method"]
    ]
    reruns = rerun_rows(agents)
    shown["Method"] = [s + rerun_mark(m, reruns) for s, m in zip(shown["Method"], df["Method"], strict=True)]
    uses_map = df["privileged"].map(lambda p: bool(MAP_KEYS & set(p)))
    done = df["Method"].map(lambda m: complete[m].complete)
    out: list[Block] = [
        Heading(level, f"{a['task_id']} · {a['split']}", (a["task_id"], a["split"])),
        Paragraph(
            f"Protocol: {PROTOCOL_TITLES[a['protocol']]}. Task hash `{a['task_hash']}`. "
            f"{a['n_houses']} houses. "
            f"{auc_col}: mean mIoU over the first {a['auc_n']} annotations (area under the "
            "mIoU-vs-annotations curve divided by its width; an episode's curve is held at its last value). "
            "mIoU is over the classes present in the reference views' ground truth; mIoU@10 over the 10 "
            "largest of them (the paper's reward mIoU)." + _split_size_note(n)
        ),
    ]
    groups = (("Comparable agents (no floor plan)", ~uses_map & done),
              ("Agents with the floor plan (full spatial knowledge: an upper bound, not comparable)", uses_map & done))  # fmt: skip
    for title, mask in groups:
        if mask.any():
            members = list(df["Method"][mask])
            ranks = tie_ranks(records, members, n_boot=n_boot, seed=seed, resample="house")
            order = rank_order([ranks[m] for m in members])
            part = shown[mask.to_numpy()].iloc[order].reset_index(drop=True)
            part.insert(0, "Rank", stats.rank_labels([ranks[members[i]] for i in order]))
            out += [Heading(level + 1, title), Table(part, tuple(members[i] for i in order))]
    if not done.all():
        part = shown[(~done).to_numpy()].reset_index(drop=True)
        part.insert(0, "Status", [complete[m].label() for m in df["Method"][~done]])
        out += [Heading(level + 1, "Incomplete (not ranked: episodes of the split are missing)"),
                Table(part, tuple(df["Method"][~done]))]  # fmt: skip
    if reruns:
        out += [
            Heading(level + 1, "Re-run episodes"),
            Paragraph("The run of these episodes ended after their agent had seen the first observation, "
                      "and the host ran them again, giving the reason shown (docs/leaderboard.md)."),
            Table(pd.DataFrame({"Method": [r[0] for r in reruns], "Episode": [str(r[1]) for r in reruns],
                                "Reason": [r[2] for r in reruns]}), tuple(r[0] for r in reruns)),
        ]  # fmt: skip
    return out


def rerun_mark(agent: str, reruns: list[tuple[str, int, str]]) -> str:
    """`` (re-run: N episodes)`` after the name of an agent with re-run records, else empty."""
    n = sum(r[0] == agent for r in reruns)
    return f" (re-run: {n} episode{'s' if n > 1 else ''})" if n else ""


def rerun_rows(agents: dict[str, list[dict[str, Any]]]) -> list[tuple[str, int, str]]:
    """``(agent, episode, reason)`` of every record that the host re-ran (``rerun_reason``), sorted."""
    return sorted(
        (m, r["episode"], r["rerun_reason"])
        for m, recs in agents.items()
        for r in recs
        if isinstance(r.get("rerun_reason"), str)
    )


def render_leaderboard(
    records: Iterable[dict[str, Any]],
    bundles: Sequence[Bundle] = (),
    command: str = DEFAULT_COMMAND,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    verified: frozenset[tuple[str, str, str]] = frozenset(),
) -> str:
    """The whole leaderboard markdown: a pure function of its arguments and of the task and round files.

    ``verified``: the (task, split, agent) rows that a recorded replay verified (``verified_rows``)."""
    return blocks_markdown(leaderboard_blocks(records, bundles, command, n_boot, seed, verified))


def leaderboard_blocks(
    records: Iterable[dict[str, Any]],
    bundles: Sequence[Bundle] = (),
    command: str = DEFAULT_COMMAND,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
    verified: frozenset[tuple[str, str, str]] = frozenset(),
) -> list[Block]:
    """The leaderboard's blocks (see :func:`render_leaderboard`)."""
    parts = partition(records)
    head: list[Block] = [
        Heading(1, "evl-bench leaderboard"),
        Comment(f"Generated by `{command}` from the result files; do not edit by hand."),
        Paragraph(f"Generated by `{command}` from the result files only (see docs/leaderboard.md for how to "
        "read it). Each metric is the mean over the episodes that finished, with its 95 % "
        "bootstrap interval in brackets, which resamples houses, not episodes: a cluster bootstrap over the "
        "section's houses (each draws as many houses as there are, with replacement, each with all its "
        f"episodes; {n_boot} resamples, seed {seed}), since an episode's house decides much of its score; "
        "`[-]`: a row from fewer than two houses has no such interval. "
        "Rank: 1 + the number of agents of the same table whose paired, house-level bootstrap interval of "
        "the mIoU difference to this one lies entirely above 0; a rank shared by several agents is a "
        "statistical tie, printed `2=`. Rows are sorted by rank, then by mean mIoU: a row with a lower mean "
        "can stand above another when some agent is significantly better than the other but not than it. "
        "#Annotate, #Collect: Annotate and Collect actions. #Collisions: "
        "movement actions that left the body in place, counted from the path that records of schema 2 hold; "
        f"records of schema 1 hold no path (nor an agent version): {NOT_RECORDED}. An episode whose "
        "agent failed ended there, was scored as it stood and counts in every mean (the agent failures in "
        "brackets); episodes that ended in a benchmark error are counted as errors and excluded from every "
        "mean. Isolation: how the agent ran (sandbox: bubblewrap with limits; no sandbox: a plain child "
        "process, as every run before the sandbox; a row whose records ran both ways counts each). "
        "Privileged: the information beyond the agent's own observations that it used (pose, depth, "
        "floor plan); agents using the floor plan are ranked apart, as the paper separates the space filler."),
        Heading(2, "Official results (challenge rounds)"),
        Paragraph("Host-run on a round's hidden houses, in the sandbox, every record tagged with the round's secret "
                  "and checked against it after the round's reveal (docs/leaderboard.md, threat model)."),
    ]  # fmt: skip
    official = sections(parts.official)
    if not official:
        head.append(
            Paragraph("No official results yet: no revealed challenge round has sandboxed, tagged records.")
        )
    head += [Paragraph(note) for note in parts.notes]
    for recs in official.values():
        head += section_blocks(recs, n_boot, seed, level=3)
    head += [
        Heading(2, "Self-reported results (public splits)"),
        Paragraph("Run by whoever submitted them, on public episodes: the records passed the consistency checks "
                  "(docs/leaderboard.md), which catch inconsistent records, not consistent fabrications. A method "
                  "marked (verified by replay) had every record replayed exactly by `evl-bench verify --write`."),
    ]  # fmt: skip
    by_section = sections(parts.self_reported)
    if not by_section:
        head.append(Paragraph("No results yet."))
    for recs in by_section.values():
        head += section_blocks(recs, n_boot, seed, verified, level=3)
    if bundles:
        head += [Heading(2, "Verified submitted bundles"),
                 Table(pd.DataFrame({
                     "Agent": [b.agent for b in bundles],
                     "Manifest sha256": [f"`{b.digest[:16]}`" for b in bundles],
                     "Results files": [str(len(b.manifest["files"])) for b in bundles],
                     "Episodes": [str(len(b.records)) for b in bundles],
                 }), tuple(b.agent for b in bundles))]  # fmt: skip
    return head


def write_leaderboard(
    results_dir: str | os.PathLike,
    out: str | os.PathLike | None = None,
    bundles: Sequence[str | os.PathLike] = (),
    task_hash: Callable[[str], str] | None = None,
    check: bool = False,
    command: str = DEFAULT_COMMAND,
    n_boot: int = stats.N_BOOT,
    seed: int = stats.SEED,
) -> tuple[Path, bool]:
    """Write (or, with ``check``, compare against) ``out`` (default ``<results_dir>/LEADERBOARD.md``).

    Returns (path, up_to_date): with ``check`` nothing is written and ``up_to_date`` says whether
    the file on disk equals what the result files give; without it the file is written and
    ``up_to_date`` says whether it was unchanged.
    """
    records, bundled = load_results(results_dir, bundles, task_hash)
    text = render_leaderboard(records, bundled, command, n_boot, seed, verified_rows(results_dir, records))
    path = Path(out) if out is not None else Path(results_dir) / "LEADERBOARD.md"
    return path, sync_file(path, text, check)


def sync_file(path: Path, text: str, check: bool) -> bool:
    """Whether ``path`` already holds ``text`` (bytes compared); unless ``check``, write it if not."""
    data = text.encode()
    same = path.is_file() and path.read_bytes() == data
    if not check and not same:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return same
