"""The user docs cannot drift from the code and the committed results.

- Every ``evl-bench`` command in README.md and docs/*.md (fenced or indented code blocks; whatever
  docs exist, so a new page is covered as soon as it lands) parses with the CLI as it is now: a
  renamed command or flag fails here. The cheap ones run (``tasks``, ``agents``); the ones that only
  read the committed results run under ``-m slow``.
- Every number the docs quote about the committed results (record counts, shapes, example values,
  the round's table, the report's size) is read from the docs and compared with what
  ``evl_bench.results.load`` and the leaderboard's tables give for ``results/``.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "results"
DOC_FILES = sorted([REPO / "README.md", *(REPO / "docs").glob("*.md")])
FENCE = re.compile(r"^\s*(```|~~~)")
COMMAND = re.compile(r"^(?:[A-Z_][A-Z0-9_]*=\S+\s+)*(?:\S*/)?evl-bench(?:\s|$)")
#: Commands that are cheap enough to run in the fast suite, by subcommand.
CHEAP = {"tasks", "agents"}
#: Commands that only read the committed results (run under -m slow); each its options as given.
READ_ONLY = {"score", "export"}


def doc_commands(text: str) -> list[tuple[int, str]]:
    """The ``evl-bench`` command lines of a markdown text, as (line number, command): lines of fenced
    code blocks and of indented ones (four spaces or more), a trailing ``\\`` joining the next line,
    each part of ``a && b`` on its own; prose never counts."""
    out: list[tuple[int, str]] = []
    fenced = False
    pending, start = "", 0
    for n, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced, pending = not fenced, ""
            continue
        if not (fenced or pending or line.startswith("    ")):
            continue
        s = (pending + " " + line.strip()) if pending else line.strip()
        if s.endswith("\\"):
            if pending or any(COMMAND.match(p.strip()) for p in s.split("&&")):
                pending, start = s[:-1].rstrip(), start if pending else n
            continue
        first = start if pending else n
        pending = ""
        out += [(first, p.strip()) for p in s.split("&&") if COMMAND.match(p.strip())]
    return out


def words_of(command: str) -> list[str]:
    """The words after ``evl-bench`` (environment assignments, comments and an output redirection
    dropped; a ``<placeholder>`` as one word)."""
    words = shlex.split(re.sub(r"<[^<>]*>", "X", command), comments=True)
    while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", words[0]):
        words.pop(0)
    argv = words[1:]
    return argv[: argv.index(">")] if ">" in argv else argv


def argv_of(command: str) -> list[str] | None:
    """:func:`words_of`, or None where the docs elide the options (``...``)."""
    argv = words_of(command)
    return None if "..." in argv else argv


def _all_commands() -> list[tuple[str, int, str]]:
    return [(p.relative_to(REPO).as_posix(), n, c) for p in DOC_FILES for n, c in doc_commands(p.read_text())]


COMMANDS = _all_commands()


def test_doc_commands_are_found_in_fences_indented_blocks_and_continuations_not_in_prose():
    text = "\n".join([
        "Run `evl-bench run --agent x` in prose: not a command.",
        "```bash",
        "evl-bench tasks            # a comment",
        "EVL_RL_CHECKPOINT=a/b evl-bench run --agent rl-agent \\",
        "    --task evl/FixedSteps-v0 --split val",
        "scripts/setup.sh && .venv/bin/evl-bench quick",
        "python x.py",
        "```",
        "",
        "    evl-bench score --results results   # indented block",
    ])  # fmt: skip
    found = doc_commands(text)
    assert found == [
        (3, "evl-bench tasks            # a comment"),
        (4, "EVL_RL_CHECKPOINT=a/b evl-bench run --agent rl-agent --task evl/FixedSteps-v0 --split val"),
        (6, ".venv/bin/evl-bench quick"),
        (10, "evl-bench score --results results   # indented block"),
    ]
    assert [argv_of(c) for _, c in found] == [
        ["tasks"],
        ["run", "--agent", "rl-agent", "--task", "evl/FixedSteps-v0", "--split", "val"],
        ["quick"],
        ["score", "--results", "results"],
    ]
    assert argv_of("evl-bench export --results b.tar.gz > mine.csv") == ["export", "--results", "b.tar.gz"]
    assert argv_of("evl-bench run --agent <its name>-sampled --task t") == [
        "run",
        "--agent",
        "X-sampled",
        "--task",
        "t",
    ]
    assert argv_of("evl-bench bundle ...   # see --help") is None


def test_the_docs_hold_commands_of_every_kind():
    files = {f for f, _, _ in COMMANDS}
    assert {"README.md", "docs/leaderboard.md", "docs/results-as-data.md", "docs/report.md"} <= files
    assert len(COMMANDS) > 40
    assert {argv[0] for _, _, c in COMMANDS if (argv := argv_of(c))} >= {
        "run", "score", "leaderboard", "export", "trajectory", "report", "verify", "submit", "train-rl"
    }  # fmt: skip


@pytest.mark.parametrize(("doc", "line", "command"), COMMANDS, ids=[f"{f}:{n}" for f, n, _ in COMMANDS])
def test_every_command_in_the_docs_parses(doc, line, command):
    from evl_bench.cli import all_commands, build_parser

    argv = argv_of(command)
    sub = next((w for w in words_of(command) if not w.startswith("-")), None)
    assert sub in all_commands(), f"{doc}:{line}: no command {sub!r}: {command}"
    if argv is None:
        return  # the docs elide its options
    try:
        build_parser(sub).parse_args(argv)
    except SystemExit as e:
        pytest.fail(f"{doc}:{line}: `{command}` does not parse (exit {e.code})")


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "evl_bench.cli", *argv], cwd=cwd, capture_output=True,
                          text=True, timeout=900)  # fmt: skip


@pytest.mark.parametrize(
    "command", sorted({c for _, _, c in COMMANDS if (a := argv_of(c)) and a[0] in CHEAP}), ids=lambda c: c
)
def test_the_cheap_commands_in_the_docs_run(command):
    done = _run(argv_of(command) or [], REPO)
    assert done.returncode == 0, done.stderr


READ_ONLY_COMMANDS = sorted(
    {
        c
        for _, _, c in COMMANDS
        if (a := argv_of(c))
        and "--results" in a
        and a[a.index("--results") + 1] == "results"
        and (a[0] in READ_ONLY or (a[0] == "leaderboard" and "--check" in a))
    }  # fmt: skip
)


@pytest.mark.slow
@pytest.mark.parametrize("command", READ_ONLY_COMMANDS, ids=lambda c: c)
def test_the_commands_that_read_the_committed_results_run(command, tmp_path):
    argv = argv_of(command) or []
    if "--out" in argv:  # written into a temporary folder, never into the checkout
        argv[argv.index("--out") + 1] = str(tmp_path / Path(argv[argv.index("--out") + 1]).name)
    done = _run(argv, REPO)
    assert done.returncode == 0, done.stderr


def test_read_only_commands_are_found():
    assert any("--check" in c for c in READ_ONLY_COMMANDS) and any(" score " in c for c in READ_ONLY_COMMANDS)
    assert any(" export " in c for c in READ_ONLY_COMMANDS)


# ---- numbers about the committed results -----------------------------------------------------------


@pytest.fixture(scope="module")
def frame():
    from evl_bench.results import load

    return load(RESULTS)


def _doc(name: str) -> str:
    return (REPO / "docs" / name).read_text()


def _find(pattern: str, text: str, where: str, flat: bool = True) -> re.Match[str]:
    """The first match of ``pattern`` in ``text`` (``flat``: with every run of white space, line breaks
    included, read as one space)."""
    m = re.search(pattern, re.sub(r"\s+", " ", text) if flat else text)
    assert m, (
        f"{where}: no text matches {pattern!r}; the docs changed, update the docs and this test together"
    )
    return m


def _int(s: str) -> int:
    return int(s.replace(",", ""))


def test_results_as_data_quotes_the_committed_results(frame):
    from evl_bench.results import score_matrix

    text = _doc("results-as-data.md")
    assert _int(
        _find(r"len\(df\) # ([\d,]+) episodes in the committed results", text, "len").group(1)
    ) == len(frame)
    test = frame[(frame.task_id == "evl/FixedSteps-v0") & (frame.split == "test")]
    m = score_matrix(test)
    shape = _find(r"final mIoU: \((\d+), (\d+)\)", text, "score_matrix").groups()
    assert tuple(map(int, shape)) == m.shape
    head = _find(r"# agent +(.+?)\n# episode *\n((?:# +\d+ .+\n)+)", text, "head(3)", flat=False)
    agents = head.group(1).split()
    rows = [line[1:].split() for line in head.group(2).splitlines()]
    quoted = {(int(r[0]), a): float(v) for r in rows for a, v in zip(agents, r[1:], strict=True)}
    assert quoted == {(e, a): round(float(m.loc[e, a]), 3) for e, a in quoted} and len(quoted) == 9
    runs = _find(r"# \{agent: \((\d+), 1\) array\}", text, "rliable_scores").group(1)
    assert int(runs) == len(m.dropna())
    assert _int(_find(r"--out episodes\.csv +# all ([\d,]+) episodes", text, "export").group(1)) == len(frame)
    v2 = _find(r"Of the ([\d,]+) committed records, ([\d,]+) are schema 2 and have a map: challenge round 1's\s+"
               r"(\d+)", text, "schema 2")  # fmt: skip
    round1 = frame[frame.split == "challenge:round-1"]
    assert (_int(v2.group(1)), _int(v2.group(2)), int(v2.group(3))) == (
        len(frame),
        int((frame.schema_version == 2).sum()),
        len(round1),
    )
    ep = round1[(round1.agent == "rl-full-51k-sampled") & (round1.episode == 3)].iloc[0]
    said = _find(r"annotating (\d+) views and collecting (\d+), and bumps\s+into walls (\d+) times in (\d+) steps"
                 r" \(the round's table: ([\d.]+) collisions per episode against Bounce's\s+([\d.]+)\)", text, "map")  # fmt: skip
    mean = round1.groupby("agent")["n_collisions"].mean()
    assert [float(x) for x in said.groups()] == [
        ep.n_annotations, ep.n_collects, ep.n_collisions, ep.n_steps,
        round(mean["rl-full-51k-sampled"], 1), round(mean["bounce"], 1),
    ]  # fmt: skip


def test_every_trajectory_command_in_the_docs_names_an_episode_with_a_path(frame):
    from evl_bench.results.trajectory import find_record, trajectory_of
    from evl_bench.scoring.leaderboard import load_results

    records, _ = load_results(RESULTS)
    maps = [argv_of(c) for _, _, c in COMMANDS if (a := argv_of(c)) and a[0] == "trajectory"]
    assert len(maps) >= 2
    for argv in maps:
        assert argv is not None
        opt = {k: argv[argv.index(k) + 1] for k in ("--results", "--agent", "--task", "--split", "--episode")}
        if opt["--results"] != "results":
            continue
        record = find_record(records, opt["--agent"], opt["--task"], opt["--split"], int(opt["--episode"]))
        trajectory_of(record)  # raises NoPath for a schema-1 record


def test_the_leaderboard_doc_quotes_the_committed_results(frame):
    from evl_bench.scoring.leaderboard import load_results
    from evl_bench.scoring.tables import sections, summarize

    text = _doc("leaderboard.md")
    said = _find(
        r"Of the ([\d,]+) committed\s+records under `results/`, ([\d,]+) are schema 2", text, "schema 2"
    )
    assert (_int(said.group(1)), _int(said.group(2))) == (len(frame), int((frame.schema_version == 2).sum()))
    mixed = _find(r"counts\s+each, e\.g\. `([^`]+)`", text, "mixed isolation").group(1)
    assert f"| {mixed} |" in (RESULTS / "LEADERBOARD.md").read_text()
    records, _ = load_results(RESULTS)
    table = summarize(sections(records)[("evl/FixedSteps-v0", "challenge:round-1")], n_boot=10).set_index(
        "Method"
    )
    round1 = _find(r"On the hidden houses the RL agent \((\S+) mIoU with (\S+) annotations\) ties with Bounce "
                   r"\((\S+) with (\S+)\)\s+and Rotate \((\S+) with (\S+)\); the frontier agent \((\S+), depth and "
                   r"pose\).*?the space filler with the floor plan \((\S+)\)", text, "round 1")  # fmt: skip
    got = table[["mIoU", "#Annotate"]]
    assert [float(x) for x in round1.groups()] == [
        round(got.loc["rl-full-51k-sampled", "mIoU"], 3), round(got.loc["rl-full-51k-sampled", "#Annotate"], 1),
        round(got.loc["bounce", "mIoU"], 3), round(got.loc["bounce", "#Annotate"], 1),
        round(got.loc["rotate", "mIoU"], 3), round(got.loc["rotate", "#Annotate"], 1),
        round(got.loc["frontier", "mIoU"], 3), round(got.loc["space-filler", "mIoU"], 3),
    ]  # fmt: skip
    assert int(_find(r"\. (\d+) episodes, [\d.]+ h of episode time", text, "round 1").group(1)) == int(
        table["ok"].sum()
    )
    houses, starts, per_agent = map(
        int, _find(r"(\d+) hidden\s+houses x (\d+) starts = (\d+) episodes", text, "round 1").groups()
    )
    r1 = frame[frame.split == "challenge:round-1"]
    assert (
        (houses, houses * starts)
        == (r1.house_seed.nunique(), per_agent)
        == (r1.house_seed.nunique(), int(r1.groupby("agent").size().max()))
    )


def test_the_leaderboard_doc_describes_the_committed_figures():
    from PIL import Image

    text = _doc("leaderboard.md")
    said = _find(
        r"The PNGs \((\d+)-(\d+) px wide, 100 dpi, 256-colour palette, no metadata; (\d+)-(\d+) KB",
        text,
        "PNGs",
    )
    w0, w1, k0, k1 = map(int, said.groups())
    pngs = sorted((RESULTS / "curves").glob("*.png"))
    assert len(pngs) == 10
    for p in pngs:
        with Image.open(p) as im:
            assert w0 <= im.width <= w1 and im.mode == "P", p.name
        assert k0 * 1000 <= p.stat().st_size <= k1 * 1000, p.name


def test_the_report_doc_quotes_the_committed_results(frame):
    from evl_bench.env.tasks import get_task

    text = _doc("report.md")
    said = _find(r"For the committed results \(([\d,]+) records, of which ([\d,]+) are schema 2: challenge round 1's"
                 r" (\d+) and ([\d,]+)\s+others; (\d+) houses\)", text, "counts")  # fmt: skip
    houses = {(get_task(t).house_size, int(s)) for t, s in zip(frame.task_id, frame.house_seed, strict=True)}
    v2 = int((frame.schema_version == 2).sum())
    n1 = int((frame.split == "challenge:round-1").sum())
    assert [_int(x) for x in said.groups()] == [len(frame), v2, n1, v2 - n1, len(houses)]
    splits = frame.groupby(["task_id", "split"]).ngroups
    agent_splits = frame.groupby(["task_id", "split", "agent"]).ngroups
    agents = frame["agent"].nunique()
    scored_v2 = int(((frame.schema_version == 2) & frame.status.isin(["ok", "agent_error"])).sum())
    build = _find(r"first build, with rendering \(([\d,]+) trajectory maps, (\d+) house sheets, the figures of (\d+)"
                  r" task splits and of (\d+) agents in them\) \| [^|]+ \| [^|]+ \(([\d,]+) pages",
                  text, "first build")  # fmt: skip
    pages = 1 + splits + agents + len(frame) + len(houses)
    assert [_int(x) for x in build.groups()] == [scored_v2, len(houses), splits, agent_splits, pages]
    assert _int(
        _find(r"the episode pages\s+\(\S+ MB: ([\d,]+) pages", text, "episode pages").group(1)
    ) == len(frame)
