"""Challenge rounds: hidden test episodes that only the host can run until the round is revealed.

A round is a file ``tasks/challenges/<round_id>.json`` (``rounds_dir()``) naming a task version, a
number of houses and of starts per house, and a public commitment to a 256-bit secret that the host
keeps in a file outside the repository (mode 0600). Everything about the round's episodes comes from
the secret through HMAC-SHA256 (``_derive``): the house seeds (all at least ``CHALLENGE_SEED_BASE``,
so never a seed of a public split), the start indices, and the agent's per-episode seeds. Without the
secret the episodes cannot be rebuilt, so an agent cannot look its episode up in a private copy of the
environment. ``reveal`` writes the secret into the round file when the round closes; from then on
anyone can check it against the commitment, rebuild the episodes and replay the records.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import json
import os
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evl_bench.agents.base import id_problem
from evl_bench.env.tasks import TaskSpec, get_task, tasks_dir

#: Every house seed of a round is at least this (public splits use seeds below 10,000).
CHALLENGE_SEED_BASE = 10**12
SPLIT_PREFIX = "challenge:"
ROUND_FORMAT = 1
DEFAULT_SUBMISSION_LIMIT = 3
_SECRET_BYTES = 32


class RoundError(ValueError):
    """A round that cannot be made, found, or run as asked; the message says what to do."""


def rounds_dir() -> Path:
    """``$EVL_ROUNDS_DIR`` if set, else ``challenges/`` of the task specs' folder."""
    env = os.environ.get("EVL_ROUNDS_DIR")
    return Path(env) if env else tasks_dir() / "challenges"


def default_secret_file(round_id: str) -> Path:
    """Where ``challenge new`` keeps a round's secret unless told otherwise: outside the repository."""
    return Path.home() / ".evl-bench" / "secrets" / f"{round_id}.secret"


def check_round_id(round_id: str) -> str:
    problem = id_problem("round", round_id, "round id")
    if problem is not None:
        raise RoundError(problem)
    return round_id


def challenge_split(round_id: str) -> str:
    """The split name of a round's episodes in records and results files."""
    return SPLIT_PREFIX + round_id


def parse_challenge_split(split: str) -> str | None:
    """The round id of a ``challenge:<round_id>`` split; None for any other split."""
    return split[len(SPLIT_PREFIX) :] if split.startswith(SPLIT_PREFIX) else None


def commitment(round_id: str, secret: bytes) -> str:
    """The public commitment to a round's secret: sha256 over a domain tag, the round id and the secret."""
    digest = hashlib.sha256(b"evl-bench commitment\n" + round_id.encode() + b"\n" + secret).hexdigest()
    return "sha256:" + digest


def _derive(secret: bytes, round_id: str, label: str) -> bytes:
    return hmac.new(secret, f"evl-bench round|{round_id}|{label}".encode(), hashlib.sha256).digest()


def derive_house_seed(secret: bytes, round_id: str, house: int) -> int:
    """The seed of the round's house ``house`` (0-based): ``CHALLENGE_SEED_BASE`` plus 48 bits of HMAC."""
    return CHALLENGE_SEED_BASE + int.from_bytes(_derive(secret, round_id, f"house|{house}")[:6], "big")


def derive_start_index(secret: bytes, round_id: str, house: int, start: int) -> int:
    """The start index (31 bits) of start ``start`` in house ``house``: it seeds the start pose and the
    reference views together with the house seed (``evl_bench.env.reference``)."""
    return int.from_bytes(_derive(secret, round_id, f"start|{house}|{start}")[:4], "big") & 0x7FFFFFFF


def derive_agent_seed(secret: bytes, round_id: str, episode: int) -> int:
    """The seed handed to the agent at the reset of episode ``episode`` (32 bits)."""
    return int.from_bytes(_derive(secret, round_id, f"agent|{episode}")[:4], "big")


@dataclass(frozen=True)
class Round:
    """One challenge round; ``secret`` is None unless loaded with the secret file or revealed."""

    round_id: str
    task_id: str
    task_hash: str
    houses: int
    starts: int
    commitment: str
    created: str
    submission_limit: int = DEFAULT_SUBMISSION_LIMIT
    secret: bytes | None = dataclasses.field(default=None, repr=False)
    revealed: str | None = None

    @property
    def split(self) -> str:
        return challenge_split(self.round_id)

    def num_episodes(self) -> int:
        return self.houses * self.starts

    def _secret(self) -> bytes:
        if self.secret is None:
            raise RoundError(
                f"round {self.round_id} is not revealed: its episodes need the secret (--secret-file FILE)"
            )
        return self.secret

    def house_seeds(self) -> list[int]:
        return [derive_house_seed(self._secret(), self.round_id, h) for h in range(self.houses)]

    def episode_address(self, episode: int) -> tuple[int, int]:
        """(house seed, start index) of episode ``episode``: house ``episode // starts``."""
        n = self.num_episodes()
        if not isinstance(episode, int) or not 0 <= episode < n:
            raise IndexError(f"round {self.round_id}: episode {episode} out of range 0..{n - 1}")
        house, start = divmod(episode, self.starts)
        secret = self._secret()
        return derive_house_seed(secret, self.round_id, house), derive_start_index(
            secret, self.round_id, house, start
        )

    def agent_seed(self, episode: int) -> int:
        return derive_agent_seed(self._secret(), self.round_id, episode)

    def public_dict(self) -> dict[str, Any]:
        """The round file's content (the secret only once revealed)."""
        return {
            "format": ROUND_FORMAT,
            "round_id": self.round_id,
            "task_id": self.task_id,
            "task_hash": self.task_hash,
            "houses": self.houses,
            "starts": self.starts,
            "commitment": self.commitment,
            "created": self.created,
            "submission_limit": self.submission_limit,
            "revealed": self.revealed,
            "secret": self.secret.hex() if self.revealed and self.secret is not None else None,
        }


def round_path(round_id: str) -> Path:
    return rounds_dir() / f"{check_round_id(round_id)}.json"


def read_secret(path: str | os.PathLike) -> bytes:
    """The secret in a secret file (64 hex digits); RoundError with the fix otherwise."""
    p = Path(path)
    try:
        text = p.read_text().strip()
    except OSError as e:
        raise RoundError(
            f"cannot read the secret file {p}: {e.strerror}; give the file `challenge new` wrote"
        ) from None
    try:
        secret = bytes.fromhex(text)
    except ValueError:
        secret = b""
    if len(secret) != _SECRET_BYTES:
        raise RoundError(f"{p} does not hold a round secret (64 hex digits)")
    return secret


def _write_secret(path: Path, secret: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secret.hex() + "\n")


def load_round(round_id: str, secret_file: str | os.PathLike | None = None) -> Round:
    """The round ``round_id`` from its round file, with its secret from ``secret_file`` (checked against
    the commitment) or from the file itself once revealed."""
    path = round_path(round_id)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise RoundError(
            f"no round {round_id!r} ({path} does not exist); `evl-bench challenge list` shows the rounds"
        ) from None
    except (OSError, json.JSONDecodeError) as e:
        raise RoundError(f"{path}: not a round file ({e})") from None
    if d.get("format") != ROUND_FORMAT or d.get("round_id") != round_id:
        raise RoundError(f"{path}: not a round file of format {ROUND_FORMAT} for round {round_id}")
    fields = {f.name for f in dataclasses.fields(Round)} - {"secret"}
    rnd = Round(**{k: v for k, v in d.items() if k in fields})
    secret: bytes | None = None
    if secret_file is not None:
        secret = read_secret(secret_file)
    elif d.get("secret"):
        secret = bytes.fromhex(d["secret"])
    if secret is not None:
        if not hmac.compare_digest(commitment(round_id, secret), rnd.commitment):
            where = secret_file if secret_file is not None else path
            raise RoundError(f"the secret in {where} does not match round {round_id}'s commitment")
        rnd = dataclasses.replace(rnd, secret=secret)
    return rnd


def list_rounds() -> list[Round]:
    d = rounds_dir()
    return [load_round(p.stem) for p in sorted(d.glob("*.json"))] if d.is_dir() else []


def round_task(rnd: Round) -> TaskSpec:
    """The round's task, checked to be the version the round was made for."""
    try:
        task = get_task(rnd.task_id)
    except KeyError as e:
        raise RoundError(str(e.args[0])) from None
    if task.spec_hash() != rnd.task_hash:
        raise RoundError(
            f"round {rnd.round_id} was made for {rnd.task_id} {rnd.task_hash}, the task now hashes to "
            f"{task.spec_hash()}; make a new round for the new task version"
        )
    return task


def _houses_usable(task: TaskSpec, rnd: Round) -> bool:
    """Every house of the round generates and every start finds its reference views (as an episode
    would draw them), so that no episode of the round fails for want of a house."""
    from evl_bench.env.reference import episode_views
    from evl_bench.world.house import generate_house
    from evl_bench.world.navigation import NavGrid

    for e in range(0, rnd.num_episodes(), rnd.starts):
        seed, _ = rnd.episode_address(e)
        try:
            nav = NavGrid.from_house(generate_house(seed, size=task.house_size))
            for s in range(rnd.starts):
                _, start_index = rnd.episode_address(e + s)
                episode_views(task.episode_seed, rnd.split, seed, start_index, nav, task.reference_radius_m,
                              task.n_reference)  # fmt: skip
        except (RuntimeError, ValueError):
            return False
    return True


def new_round(
    round_id: str,
    task_id: str,
    houses: int,
    starts: int,
    secret_file: str | os.PathLike | None = None,
    submission_limit: int = DEFAULT_SUBMISSION_LIMIT,
    secret: bytes | None = None,
) -> tuple[Round, Path]:
    """Make a round: draw its secret (``secret`` only for tests), check that its houses are usable
    (else draw again), write the secret file (mode 0600, never overwritten) and the round file.
    Returns the round (with its secret) and the secret file's path."""
    check_round_id(round_id)
    if houses < 1 or starts < 1:
        raise RoundError(f"--houses and --starts must be at least 1, got {houses} and {starts}")
    if submission_limit < 1:
        raise RoundError(f"--submission-limit must be at least 1, got {submission_limit}")
    try:
        task = get_task(task_id)
    except KeyError as e:
        raise RoundError(str(e.args[0])) from None
    path = round_path(round_id)
    if path.exists():
        raise RoundError(f"round {round_id} exists ({path}); choose another round id")
    secret_path = Path(secret_file) if secret_file is not None else default_secret_file(round_id)
    if secret_path.exists():
        raise RoundError(f"{secret_path} exists; give another --secret-file (a secret is never overwritten)")
    created = datetime.now(UTC).isoformat(timespec="seconds")
    for _ in range(8):
        s = secret if secret is not None else secrets.token_bytes(_SECRET_BYTES)
        rnd = Round(round_id, task_id, task.spec_hash(), houses, starts, commitment(round_id, s), created,
                    submission_limit, secret=s)  # fmt: skip
        if _houses_usable(task, rnd):
            break
        if secret is not None:
            raise RoundError("the given secret derives an unusable house; draw another")
    else:
        raise RoundError("eight secrets in a row derived an unusable house; the house generator is broken")
    _write_secret(secret_path, s)
    _write_round(path, rnd)
    return rnd, secret_path


def _write_round(path: Path, rnd: Round) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(rnd.public_dict(), indent=2) + "\n")
    tmp.replace(path)


def reveal_round(round_id: str, secret_file: str | os.PathLike | None = None) -> Round:
    """Close a round: write its secret (checked against the commitment) into the round file."""
    rnd = load_round(round_id, secret_file if secret_file is not None else default_secret_file(round_id))
    if rnd.revealed:
        raise RoundError(f"round {round_id} was revealed on {rnd.revealed}")
    rnd = dataclasses.replace(rnd, revealed=datetime.now(UTC).isoformat(timespec="seconds"))
    _write_round(round_path(round_id), rnd)
    return rnd
