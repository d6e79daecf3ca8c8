"""Which records are official: challenge-round records with valid tags, from sandboxed runs.

A record of split ``challenge:<round_id>`` is official when its round file is revealed (the secret
is in it, checked against the commitment by ``load_round``), its tag checks with that secret
(``challenge.tags.check_tag``), it names the round's task version and commitment and the house and
start the secret derives for its episode, and its agent ran in the bubblewrap sandbox; an agent's
records of a round all come from one submission (one ``agent_identity``). A record of a
round not yet revealed cannot be checked by anyone but the host: it is not shown (one line says how
many). A record whose tag does not check is a forgery (or was edited after tagging): an error.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from evl_bench.runner.records import RecordError, isolation_mode
from evl_bench.scoring.checks import challenge_round_id

OFFICIAL_ISOLATION = "bwrap"


@dataclass(frozen=True)
class Partition:
    """Records split into official ones, self-reported ones (public splits), and one-line notes on the
    challenge records left out."""

    official: list[dict[str, Any]] = field(default_factory=list)
    self_reported: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def round_problem(d: dict[str, Any], rnd: Any) -> str | None:
    """Why a challenge record does not belong to the revealed round ``rnd`` with a valid tag, or None."""
    from evl_bench.challenge.tags import check_tag

    if d["task_id"] != rnd.task_id or d["task_hash"] != rnd.task_hash:
        return f"made with {d['task_id']} {d['task_hash']}, the round is of {rnd.task_id} {rnd.task_hash}"
    if (d.get("round") or {}).get("commitment") != rnd.commitment:
        return "its round commitment is not the round file's"
    if not 0 <= d["episode"] < rnd.num_episodes():
        return f"episode {d['episode']} lies outside the round (episodes 0..{rnd.num_episodes() - 1})"
    if (d.get("house_seed"), d.get("start_index")) != rnd.episode_address(d["episode"]):
        return f"its house and start are not those the round's secret gives episode {d['episode']}"
    if not check_tag(rnd.secret, d):
        return (
            "its tag does not check with the round's secret (forged, or the record was edited after tagging)"
        )
    return None


def mixed_submission(records: Iterable[dict[str, Any]]) -> str | None:
    """Why an agent's records of one round come from more than one submission (two agent identities:
    e.g. the best episodes of two code versions picked into one row), or None."""
    first: dict[str, dict[str, Any]] = {}
    for d in records:
        seen = first.setdefault(d["agent"], d)
        if d.get("agent_identity") != seen.get("agent_identity"):
            return (
                f"{d['agent']}'s records come from two submissions (episode {seen['episode']}: "
                f"{seen.get('agent_identity')}, episode {d['episode']}: {d.get('agent_identity')}); an official "
                "row holds the records of one submission: evaluate one submission on the whole round"
            )
    return None


def shared_rows(records: Iterable[dict[str, Any]]) -> str | None:
    """Why two agents' records of one round would make two rows of one submission (one code hash) or
    of one name (names compared without case), or None: an official table holds one row of each."""
    by_code: dict[str, str] = {}
    by_name: dict[str, str] = {}
    for d in records:
        agent = d["agent"]
        code = str((d.get("agent_identity") or {}).get("sha256"))
        pairs = ((by_code, code, f"one code hash ({code[:20]}...)"), (by_name, agent.casefold(), "one name"))
        for seen, key, what in pairs:
            other = seen.setdefault(key, agent)
            if other != agent:
                return (
                    f"agents {other!r} and {agent!r} have {what}; an official table holds one row per "
                    "submission and name: move one agent's results file of the round away"
                )
    return None


def partition(records: Iterable[dict[str, Any]]) -> Partition:
    """Split ``records`` (see the module docstring); RecordError for a challenge record of an unknown
    round or one that fails its revealed round's checks."""
    out = Partition()
    by_round: dict[str, list[dict[str, Any]]] = {}
    for d in records:
        rid = challenge_round_id(d["split"])
        if rid is None:
            out.self_reported.append(d)
        else:
            by_round.setdefault(rid, []).append(d)
    for rid in sorted(by_round):
        from evl_bench.challenge.rounds import RoundError, load_round

        recs = by_round[rid]
        try:
            rnd = load_round(rid)
        except RoundError as e:
            raise RecordError(f"{len(recs)} records of split challenge:{rid}: {e}") from None
        if rnd.secret is None:
            out.notes.append(f"Round {rid} is not revealed yet: its {len(recs)} records are not shown.")
            continue
        for d in recs:
            why = round_problem(d, rnd)
            if why is not None:
                raise RecordError(f"{d['agent']} challenge:{rid} episode {d['episode']}: check tag: {why}")
        mixed = mixed_submission(recs) or shared_rows(recs)
        if mixed is not None:
            raise RecordError(f"challenge:{rid}: {mixed}")
        sandboxed = [d for d in recs if isolation_mode(d) == OFFICIAL_ISOLATION]
        if len(sandboxed) < len(recs):
            out.notes.append(
                f"Round {rid}: {len(recs) - len(sandboxed)} records ran without the sandbox and are not official."
            )
        out.official.extend(sandboxed)
    return out
