"""A small report site for the report's tests (imported by name: tests/ is on sys.path).

Its records: the committed v2 records of the tiny task (bounce, val 0-1), the same episodes as
schema-1 records of an agent whose mIoU is halved (``V1_AGENT``: no path), and the same as v2 records
of an agent with a hostile name (``HOSTILE``: markup that would run if a page did not escape it).
"""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlsplit

V2_FILE = Path(__file__).parent / "data" / "results-v2" / "evl__TinyFixedSteps-v0" / "bounce" / "val.jsonl"
V1_AGENT = "bounce-v1"
HOSTILE = '<script>document.title="pwned"</script><img src=x onerror=alert(1)>'
V2_ONLY = ("actions", "poses", "start_pose", "annotated_steps", "collected_steps", "agent_identity",
           "round", "tag")  # fmt: skip


def _halved(d: dict[str, Any]) -> dict[str, Any]:
    curve = [{**p, "miou": p["miou"] / 2} for p in d["curve"]]
    return {**d, "curve": curve, "metrics": {**d["metrics"], "miou": d["metrics"]["miou"] / 2}}


def site_records() -> list[dict[str, Any]]:
    bounce = [json.loads(line) for line in V2_FILE.read_text().splitlines()]
    v1 = [{**{k: v for k, v in _halved(d).items() if k not in V2_ONLY}, "agent": V1_AGENT, "schema_version": 1}
          for d in bounce]  # fmt: skip
    hostile = [
        {**d, "agent": HOSTILE, "agent_identity": {**d["agent_identity"], "name": HOSTILE}} for d in bounce
    ]
    return bounce + v1 + hostile


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.targets: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("href", "src") and value is not None:
                self.targets.append(value)


def links_of(page: Path) -> list[str]:
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser.targets


def broken_links(out: Path) -> list[str]:
    """Every href / src of every page that does not name a file of the site (``page -> target``);
    any link that leaves the site (a scheme, a host or an absolute path) counts as broken."""
    bad = []
    for page in sorted(out.rglob("*.html")):
        for target in links_of(page):
            parts = urlsplit(target)
            if parts.scheme or parts.netloc or target.startswith("/"):
                bad.append(f"{page.relative_to(out)} -> {target} (leaves the site)")
                continue
            if not parts.path:
                continue  # "#anchor" on the same page
            if not (page.parent / unquote(parts.path)).resolve().is_file():
                bad.append(f"{page.relative_to(out)} -> {target}")
    return bad


class _Rows(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self.cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "tr":
            self.rows.append([])
        elif tag == "td":
            self.cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self.cell is not None:
            self.rows[-1].append("".join(self.cell).strip())
            self.cell = None

    def handle_data(self, data: str) -> None:
        if self.cell is not None:
            self.cell.append(data)


def table_rows(text: str, after: str = "", before: str | None = None) -> list[list[str]]:
    """The body rows (cells' text) of every table in ``text`` between the markers ``after`` and ``before``."""
    start = text.index(after)
    part = text[start : text.index(before, start) if before else None]
    parser = _Rows()
    parser.feed(part)
    return [r for r in parser.rows if r]
