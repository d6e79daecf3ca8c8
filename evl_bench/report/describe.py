"""What the report says about an agent, from its records alone: how it was loaded (without the host's
paths), what it is, and the command that runs its episodes again. Pure functions of the records.

A record's ``agent_ref`` is what the runner loaded: an installed agent's name (``bounce``), a
``module:Class``, or a file. A file is recorded as the absolute path it was loaded from (for a
challenge submission, a folder of the host's that no longer exists), so it is shown as the file's
name within its submission or package (``bounce.py:BounceAgent``), with the code hash that
identifies it (``agent_identity.sha256``).
"""

from __future__ import annotations

import shlex
from collections.abc import Iterable
from pathlib import PurePosixPath
from typing import Any

NOT_RECORDED = "–"


def is_file_ref(ref: str) -> bool:
    """Whether an agent reference names a Python file (``path/to/agent.py`` or ``...py:Class``)."""
    return ".py:" in ref or ref.endswith(".py")


def shown_reference(ref: str | None) -> str:
    """``ref`` as the report shows it: a file as its name (and ``:Class``), never the folder it was
    loaded from; an installed agent's name or a ``module:Class`` as recorded; ``–`` when none."""
    if not ref:
        return NOT_RECORDED
    if not is_file_ref(ref):
        return ref
    path, sep, attr = ref.rpartition(".py:") if ".py:" in ref else (ref.removesuffix(".py"), "", "")
    return PurePosixPath(path.replace("\\", "/") + ".py").name + (f":{attr}" if sep else "")


def _identity(d: dict[str, Any]) -> dict[str, Any]:
    ident = d.get("agent_identity") if d.get("schema_version", 1) >= 2 else None
    return ident if isinstance(ident, dict) else {}


def agent_kind(ref: str | None, source: str | None = None) -> str:
    """One phrase saying what kind of agent a reference loads (``source``: ``agent_identity.source``)."""
    if not ref:
        return "an agent whose records do not say how it was loaded"
    shown = shown_reference(ref)
    if is_file_ref(ref):
        file, _, attr = shown.partition(":")
        what = f"the agent file {file}" + (f" (class {attr})" if attr else "")
        return what + (", from a challenge submission" if source == "submission" else "")
    if ":" in ref:
        module, _, attr = ref.partition(":")
        return f"the class {attr} of the module {module}"
    return f"the installed agent {ref} (an evl_bench.agents entry point; `evl-bench agents` lists them)"


def describe_agent(agent: str, records: Iterable[dict[str, Any]]) -> str:
    """A sentence saying what ``agent`` is, from its records' references and identities."""
    recs = list(records)
    kinds = sorted({agent_kind(d.get("agent_ref"), _identity(d).get("source")) for d in recs})
    text = f"{agent} is " + "; in other records ".join(kinds) + "."
    refs = {str(d["agent_ref"]) for d in recs if d.get("agent_ref")}
    if refs and all(not is_file_ref(r) and ":" not in r for r in refs) and agent not in refs:
        text += (
            f" It names itself {agent} from its configuration (the RL agent: from the exported policy "
            "it loads, docs/rl-agent.md)." if any(r.startswith("rl-agent") for r in refs)
            else f" It names itself {agent} (or its records were filed under that name with `--name`)."
        )  # fmt: skip
    return text


def episode_ranges(episodes: Iterable[int]) -> str:
    """Episode numbers in ``--episodes`` syntax: ``0-71``, ``0-3,7``."""
    eps = sorted(set(episodes))
    parts = []
    i = 0
    while i < len(eps):
        j = i
        while j + 1 < len(eps) and eps[j + 1] == eps[j] + 1:
            j += 1
        parts.append(str(eps[i]) if i == j else f"{eps[i]}-{eps[j]}")
        i = j + 1
    return ",".join(parts)


def reproduce_command(task_id: str, split: str, records: Iterable[dict[str, Any]]) -> tuple[str, str]:
    """The command that runs one agent's episodes of a task split again, and a note on what it needs
    (empty when nothing): from the records' agent reference and identity."""
    recs = list(records)
    refs = sorted({str(d["agent_ref"]) for d in recs if d.get("agent_ref")})
    eps = episode_ranges(int(d["episode"]) for d in recs)
    ref = refs[0] if refs else "AGENT"
    command = shlex.join(["evl-bench", "run", "--agent", shown_reference(ref), "--task", task_id,
                          "--split", split, "--episodes", eps])  # fmt: skip
    notes = []
    if not refs:
        notes.append("the records do not say how the agent was loaded: give it as AGENT")
    elif len(refs) > 1:
        notes.append(
            "its records were loaded by several references: " + ", ".join(map(shown_reference, refs))
        )
    if refs and is_file_ref(ref):
        codes = sorted({str(_identity(d).get("sha256", ""))[7:19] for d in recs} - {""})
        notes.append(
            f"run it in the folder that holds {shown_reference(ref).partition(':')[0]}"
            + (f" (its code: sha256 {', '.join(codes)}...)" if codes else "")
        )
    if any(str(r).startswith("rl-agent") for r in refs):
        notes.append("with EVL_RL_CHECKPOINT naming the exported policy it ran (docs/rl-agent.md)")
    return command, "; ".join(notes)
