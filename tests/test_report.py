"""``evl-bench report``: file names and escaping, a small site's pages and links, the image cache, the
output folder's safety, and the site of the committed results (built without rendering; every
internal link resolves). The pages in a real browser: tests/test_report_browser.py."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from report_site import HOSTILE, V1_AGENT, broken_links, links_of, site_records, table_rows

from evl_bench.cli import main
from evl_bench.report.html import _ticks, curve_svg, esc, inline, slug, table
from evl_bench.report.site import agent_page, build_site, episode_page
from evl_bench.results import load
from evl_bench.scoring.palette import short_name

REPO = Path(__file__).resolve().parents[1]
TINY = "evl/TinyFixedSteps-v0"


def test_slugs_keep_plain_names_and_make_any_other_safe_and_unique():
    assert slug("rl-full-51k-sampled") == "rl-full-51k-sampled" and slug("v1.2_x") == "v1.2_x"
    for name in ("../../etc/passwd", "challenge:round-1", HOSTILE, "a/b", "", "...", "x" * 65):
        assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", slug(name)), name
    assert slug("../../etc/passwd").startswith("etc_passwd-")
    assert slug("a/b") != slug("a:b") and slug("a b") != slug("a_b")


def test_escaping_code_spans_and_cells():
    assert esc('<a href="x">') == "&lt;a href=&quot;x&quot;&gt;"
    assert inline("hash `<b>` and `x`") == "hash <code>&lt;b&gt;</code> and <code>x</code>"
    html = table(["Rank", "mIoU", "Version"], [["2=", "0.328 [0.261, 0.397]", "0.1.0 (d28a4)"]])
    assert '<td class="num">2=</td>' in html and "<td>0.1.0 (d28a4)</td>" in html
    assert '<td class="num">0.328<br><span class="ci">[0.261, 0.397]</span></td>' in html


def test_curve_ticks_are_round_integers():
    assert _ticks(12) == [0, 2, 4, 6, 8, 10, 12]
    assert _ticks(256) == [0, 50, 100, 150, 200, 250] and _ticks(100) == [0, 20, 40, 60, 80, 100]
    assert _ticks(1) == [0, 1]


def test_the_curve_is_a_step_function_held_to_the_last_step():
    pts = [
        {"step": 0, "n_ann": 0, "miou": 0.0, "acc": 0.5},
        {"step": 10, "n_ann": 1, "miou": 1.0, "acc": 1.0},
    ]
    svg = curve_svg(pts, width=144, height=144)  # plot area 10..54 x 10..110 (see the margins)
    miou = re.search(r'<polyline points="([^"]+)" fill="none" stroke="#0b5cad"', svg).group(1)
    assert miou == "44.0,110.0 53.6,110.0 53.6,10.0 54.0,10.0"  # 0 until step 10, then 1 (held a little)
    assert "final 1.000" in svg and svg.count('stroke="#d97706"') == 2  # one annotation tick + the legend's
    assert "no measurement" in curve_svg([])


@pytest.fixture(scope="module")
def small_site(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "site"
    built = build_site(site_records(), out, render=False, n_boot=50)
    return out, built


def test_every_page_exists_and_every_link_resolves(small_site):
    out, built = small_site
    pages = {p.relative_to(out).as_posix() for p in out.rglob("*.html")}
    assert built.pages == len(pages) == 1 + 1 + 2 + 3 + 6  # index, task split, houses, agents, episodes
    assert episode_page(TINY, "val", V1_AGENT, 1) in pages and agent_page(HOSTILE) in pages
    assert broken_links(out) == []
    index = links_of(out / "index.html")
    assert agent_page("bounce") in index and "tasks/evl__TinyFixedSteps-v0__val.html" in index
    episode = links_of(out / episode_page(TINY, "val", "bounce", 0))  # links back up and across
    assert {"../index.html", "../agents/bounce.html", "../houses/tiny-2000.html",
            "../tasks/evl__TinyFixedSteps-v0__val.html", f"../{episode_page(TINY, 'val', 'bounce', 1)}",
            f"../{episode_page(TINY, 'val', V1_AGENT, 0)}"} <= set(episode)  # fmt: skip
    house = links_of(out / "houses" / "tiny-2000.html")
    assert f"../{episode_page(TINY, 'val', V1_AGENT, 0)}" in house and "../agents/bounce.html" in house


def test_a_hostile_agent_name_is_text_everywhere(small_site):
    out, _ = small_site
    for page in out.rglob("*.html"):
        text = page.read_text()
        assert "<script>document" not in text and "<img src=x" not in text, page
        assert text.count("<script") == 1  # the site's own report.js
    assert "&lt;script&gt;document.title=&quot;pwned&quot;" in (out / "index.html").read_text()


def test_schema_1_episodes_say_they_hold_no_path_and_v2_ones_that_they_were_not_rendered(small_site):
    out, _ = small_site
    v1 = (out / episode_page(TINY, "val", V1_AGENT, 0)).read_text()
    assert "records of schema 1 hold no path" in v1 and "<img" not in v1 and "<svg" in v1
    v2 = (out / episode_page(TINY, "val", "bounce", 0)).read_text()
    assert "built with --no-render" in v2 and "Annotate at steps" in v2


def test_a_rebuild_draws_only_what_changed_and_drops_stale_images(small_site, tmp_path):
    out, first = small_site
    site = tmp_path / "site"
    build_site(site_records(), site, render=False, n_boot=50)
    again = build_site(site_records(), site, render=False, n_boot=50)
    assert again.images_drawn == 0 and again.images_reused == first.images_drawn and again.images_pruned == 0
    fewer = [d for d in site_records() if d["agent"] != V1_AGENT]
    smaller = build_site(fewer, site, render=False, n_boot=50)
    # the split's figures and the v1 agent's curves change or go; house plans and the others' curves stay
    assert smaller.images_pruned > 0 and smaller.images_reused >= 4
    assert not (site / agent_page(V1_AGENT)).exists() and broken_links(site) == []


def test_the_report_never_writes_into_a_folder_it_did_not_make(tmp_path, capsys):
    other = tmp_path / "docs"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    results = str(Path(__file__).parent / "data" / "results-v2")
    assert main(["report", "--results", results, "--out", str(other), "--no-render", "--n-boot", "20"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did not make" in err and (other / "notes.txt").read_text() == "mine"
    assert main(["report", "--results", str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 2
    assert "no such results directory" in capsys.readouterr().err


def test_the_committed_results_build_into_a_site_whose_links_all_resolve(tmp_path):
    """CI builds the committed results' report (without rendering: a full build renders 72 trajectory
    maps and 35 houses, docs/report.md) and checks it: one page per record, every link resolves,
    and the index holds the leaderboard's rows."""
    out = tmp_path / "site"
    cmd = [sys.executable, "-m", "evl_bench.cli", "report", "--results", str(REPO / "results"), "--out", str(out),
           "--no-render", "--n-boot", "100"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert broken_links(out) == []
    # the leaderboard's rows: the same agents with the same means (the intervals resample fewer times here)
    md = [line.split(" | ") for line in (REPO / "results" / "LEADERBOARD.md").read_text().splitlines()
          if line.startswith("| ") and not line.startswith(("| Rank", "| Status", "| ---"))]  # fmt: skip
    html_rows = table_rows((out / "index.html").read_text(), after='id="leaderboard"', before='id="splits"')
    assert len(md) == len(html_rows) > 30

    def shown(cell: str) -> str:  # the report shortens a long name, not what follows it
        name = cell.removesuffix(" (verified by replay)")
        return short_name(name) + cell[len(name) :]

    assert sorted((shown(r[1]), r[2].split()[0]) for r in md) == sorted(
        (r[1], r[2].split("[")[0]) for r in html_rows
    )
    n_records = len(load(REPO / "results"))
    assert len(list((out / "episodes").glob("*.html"))) == n_records > 1000


# ---- what the pages say about agents, without host paths ----------------------------------------


def test_agent_references_are_shown_without_the_folders_they_were_loaded_from():
    from evl_bench.report.describe import agent_kind, episode_ranges, shown_reference

    assert (
        shown_reference("/tmp/evl-evaluate-wfnizqfp/venv/agent/bounce.py:BounceAgent")
        == "bounce.py:BounceAgent"
    )
    assert shown_reference("/tmp/evl-evaluate-4g9lbrbf/venv/agent/rl_agent.py") == "rl_agent.py"
    assert shown_reference("C:\\Users\\me\\agent.py:A") == "agent.py:A"
    assert (
        shown_reference("bounce") == "bounce"
        and shown_reference("my_pkg.agent:MyAgent") == "my_pkg.agent:MyAgent"
    )
    assert shown_reference(None) == "–"
    assert agent_kind("/x/y/bounce.py:BounceAgent", "submission") == (
        "the agent file bounce.py (class BounceAgent), from a challenge submission"
    )
    assert agent_kind("my_pkg.agent:MyAgent") == "the class MyAgent of the module my_pkg.agent"
    assert agent_kind("bounce").startswith("the installed agent bounce")
    assert episode_ranges([3, 0, 1, 2, 7, 9, 8]) == "0-3,7-9" and episode_ranges([5]) == "5"


def test_each_agent_page_gives_the_command_that_runs_its_row_again(make_record):
    from evl_bench.report.describe import describe_agent, reproduce_command

    sub = [make_record(e, agent="bounce", agent_ref="/tmp/evl-evaluate-x/venv/agent/bounce.py:BounceAgent",
                       agent_identity={"name": "bounce", "version": "0.1.0", "source": "submission",
                                       "sha256": "sha256:63fc061c0e08dd945ef3"}).to_dict() for e in range(12)]  # fmt: skip
    command, needs = reproduce_command("evl/FixedSteps-v0", "challenge:round-1", sub)
    assert command == (
        "evl-bench run --agent bounce.py:BounceAgent --task evl/FixedSteps-v0 --split challenge:round-1 "
        "--episodes 0-11"
    )
    assert (
        needs == "run it in the folder that holds bounce.py (its code: sha256 63fc061c0e08...)"
        and "/tmp" not in needs
    )
    rl = [
        make_record(e, agent="rl-full-51k-sampled", agent_ref="rl-agent-sampled").to_dict()
        for e in (0, 1, 2, 5)
    ]
    command, needs = reproduce_command("evl/FixedSteps-v0", "val", rl)
    assert command.endswith("--agent rl-agent-sampled --task evl/FixedSteps-v0 --split val --episodes 0-2,5")
    assert "EVL_RL_CHECKPOINT" in needs
    assert "names itself rl-full-51k-sampled" in describe_agent("rl-full-51k-sampled", rl)
    hostile = [make_record(0, agent="x", agent_ref="a b;rm -rf ~").to_dict()]
    assert (
        reproduce_command("evl/FixedSteps-v0", "val", hostile)[0]
        .split("--agent ")[1]
        .startswith("'a b;rm -rf ~'")
    )


def test_the_report_names_its_own_command_without_absolute_paths(tmp_path):
    from evl_bench.report.commands import report_command, shown_path

    assert shown_path("results") == "results" and shown_path(str(tmp_path / "r"), cwd=tmp_path) == "r"
    assert shown_path("/somewhere/else/results", cwd=tmp_path) == "results"
    assert report_command(str(tmp_path / "results"), [str(tmp_path / "b.tar.gz")], cwd=tmp_path) == (
        "evl-bench report --results results --bundle b.tar.gz"
    )


def test_no_page_shows_a_host_path_and_the_index_leads_with_a_table_per_split(tmp_path):
    recs = [
        {**d, "agent_ref": "/tmp/evl-evaluate-abc/venv/agent/bounce.py:BounceAgent"} for d in site_records()
    ]
    out = tmp_path / "site"
    build_site(recs, out, render=False, n_boot=20, command="evl-bench report --results results")
    for page in out.rglob("*.html"):
        assert "/tmp/" not in page.read_text(), page
    agent = (out / agent_page("bounce")).read_text()
    assert "bounce.py:BounceAgent" in agent and "evl-bench run --agent bounce.py:BounceAgent" in agent
    index = (out / "index.html").read_text()
    assert "Generated by <code>evl-bench report --results results</code>" in index
    head = index[: index.index('id="leaderboard"')]  # before the leaderboard and its prose
    rows = table_rows(head, after='class="summaries"')
    assert (
        [r[0] for r in rows] == ["1=", "1=", "3"]
        and rows[2][1] == V1_AGENT
        and rows[0][2].startswith("0.050 [")
    )
    assert f'title="{esc(HOSTILE)}"' in head and "isolation" not in head.lower()


def test_the_house_sheet_puts_the_classes_legend_under_its_plan():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from evl_bench.world.draw import plot_plan
    from evl_bench.world.house import generate_house

    spec = generate_house(2000, size="tiny")
    fig = plt.figure(figsize=(14, 8))
    plan, views = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)  # the sheet's layout: views to the right
    plot_plan(plan, spec, legend="below")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legend = plan.get_legend().get_window_extent(renderer)
    assert (
        not legend.overlaps(views.get_window_extent(renderer))
        and legend.y1 < plan.get_window_extent(renderer).y0
    )
    assert {t.get_text() for t in plan.get_legend().get_texts()} >= {"wall", "floor"}
    plt.close(fig)
