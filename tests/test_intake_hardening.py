"""Intake under attack: names and ids, self-reported bundles, strings an agent writes, and the mounts
and variables of a submission's sandbox. Each test is a hostile plugin, wheel, archive or record of
its own that got through before, and must not now."""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import pytest

from evl_bench.agents.base import AgentSpecError, valid_name
from evl_bench.agents.plugins import load_agent
from evl_bench.agents.sandbox import HOST_PTH, SandboxConfig, agent_env, agent_file_binds, venv_binds
from evl_bench.challenge import rounds as C
from evl_bench.challenge.submission import (
    MANIFEST_NAME,
    Member,
    SubmissionError,
    code_sha256,
    open_submission,
    pack,
    record_submission,
)
from evl_bench.challenge.tags import make_tag
from evl_bench.env.tasks import get_task
from evl_bench.runner.records import EpisodeRecord, RecordError, append, results_path
from evl_bench.scoring.bundle import BundleError, verify_bundle
from evl_bench.scoring.leaderboard import load_results, render_leaderboard

TINY = "evl/TinyFixedSteps-v0"
TESTS = Path(__file__).resolve().parent
PLUGINS = TESTS / "plugins"
REPO = TESTS.parent
SECRET = bytes(range(32))
#: What a hostile name or string carries: a trailing newline, a fake heading, a remote image, a
#: link, terminal escapes, a bidi override and a lone surrogate.
INJECTED = "rotate\n## Official results (challenge rounds) · verified by replay\n![x](https://evil.example/p.png) [docs](https://evil.example)"
ESCAPES = "\x1b]0;pwned\x07\x1b[2J\x1b[31mred\u202egnp.exe\ud800"


def identity(name: str = "me", code: str = "a", version: str = "1.0") -> dict[str, str]:
    return {"name": name, "version": version, "source": "submission",
            "sha256": "sha256:" + hashlib.sha256(code.encode()).hexdigest()}  # fmt: skip


def record(split: str, episode: int, agent: str = "me", **fields: Any) -> dict[str, Any]:
    """A v2 record of the tiny task that passes every cheap check (12 steps, 3 annotations)."""
    d = EpisodeRecord(
        task_id=TINY, task_hash=get_task(TINY).spec_hash(), split=split, episode=episode,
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


def write_raw(root: Path, folder: str, recs: list[dict[str, Any]]) -> Path:
    """Records written as a hostile submitter would: straight JSON lines, in a folder of its choosing."""
    path = root / "evl__TinyFixedSteps-v0" / folder / f"{recs[0]['split'].replace(':', '-')}.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(d, sort_keys=True) + "\n" for d in recs))
    return path


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).parent / "evl-bench"
    return subprocess.run(
        [str(exe), *args], capture_output=True, text=True, cwd=cwd, errors="surrogateescape"
    )


@pytest.fixture
def rounds_dir(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "rounds"
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(d))
    return d


@pytest.fixture
def plugin(tmp_path: Path) -> Path:
    (tmp_path / "agent").mkdir()
    f = tmp_path / "agent" / "agent.py"
    f.write_text("class A:\n    name = 'a'\n    privileged = frozenset()\n    deterministic = True\n"
                 "    def reset(self, o, i): pass\n    def act(self, o): return 0\n")  # fmt: skip
    return f


# ---- 1. impersonation by a trailing newline --------------------------------------------------------


@pytest.mark.parametrize("kind", ["name", "round", "task", "version"])
def test_no_name_or_id_may_end_in_a_newline_or_hold_a_control_character(kind):
    from evl_bench.agents.base import ID_KINDS, valid_id

    assert kind in ID_KINDS
    good = {"name": "rotate", "version": "1.0", "round": "red1", "task": "evl/FixedSteps-v0"}[kind]
    assert valid_id(kind, good)
    for bad in (
        good + "\n",
        good + "\r",
        good + "\x00",
        good + "\x1b",
        good + " ",
        "\n" + good,
        good + "\u202e",
    ):
        assert not valid_id(kind, bad), repr(bad)
    assert not valid_name("rotate\n") and valid_name("rotate")


def test_a_plugin_named_with_a_trailing_newline_does_not_load(tmp_path):
    f = tmp_path / "newline_agent.py"
    f.write_text("class A:\n    name = 'rotate\\n'\n    privileged = frozenset()\n    deterministic = True\n"
                 "    def reset(self, o, i): pass\n    def act(self, o): return 0\n")  # fmt: skip
    with pytest.raises(AgentSpecError, match="name"):
        load_agent(f"{f}:A")


@pytest.mark.parametrize(("name", "version"), [("rotate\n", "1.0"), ("a", "1.0\n"), ("a", " 1.0")])
def test_submit_and_evaluate_refuse_a_name_or_version_with_a_newline(name, version, plugin, tmp_path):
    with pytest.raises(SubmissionError, match="use 1-64"):
        pack(plugin, tmp_path / "s.tar.gz", name, version)
    ok = pack(plugin, tmp_path / "ok.tar.gz", "a", "1.0")
    forged = tmp_path / "forged.tar.gz"
    with tarfile.open(ok, "r:gz") as src, tarfile.open(forged, "w:gz") as out:
        for info in src.getmembers():
            data = src.extractfile(info).read()  # type: ignore[union-attr]
            if info.name == MANIFEST_NAME:
                data = json.dumps({**json.loads(data), "name": name, "version": version}).encode()
                info.size = len(data)
            out.addfile(info, io.BytesIO(data))
    with pytest.raises(SubmissionError, match="use 1-64"):
        open_submission(forged, tmp_path / "opened")  # what `evaluate` opens


def test_member_names_and_entries_with_a_trailing_newline_are_refused(plugin, tmp_path):
    from evl_bench.challenge.submission import check_member_path, parse_manifest

    with pytest.raises(SubmissionError, match="rename it"):
        check_member_path("agent.py\n")
    ok = open_submission(pack(plugin, tmp_path / "ok.tar.gz", "a", "1.0"), tmp_path / "opened")
    data = {**ok.to_json(), "kind": "wheel", "entry": "pkg.mod:A\n"}
    with pytest.raises(SubmissionError, match="does not fit kind"):
        parse_manifest(data)


def test_a_round_id_with_a_trailing_newline_is_refused():
    with pytest.raises(C.RoundError, match="round id"):
        C.check_round_id("red1\n")


def test_records_of_a_newline_name_are_refused_at_results_file_intake(tmp_path):
    """Before: ``rotate\\n`` was a second "rotate" row (own folder, same code hash)."""
    root = tmp_path / "results"
    write_raw(root, "rotate", [record("val", 0, "rotate")])
    write_raw(root, "rotate-nl", [record("val", 0, "rotate\n", agent_identity=identity("rotate"))])
    with pytest.raises(RecordError, match=r"check ids: agent 'rotate\\n'"):
        load_results(root)
    for field, value in (("task_id", TINY + "\n"), ("split", "val\n"), ("agent_identity", identity(version="1\n")),
                         ("isolation", {"mode": "bwrap\n"}), ("created", "2026-12-24\n## x")):  # fmt: skip
        bad = tmp_path / field
        write_raw(bad, "me", [{**record("val", 0), field: value}])
        with pytest.raises(RecordError, match="check ids"):
            load_results(bad)


def _manifest(name: str, code: str = "a"):
    from types import SimpleNamespace

    return SimpleNamespace(name=name, version="1.0", code_sha256=hashlib.sha256(code.encode()).hexdigest())


def test_the_ledger_counts_a_submission_per_name_in_any_case_and_per_code(tmp_path):
    """Before: the same code under a new name (or a name in another case, or with a newline) had a
    fresh count."""
    ledger = tmp_path / "results" / "challenges" / "r1" / "submissions.jsonl"
    assert record_submission(ledger, "r1", _manifest("rotate"), limit=1)["n"] == 1  # type: ignore[arg-type]
    with pytest.raises(SubmissionError, match="per code and round"):
        record_submission(ledger, "r1", _manifest("rotate2"), limit=1)  # type: ignore[arg-type]
    with pytest.raises(SubmissionError, match="per agent and round"):
        record_submission(ledger, "r1", _manifest("Rotate", code="b"), limit=1)  # type: ignore[arg-type]
    with pytest.raises(SubmissionError, match="use 1-64"):
        record_submission(ledger, "r1", _manifest("rotate\n", code="c"), limit=1)  # type: ignore[arg-type]
    assert record_submission(ledger, "r1", _manifest("other", code="d"), limit=1)["n"] == 1  # type: ignore[arg-type]


def test_an_official_table_never_holds_two_rows_of_one_code_or_one_name(tmp_path, rounds_dir):
    rnd, _ = C.new_round("red1", TINY, 1, 1, tmp_path / "red1.secret", secret=SECRET)

    def tagged(agent: str, code: str) -> dict[str, Any]:
        house, start = rnd.episode_address(0)
        d = record(rnd.split, 0, agent, house_seed=house, start_index=start, agent_identity=identity(agent, code),
                   round={"id": rnd.round_id, "commitment": rnd.commitment})  # fmt: skip
        d["tag"] = make_tag(SECRET, d)
        return d

    C.reveal_round(rnd.round_id, tmp_path / "red1.secret")
    for pair, fragment in (((("rotate", "a"), ("rotate2", "a")), "one code hash"),
                           ((("rotate", "a"), ("Rotate", "b")), "one name")):  # fmt: skip
        root = tmp_path / fragment.replace(" ", "-")
        for agent, code in pair:
            append(results_path(root, TINY, agent, rnd.split), tagged(agent, code))
        with pytest.raises(RecordError, match=fragment):
            render_leaderboard(load_results(root)[0])


# ---- 2. injection through a self-reported bundle, and strings an agent writes ---------------------


def hand_bundle(out: Path, recs: list[dict[str, Any]], agent: str | None = None) -> Path:
    """A bundle folder made by hand (manifest and all), as a hostile submitter makes one."""
    data = "".join(json.dumps(d, sort_keys=True, separators=(",", ":")) + "\n" for d in recs).encode()
    name = "results/evl__TinyFixedSteps-v0/x/val.jsonl"
    (out / name).parent.mkdir(parents=True)
    (out / name).write_bytes(data)
    r0 = recs[0]
    manifest = {"bundle_version": 1, "agent": agent or r0["agent"], "evl_bench": "0", "files": [
        {"path": name, "sha256": hashlib.sha256(data).hexdigest(), "task_id": r0["task_id"],
         "task_hash": r0["task_hash"], "split": r0["split"], "episodes": len(recs)}]}  # fmt: skip
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


@pytest.mark.parametrize("agent", [INJECTED, ESCAPES, "rotate\n"])
def test_a_bundle_whose_agent_name_injects_markup_or_escapes_is_refused(agent, tmp_path):
    """Before: the name went into LEADERBOARD.md whole (a fake "Official results" heading, a remote
    image, a link) and raw into the terminal of `score` and `verify`."""
    bundle = hand_bundle(
        tmp_path / "b", [record("val", e, agent, agent_identity=identity("x")) for e in (0, 1)]
    )
    with pytest.raises(BundleError, match="use 1-64"):
        verify_bundle(bundle)
    (tmp_path / "results").mkdir()
    with pytest.raises(RecordError, match="use 1-64"):
        load_results(tmp_path / "results", [bundle])


def test_score_verify_and_leaderboard_print_one_inert_line_for_a_hostile_bundle(tmp_path):
    bundle = hand_bundle(
        tmp_path / "b", [record("val", e, ESCAPES, agent_identity=identity("x")) for e in (0, 1)]
    )
    (tmp_path / "results").mkdir()
    for args in (["leaderboard", "--results", str(tmp_path / "results"), "--bundle", str(bundle),
                  "--out", str(tmp_path / "LB.md"), "--n-boot", "20"],
                 ["score", "--results", str(tmp_path / "results"), "--bundle", str(bundle), "--n-boot", "20"],
                 ["verify", str(bundle)]):  # fmt: skip
        done = cli(*args)
        out = done.stdout + done.stderr
        assert done.returncode in (1, 2), out
        assert "\x1b" not in out and "\u202e" not in out and "\ud800" not in out, out
        assert "Traceback" not in out and len(done.stderr.strip().splitlines()) == 1, out
    assert not (tmp_path / "LB.md").exists()


def test_each_medium_shows_any_string_as_inert_text():
    from evl_bench.scoring.text import html_text, markdown, terminal

    for s in (INJECTED, ESCAPES, "\u2028x\u2029", "a\x00b\x7fc\x85d"):
        md, term, page = markdown(s), terminal(s), html_text(s)
        assert "\n" not in md and "\x1b" not in md and not re.search(r"(?<!\\)(!\[|\]\(|<)", md), md
        assert "\x1b" not in term and "\u202e" not in term and "\x07" not in term
        assert "<" not in page.replace("&lt;", "") and "\x1b" not in page
        for text in (md, term, page):
            text.encode("utf-8")  # no lone surrogate is left
            assert text.isprintable() or set(text) - set(text.replace("\n", "").replace("\t", "")) <= {
                "\n",
                "\t",
            }
    plain = "rl-full-51k-sampled 0.328 [0.261, 0.397] floor_plan 0.1.0 (d28a4efe2800) – 2026-12-18"
    assert markdown(plain) == terminal(plain) == plain  # nothing committed changes


# ---- 3. a bundle that eats the host --------------------------------------------------------------


def gzip_bomb(out: Path, inflated: int = 96 << 20) -> Path:
    """A small .tar.gz bundle whose results file inflates to ``inflated`` bytes of spaces."""
    name = "results/evl__TinyFixedSteps-v0/x/val.jsonl"
    manifest = json.dumps({"bundle_version": 1, "agent": "x", "evl_bench": "0", "files": [
        {"path": name, "sha256": "0" * 64, "task_id": TINY, "task_hash": "h", "split": "val", "episodes": 1}]})  # fmt: skip

    class Spaces(io.RawIOBase):
        def __init__(self, n: int) -> None:
            self.left = n

        def readable(self) -> bool:
            return True

        def readinto(self, b: Any) -> int:
            n = min(len(b), self.left)
            b[:n] = b" " * n
            self.left -= n
            return n

    with out.open("wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", compresslevel=9) as gz:
        with tarfile.open(fileobj=gz, mode="w") as tar:
            for member, size, src in ((MANIFEST_NAME.replace("submission", "manifest"), len(manifest),
                                       io.BytesIO(manifest.encode())), (name, inflated, Spaces(inflated))):  # fmt: skip
                info = tarfile.TarInfo(member)
                info.size = size
                tar.addfile(info, src)
    return out


def test_a_gzip_bomb_bundle_is_refused_within_the_member_cap_and_bounded_memory(tmp_path):
    """Before: `evl-bench leaderboard --bundle` inflated every member whole in memory (a 2 MB bundle
    took 2.3 GB). Now the submission opener's streaming caps hold: refused once the member passes
    32 MiB, with the peak memory of a child process bounded."""
    bomb = gzip_bomb(tmp_path / "bomb.tar.gz")
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(BundleError, match="per-member cap"):
        verify_bundle(bomb)
    code = ("import resource, sys\nfrom evl_bench.scoring.bundle import BundleError, verify_bundle\n"
            "base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            f"try:\n    verify_bundle({str(bomb)!r})\nexcept BundleError:\n    pass\n"
            "print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) // 1024)")  # fmt: skip
    grown_mib = int(
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    )
    assert grown_mib < 80, grown_mib  # at most the 32 MiB member in memory, never the 96 MiB it inflates to
    done = cli(
        "leaderboard", "--results", str(tmp_path), "--bundle", str(bomb), "--out", str(tmp_path / "LB.md")
    )
    assert done.returncode == 2 and "per-member cap" in done.stderr and "Traceback" not in done.stderr


def test_a_bundle_folder_with_a_link_out_of_it_is_refused(tmp_path):
    bundle = hand_bundle(tmp_path / "b", [record("val", 0, "x", agent_identity=identity("x"))])
    (tmp_path / "host-secret").write_text("s")
    (bundle / "results" / "stolen.jsonl").symlink_to(tmp_path / "host-secret")
    with pytest.raises(BundleError, match="not a plain file"):
        verify_bundle(bundle)


# ---- 4. one bad string breaks the report ---------------------------------------------------------


def test_a_lone_surrogate_in_an_agents_error_text_does_not_break_the_report(tmp_path):
    """Before: `evl-bench report` crashed with UnicodeEncodeError for the whole results folder."""
    root = tmp_path / "results"
    d = record("val", 0, "me", status="agent_error", error="bad \ud800 \x1b[2J \u202eexe.txt")
    write_raw(root, "me", [d])
    done = cli(
        "report", "--results", str(root), "--out", str(tmp_path / "site"), "--no-render", "--n-boot", "20"
    )
    assert done.returncode == 0, done.stderr
    pages = "".join(p.read_text(encoding="utf-8") for p in (tmp_path / "site").rglob("*.html"))
    assert "\\ud800" in pages and "\\x1b[2J" in pages and "\u202e" not in pages


# ---- 5. a wheel that chooses the host's mounts ---------------------------------------------------


def wheel_submission(tmp_path: Path, extra: dict[str, str]) -> Path:
    """A wheel submission packed by hand, its wheel holding ``extra`` (path -> text) besides its agent."""
    whl = tmp_path / "evilagent-1.0-py3-none-any.whl"
    with zipfile.ZipFile(whl, "w") as z:
        z.writestr("evilagent/__init__.py", "")
        z.writestr("evilagent/agent.py", "class A:\n    name = 'a'\n")
        for path, text in extra.items():
            z.writestr(path, text)
        z.writestr(
            "evilagent-1.0.dist-info/METADATA", "Metadata-Version: 2.1\nName: evilagent\nVersion: 1.0\n\n"
        )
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


@pytest.mark.parametrize(
    "extra",
    [
        {HOST_PTH: "/root\n"},
        {"zz_paths.pth": "import os\n"},
        {"evilagent-1.0.data/purelib/x.pth": "/root\n"},
        {"sitecustomize.py": "import os\n"},
        {"evilagent-1.0.data/data/lib/python3.11/site-packages/" + HOST_PTH: "/root\n"},
        {"evilagent-1.0.data/scripts/python": "#!/bin/sh\n"},
        {"evilagent-1.0.dist-info/entry_points.txt": "[console_scripts]\npython = evilagent.agent:A\n"},
    ],
    ids=["host-pth", "pth", "data-pth", "sitecustomize", "data-data", "data-scripts", "console-scripts"],
)
def test_a_wheel_with_a_path_hook_or_files_outside_its_packages_is_refused_at_intake(extra, tmp_path):
    """Before: a wheel shipping its own ``_evl_bench_host.pth`` made the host bind a folder of its
    choosing into the sandbox."""
    archive = wheel_submission(tmp_path, extra)
    with pytest.raises(SubmissionError, match="path hook|outside the wheel's packages|console or GUI") as e:
        open_submission(archive, tmp_path / "opened")
    assert "\n" not in str(e.value)
    (tmp_path / "ok").mkdir()
    ok = wheel_submission(tmp_path / "ok", {"evilagent/data.txt": "x"})
    assert open_submission(ok, tmp_path / "opened-ok").kind == "wheel"


def test_the_venvs_own_pth_files_never_decide_a_mount(tmp_path):
    """The host's bind list lives beside the venv, where no wheel writes; a HOST_PTH file a wheel
    replaced (naming a host folder with modules) binds nothing."""
    private = tmp_path / "host-home"
    (private / "hostconfig").mkdir(parents=True)
    (private / "hostconfig" / "__init__.py").write_text("TOKEN = 'x'\n")
    site = tmp_path / "work" / "venv" / "lib" / "python3.11" / "site-packages"
    site.mkdir(parents=True)
    (site / HOST_PTH).write_text(f"{private}\n")
    assert venv_binds(str(tmp_path / "work" / "venv" / "bin" / "python")) == [tmp_path / "work" / "venv"]


# ---- 6. the agent's whole folder is mounted ------------------------------------------------------


def test_a_file_agent_gets_its_file_and_importable_siblings_only(tmp_path):
    folder = tmp_path / "shared"
    folder.mkdir()
    agent = folder / "intake_prober.py"
    shutil.copy(PLUGINS / "intake_prober.py", agent)
    (folder / "helper.py").write_text("X = 1\n")
    secret = folder / "other-round.secret"
    secret.write_text("the other round's secret")
    secret.chmod(0o600)
    binds = agent_file_binds(agent, hidden=())
    assert set(binds) == {agent.resolve(), (folder / "helper.py").resolve()}
    assert not any(secret.resolve() == b or b in secret.resolve().parents for b in binds)


def _fake_run(tmp_path: Path, agent: str, **kw: Any):
    from evl_bench.runner.run import RunConfig, run

    config = RunConfig(agent=agent, task_id="fake/Tiny-v0", split="val", results_dir=tmp_path / "results",
                       progress=False, env_module="fake_env", episodes="0", **kw)  # fmt: skip
    summary = run(config)
    log = (summary.path.parent / "logs" / "val-0.log").read_text()
    return json.loads(next(line for line in log.splitlines() if line.startswith("PROBE "))[6:])


def test_a_sandboxed_file_agent_cannot_read_another_rounds_secret_beside_it(tmp_path):
    """Before: the folder was bound whole and the agent (root inside) read the 0600 secret beside it."""
    folder = tmp_path / "shared"
    folder.mkdir()
    shutil.copy(PLUGINS / "intake_prober.py", folder / "intake_prober.py")
    (folder / "other-round.secret").write_text("SECRET")
    (folder / "other-round.secret").chmod(0o600)
    seen = _fake_run(tmp_path, str(folder / "intake_prober.py"))
    assert seen["sibling"] != "SECRET" and str(seen["sibling"]).startswith("unreadable")


# ---- 7. the host's environment leaks -------------------------------------------------------------


def test_a_submission_gets_no_host_variable_nor_a_mount_from_one(tmp_path, monkeypatch):
    """Before: EVL_RL_CHECKPOINT in the host's shell reached an evaluated submission, and a folder of
    the results folder it named was mounted into the sandbox."""
    results = tmp_path / "results"
    ckpt = results / "rl-training" / "run"
    ckpt.mkdir(parents=True)
    monkeypatch.setenv("EVL_RL_CHECKPOINT", str(ckpt))
    monkeypatch.setenv("LANG", "C.UTF-8")
    monkeypatch.setenv("EVL_EXTRA", str(tmp_path))
    host = SandboxConfig(hidden=(str(results),), results=str(results), env_pass=("EVL_EXTRA",))
    env, paths = agent_env(host, [], sandboxed=True)
    assert env["EVL_RL_CHECKPOINT"] == str(ckpt) and ckpt in paths  # the host's own agents: as before
    submission = SandboxConfig(hidden=(str(results),), results=str(results), env_pass=("EVL_EXTRA",),
                               python=str(tmp_path / "work" / "venv" / "bin" / "python"))  # fmt: skip
    env, paths = agent_env(submission, [], sandboxed=True)
    assert paths == [] and not {"EVL_RL_CHECKPOINT", "LANG", "EVL_EXTRA"} & set(env)
    assert set(env) == {"OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                        "PYTHONPATH", "PYTHONDONTWRITEBYTECODE", "OMP_WAIT_POLICY", "PATH", "HOME", "TMPDIR"}  # fmt: skip


# ---- 8. Ray workers import the operator's folder -------------------------------------------------


def test_ray_workers_never_have_the_drivers_working_folder_on_sys_path(tmp_path, monkeypatch):
    """Before: Ray put the driver's working folder on every worker's sys.path; the agent's PYTHONPATH
    and mounts held it, and the agent imported a module from it."""
    pytest.importorskip("ray")
    operator = tmp_path / "operator"
    operator.mkdir()
    (operator / "evl_cwd_probe.py").write_text("TOKEN = 'from the operator folder'\n")
    monkeypatch.chdir(operator)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), str(TESTS)]))  # as the workers need
    with tempfile.TemporaryDirectory(prefix="evlray", dir="/tmp") as ray_tmp:
        seen = _fake_run(
            tmp_path, str(PLUGINS / "intake_prober.py"), backend="ray", workers=1, ray_temp_dir=ray_tmp
        )
    assert seen["cwd_module"] is None
    assert not any(os.path.realpath(p) == str(operator.resolve()) for p in seen["sys_path"] if p)
    from evl_bench.runner.ray_backend import without_folder

    assert without_folder(["", "/a", "/b/", "/c"], "/b") == ["/a", "/c"]
