"""Submitted agents (issue #35, item 5): packing, opening under streaming limits (path traversal,
links, duplicates, manifest mismatches, an archive that inflates to a gigabyte), the submissions
ledger, installing into a fresh venv, and `evl-bench submit` / `evaluate` input errors."""

from __future__ import annotations

import gzip
import io
import json
import os
import subprocess
import sys
import tarfile
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import pytest

from evl_bench.challenge import submission as sub
from evl_bench.challenge.submission import (
    MANIFEST_NAME,
    Member,
    SubmissionError,
    SubmissionLimits,
    code_sha256,
    install,
    ledger_path,
    open_submission,
    pack,
    record_submission,
)

MiB = 1 << 20
AGENT = """import sys
from pathlib import Path


class WeightsAgent:
    name = "weights-agent"
    privileged = frozenset()
    deterministic = True

    def __init__(self):
        self.turn = int((Path(__file__).parent / "weights" / "w.txt").read_text())

    def reset(self, observation, info):
        pass

    def act(self, observation):
        return self.turn
"""


@pytest.fixture
def plugin(tmp_path: Path) -> Path:
    folder = tmp_path / "plugin"
    (folder / "weights").mkdir(parents=True)
    (folder / "agent.py").write_text(AGENT)
    (folder / "weights" / "w.txt").write_text("3\n")
    (folder / "unused.txt").write_text("not packed")
    return folder / "agent.py"


@pytest.fixture
def packed(plugin: Path, tmp_path: Path) -> Path:
    return pack(plugin, tmp_path / "out" / "sub.tar.gz", "weights-agent", "1.0", include=["weights"])


def tar_gz(path: Path, entries: list[tuple[tarfile.TarInfo, bytes | None]]) -> Path:
    """Write ``entries`` (a header and its data) as a .tar.gz, exactly as given."""
    with tarfile.open(path, "w:gz") as tar:
        for info, data in entries:
            if data is not None:
                info.size = len(data)
            tar.addfile(info, io.BytesIO(data) if data is not None else None)
    return path


def file_entry(name: str, data: bytes) -> tuple[tarfile.TarInfo, bytes]:
    return tarfile.TarInfo(name), data


def manifest_entry(members: dict[str, bytes], **override) -> tuple[tarfile.TarInfo, bytes]:
    import hashlib

    ms = [Member(p, hashlib.sha256(d).hexdigest(), len(d)) for p, d in members.items()]
    data = {
        "format": 1, "name": "a", "version": "1", "kind": "file", "entry": "agent.py", "requires": [],
        "members": [{"path": m.path, "sha256": m.sha256, "size": m.size} for m in ms],
        "code_sha256": code_sha256(ms),
    }  # fmt: skip
    data.update(override)
    return file_entry(MANIFEST_NAME, json.dumps(data).encode())


def valid_entries(members: dict[str, bytes]) -> list[tuple[tarfile.TarInfo, bytes | None]]:
    return [manifest_entry(members), *(file_entry(p, d) for p, d in members.items())]


# --- pack / open round trips ------------------------------------------------------------------


def test_a_file_plugin_with_an_include_round_trips(packed: Path, plugin: Path, tmp_path: Path):
    m = open_submission(packed, tmp_path / "opened")
    assert (m.name, m.version, m.kind, m.entry, m.requires) == (
        "weights-agent",
        "1.0",
        "file",
        "agent.py",
        (),
    )
    assert [x.path for x in m.members] == ["agent.py", "weights/w.txt"]  # unused.txt is not packed
    assert m.root is not None and (m.root / "agent.py").read_text() == AGENT
    assert (m.root / "weights" / "w.txt").read_text() == "3\n"
    assert m.code_sha256 == code_sha256(m.members)
    again = pack(plugin, tmp_path / "again.tar.gz", "weights-agent", "1.0", include=["weights"])
    assert again.read_bytes() == packed.read_bytes()  # reproducible: no times or owners inside


def test_a_project_folder_round_trips_as_a_wheel(tmp_path: Path):
    project = tmp_path / "proj"
    (project / "src" / "tinyagentpkg").mkdir(parents=True)
    (project / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools>=61"]\nbuild-backend = "setuptools.build_meta"\n\n'
        '[project]\nname = "tiny-agent-pkg"\nversion = "0.2"\n\n'
        '[project.entry-points."evl_bench.agents"]\ntiny = "tinyagentpkg.agent:TinyAgent"\n'
    )
    (project / "src" / "tinyagentpkg" / "__init__.py").write_text("")
    (project / "src" / "tinyagentpkg" / "agent.py").write_text(AGENT.replace("WeightsAgent", "TinyAgent"))
    try:
        import setuptools  # noqa: F401  (the build runs without isolation, offline, with the host's)
    except ImportError:
        pytest.skip("setuptools is not installed here; building a wheel would need the network")
    out = pack(project, tmp_path / "wheel.tar.gz", "tiny", "0.2", requires=["numpy >= 1.20"])
    m = open_submission(out, tmp_path / "opened")
    assert (m.kind, m.entry, m.requires) == ("wheel", "tinyagentpkg.agent:TinyAgent", ("numpy>=1.20",))
    assert [x.path for x in m.members] == ["tiny_agent_pkg-0.2-py3-none-any.whl"]


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"name": "bad name"}, "name 'bad name'"),
        ({"version": "one"}, "PEP 440"),
        ({"requires": ["numpy >>> 1"]}, "PEP 508"),
        ({"include": ["../secret"]}, "'..'"),
        ({"include": ["/etc/passwd"]}, "absolute"),
        ({"include": ["nope.bin"]}, "no such file"),
        ({"entry": "x:Y"}, "--entry is for a project folder"),
    ],
)
def test_pack_refuses_bad_input(plugin: Path, tmp_path: Path, kwargs: dict, fragment: str):
    args = {"name": "a", "version": "1", **kwargs}
    with pytest.raises(SubmissionError, match=None) as e:
        pack(plugin, tmp_path / "x.tar.gz", **args)
    assert fragment in str(e.value) and "\n" not in str(e.value)


# --- hostile archives -------------------------------------------------------------------------


def _link(name: str, kind: bytes, target: str) -> tuple[tarfile.TarInfo, None]:
    info = tarfile.TarInfo(name)
    info.type, info.linkname = kind, target
    return info, None


def _fifo(name: str) -> tuple[tarfile.TarInfo, None]:
    info = tarfile.TarInfo(name)
    info.type = tarfile.FIFOTYPE
    return info, None


GOOD = {"agent.py": b"class A: pass\n"}


@pytest.mark.parametrize(
    "entries, fragment",
    [
        ([manifest_entry({"../x": b"1"}), file_entry("../x", b"1")], "'..' is not allowed"),
        (
            [manifest_entry(GOOD), file_entry("agent.py", GOOD["agent.py"]), file_entry("/abs", b"1")],
            "absolute",
        ),
        ([*valid_entries(GOOD), _link("ln", tarfile.SYMTYPE, "/etc/passwd")], "is a symbolic link"),
        ([*valid_entries(GOOD), _link("hard", tarfile.LNKTYPE, "agent.py")], "is a hard link"),
        ([*valid_entries(GOOD), _fifo("pipe")], "is a fifo"),
        ([*valid_entries(GOOD), file_entry("agent.py", b"other")], "appears twice"),
        ([*valid_entries(GOOD), file_entry("agent.py/x", b"1")], "both a file and a folder"),
        ([*valid_entries(GOOD), file_entry("we ird.py", b"1")], "characters other than"),
        ([manifest_entry(GOOD), file_entry("agent.py", b"class B: pass\n")], "does not match its sha256"),
        ([*valid_entries(GOOD), file_entry("extra.py", b"1")], "does not list: extra.py"),
        ([manifest_entry({**GOOD, "w.bin": b"1"}), file_entry("agent.py", GOOD["agent.py"])], "missing"),
        (
            [manifest_entry(GOOD, code_sha256="0" * 64), file_entry("agent.py", GOOD["agent.py"])],
            "code_sha256",
        ),
        ([manifest_entry(GOOD, kind="exe"), file_entry("agent.py", GOOD["agent.py"])], "kind 'exe'"),
        ([file_entry("agent.py", GOOD["agent.py"])], f"no {MANIFEST_NAME}"),
    ],
    ids=[
        "dotdot",
        "absolute",
        "symlink",
        "hardlink",
        "fifo",
        "duplicate",
        "file-and-folder",
        "odd-name",
        "hash-mismatch",
        "extra-member",
        "missing-member",
        "code-sha256",
        "bad-kind",
        "no-manifest",
    ],  # fmt: skip
)
def test_a_hostile_or_broken_archive_is_refused(tmp_path: Path, entries, fragment: str):
    archive = tar_gz(tmp_path / "bad.tar.gz", entries)
    dest = tmp_path / "opened"
    with pytest.raises(SubmissionError) as e:
        open_submission(archive, dest)
    assert fragment in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert not dest.exists()  # nothing is left behind
    assert not (tmp_path / "x").exists() and not Path("/abs").exists()


def test_the_archive_as_given_is_accepted(tmp_path: Path):
    """The hand-made archives above differ from a valid one only in what each test changes."""
    m = open_submission(tar_gz(tmp_path / "ok.tar.gz", valid_entries(GOOD)), tmp_path / "opened")
    assert [x.path for x in m.members] == ["agent.py"]


def test_not_an_archive_and_limits_on_size_and_count(tmp_path: Path):
    junk = tmp_path / "junk.tar.gz"
    junk.write_bytes(b"not gzip at all" * 100)
    with pytest.raises(SubmissionError, match="not a readable .tar.gz"):
        open_submission(junk, tmp_path / "a")
    with pytest.raises(SubmissionError, match="no such submission file"):
        open_submission(tmp_path / "missing.tar.gz", tmp_path / "b")
    many = {f"f{i}.py": b"x" for i in range(5)}
    archive = tar_gz(
        tmp_path / "many.tar.gz", [manifest_entry(many), *(file_entry(p, d) for p, d in many.items())]
    )
    with pytest.raises(SubmissionError, match="more than 4 members"):
        open_submission(archive, tmp_path / "c", SubmissionLimits(members=4))
    with pytest.raises(SubmissionError, match="archive limit"):
        open_submission(archive, tmp_path / "d", SubmissionLimits(archive_bytes=100))
    with pytest.raises(SubmissionError, match="total limit"):
        open_submission(archive, tmp_path / "e", SubmissionLimits(total_bytes=300))


class _Zeros(io.RawIOBase):
    def __init__(self, n: int) -> None:
        self.left = n

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        n = min(len(b), self.left)
        b[:n] = bytes(n)
        self.left -= n
        return n


def _zeros_archive(path: Path, size: int, kind: bytes = tarfile.REGTYPE, name: str = "weights.bin") -> Path:
    """A .tar.gz whose one member (after a valid-looking manifest) is ``size`` zero bytes."""
    with path.open("wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", compresslevel=6) as gz:
        with tarfile.open(fileobj=gz, mode="w", format=tarfile.USTAR_FORMAT) as tar:
            info, data = manifest_entry({"agent.py": b""})
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
            big = tarfile.TarInfo(name)
            big.type, big.size = kind, size
            tar.addfile(big, io.BufferedReader(_Zeros(size), 1 << 20))
    return path


def test_a_small_archive_holding_a_1_gb_member_is_refused_quickly_with_bounded_memory(tmp_path: Path):
    archive = _zeros_archive(tmp_path / "bomb.tar.gz", 1 << 30)
    assert archive.stat().st_size < 2 * MiB  # ~1 MB on disk
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(SubmissionError, match="larger than the 32 MiB per-member cap"):
        open_submission(archive, tmp_path / "opened")
    seconds = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # The same in a fresh process, by its resident set: the peak growth over what it had after imports.
    code = (
        "import sys, time\nfrom evl_bench.challenge.submission import SubmissionError, open_submission\n"
        "def kib(key):\n    return next(int(x.split()[1]) for x in open('/proc/self/status') if x.startswith(key))\n"
        "open('/proc/self/clear_refs', 'w').write('5')  # VmHWM := VmRSS (Linux)\n"
        "before = kib('VmRSS:')\nt0 = time.perf_counter()\n"
        "try:\n    open_submission(sys.argv[1], sys.argv[2])\nexcept SubmissionError:\n    pass\n"
        "print(kib('VmHWM:') - before, time.perf_counter() - t0, before)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(archive), str(tmp_path / "o2")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    rss_kib, sub_seconds, before_kib = out.stdout.split()
    print(
        f"\n1 GiB member in a {archive.stat().st_size / MiB:.2f} MiB archive: refused in {seconds:.3f} s, "
        f"tracemalloc peak {peak / MiB:.2f} MiB; in a fresh process {float(sub_seconds):.3f} s, "
        f"peak RSS {int(before_kib) / 1024:.1f} MiB after imports + {int(rss_kib) / 1024:.1f} MiB while opening"
    )
    assert peak < 8 * MiB and int(rss_kib) * 1024 < 64 * MiB
    assert seconds < 30  # it stops after 32 MiB of the 1 GiB (a generous bound for a loaded machine)
    assert not (tmp_path / "opened").exists()


def test_a_huge_extended_header_is_refused_before_tarfile_reads_it_into_memory(tmp_path: Path):
    archive = _zeros_archive(tmp_path / "pax.tar.gz", 64 * MiB, kind=tarfile.XHDTYPE, name="././@PaxHeader")
    tracemalloc.start()
    with pytest.raises(SubmissionError, match="extended header"):
        open_submission(archive, tmp_path / "opened")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 8 * MiB


# --- the submissions ledger -------------------------------------------------------------------


def test_the_submission_limit_holds_per_agent_and_round(packed: Path, tmp_path: Path):
    m = open_submission(packed, tmp_path / "opened")
    other = SimpleNamespace(**{**m.__dict__, "name": "other-agent", "code_sha256": "0" * 64})  # other code
    ledger = ledger_path(tmp_path / "results", "r1")
    assert ledger == tmp_path / "results" / "challenges" / "r1" / "submissions.jsonl"
    assert record_submission(ledger, "r1", m, limit=2)["n"] == 1
    assert record_submission(ledger, "r1", m, limit=2)["n"] == 2
    with pytest.raises(SubmissionError, match="used its 2 submissions for round r1"):
        record_submission(ledger, "r1", m, limit=2)
    assert record_submission(ledger, "r1", other, limit=2)["n"] == 1  # type: ignore[arg-type]
    assert record_submission(ledger_path(tmp_path / "results", "r2"), "r2", m, limit=2)["n"] == 1
    lines = [json.loads(line) for line in ledger.read_text().splitlines()]
    assert [d["name"] for d in lines] == ["weights-agent", "weights-agent", "other-agent"]
    assert sub.submissions_used(ledger, "weights-agent") == 2
    from evl_bench.runner.records import find_results_files

    assert find_results_files(tmp_path / "results") == []  # a ledger is not a results file


# --- install ----------------------------------------------------------------------------------


def test_install_gives_a_venv_whose_python_imports_evl_bench_and_loads_the_agent(
    packed: Path, tmp_path: Path
):
    m = open_submission(packed, tmp_path / "opened")
    t0 = time.perf_counter()
    agent = install(m, tmp_path / "work")
    print(f"\ninstall() of a file submission: {time.perf_counter() - t0:.2f} s")
    assert Path(agent.python) == tmp_path / "work" / "venv" / "bin" / "python"
    assert agent.agent_spec == str(tmp_path / "work" / "venv" / "agent" / "agent.py")
    assert agent.identity == {
        "name": "weights-agent",
        "version": "1.0",
        "sha256": "sha256:" + m.code_sha256,
        "source": "submission",
    }
    code = (
        "import sys, evl_bench\nfrom evl_bench.agents.plugins import load_agent\n"
        "a = load_agent(sys.argv[1])\nprint(a.name, a.act({}), sys.prefix)"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # evl_bench through the venv's .pth
    out = subprocess.run(
        [agent.python, "-c", code, agent.agent_spec], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["weights-agent", "3", str(tmp_path / "work" / "venv")]
    with pytest.raises(SubmissionError, match="exists"):
        install(m, tmp_path / "work")


# --- the command line -------------------------------------------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "evl_bench.cli", *args], capture_output=True, text=True, timeout=120
    )


def _one_line_error(out: subprocess.CompletedProcess, fragment: str) -> None:
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2 and len(lines) == 1 and lines[0].startswith("error:"), out.stderr
    assert "Traceback" not in out.stderr and fragment in lines[0], lines[0]


def test_submit_on_the_command_line(plugin: Path, tmp_path: Path):
    out = tmp_path / "s.tar.gz"
    done = _cli(
        "submit",
        str(plugin),
        "--name",
        "weights-agent",
        "--version",
        "2",
        "--include",
        "weights/w.txt",
        "-o",
        str(out),
    )
    assert done.returncode == 0 and out.is_file(), done.stderr
    _one_line_error(
        _cli("submit", str(plugin), "--name", "a b", "--version", "1", "-o", str(out)), "name 'a b'"
    )
    _one_line_error(
        _cli("submit", str(tmp_path / "nope.py"), "--name", "a", "--version", "1", "-o", str(out)),
        "not a plugin",
    )
    bad_req = _cli(
        "submit", str(plugin), "--name", "a", "--version", "1", "--requires", "x==", "-o", str(out)
    )
    _one_line_error(bad_req, "PEP 508")


def test_evaluate_refuses_a_missing_or_hostile_submission_or_an_unknown_round_in_one_line(
    tmp_path: Path, packed: Path, monkeypatch
):
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(tmp_path / "rounds"))
    secret = tmp_path / "s.secret"
    secret.write_text("0" * 64 + "\n")
    args = (
        "--round",
        "r1",
        "--secret-file",
        str(secret),
        "--results",
        str(tmp_path / "results"),
        "--no-progress",
    )
    _one_line_error(_cli("evaluate", str(tmp_path / "none.tar.gz"), *args), "no such submission file")
    bomb = tar_gz(tmp_path / "bad.tar.gz", [*valid_entries(GOOD), _link("ln", tarfile.SYMTYPE, "/etc")])
    _one_line_error(_cli("evaluate", str(bomb), *args), "symbolic link")
    _one_line_error(_cli("evaluate", str(packed), *args), "no round 'r1'")
    assert not ledger_path(tmp_path / "results", "r1").exists()


# --- evaluate ---------------------------------------------------------------------------------


def test_evaluate_opens_counts_installs_and_runs_the_submission(packed: Path, tmp_path: Path):
    from evl_bench.runner.evaluate import evaluate
    from evl_bench.runner.run import RunSummary

    secret = tmp_path / "r1.secret"
    secret.write_text("ab" * 32 + "\n")
    rnd = SimpleNamespace(task_id="evl/TinyFixedSteps-v0", submission_limit=2)
    rounds: list[tuple[str, str]] = []
    configs = []

    def load_round(round_id, secret_file):
        rounds.append((round_id, str(secret_file)))
        return rnd

    def fake_run(config):
        assert Path(config.agent_python).is_file() and Path(config.agent.partition(":")[0]).is_file()
        configs.append(config)
        return RunSummary(path=tmp_path / "records.jsonl", agent=config.name)

    results = tmp_path / "results"
    kw = {"results_dir": results, "get_round": load_round, "run_fn": fake_run, "progress": False}
    done = evaluate(packed, "r1", secret, workers=2, work_dir=tmp_path / "work", **kw)
    (c,) = configs
    assert (c.task_id, c.split, c.name, c.workers, c.secret_file) == (
        "evl/TinyFixedSteps-v0", "challenge:r1", "weights-agent", 2, str(secret)
    )  # fmt: skip
    assert (c.agent, c.agent_python, c.identity) == (
        done.agent.agent_spec,
        done.agent.python,
        done.agent.identity,
    )
    assert done.agent.identity["sha256"] == "sha256:" + done.manifest.code_sha256
    assert done.ledger_entry["n"] == 1 and rounds == [("r1", str(secret))]
    assert evaluate(packed, "r1", secret, **kw).ledger_entry["n"] == 2  # in a temporary work folder
    with pytest.raises(SubmissionError, match="used its 2 submissions"):
        evaluate(packed, "r1", secret, **kw)
    assert len(configs) == 2  # the refused one never ran
    resumed = evaluate(packed, "r1", secret, **kw, resume=True)  # finishing the last one counts nothing
    assert configs[-1].resume and resumed.ledger_entry["n"] == 2 and len(configs) == 3
    assert len(ledger_path(results, "r1").read_text().splitlines()) == 2
    with pytest.raises(SubmissionError, match="was not this submission"):
        evaluate(packed, "r3", secret, **kw, resume=True)  # never evaluated there

    def wrong_secret(round_id, secret_file):
        raise ValueError("the secret does not match the round's commitment")

    with pytest.raises(ValueError, match="commitment"):
        evaluate(packed, "r2", secret, **{**kw, "get_round": wrong_secret})
    assert not ledger_path(results, "r2").exists()  # nothing counted


@pytest.mark.render
def test_a_submission_evaluated_end_to_end_on_a_tiny_round(tmp_path: Path, monkeypatch):
    """submit -> evaluate on a one-episode round of the tiny task: the agent runs sandboxed from its
    venv, and the tagged record carries the submission's identity."""
    from evl_bench.agents.sandbox import sandbox_problem
    from evl_bench.challenge.rounds import new_round
    from evl_bench.challenge.tags import check_tag
    from evl_bench.runner.evaluate import evaluate

    if sandbox_problem() is not None:
        pytest.skip(f"no sandbox here: {sandbox_problem()}")
    monkeypatch.setenv("EVL_ROUNDS_DIR", str(tmp_path / "rounds"))
    secret = bytes(range(32))
    rnd, secret_file = new_round(
        "sub1", "evl/TinyFixedSteps-v0", 1, 1, tmp_path / "secrets" / "sub1.secret", secret=secret
    )
    folder = tmp_path / "plugin"
    (folder / "weights").mkdir(parents=True)
    (folder / "agent.py").write_text(
        AGENT.replace("        pass\n", '        print("prefix", sys.prefix, flush=True)\n')
    )
    (folder / "weights" / "w.txt").write_text("3\n")
    archive = pack(folder / "agent.py", tmp_path / "s.tar.gz", "weights-agent", "1.0", include=["weights"])
    results = tmp_path / "results"
    done = evaluate(archive, "sub1", secret_file, results, progress=False, work_dir=tmp_path / "work")
    assert done.summary.n_ok == 1, done.summary.errors
    assert done.summary.path == results / "evl__TinyFixedSteps-v0" / "weights-agent" / "challenge-sub1.jsonl"
    (record,) = [json.loads(line) for line in done.summary.path.read_text().splitlines()]
    assert record["agent_identity"] == done.agent.identity and record["split"] == "challenge:sub1"
    assert check_tag(secret, record) and record["round"]["commitment"] == rnd.commitment
    assert set(record["actions"]) == {3}  # the weights file said RotateLeft
    log = (done.summary.path.parent / "logs" / "challenge-sub1-0.log").read_text()
    assert f"prefix {tmp_path / 'work' / 'venv'}" in log  # the venv's interpreter ran the agent
    assert ledger_path(results, "sub1").read_text().count("\n") == 1
