"""HTML building blocks of the report: escaping, file names, page frame, tables, the leaderboard's blocks
and an episode's curve as inline SVG. Pure functions of their arguments (strings in, strings out).

Every string that comes from a record goes through :func:`esc` (agent names come from plugins that
need not be friendly); file names go through :func:`slug`, which keeps only ``[A-Za-z0-9._-]``.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from evl_bench.scoring.leaderboard import Block, Comment, Heading, Paragraph, Table
from evl_bench.scoring.palette import short_name
from evl_bench.scoring.text import html_text

#: Shared by every page (``assets/report.css``); system fonts only, nothing fetched.
CSS = """\
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       margin: 0 auto; padding: 0 24px 48px; max-width: 1400px; color: #1b1f24; }
nav.crumbs { padding: 10px 0; border-bottom: 1px solid #d0d7de; margin-bottom: 8px; font-size: 13px; }
nav.crumbs a { text-decoration: none; }
h1 { font-size: 22px; margin: 14px 0 8px; } h2 { font-size: 18px; margin: 26px 0 6px; }
h3 { font-size: 16px; margin: 20px 0 6px; } h4 { font-size: 14px; margin: 14px 0 4px; }
p { max-width: 110ch; } code { font-size: 12px; background: #f3f4f6; padding: 0 3px; border-radius: 3px; }
a { color: #0b5cad; }
.wide { overflow-x: auto; }
table { border-collapse: collapse; font-size: 12.5px; margin: 4px 0 12px; }
th, td { border: 1px solid #d0d7de; padding: 3px 7px; text-align: left; vertical-align: top; }
th { background: #f3f4f6; min-width: 3em; }
table.sortable th { cursor: pointer; user-select: none; }
table.sortable th::after { content: " \\2195"; color: #8c959f; }
table.sortable th[data-dir="asc"]::after { content: " \\2191"; color: #1b1f24; }
table.sortable th[data-dir="desc"]::after { content: " \\2193"; color: #1b1f24; }
tbody tr:nth-child(even) { background: #f9fafb; }
.ci { color: #57606a; font-size: 11px; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
table.facts th { text-align: right; background: none; border: none; color: #57606a; font-weight: normal; }
table.facts td { border: none; }
img { max-width: 100%; height: auto; border: 1px solid #eaeef2; }
.figs { display: flex; flex-wrap: wrap; gap: 8px; align-items: flex-start; }
.figs img { width: calc(50% - 6px); min-width: 420px; }
.note { color: #57606a; border-left: 3px solid #d0d7de; padding-left: 8px; }
.chips a { display: inline-block; margin: 0 6px 4px 0; }
.summaries { display: flex; flex-wrap: wrap; align-items: flex-start; gap: 4px 22px; }
.summaries h3 { margin: 8px 0 2px; font-size: 14px; }
table.summary { font-size: 12px; margin: 2px 0 6px; }
table.summary th, table.summary td { padding: 1px 5px; white-space: nowrap; }
table.summary tr.group td { background: #fff; color: #57606a; font-size: 11.5px; border-left: none; border-right: none; }
.lead { color: #57606a; margin: 2px 0 6px; }
.command { white-space: pre-wrap; word-break: break-all; }
svg text { font: 11px system-ui, "DejaVu Sans", sans-serif; fill: #1b1f24; }
"""

#: Click a header to sort its table (numbers by value, then text; a second click reverses).
SORT_JS = """\
document.querySelectorAll("table.sortable th").forEach(function (th) {
  th.addEventListener("click", function () {
    var body = th.closest("table").tBodies[0], col = th.cellIndex;
    var dir = th.dataset.dir === "asc" ? -1 : 1;
    th.parentNode.querySelectorAll("th").forEach(function (h) { delete h.dataset.dir; });
    th.dataset.dir = dir === 1 ? "asc" : "desc";
    function key(row) { var t = row.cells[col].textContent.trim(), n = parseFloat(t); return isNaN(n) ? t : n; }
    Array.from(body.rows).map(function (r) { return [key(r), r]; }).sort(function (a, b) {
      var x = a[0], y = b[0], nx = typeof x === "number", ny = typeof y === "number";
      if (nx !== ny) { return nx ? -1 : 1; }  // text (e.g. "-") after numbers, either way
      return dir * (nx ? x - y : x.localeCompare(y));
    }).forEach(function (p) { body.appendChild(p[1]); });
  });
});
"""

_SAFE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def esc(value: Any) -> str:
    """``value`` as HTML text or attribute value (quotes escaped too; control and bidi characters and
    lone surrogates spelt out, so that any string an agent wrote shows as it is and encodes as UTF-8)."""
    return html_text(value)


def slug(name: str) -> str:
    """A file-name-safe form of ``name``: itself if it is ``[A-Za-z0-9][A-Za-z0-9._-]*`` (at most 64
    characters), else its safe characters and 10 hex digits of its sha256 (so that two names never
    share a file, and ``..`` or ``/`` never reach the file system)."""
    if _SAFE.fullmatch(name):
        return name
    kept = re.sub(r"[^A-Za-z0-9._-]+", "_", name)[:40].strip("._-") or "x"
    return f"{kept}-{hashlib.sha256(name.encode(errors='surrogatepass')).hexdigest()[:10]}"


def inline(text: str) -> str:
    """Escaped text with its markdown `code` spans as ``<code>``."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", esc(text))


def link(href: str, text: Any) -> str:
    return f'<a href="{esc(href)}">{esc(text)}</a>'


def crumbs(parts: Sequence[tuple[str | None, str]]) -> str:
    """A breadcrumb trail: (href or None for the current page, label)."""
    items = [link(h, t) if h is not None else esc(t) for h, t in parts]
    return '<nav class="crumbs">' + " &rsaquo; ".join(items) + "</nav>"


def page(title: str, body: str, root: str, trail: Sequence[tuple[str | None, str]] = ()) -> str:
    """A whole page; ``root`` is the relative path to the site's root (``""`` or ``"../"``)."""
    nav = crumbs([(f"{root}index.html", "evl-bench report"), *trail]) if trail else ""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{esc(title)}</title>\n"
        f'<link rel="stylesheet" href="{root}assets/report.css">\n</head>\n<body>\n'
        f"{nav}\n{body}\n"
        f'<script src="{root}assets/report.js"></script>\n</body>\n</html>\n'
    )


_NUMBER = re.compile(r"-?\d+(\.\d+)?=?")  # 0.328, 12, 2= (a tied rank)
_INTERVAL = re.compile(r"(-?\d+(?:\.\d+)?) (\[[^\]]*\])")  # "0.328 [0.261, 0.397]"


def _numeric(cell: str) -> bool:
    """Whether a cell reads as a number (right-aligned): its first word is one (``12 / 0`` too)."""
    return bool(_NUMBER.fullmatch(cell.split(" ", 1)[0]))


def _cell(text: str) -> str:
    """A cell's HTML: an estimate with its interval on two lines (the interval smaller)."""
    m = _INTERVAL.fullmatch(text)
    if m:
        return f'{esc(m.group(1))}<br><span class="ci">{esc(m.group(2))}</span>'
    return inline(text)


def name_link(href: str | None, name: str) -> str:
    """An agent's name where it has to fit: its short name (``palette.short_name``), the whole name on
    hover (``title``), linked to ``href`` when given."""
    short = short_name(name)
    title = f' title="{esc(name)}"' if short != name else ""
    if href is None:
        return f"<span{title}>{esc(short)}</span>"
    return f'<a href="{esc(href)}"{title}>{esc(short)}</a>'


def summary_table(
    columns: Sequence[str], groups: Sequence[tuple[str | None, Sequence[Sequence[str]]]]
) -> str:
    """A compact table (not sortable) of already escaped HTML cells, its rows in groups each under a
    one-line label (None: no label)."""
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = []
    for label, rows in groups:
        if label is not None and rows:
            body.append(f'<tr class="group"><td colspan="{len(columns)}">{esc(label)}</td></tr>')
        body += ["<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows]
    return f'<table class="summary"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def table(
    columns: Sequence[str],
    rows: Iterable[Sequence[Any]],
    links: Callable[[int, int], str | None] | None = None,
    sortable: bool = True,
    names: Callable[[int, int], str | None] | None = None,
) -> str:
    """An HTML table of strings; ``links(row, col)`` gives a cell's href (None: plain text);
    ``names(row, col)`` the agent whose name a cell shows (written with :func:`name_link`)."""
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = []
    for i, row in enumerate(rows):
        cells = []
        for j, v in enumerate(row):
            text = "" if v is None else str(v)
            href = links(i, j) if links else None
            name = names(i, j) if names else None
            if name is not None and text.startswith(name):  # the name, and what follows it as text
                content = name_link(href, name) + esc(text[len(name) :])
            else:
                content = link(href, text) if href else _cell(text)
            cells.append(f'<td class="num">{content}</td>' if _numeric(text) else f"<td>{content}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    cls = ' class="sortable"' if sortable else ""
    return (
        f'<div class="wide"><table{cls}><thead><tr>{head}</tr></thead>\n<tbody>\n'
        + "\n".join(body)
        + "\n</tbody></table></div>"
    )


def facts(items: Iterable[tuple[str, str]]) -> str:
    """A two-column table of (label, already escaped HTML)."""
    rows = "".join(f"<tr><th>{esc(k)}</th><td>{v}</td></tr>" for k, v in items)
    return f'<table class="facts">{rows}</table>'


def blocks_html(
    blocks: Iterable[Block],
    section_href: Callable[[str, str], str],
    agent_href: Callable[[str], str],
    shift: int = 0,
) -> str:
    """The leaderboard's blocks as HTML: section headings link to their task page, each table's
    ``Method`` (or ``Agent``) cell to the row's agent page; headings move ``shift`` levels down."""
    out = []
    for b in blocks:
        if isinstance(b, Heading):
            level = min(b.level + shift, 6)
            text = link(section_href(*b.section), b.text) if b.section else esc(b.text)
            out.append(f"<h{level}>{text}</h{level}>")
        elif isinstance(b, Paragraph):
            out.append(f"<p>{inline(b.text)}</p>")
        elif isinstance(b, Comment):
            continue
        elif isinstance(b, Table):
            cols = list(b.frame.columns)
            target = next((j for j, c in enumerate(cols) if c in ("Method", "Agent")), None)
            agents = b.agents

            def href(
                i: int, j: int, agents: tuple[str, ...] = agents, target: int | None = target
            ) -> str | None:
                return agent_href(agents[i]) if j == target else None

            def name(
                i: int, j: int, agents: tuple[str, ...] = agents, target: int | None = target
            ) -> str | None:
                return agents[i] if j == target else None

            out.append(table(cols, b.frame.astype(str).values.tolist(), href, names=name))
    return "\n".join(out)


def _ticks(top: int, n: int = 6) -> list[int]:
    """At most ``n`` + 1 round tick values from 0 to ``top``, spaced 1, 2, 5, 10, 20, 50, ..."""
    step = 1
    while top / step > n:
        step = step * 5 // 2 if str(step)[0] == "2" else step * 2
    return list(range(0, top + 1, step))


def curve_svg(points: Sequence[dict[str, Any]], width: int = 620, height: int = 240) -> str:
    """An episode's curve as inline SVG: mIoU (solid) and accuracy (dashed) against steps, each held at
    its last measurement (as the tables read it); a tick on the x axis at every annotation."""
    pts = sorted(points, key=lambda p: p["step"])
    if not pts:
        return '<p class="note">No curve: the episode has no measurement.</p>'
    left, right, top, bottom = 44, 90, 10, 34
    w, h = width - left - right, height - top - bottom
    x_max = max(1, max(p["step"] for p in pts))
    x_end = x_max * 1.04  # room to see the last step's value held

    def x(s: float) -> float:
        return left + w * s / x_end

    def y(v: float) -> float:
        return top + h * (1 - v)

    def path(key: str) -> str:
        xy = []
        for k, p in enumerate(pts):
            if k:
                xy.append((x(p["step"]), y(pts[k - 1][key])))
            xy.append((x(p["step"]), y(p[key])))
        xy.append((x(x_end), y(pts[-1][key])))
        return " ".join(f"{a:.1f},{b:.1f}" for a, b in xy)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img" '
           f'aria-label="mIoU and accuracy against steps">']  # fmt: skip
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        out.append(f'<line x1="{left}" x2="{left + w}" y1="{y(v):.1f}" y2="{y(v):.1f}" stroke="#eaeef2"/>')
        out.append(f'<text x="{left - 6}" y="{y(v) + 4:.1f}" text-anchor="end">{v:g}</text>')
    for t in _ticks(x_max):
        out.append(f'<text x="{x(t):.1f}" y="{top + h + 16}" text-anchor="middle">{t:g}</text>')
    out.append(f'<text x="{left + w / 2:.1f}" y="{height - 3}" text-anchor="middle">step</text>')
    ann = [p["step"] for k, p in enumerate(pts) if k and p["n_ann"] > pts[k - 1]["n_ann"]]
    for s in ann:
        out.append(
            f'<line x1="{x(s):.1f}" x2="{x(s):.1f}" y1="{top + h}" y2="{top + h - 6}" stroke="#d97706"/>'
        )
    out.append(f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#8c959f"/>')
    out.append(f'<polyline points="{path("acc")}" fill="none" stroke="#6b7280" stroke-dasharray="4 3"/>')
    out.append(f'<polyline points="{path("miou")}" fill="none" stroke="#0b5cad" stroke-width="2"/>')
    last, x0 = pts[-1], left + w + 8
    legend = (("miou", "mIoU", "#0b5cad", ""), ("acc", "accuracy", "#6b7280", ' stroke-dasharray="4 3"'))
    for k, (key, label, colour, dash) in enumerate(legend):
        y0 = top + 12 + 30 * k
        out.append(f'<line x1="{x0}" x2="{x0 + 18}" y1="{y0 - 4}" y2="{y0 - 4}" stroke="{colour}"{dash}/>')
        out.append(f'<text x="{x0 + 22}" y="{y0}">{label}</text>')
        out.append(f'<text x="{x0 + 22}" y="{y0 + 13}">final {last[key]:.3f}</text>')
    out.append(f'<line x1="{x0 + 9}" x2="{x0 + 9}" y1="{top + 68}" y2="{top + 74}" stroke="#d97706"/>')
    out.append(f'<text x="{x0 + 22}" y="{top + 76}">Annotate</text>')
    out.append("</svg>")
    return "\n".join(out)
