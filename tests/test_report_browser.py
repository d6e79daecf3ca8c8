"""The report in a real browser: headless Chromium (Debian's ``chromium``) driven by Selenium through
Debian's ``chromium-driver``, opening the pages by ``file://``. No console errors, tables that hold
the records, every image loaded, sorting by a click, a hostile agent name shown as text; screenshots
go to pytest's temporary folder (the path is printed; ``-s`` shows it).

``scripts/setup.sh`` installs the browser; without it these tests fail and say how to install it.
``EVL_SKIP_BROWSER=1`` skips them (a machine where the browser cannot be installed).

The slow test builds the committed results' site (without rendering) and checks that its index leads
with the numbers at a 1300 x 1000 window; with ``EVL_UPDATE_SCREENSHOT=1`` it writes that first
screen to docs/report_screenshot.png (docs/report.md)::

    EVL_UPDATE_SCREENSHOT=1 .venv/bin/python -m pytest -m slow tests/test_report_browser.py -k committed
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from report_site import HOSTILE, V1_AGENT, site_records

from evl_bench.report.site import agent_page, build_site, episode_page
from evl_bench.scoring.palette import short_name

TINY = "evl/TinyFixedSteps-v0"
REPO = Path(__file__).resolve().parents[1]
FOLD = 1000  # px: the window's height for what a reader sees first
INSTALL = (
    "install it with scripts/setup.sh (apt-get install chromium chromium-driver; pip install -e '.[dev]')"
)


def _browser_paths() -> tuple[str, str]:
    if os.environ.get("EVL_SKIP_BROWSER") == "1":
        pytest.skip("EVL_SKIP_BROWSER=1: the report's browser tests are skipped")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.fail(
            f"the report's browser tests need chromium and chromedriver: {INSTALL}, or set EVL_SKIP_BROWSER=1"
        )
    return chromium, driver


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    chromium, driver = _browser_paths()
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.fail(f"the report's browser tests need selenium: {INSTALL}")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1300,900",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(driver), options=options)
    yield drv
    drv.quit()


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The small site, rendered (trajectory maps and house views: the render device, tiny houses)."""
    out = tmp_path_factory.mktemp("report-browser") / "site"
    build_site(site_records(), out, render=True, n_boot=50)
    return out


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("screenshots")


def _open(browser: Any, page: Path) -> None:
    browser.get_log("browser")  # drop what earlier pages logged
    browser.get(page.as_uri())


def _severe(browser: Any) -> list[str]:
    return [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]


def _images(browser: Any) -> list[tuple[str, int]]:
    return browser.execute_script(
        "return Array.from(document.images).map(function (i) { return [i.src, i.complete ? i.naturalWidth : 0]; });"
    )


def _shot(browser: Any, shots: Path, name: str) -> Path:
    browser.execute_script("window.scrollTo(0, 0)")
    height = browser.execute_script("return document.documentElement.scrollHeight")
    browser.set_window_size(1300, min(max(height, 600), 4000))
    path = shots / f"{name}.png"
    assert browser.save_screenshot(str(path)) and path.stat().st_size > 10_000
    print(f"screenshot: {path}")
    browser.set_window_size(1300, 900)
    return path


def _column(browser: Any, table: Any, name: str) -> list[str]:
    heads = [th.text.strip() for th in table.find_elements("css selector", "thead th")]
    j = heads.index(name)
    return [
        tr.find_elements("css selector", "td")[j].text
        for tr in table.find_elements("css selector", "tbody tr")
    ]


def test_the_index_shows_the_leaderboard_of_the_records_and_sorts_it(browser, site, shots):
    records = site_records()
    _open(browser, site / "index.html")
    assert _severe(browser) == []
    assert browser.title == "evl-bench report"
    board = browser.find_element("css selector", "#leaderboard table.sortable")
    methods = _column(browser, board, "Method")
    # one row per agent, names as text: short where long, the whole name on hover
    assert sorted(methods) == sorted({short_name(d["agent"]) for d in records})
    long = board.find_element("css selector", "a[title]")
    assert long.get_attribute("title") == HOSTILE and long.text == short_name(HOSTILE) != HOSTILE
    methods = [{short_name(a): a for a in {d["agent"] for d in records}}[m] for m in methods]
    miou = dict(zip(methods, _column(browser, board, "mIoU"), strict=True))
    for agent in ("bounce", V1_AGENT):
        mean = statistics.mean(d["metrics"]["miou"] for d in records if d["agent"] == agent)
        assert miou[agent].split()[0] == f"{mean:.3f}" and miou[agent].split()[1].startswith("[")
    assert [c.split(" / ")[0] for c in _column(browser, board, "Episodes (ok / errors)")] == ["2"] * 3
    header = next(th for th in board.find_elements("css selector", "thead th") if th.text.strip() == "mIoU")
    header.click()
    up = [float(c.split()[0]) for c in _column(browser, board, "mIoU")]
    assert up == sorted(up) and _column(browser, board, "Method")[0] == V1_AGENT  # its mIoU is halved
    header.click()
    down = [float(c.split()[0]) for c in _column(browser, board, "mIoU")]
    assert down == sorted(down, reverse=True) and _column(browser, board, "Method")[-1] == V1_AGENT
    name = next(th for th in board.find_elements("css selector", "thead th") if th.text.strip() == "Method")
    name.click()
    assert _column(browser, board, "Method") == sorted(short_name(m) for m in methods)
    assert _severe(browser) == []
    _shot(browser, shots, "index")


def _first_screen(browser: Any, shots: Path, name: str) -> Path:
    """A screenshot of what a 1300 x 1000 viewport shows first."""
    browser.set_window_size(1300, FOLD)
    chrome = browser.execute_script("return window.outerHeight - window.innerHeight")
    browser.set_window_size(1300, FOLD + chrome)
    browser.execute_script("window.scrollTo(0, 0)")
    path = shots / f"{name}-first-screen.png"
    assert browser.save_screenshot(str(path))
    print(f"screenshot: {path}")
    return path


def _leads_with_numbers(browser: Any) -> None:
    """The index's first table of numbers lies above the fold, and none of its rows wraps."""
    inner = browser.execute_script("return window.innerHeight")
    first = browser.find_element("css selector", ".summaries table.summary")
    box = browser.execute_script("return arguments[0].getBoundingClientRect().toJSON()", first)
    assert box["top"] < inner and box["bottom"] <= inner, (box, inner)
    heights = browser.execute_script(
        "return Array.from(document.querySelectorAll('.summaries tr')).map(r => r.getBoundingClientRect().height)"
    )
    assert heights and max(heights) < 1.6 * min(heights), "a row of the index's tables wraps"
    boxes = browser.execute_script(
        "return Array.from(document.querySelectorAll('.summaries table')).map(e => e.getBoundingClientRect().toJSON())"
    )
    for i, p in enumerate(boxes):  # the tables stand side by side or below each other, never on each other
        for q in boxes[i + 1 :]:
            apart = (
                p["right"] <= q["left"]
                or q["right"] <= p["left"]
                or p["bottom"] <= q["top"]
                or q["bottom"] <= p["top"]
            )
            assert apart, (p, q)
    assert browser.execute_script("return document.documentElement.scrollWidth <= window.innerWidth")
    lead = browser.find_element("css selector", "p.lead").text
    assert len(lead.split()) < 50, "the index opens with a long paragraph"


def test_the_index_leads_with_a_compact_table_per_task_split(browser, site, shots):
    _open(browser, site / "index.html")
    _first_screen(browser, shots, "index")
    _leads_with_numbers(browser)
    summary = browser.find_element("css selector", ".summaries table.summary")
    assert [th.text.strip() for th in summary.find_elements("css selector", "thead th")] == [
        "Rank", "Agent", "mIoU", "#Annotate"
    ]  # fmt: skip
    rows = {
        r.find_elements("css selector", "td")[1].text: r.text
        for r in summary.find_elements("css selector", "tbody tr")
    }
    assert set(rows) == {short_name(a) for a in {d["agent"] for d in site_records()}}
    assert summary.find_element("css selector", "a[title]").get_attribute("title") == HOSTILE
    assert _severe(browser) == []
    browser.set_window_size(1300, 900)


@pytest.mark.slow
def test_the_committed_results_index_leads_with_its_numbers(browser, shots, tmp_path):
    """The committed results' site (built without rendering): the first table of numbers above the fold
    at 1000 px, no row wrapping; with EVL_UPDATE_SCREENSHOT=1 its first screen becomes
    docs/report_screenshot.png."""
    out = tmp_path / "site"
    cmd = [sys.executable, "-m", "evl_bench.cli", "report", "--results", "results", "--out", str(out),
           "--no-render", "--n-boot", "100"]  # fmt: skip
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    _open(browser, out / "index.html")
    assert _severe(browser) == []
    shot = _first_screen(browser, shots, "committed-index")
    _leads_with_numbers(browser)
    assert len(browser.find_elements("css selector", ".summaries table.summary")) == 5
    text = browser.find_element("tag name", "body").text
    assert "Generated by evl-bench report --results results " in text and "/tmp" not in text
    if os.environ.get("EVL_UPDATE_SCREENSHOT") == "1":
        shutil.copyfile(shot, REPO / "docs" / "report_screenshot.png")
    browser.set_window_size(1300, 900)


def test_an_episode_page_shows_its_map_its_numbers_and_its_curve(browser, site, shots):
    d = site_records()[0]
    _open(browser, site / episode_page(TINY, "val", "bounce", 0))
    assert _severe(browser) == []
    imgs = _images(browser)
    assert len(imgs) == 1 and "trajectory" in imgs[0][0] and all(w > 0 for _, w in imgs), imgs
    text = browser.find_element("tag name", "body").text
    assert f"{d['metrics']['miou']:.3f}" in text and f"{d['n_steps']}, {d['n_annotations']}, " in text
    assert browser.find_elements("css selector", "svg polyline")
    _first_screen(browser, shots, "episode-v2")
    browser.set_window_size(1300, 900)
    _shot(browser, shots, "episode-v2")
    browser.find_element("link text", "house 2000").click()  # the links lead where they say
    assert browser.title == "house 2000" and _severe(browser) == []
    assert all(w > 0 for _, w in _images(browser)) and len(_images(browser)) == 1
    _shot(browser, shots, "house")


def test_a_schema_1_episode_says_it_holds_no_path(browser, site, shots):
    _open(browser, site / episode_page(TINY, "val", V1_AGENT, 1))
    assert _severe(browser) == [] and _images(browser) == []
    assert "records of schema 1 hold no path" in browser.find_element("tag name", "body").text
    _shot(browser, shots, "episode-v1")


@pytest.mark.parametrize("page", ["agent", "task"])
def test_every_image_of_the_other_pages_loads(browser, site, shots, page):
    path = site / (agent_page("bounce") if page == "agent" else "tasks/evl__TinyFixedSteps-v0__val.html")
    _open(browser, path)
    assert _severe(browser) == []
    imgs = _images(browser)
    assert imgs and all(w > 0 for _, w in imgs), imgs
    if page == "task":
        _first_screen(browser, shots, page)
        browser.set_window_size(1300, 900)
    _shot(browser, shots, page)


def test_a_hostile_agent_name_stays_text(browser, site):
    _open(browser, site / agent_page(HOSTILE))
    assert _severe(browser) == []  # the <img onerror> would log a failed load of "x"
    assert browser.title == HOSTILE and browser.find_element("tag name", "h1").text == HOSTILE
    assert browser.execute_script("return document.scripts.length") == 1  # report.js alone
