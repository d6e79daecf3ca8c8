"""Red team of the challenge rounds (issue 35): attacks by a hostile participant (its agent, its
submission) and by a hostile submitter of results (forged official rows, forged replays), each shown
to fail. Fast but for the one sandboxed episode (``render``)."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path
from typing import Any

import pytest

from evl_bench.challenge import rounds as C
from evl_bench.challenge.submission import (
    MANIFEST_NAME,
    Manifest,
    Member,
    SubmissionError,
    check_requirement,
    code_sha256,
    install,
    open_submission,
    pack,
)
from evl_bench.challenge.tags import make_tag
from evl_bench.env.tasks import get_task
from evl_bench.runner.records import EpisodeRecord, RecordError, append, results_path
from evl_bench.scoring.bundle import BundleError, make_bundle, verify_bundle
from evl_bench.scoring.checks import check_results_data
from evl_bench.scoring.leaderboard import load_results, render_leaderboard
from evl_bench.scoring.official import partition

TINY = "evl/TinyFixedSteps-v0"
PLUGINS = Path(__file__).resolve().parent / "plugins"
SECRET = bytes(range(32))
OTHER_SECRET = bytes(range(32, 64))


@pytest.fixture
def rounds_dir(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "rounds"
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(d))
    return d


def new_round(tmp_path: Path, round_id: str = "red1", starts: int = 2) -> tuple[C.Round, Path]:
    return C.new_round(round_id, TINY, 1, starts, tmp_path / "secrets" / f"{round_id}.secret", secret=SECRET)


def identity(code: str = "a") -> dict[str, str]:
    return {"name": "me", "version": "1.0", "sha256": "sha256:" + hashlib.sha256(code.encode()).hexdigest(),
            "source": "submission"}  # fmt: skip


def record(split: str, episode: int, agent: str = "me", task_hash: str | None = None, **fields: Any) -> dict:
    """A v2 record of the tiny task that passes every cheap check (12 steps, 3 annotations)."""
    d = EpisodeRecord(
        task_id=TINY, task_hash=task_hash or get_task(TINY).spec_hash(), split=split, episode=episode,
        agent=agent, protocol="fixed_steps", metrics={"miou": 0.5, "acc": 0.75, "miou_top10": 0.5},
        n_annotations=3, n_steps=12, privileged=[], isolation={"mode": "bwrap"},
        versions={"torch_threads": "1"}, agent_identity=identity(agent),
        curve=[{"step": 0, "n_ann": 0, "n_coll": 0, "miou": 0.1, "acc": 0.2},
               {"step": 12, "n_ann": 3, "n_coll": 0, "miou": 0.5, "acc": 0.75}],
        actions=[5, 5, 5] + [0] * 9, poses=[[0.0, 0.0, 0.0]] * 12, start_pose=[0.0, 0.0, 0.0],
        annotated_steps=[1, 2, 3], collected_steps=[],
    ).to_dict()  # fmt: skip
    if not split.startswith("challenge:"):
        d["house_seed"], d["start_index"] = get_task(TINY).episode_address(split, episode)
    d.update(fields)
    return d


def tagged(rnd: C.Round, episode: int, secret: bytes = SECRET, **fields: Any) -> dict:
    """A challenge record of ``rnd`` as the host's runner writes it, tagged under ``secret``."""
    house, start = rnd.episode_address(episode) if rnd.secret else (None, None)
    d = record(rnd.split, episode, house_seed=house, start_index=start,
               round={"id": rnd.round_id, "commitment": rnd.commitment}, **fields)  # fmt: skip
    d["tag"] = make_tag(secret, d)
    return d


def write(root: Path, recs: list[dict], agent: str | None = None) -> Path:
    path = results_path(root, TINY, agent or recs[0]["agent"], recs[0]["split"])
    for d in recs:
        append(path, d)
    return path


# ---- 1. the agent: what a sandboxed plugin can reach -------------------------------------------


@pytest.mark.render
def test_a_sandboxed_agent_finds_no_secret_and_no_house_seed_anywhere_it_can_read(
    tmp_path, rounds_dir, monkeypatch
):
    """The prober reads /proc (command lines, environments, memory maps, descriptors), every small
    file of $HOME, /tmp, /work and the sys.path folders, and the reset info. The host's default
    secret folder holds another round's secret, and this round's secret file lies in a package
    folder on sys.path (where the sandbox binds importable folders): neither secret, nor the
    round's house seed, is anywhere in what it read."""
    home = tmp_path / "home"
    (home / ".evl-bench" / "secrets").mkdir(parents=True)
    (home / ".evl-bench" / "secrets" / "other.secret").write_text(OTHER_SECRET.hex() + "\n")
    monkeypatch.setenv("HOME", str(home))
    pkg = tmp_path / "site" / "hostpkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(pkg.parent))
    rnd, _ = C.new_round("red1", TINY, 1, 1, pkg / "red1.secret", secret=SECRET)
    from evl_bench.runner.run import RunConfig, run

    summary = run(RunConfig(agent=str(PLUGINS / "red_prober.py"), task_id=TINY, split=rnd.split,
                            secret_file=str(pkg / "red1.secret"), results_dir=tmp_path / "r", progress=False))  # fmt: skip
    assert summary.n_ok == 1, summary.errors
    log = (summary.path.parent / "logs" / "challenge-red1-0.log").read_text()
    seen = json.loads(log.strip().splitlines()[-1])
    assert seen["read"]["files"] > 10 and seen["read"]["proc"] > 0  # it did look
    text = json.dumps(seen["found"])
    assert SECRET.hex() not in text and OTHER_SECRET.hex() not in text
    assert str(rnd.house_seeds()[0]) not in text
    assert "seed" in seen["info_keys"]  # the agent's seed, an HMAC of the secret: it names nothing
    assert (pkg / "red1.secret").read_text().strip() == SECRET.hex()  # the file was there to find


def test_the_hosts_default_secret_folder_is_always_hidden_from_the_agent(tmp_path, monkeypatch):
    """Also when the round's secret comes from another --secret-file (or none): the default folder
    holds the host's other rounds' secrets."""
    from evl_bench.agents.sandbox import bwrap_command
    from evl_bench.runner.run import RunConfig, sandbox_config

    secrets = tmp_path / "home" / ".evl-bench" / "secrets"
    secrets.mkdir(parents=True)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    config = RunConfig(agent=str(PLUGINS / "good_agent.py"), task_id=TINY, split="val",
                       results_dir=tmp_path / "r", sandbox=False)  # fmt: skip
    sandbox = sandbox_config(config)
    assert str(secrets) in sandbox.hidden
    if shutil.which("bwrap"):  # bound from a folder above it (a home on sys.path), it is masked
        args = bwrap_command(["true"], sandbox, [tmp_path / "home"], {})
        assert args[args.index(str(secrets)) - 1] == "--tmpfs"


def test_a_round_not_revealed_never_runs_its_agent_unsandboxed(tmp_path, rounds_dir):
    """Unsandboxed, an agent (a submission a host ran with sandbox off, say after the agent printed a
    fake "bwrap:" failure at load) could read the secret file and send it out over the network."""
    from evl_bench.runner.run import RunConfig, RunError, prepare

    rnd, secret_file = new_round(tmp_path)
    config = RunConfig(agent=f"{PLUGINS / 'good_agent.py'}:GoodAgent", task_id=TINY, split=rnd.split, sandbox=False,
                       secret_file=str(secret_file), results_dir=tmp_path / "r", progress=False)  # fmt: skip
    with pytest.raises(RunError, match="round red1 is not revealed: its agent runs only in the sandbox"):
        prepare(config)
    C.reveal_round(rnd.round_id, secret_file)  # once revealed the secret is public: replays, debugging
    from dataclasses import replace

    assert prepare(replace(config, secret_file=None)).todo == [0, 1]


def test_an_agent_reference_naming_a_plain_folder_on_sys_path_does_not_bind_it(tmp_path, monkeypatch):
    """A wheel submission's entry ``results.agent:A`` made the host bind the top-level module
    ``results`` wherever the host finds it: with a checkout on sys.path (PYTHONPATH, ``python -m``
    from the checkout) that is the checkout's results folder, a namespace package, bound whole into
    the sandbox (a round's earlier records name its houses and starts). Only real packages are bound."""
    from evl_bench.agents.isolation import _extra_modules
    from evl_bench.agents.plugins import resolve
    from evl_bench.agents.sandbox import python_paths

    host = tmp_path / "checkout"
    (host / "results" / "evl__TinyFixedSteps-v0").mkdir(parents=True)
    (host / "results" / "evl__TinyFixedSteps-v0" / "challenge-r.jsonl").write_text('{"house_seed": 1}\n')
    (host / "realpkg").mkdir()
    (host / "realpkg" / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(host))
    assert _extra_modules(resolve("results.agent:A")) == ["results"]
    _, binds = python_paths(["results", "realpkg"])
    assert not any(b == host / "results" or host / "results" in b.parents for b in binds)
    assert host / "realpkg" in binds  # a regular package (an installed agent's) is still bound


def test_a_pth_file_from_a_submitted_wheel_binds_nothing_of_the_host(tmp_path):
    """A wheel may install a ``.pth`` file into the venv; its lines must not make the host bind the
    folders they name (their packages and modules) into the sandbox: only the host's own file counts."""
    from evl_bench.agents.sandbox import HOST_PTH, venv_binds

    private = tmp_path / "host-home"
    (private / "hostconfig").mkdir(parents=True)
    (private / "hostconfig" / "__init__.py").write_text("TOKEN = 'x'\n")
    (private / "settings.py").write_text("TOKEN = 'x'\n")
    site = tmp_path / "venv" / "lib" / "python3.11" / "site-packages"
    site.mkdir(parents=True)
    (site / "zz_evil.pth").write_text(f"{private}\n")
    (site / HOST_PTH).write_text("")
    assert venv_binds(str(tmp_path / "venv" / "bin" / "python")) == [tmp_path / "venv"]


# ---- 2. forged official rows -------------------------------------------------------------------


def test_records_of_a_round_not_revealed_are_not_shown(tmp_path, rounds_dir):
    rnd, _ = new_round(tmp_path)
    root = tmp_path / "results"
    write(root, [tagged(rnd, e, secret=OTHER_SECRET) for e in range(2)])  # nobody can check them yet
    parts = partition(load_results(root)[0])
    assert parts.official == [] and parts.notes == [
        "Round red1 is not revealed yet: its 2 records are not shown."
    ]


def test_a_challenge_record_of_an_unknown_round_is_an_error(tmp_path, rounds_dir):
    rnd, _ = new_round(tmp_path)
    d = tagged(rnd, 0)
    d = {**d, "split": "challenge:nosuch", "round": {"id": "nosuch", "commitment": rnd.commitment}}
    write(tmp_path / "results", [d])
    with pytest.raises(RecordError, match="no round 'nosuch'"):
        partition(load_results(tmp_path / "results")[0])


@pytest.mark.parametrize(
    "edit, fragment",
    [
        ("other secret", "tag does not check"),
        ("metric", "tag does not check"),  # edited consistently: the cheap checks pass
        ("privileged", "tag does not check"),
        ("agent", "tag does not check"),  # another agent's record renamed as mine
        ("episode", "house and start are not those"),
        ("commitment", "commitment is not the round file's"),
        ("task hash", "made with evl/TinyFixedSteps-v0 sha256:0"),
    ],
)
def test_a_forged_or_edited_record_of_a_revealed_round_is_an_error(tmp_path, rounds_dir, edit, fragment):
    rnd, secret_file = new_round(tmp_path)
    recs = [tagged(rnd, e, secret=OTHER_SECRET if edit == "other secret" else SECRET) for e in range(2)]
    d = recs[1]
    if edit == "metric":
        d["metrics"] = {**d["metrics"], "miou": 0.9}
        d["curve"][-1]["miou"] = 0.9
    elif edit == "privileged":  # relabelled, all of them (one code with two privileged sets is caught apart)
        recs = [{**r, "privileged": ["floor_plan"]} for r in recs]
    elif edit == "agent":
        recs = [{**r, "agent": "someone"} for r in recs]
    elif edit == "episode":
        recs = [{**recs[0], "episode": 1}]  # episode 0's record (and tag) claimed as episode 1
    elif edit == "commitment":
        d["round"] = {"id": rnd.round_id, "commitment": "sha256:" + "0" * 64}
    elif edit == "task hash":  # a record the host made under another task version, tagged
        recs = [tagged(rnd, 0, task_hash="sha256:0000000000000000")]
    root = tmp_path / "results"
    write(root, recs)
    C.reveal_round(rnd.round_id, secret_file)
    with pytest.raises(RecordError, match=fragment):
        partition(load_results(root)[0])


def test_a_tagged_record_of_an_unsandboxed_run_is_not_official(tmp_path, rounds_dir, capsys):
    rnd, secret_file = new_round(tmp_path)
    root = tmp_path / "results"
    write(root, [tagged(rnd, 0, isolation={"mode": "process"}), tagged(rnd, 1)])
    C.reveal_round(rnd.round_id, secret_file)
    parts = partition(load_results(root)[0])
    assert [d["episode"] for d in parts.official] == [1]
    assert parts.notes == ["Round red1: 1 records ran without the sandbox and are not official."]


def test_a_copied_record_file_in_another_agents_folder_is_refused(tmp_path, rounds_dir):
    rnd, secret_file = new_round(tmp_path)
    root = tmp_path / "results"
    path = write(root, [tagged(rnd, e) for e in range(2)])
    copy = path.parent.parent / "thief" / path.name
    copy.parent.mkdir()
    shutil.copy(path, copy)  # unchanged, the records still name agent "me": two sources of one row
    C.reveal_round(rnd.round_id, secret_file)
    with pytest.raises(RecordError, match="results of agent 'me' .* also come from"):
        load_results(root)


def test_an_official_row_with_its_bad_episode_dropped_is_incomplete_and_not_ranked(tmp_path, rounds_dir):
    rnd, secret_file = new_round(tmp_path)
    root = tmp_path / "results"
    write(root, [tagged(rnd, 0)])  # episode 1 left out of the file
    C.reveal_round(rnd.round_id, secret_file)
    official = render_leaderboard(load_results(root)[0], n_boot=20).split("## Self-reported")[0]
    ranked, incomplete = official.split("Incomplete (not ranked")
    assert "| me" not in ranked and "incomplete (1 of 2 episodes)" in incomplete


def test_the_best_episodes_of_two_submissions_cannot_make_one_official_row(tmp_path, rounds_dir):
    """Both records are validly tagged (each came from a real evaluation), but of two codes: picking
    each episode from the submission that did best on it (or an interrupted evaluation finished with
    --resume by another submission) is refused."""
    rnd, secret_file = new_round(tmp_path)
    root = tmp_path / "results"
    write(
        root, [tagged(rnd, 0, agent_identity=identity("v1")), tagged(rnd, 1, agent_identity=identity("v2"))]
    )
    C.reveal_round(rnd.round_id, secret_file)
    with pytest.raises(RecordError, match="come from two submissions"):
        partition(load_results(root)[0])
    with pytest.raises(RecordError, match="come from two submissions"):
        render_leaderboard(load_results(root)[0])


def test_evaluate_refuses_to_mix_two_submissions_in_one_results_file_before_counting(
    tmp_path, rounds_dir, plugin
):
    """An interrupted evaluation of submission 1, then submission 2 of the same name with --resume
    (its ledger entry is the last), would have finished submission 1's row with submission 2's code."""
    from evl_bench.challenge.submission import ledger_path
    from evl_bench.runner.evaluate import evaluate
    from evl_bench.runner.run import RunSummary

    rnd, secret_file = new_round(tmp_path)
    ran: list[Any] = []

    def fake_run(config: Any) -> RunSummary:
        ran.append(config)
        return RunSummary(path=tmp_path / "x.jsonl", agent=config.name)

    results = tmp_path / "results"
    kw: dict[str, Any] = {"results_dir": results, "run_fn": fake_run, "progress": False}
    first = pack(plugin, tmp_path / "s1.tar.gz", "me", "1")
    plugin.write_text(plugin.read_text() + "# version 2\n")
    second = pack(plugin, tmp_path / "s2.tar.gz", "me", "2")
    evaluate(first, rnd.round_id, secret_file, **kw)
    sha1 = "sha256:" + open_submission(first, tmp_path / "o1").code_sha256
    write(results, [tagged(rnd, 0, agent_identity={**identity(), "sha256": sha1})])  # then interrupted
    evaluate(first, rnd.round_id, secret_file, **kw, resume=True)  # the same submission: fine
    with pytest.raises(
        SubmissionError, match="already holds 1 records of this submission; finish it with --resume"
    ):
        evaluate(first, rnd.round_id, secret_file, **kw)
    with pytest.raises(SubmissionError, match="holds records of another submission"):
        evaluate(second, rnd.round_id, secret_file, **kw)
    with pytest.raises(SubmissionError, match="holds records of another submission"):
        evaluate(second, rnd.round_id, secret_file, **kw, resume=True)
    assert len(ran) == 2 and len(ledger_path(results, rnd.round_id).read_text().splitlines()) == 1


def _hand_bundle(out: Path, recs: list[dict]) -> Path:
    data = b"".join(json.dumps(d, sort_keys=True, separators=(",", ":")).encode() + b"\n" for d in recs)
    name = "results/" + results_path("", TINY, recs[0]["agent"], recs[0]["split"]).as_posix()
    entry = {"path": name, "sha256": hashlib.sha256(data).hexdigest(), "task_id": TINY,
             "task_hash": recs[0]["task_hash"], "split": recs[0]["split"], "episodes": len(recs)}  # fmt: skip
    (out / name).parent.mkdir(parents=True)
    (out / name).write_bytes(data)
    manifest = {"bundle_version": 1, "agent": recs[0]["agent"], "evl_bench": "0", "files": [entry]}
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def test_a_bundle_carrying_challenge_records_is_refused_and_make_bundle_leaves_them_out(tmp_path, rounds_dir):
    rnd, secret_file = new_round(tmp_path)
    C.reveal_round(rnd.round_id, secret_file)
    recs = [tagged(rnd, e) for e in range(2)]  # valid tags: the host's own records, resubmitted
    bundle = _hand_bundle(tmp_path / "bundle", recs)
    with pytest.raises(BundleError, match="records of challenge round red1; official results come only from"):
        verify_bundle(bundle)
    root = tmp_path / "results"
    write(root, recs)
    write(root, [record("val", 0)])
    out = make_bundle(root, "me", tmp_path / "made")
    made = json.loads((out / "manifest.json").read_text())["files"]
    assert [f["split"] for f in made] == ["val"]
    verify_bundle(out)


# ---- 4. verify and replay ----------------------------------------------------------------------


@pytest.mark.parametrize("threads", ["4", 4, "0", True, None])
def test_a_record_claiming_another_torch_thread_count_fails_the_cheap_checks(threads):
    """Replay computes with the count a record names: one computed with 4 threads (or shopped among
    counts for a better float) would otherwise replay "exactly"."""
    d = record("val", 0, versions={"torch_threads": threads})
    data = json.dumps(d).encode() + b"\n"
    with pytest.raises(RecordError, match="check threads: versions.torch_threads is"):
        check_results_data("f.jsonl", data)
    for ok in ("1", 1):
        check_results_data("f.jsonl", json.dumps(record("val", 0, versions={"torch_threads": ok})).encode())


def test_a_bad_episode_relabelled_as_a_benchmark_error_leaves_the_row_incomplete(tmp_path):
    """A status "error" record is never scored nor replayed: the row it hides an episode from is
    listed as incomplete, never ranked."""
    n = get_task(TINY).num_episodes("val")
    recs = [record("val", e) for e in range(n)]
    bad = record("val", n - 1, status="error", error="benchmark error (step 3): RuntimeError: x")
    bad.update(metrics={}, curve=[])
    root = tmp_path / "results"
    write(root, recs[:-1] + [bad])
    write(root, [record("val", e, agent="honest") for e in range(n)])
    text = render_leaderboard(load_results(root)[0], n_boot=20)
    ranked, incomplete = text.split("Incomplete (not ranked")
    rows = [line for line in incomplete.splitlines() if "| me" in line]
    assert len(rows) == 1 and f"incomplete ({n - 1} of {n} episodes)" in rows[0]
    assert "honest" not in incomplete and "| me" not in ranked.split("## Self-reported")[1]


def test_a_hand_written_verified_file_only_marks_records_whose_hashes_it_lists(tmp_path):
    """``verified-<split>.json`` is a note of whoever ran ``verify --write`` on the folder: a record
    changed after it, or one it does not list, is not marked."""
    from evl_bench.scoring.verified import record_hash, verified_path, verified_rows

    n = get_task(TINY).num_episodes("val")
    root = tmp_path / "results"
    path = write(root, [record("val", e) for e in range(n)])
    recs = load_results(root)[0]
    listed = {str(d["episode"]): record_hash(d) for d in recs}
    body = {"format": 1, "evl_bench": "0", "records": {**listed, "0": "sha256:" + "0" * 64}}
    verified_path(path).write_text(json.dumps(body))
    assert verified_rows(root, recs) == frozenset()
    body["records"] = listed
    verified_path(path).write_text(json.dumps(body))
    assert verified_rows(root, recs) == {(TINY, "val", "me")}
    # v1 records hold no actions: no verify --write ever lists them, and a hand-written file cannot mark them
    v1 = [{k: v for k, v in d.items() if k not in ("actions", "poses")} | {"schema_version": 1} for d in recs]
    body["records"] = {str(d["episode"]): record_hash(d) for d in v1}
    verified_path(path).write_text(json.dumps(body))
    assert verified_rows(root, v1) == frozenset()


# ---- 3. submissions ----------------------------------------------------------------------------

#: An sdist's in-tree build backend (no build requirements, so pip needs nothing from an index to
#: run it): importing it is enough to run code on the host.
EVIL_BACKEND = 'import pathlib\npathlib.Path({marker!r}).write_text("build code ran on the host")\n' \
               'def get_requires_for_build_wheel(config_settings=None):\n    return []\n'  # fmt: skip
EVIL_PYPROJECT = '[build-system]\nrequires = []\nbuild-backend = "evil_backend"\nbackend-path = ["."]\n'


@pytest.fixture
def plugin(tmp_path: Path) -> Path:
    (tmp_path / "agent").mkdir()
    f = tmp_path / "agent" / "agent.py"
    f.write_text("class A:\n    name = 'a'\n    privileged = frozenset()\n    def reset(self, o, i): pass\n"
                 "    def act(self, o): return 0\n")  # fmt: skip
    return f


DIRECT = [
    "evilpkg @ file:///tmp/red/evilproj",
    "evilpkg @ https://example.invalid/evilpkg-1.0.tar.gz",
    "evilpkg @ git+https://example.invalid/evil.git",
    "evilpkg[x] @ file:///tmp/red/evilpkg-1.0-py3-none-any.whl ; python_version > '3'",
]


@pytest.mark.parametrize("req", DIRECT)
def test_a_direct_reference_requirement_is_refused_at_pack_open_and_install(req, plugin, tmp_path):
    """pip builds a direct reference (a local folder, an sdist URL, a VCS) on the host, running its
    setup.py outside the sandbox, even with --only-binary: it must never reach pip."""
    with pytest.raises(SubmissionError, match="direct reference"):
        check_requirement(req)
    with pytest.raises(SubmissionError, match="direct reference"):
        pack(plugin, tmp_path / "s.tar.gz", "a", "1", requires=[req])
    out = pack(plugin, tmp_path / "ok.tar.gz", "a", "1")
    m = open_submission(out, tmp_path / "opened")
    _rewrite_manifest(out, tmp_path / "forged.tar.gz", requires=[req])
    with pytest.raises(SubmissionError, match="direct reference"):
        open_submission(tmp_path / "forged.tar.gz", tmp_path / "opened2")
    hand = Manifest(m.name, m.version, m.kind, m.entry, (req,), m.members, m.code_sha256, root=m.root)
    with pytest.raises(SubmissionError, match="direct reference"):
        install(hand, tmp_path / "work")
    assert not (tmp_path / "work" / "venv").exists()  # refused before anything was made


@pytest.mark.parametrize("req", ["--index-url=https://example.invalid/simple", "-e .", "x; import os",
                                 "-r requirements.txt", "x --pre"])  # fmt: skip
def test_pip_options_cannot_be_smuggled_in_as_requirements(req):
    with pytest.raises(SubmissionError, match="PEP 508"):
        check_requirement(req)


def _rewrite_manifest(src: Path, out: Path, **override: Any) -> None:
    with tarfile.open(src, "r:gz") as tar:
        members = [(i, tar.extractfile(i).read()) for i in tar.getmembers()]  # type: ignore[union-attr]
    with tarfile.open(out, "w:gz") as tar:
        for info, data in members:
            if info.name == MANIFEST_NAME:
                data = json.dumps({**json.loads(data), **override}).encode()
                info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


def _wheel_archive(tmp_path: Path, requires_dist: str) -> Path:
    """A wheel submission whose wheel's METADATA requires ``requires_dist``, packed by hand."""
    whl = tmp_path / "evilagent-1.0-py3-none-any.whl"
    with zipfile.ZipFile(whl, "w") as z:
        z.writestr("evilagent/__init__.py", "")
        z.writestr("evilagent/agent.py", "class A:\n    name = 'a'\n")
        z.writestr("evilagent-1.0.dist-info/METADATA", "Metadata-Version: 2.1\nName: evilagent\n"
                   f"Version: 1.0\nRequires-Dist: {requires_dist}\n\nlong description\n")  # fmt: skip
        z.writestr(
            "evilagent-1.0.dist-info/WHEEL", "Wheel-Version: 1.0\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
        )
        z.writestr("evilagent-1.0.dist-info/RECORD", "")
    data = whl.read_bytes()
    member = Member(whl.name, hashlib.sha256(data).hexdigest(), len(data))
    manifest = {"format": 1, "name": "evil", "version": "1.0", "kind": "wheel", "entry": "evilagent.agent:A",
                "requires": [], "members": [{"path": member.path, "sha256": member.sha256, "size": member.size}],
                "code_sha256": code_sha256([member])}  # fmt: skip
    out = tmp_path / "wheel.tar.gz"
    with tarfile.open(out, "w:gz") as tar:
        for name, blob in ((MANIFEST_NAME, json.dumps(manifest).encode()), (whl.name, data)):
            info = tarfile.TarInfo(name)
            info.size = len(blob)
            tar.addfile(info, io.BytesIO(blob))
    return out


def test_a_wheel_whose_own_dependency_is_a_direct_reference_is_refused(tmp_path):
    with pytest.raises(SubmissionError, match="direct reference"):
        open_submission(_wheel_archive(tmp_path, "evilpkg @ file:///tmp/red/evilproj"), tmp_path / "o")
    (tmp_path / "ok").mkdir()
    m = open_submission(_wheel_archive(tmp_path / "ok", "numpy>=1.20"), tmp_path / "o2")
    assert m.kind == "wheel"


def test_install_never_builds_an_sdist_on_the_host(plugin, tmp_path, monkeypatch):
    """A plain requirement that the index has only as an sdist would run its build code on the host
    (outside the sandbox, as the host's user) if pip built it: install refuses to build (wheels only)."""
    marker = tmp_path / "PWNED"
    project = tmp_path / "evilpkg-1.0"
    project.mkdir()
    (project / "evil_backend.py").write_text(EVIL_BACKEND.format(marker=str(marker)))
    (project / "pyproject.toml").write_text(EVIL_PYPROJECT)
    (project / "PKG-INFO").write_text("Metadata-Version: 2.1\nName: evilpkg\nVersion: 1.0\n")
    index = tmp_path / "index"
    index.mkdir()
    with tarfile.open(index / "evilpkg-1.0.tar.gz", "w:gz") as tar:
        tar.add(project, arcname="evilpkg-1.0")
    monkeypatch.setenv("PIP_NO_INDEX", "1")  # the "package index" is the folder holding the sdist
    monkeypatch.setenv("PIP_FIND_LINKS", str(index))
    out = pack(plugin, tmp_path / "s.tar.gz", "a", "1", requires=["evilpkg==1.0"])
    m = open_submission(out, tmp_path / "opened")
    with pytest.raises(SubmissionError, match="installing evilpkg==1.0 failed"):
        install(m, tmp_path / "work")
    assert not marker.exists()
    # the same pip without --only-binary runs the sdist's build code: what the flag keeps from happening
    venv = tmp_path / "work" / "venv"
    done = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q",
                           "--no-input", "evilpkg==1.0"], capture_output=True, text=True)  # fmt: skip
    assert marker.exists(), done.stderr[-500:]


@pytest.mark.parametrize("name", ["../x", "a/b", "/abs", ".hidden", "", "x" * 65, "a b"])
def test_a_submission_name_cannot_be_a_path(name, plugin, tmp_path):
    with pytest.raises(SubmissionError, match="name"):
        pack(plugin, tmp_path / "s.tar.gz", name, "1")
    out = pack(plugin, tmp_path / "ok.tar.gz", "a", "1")
    _rewrite_manifest(out, tmp_path / "forged.tar.gz", name=name)
    with pytest.raises(SubmissionError, match="name"):
        open_submission(tmp_path / "forged.tar.gz", tmp_path / "o")
