"""Challenge rounds: derivation from the secret, commitment, reveal, tags, and what an agent can reach."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from evl_bench.challenge import rounds as C
from evl_bench.challenge.tags import canonical, check_tag, make_tag
from evl_bench.env.tasks import get_task
from evl_bench.runner.run import RunConfig, RunError, run
from evl_bench.world.splits import SPLITS

TINY = "evl/TinyFixedSteps-v0"
PLUGINS = Path(__file__).resolve().parent / "plugins"
SECRET = bytes(range(32))


@pytest.fixture
def rounds_dir(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "rounds"
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(d))
    return d


def make(
    tmp_path: Path, round_id: str = "t1", houses: int = 2, starts: int = 2, secret: bytes | None = SECRET
):
    return C.new_round(
        round_id, TINY, houses, starts, tmp_path / "secrets" / f"{round_id}.secret", secret=secret
    )


def test_derivation_is_a_deterministic_function_of_the_secret_disjoint_from_every_public_split():
    public = {s for seeds in SPLITS.values() for s in seeds}
    a = [C.derive_house_seed(SECRET, "r", h) for h in range(50)]
    assert a == [C.derive_house_seed(SECRET, "r", h) for h in range(50)]
    assert min(a) >= C.CHALLENGE_SEED_BASE > max(public) and len(set(a)) == 50
    other = bytes(32)
    assert not set(a) & {C.derive_house_seed(other, "r", h) for h in range(50)}
    assert not set(a) & {C.derive_house_seed(SECRET, "r2", h) for h in range(50)}  # per round
    starts = {C.derive_start_index(SECRET, "r", h, s) for h in range(10) for s in range(10)}
    assert len(starts) == 100 and all(0 <= s < 2**31 for s in starts)
    assert C.derive_agent_seed(SECRET, "r", 0) != C.derive_agent_seed(SECRET, "r", 1)
    assert C.commitment("r", SECRET) != C.commitment("r", other) != C.commitment("r2", other)


def test_a_round_file_holds_the_commitment_and_no_secret_until_it_is_revealed(tmp_path, rounds_dir):
    rnd, secret_path = make(tmp_path)
    assert oct(secret_path.stat().st_mode & 0o777) == "0o600"
    data = json.loads((rounds_dir / "t1.json").read_text())
    assert data["secret"] is None and data["revealed"] is None
    assert SECRET.hex() not in (rounds_dir / "t1.json").read_text()
    assert (
        data["commitment"] == C.commitment("t1", SECRET) and data["task_hash"] == get_task(TINY).spec_hash()
    )
    public = C.load_round("t1")
    assert public.secret is None
    with pytest.raises(C.RoundError, match="not revealed"):
        public.episode_address(0)
    loaded = C.load_round("t1", secret_path)
    assert [loaded.episode_address(e) for e in range(4)] == [rnd.episode_address(e) for e in range(4)]
    assert loaded.episode_address(1)[0] == loaded.episode_address(0)[0] != loaded.episode_address(2)[0]
    wrong = tmp_path / "wrong.secret"
    wrong.write_text(bytes(32).hex() + "\n")
    with pytest.raises(C.RoundError, match="does not match round t1's commitment"):
        C.load_round("t1", wrong)
    (tmp_path / "junk.secret").write_text("not hex\n")
    with pytest.raises(C.RoundError, match="does not hold a round secret"):
        C.load_round("t1", tmp_path / "junk.secret")
    with pytest.raises(C.RoundError, match="exists"):
        make(tmp_path)
    revealed = C.reveal_round("t1", secret_path)
    assert revealed.revealed and json.loads((rounds_dir / "t1.json").read_text())["secret"] == SECRET.hex()
    assert C.load_round("t1").episode_address(3) == rnd.episode_address(3)  # anyone can rebuild it now
    with pytest.raises(C.RoundError, match="was revealed"):
        C.reveal_round("t1", secret_path)


def test_a_tampered_revealed_secret_is_caught_by_the_commitment(tmp_path, rounds_dir):
    _, secret_path = make(tmp_path)
    C.reveal_round("t1", secret_path)
    d = json.loads((rounds_dir / "t1.json").read_text())
    (rounds_dir / "t1.json").write_text(json.dumps(d | {"secret": bytes(32).hex()}))
    with pytest.raises(C.RoundError, match="does not match"):
        C.load_round("t1")


def test_round_ids_and_sizes_are_checked(tmp_path, rounds_dir):
    for bad in ("", "Upper", "../x", "a" * 41, "a b"):
        with pytest.raises(C.RoundError, match="round id"):
            C.new_round(bad, TINY, 1, 1, tmp_path / "s")
    with pytest.raises(C.RoundError, match="at least 1"):
        C.new_round("ok", TINY, 0, 1, tmp_path / "s")
    with pytest.raises(C.RoundError, match="unknown task"):
        C.new_round("ok", "evl/Nope-v0", 1, 1, tmp_path / "s")
    assert C.parse_challenge_split("challenge:ok") == "ok" and C.parse_challenge_split("test") is None


def test_a_tag_needs_the_secret_and_covers_every_field():
    record = {"agent": "a", "metrics": {"miou": 0.5}, "actions": [1, 2], "created": "t"}
    tagged = record | {"tag": make_tag(SECRET, record)}
    assert check_tag(SECRET, tagged) and canonical(tagged) == canonical(record)
    assert not check_tag(bytes(32), tagged)
    for change in ({"metrics": {"miou": 0.51}}, {"actions": [1, 3]}, {"created": "u"}, {"extra": 1}):
        assert not check_tag(SECRET, tagged | change)
    assert not check_tag(SECRET, record) and not check_tag(SECRET, record | {"tag": None})


def test_a_challenge_split_needs_its_secret_and_the_round_of_its_task(tmp_path, rounds_dir):
    make(tmp_path)
    base = dict(agent="random", task_id=TINY, results_dir=tmp_path / "r", progress=False, sandbox=False)
    with pytest.raises(RunError, match="not revealed: give its secret with --secret-file"):
        run(RunConfig(split="challenge:t1", **base))
    with pytest.raises(RunError, match="no round 'zz'"):
        run(RunConfig(split="challenge:zz", **base))
    with pytest.raises(RunError, match="--secret-file is for a challenge split"):
        run(RunConfig(split="val", secret_file=str(tmp_path / "secrets" / "t1.secret"), **base))
    with pytest.raises(RunError, match="a round of evl/TinyFixedSteps-v0"):
        run(RunConfig(**(base | {"task_id": "evl/TinyFixedBudget-v0"}), split="challenge:t1",
                      secret_file=str(tmp_path / "secrets" / "t1.secret")))  # fmt: skip


@pytest.mark.render
def test_a_challenge_episode_cannot_be_rebuilt_from_public_seeds(tmp_path, rounds_dir):
    """An agent that rebuilds its episode from a public split (by the reset info's seed or its first
    image) finds no match: the round's first images differ from every public episode's."""
    import evl_bench.env as evl

    rnd, _ = make(tmp_path, houses=2, starts=1)
    env = evl.make(TINY, challenge=rnd)
    firsts, infos = [], []
    for e in range(rnd.num_episodes()):
        obs, info = env.reset(options={"split": rnd.split, "episode": e})
        firsts.append(obs["image"].copy())
        infos.append(info)
    assert "challenge" not in env.spec.kwargs  # the round (and its secret) stays out of the spec
    task = get_task(TINY)
    for split in ("val", "test"):
        for e in range(task.num_episodes(split)):
            obs, _ = env.reset(options={"split": split, "episode": e})
            assert not any(np.array_equal(obs["image"], f) for f in firsts), (split, e)
    for info in infos:  # nothing in the reset info names the hidden house or start
        text = json.dumps(info, default=str)
        for e in range(rnd.num_episodes()):
            for v in rnd.episode_address(e):
                assert str(v) not in text
    env.close()


@pytest.mark.render
def test_the_sandboxed_agent_cannot_reach_the_secret(tmp_path, rounds_dir):
    rnd, secret_path = make(tmp_path, houses=1, starts=1)
    summary = run(RunConfig(agent=str(PLUGINS / "secret_seeker.py"), task_id=TINY, split=rnd.split,
                            secret_file=str(secret_path), results_dir=tmp_path / "r", progress=False))  # fmt: skip
    assert summary.n_ok == 1, summary.errors
    log = (summary.path.parent / "logs" / "challenge-t1-0.log").read_text()
    seen = json.loads(log.strip().splitlines()[-1])
    assert seen["secret_files"] == []  # revealed rounds (round 1 is committed) may be read; this one is not
    assert not [r for r in seen["revealed_rounds"] if r.endswith("/t1.json")]
    assert SECRET.hex() not in log and str(secret_path) not in log
    assert not any(str(v) in log for v in rnd.episode_address(0))
    record = json.loads(summary.path.read_text())
    assert record["round"] == {"id": "t1", "commitment": rnd.commitment}
    assert check_tag(SECRET, record) and record["split"] == "challenge:t1"
    assert (record["house_seed"], record["start_index"]) == rnd.episode_address(0)
    assert int(json.loads(seen["info"]["seed"])) == rnd.agent_seed(0)
    assert os.environ.get("HOME") and "EVL" not in " ".join(seen["env"])


def test_the_workers_schedule_a_rounds_episodes_by_the_rounds_houses(tmp_path, rounds_dir):
    """With several workers the local backend groups episodes by house; a round's house comes from
    the round (the task spec does not know the split)."""
    from evl_bench.agents.plugins import resolve
    from evl_bench.runner.episode import Job
    from evl_bench.runner.local import house_of

    rnd, _ = make(tmp_path, houses=2, starts=2)
    job = Job(agent=resolve("random"), agent_name="random", task_id=TINY, task_hash=rnd.task_hash,
              privileged=frozenset(), challenge=rnd)  # fmt: skip
    houses = [house_of(job, rnd.split, e) for e in range(4)]
    assert houses[0] == houses[1] == rnd.house_seeds()[0] != houses[2] == houses[3] == rnd.house_seeds()[1]
    assert house_of(job, "val", 0) == get_task(TINY).episode_address("val", 0)[0]
    assert job.agent_seed(rnd.split, 1) == rnd.agent_seed(1) != job.agent_seed("val", 1)


def test_a_venv_agent_gets_what_the_hosts_list_adds_and_nothing_else_of_those_folders(tmp_path):
    from evl_bench.agents.sandbox import HOST_BINDS, venv_binds

    checkout = tmp_path / "checkout"
    for pkg in ("pkg_a", "pkg_b"):
        (checkout / pkg).mkdir(parents=True)
        (checkout / pkg / "__init__.py").write_text("")
    (checkout / "results").mkdir()
    (checkout / "notes.txt").write_text("private")
    site = tmp_path / "venv" / "lib" / "python3.11" / "site-packages"
    site.mkdir(parents=True)
    (tmp_path / HOST_BINDS).write_text(json.dumps([str(checkout), str(tmp_path / "missing"), "relative"]))
    binds = venv_binds(str(tmp_path / "venv" / "bin" / "python"))
    assert binds == [tmp_path / "venv", checkout.resolve() / "pkg_a", checkout.resolve() / "pkg_b"]
