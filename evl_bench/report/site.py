"""The static site of ``evl-bench report``: pages from records, pictures from :mod:`evl_bench.report.images`.

Layout of the output folder (every page but the index one level down, so links are ``../kind/x.html``)::

    index.html                the leaderboard (the blocks of LEADERBOARD.md), task splits, agents, houses
    tasks/<task>__<split>.html   protocol, task hash, split sizes, its section of the leaderboard, figures
    agents/<agent>.html       per task split: identity, privileged, isolation, curves, per-episode table
    episodes/<task>__<split>__<agent>__<n>.html   trajectory map (schema 2), counts, its curve
    houses/<size>-<seed>.html floor plan, example views, the episodes run in it
    img/                      the content-keyed image cache (kept between builds)
    assets/                   report.css, report.js (click-to-sort tables)

Only records the leaderboard shows get pages (``scoring.official.partition``: a challenge round that
is not revealed yet keeps its houses hidden here too).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd

import evl_bench
from evl_bench.env.tasks import get_task, task_slug
from evl_bench.report import images
from evl_bench.report.describe import describe_agent, reproduce_command, shown_reference
from evl_bench.report.html import (
    CSS,
    SORT_JS,
    blocks_html,
    curve_svg,
    esc,
    facts,
    inline,
    link,
    name_link,
    page,
    slug,
    summary_table,
    table,
)
from evl_bench.results.frame import records_frame
from evl_bench.results.trajectory import NoPath, trajectory_of
from evl_bench.runner.records import SCORED, RecordError
from evl_bench.scoring import checks, stats
from evl_bench.scoring.bundle import Bundle
from evl_bench.scoring.leaderboard import (
    PROTOCOL_TITLES,
    Block,
    Heading,
    Table,
    agent_version,
    leaderboard_blocks,
    records_date,
)
from evl_bench.scoring.official import partition
from evl_bench.scoring.tables import auc_horizon, by_agent, has_path, isolation_words, protocol_of, sections

MARKER = ".evl-bench-report"  # in an output folder this command made (it may clean it)
OWNED = ("index.html", "assets", "tasks", "agents", "episodes", "houses")
NO_RENDER = "not rendered: the report was built with --no-render"

Key = tuple[str, str]  # (task id, split)
EpisodeKey = tuple[str, str, str, int]  # (task id, split, agent, episode)


class ReportError(ValueError):
    """Bad input to the report (one line, with the fix)."""


@dataclass(frozen=True)
class BuildStats:
    out: Path
    pages: int
    images_drawn: int
    images_reused: int
    images_pruned: int
    bytes: int
    seconds: float


# ---- where pages live (relative to the site's root) -----------------------------------------------


def task_page(task_id: str, split: str) -> str:
    return f"tasks/{task_slug(task_id)}__{slug(split)}.html"


def agent_page(agent: str) -> str:
    return f"agents/{slug(agent)}.html"


def episode_page(task_id: str, split: str, agent: str, episode: int) -> str:
    return f"episodes/{task_slug(task_id)}__{slug(split)}__{slug(agent)}__{int(episode)}.html"


def house_page(size: str, seed: int) -> str:
    return f"houses/{slug(size)}-{int(seed)}.html"


def house_size(task_id: str) -> str:
    return get_task(task_id).house_size


# ---- the output folder ----------------------------------------------------------------------------


def prepare_out(out: Path) -> None:
    """Make ``out`` ready: new, empty, or a report's (whose pages are removed; its image cache stays)."""
    if out.exists() and not out.is_dir():
        raise ReportError(f"--out {out} is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise ReportError(f"--out {out} is a folder this command did not make; give a new or empty folder")
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("made by evl-bench report; rebuilt in place (img/ is its image cache)\n")
    for name in OWNED:
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
    (out / "assets").mkdir()
    (out / "assets" / "report.css").write_text(CSS)
    (out / "assets" / "report.js").write_text(SORT_JS)


def _img(name: str | None, alt: str, note: str | None = None) -> str:
    if name is None:
        return f'<p class="note">{esc(note or alt)}</p>'
    return f'<p><img src="../{images.IMG_DIR}/{esc(name)}" alt="{esc(alt)}"></p>'


def _figs(names: Sequence[str], alt: str) -> str:
    """Figures side by side (against steps, against annotations)."""
    imgs = "".join(f'<img src="../{images.IMG_DIR}/{esc(n)}" alt="{esc(alt)}">' for n in names)
    return f'<div class="figs">{imgs}</div>'


def _num(v: Any, digits: int = 3) -> str:
    if v is None or pd.isna(v):
        return "–"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


# ---- the builder ----------------------------------------------------------------------------------


class Site:
    """Everything the pages of one build share: the records (those the leaderboard shows), their frame
    (``results.frame``), the leaderboard's blocks and the image cache."""

    def __init__(
        self,
        records: list[dict[str, Any]],
        blocks: list[Block],
        cache: images.ImageCache,
        render: bool,
        n_boot: int,
        log: Callable[[str], None],
    ) -> None:
        self.records = records
        self.blocks = blocks
        self.cache = cache
        self.render = render
        self.n_boot = n_boot
        self.log = log
        self.sections = sections(records)
        self.section_agents = {k: list(by_agent(v)) for k, v in self.sections.items()}
        df = records_frame(records)
        self.rows = {
            (r.task_id, r.split, r.agent, int(r.episode)): r._asdict()
            for r in df.itertuples(index=False, name="Row")
        }
        self.by_key = {(d["task_id"], d["split"], d["agent"], d["episode"]): d for d in records}
        self.houses: dict[tuple[str, int], list[dict[str, Any]]] = {}
        for d in records:
            if d.get("house_seed") is not None:
                self.houses.setdefault((house_size(d["task_id"]), d["house_seed"]), []).append(d)
        self.trajectories: dict[EpisodeKey, str | None] = {}
        self.trajectory_notes: dict[EpisodeKey, str] = {}

    # -- pictures --

    def draw_rendered(self) -> None:
        """Trajectory maps of every record that holds a path, in house order (one renderer for all; the
        navigation grid of a house is cached by ``world``, its scene is loaded again for each map)."""
        todo = [d for d in self.records if has_path(d) and d["status"] in SCORED]
        todo.sort(key=lambda d: (d["house_seed"], d["task_id"], d["split"], d["agent"], d["episode"]))
        if not self.render:
            for d in todo:
                self.trajectory_notes[_ek(d)] = NO_RENDER
            return
        self.log(f"trajectory maps: {len(todo)} episodes")
        for k, d in enumerate(todo):
            try:
                self.trajectories[_ek(d)] = self.cache.get(
                    "trajectory", d, partial(images.draw_trajectory_map, d)
                )
            except RecordError as e:  # e.g. a task version this evl-bench cannot draw the references of
                self.trajectory_notes[_ek(d)] = f"no trajectory map: {e}"
            if (k + 1) % 12 == 0:
                self.log(f"  {k + 1} / {len(todo)} (drawn {self.cache.drawn}, cached {self.cache.reused})")

    def house_image(self, spec: Any) -> str:
        """With rendering, the floor plan and numbered views beside it; without, the floor plan."""
        key = [spec.size, spec.seed]
        if not self.render:
            return self.cache.get("plan", key, lambda p: images.draw_plan(spec, p))
        return self.cache.get("house", [*key, images.VIEW_SIZE, images.N_VIEWS],
                              lambda p: images.draw_house_sheet(spec, p))  # fmt: skip

    # -- pages --

    def index(self) -> str:
        agents = by_agent(self.records)
        v = sorted({d.get("schema_version", 1) for d in self.records})
        n_v2 = sum(1 for d in self.records if has_path(d))
        lead = (
            f'<p class="lead">{len(self.records)} episodes of {len(agents)} agents on {len(self.sections)} task '
            f"splits in {len(self.houses)} houses. mIoU: mean final mIoU with its 95 % interval over houses; "
            "rank: 1 + the agents clearly better (the full leaderboard below says how).</p>"
        )
        summaries = self.summaries()
        intro = (
            f"<p>Records schema {', '.join(map(str, v)) or '–'}; {n_v2} records hold their path and have a "
            f"trajectory map. Built by <code>evl-bench report</code> (evl-bench {esc(evl_bench.__version__)}) "
            "from the result files only; every table below sorts by a click on its header.</p>"
            '<p class="chips"><a href="#leaderboard">Leaderboard</a> <a href="#splits">Task splits</a> '
            '<a href="#agents">Agents</a> <a href="#houses">Houses</a></p>'
        )
        board = blocks_html(self.blocks, task_page, agent_page, shift=1)
        split_rows = []
        for (t, s), recs in self.sections.items():
            split_rows.append([f"{t} · {s}", PROTOCOL_TITLES[protocol_of(t, recs[0].get("protocol"))],
                               len(by_agent(recs)), len(recs), len({d.get("house_seed") for d in recs})])  # fmt: skip
        keys = list(self.sections)
        splits = table(["Task · split", "Protocol", "Agents", "Episodes", "Houses"], split_rows,
                       lambda i, j: task_page(*keys[i]) if j == 0 else None)  # fmt: skip
        names = list(agents)
        agent_rows = [[a, ", ".join(f"{t} · {s}" for t, s in sections(recs)), len(recs),
                       ", ".join(sorted({", ".join(sorted(d["privileged"])) or "none" for d in recs})),
                       agent_version(recs)] for a, recs in agents.items()]  # fmt: skip
        agent_table = table(["Agent", "Task splits", "Episodes", "Privileged", "Agent version (code)"],
                            agent_rows, lambda i, j: agent_page(names[i]) if j == 0 else None,
                            names=lambda i, j: names[i] if j == 0 else None)  # fmt: skip
        houses = sorted(self.houses)
        house_rows = [[f"house {seed}", size, ", ".join(sorted({f"{d['task_id']} · {d['split']}" for d in recs})),
                       len(recs)] for (size, seed), recs in ((k, self.houses[k]) for k in houses)]  # fmt: skip
        house_table = table(["House", "Size", "Task splits", "Episodes"], house_rows,
                            lambda i, j: house_page(*houses[i]) if j == 0 else None)  # fmt: skip
        body = (
            f"<h1>evl-bench report</h1>\n{lead}\n{summaries}\n{intro}\n"
            f'<div id="leaderboard">{board}</div>\n'
            f'<h2 id="splits">Task splits</h2>\n{splits}\n<h2 id="agents">Agents</h2>\n{agent_table}\n'
            f'<h2 id="houses">Houses</h2>\n{house_table}'
        )
        return page("evl-bench report", body, "")

    def summaries(self) -> str:
        """One compact table per task split (rank, agent, mIoU with its interval, the protocol's count),
        from the leaderboard's tables, in its order (official first)."""
        out = []
        section: tuple[str, str] | None = None
        groups: list[tuple[str | None, list[list[str]]]] = []
        count_col = "#Annotate"
        label: str | None = None

        def close() -> None:
            if section is not None and groups:
                t, sp = section
                official = " (official)" if sp.startswith("challenge:") else ""
                title = link(task_page(t, sp), f"{t} · {sp}") + esc(official)
                cols = ["Rank", "Agent", "mIoU", count_col]
                out.append(f"<div><h3>{title}</h3>{summary_table(cols, groups)}</div>")

        for b in self.blocks:
            if isinstance(b, Heading) and b.section is not None:
                close()
                section, groups, label = b.section, [], None
            elif isinstance(b, Heading) and section is not None:
                label = (None if b.text.startswith("Comparable") else
                         "with the floor plan (ranked apart)" if "floor plan" in b.text else "incomplete (not ranked)")  # fmt: skip
            elif isinstance(b, Table) and section is not None:
                f = b.frame
                count_col = next((c for c in ("#Annotate", "#Steps") if c in f.columns), count_col)
                rows = []
                for i, agent in enumerate(b.agents):
                    rank = str(f["Rank"].iloc[i]) if "Rank" in f.columns else "–"
                    miou, _, ci = str(f["mIoU"].iloc[i]).partition(" ")
                    rows.append([esc(rank), name_link(agent_page(agent), agent),
                                 f'{esc(miou)} <span class="ci">{esc(ci)}</span>',
                                 esc(str(f[count_col].iloc[i]).partition(" ")[0])])  # fmt: skip
                groups.append((label, rows))
        close()
        return f'<div class="summaries">{"".join(out)}</div>'

    def section_blocks(self, key: Key) -> list[Block]:
        """The leaderboard's blocks of one task split (its heading to the next heading as high)."""
        out: list[Block] = []
        level = None
        for b in self.blocks:
            if isinstance(b, Heading):
                if level is not None and b.level <= level:
                    break
                if b.section == key:
                    level = b.level
                    continue  # the page has its own title
            if level is not None:
                out.append(b)
        return out

    def task(self, key: Key) -> str:
        t, s = key
        recs = self.sections[key]
        r0 = recs[0]
        n = checks.episode_count(t, r0["task_hash"], s)
        spec = checks.registered_task(t, r0["task_hash"])
        items = [("Protocol", esc(PROTOCOL_TITLES[protocol_of(t, r0.get("protocol"))])),
                 ("Task hash", f"<code>{esc(r0['task_hash'])}</code>"),
                 ("Split", f"{esc(s)}: {n if n is not None else 'unknown number of'} episodes, "
                           f"{len({d.get('house_seed') for d in recs})} houses in these records"),
                 ("Records", f"{len(recs)} episodes of {len(by_agent(recs))} agent{'s' if len(by_agent(recs)) > 1 else ''}")]  # fmt: skip
        if spec is not None:
            budget = f", at most {spec.max_annotations} annotations" if spec.max_annotations else ""
            items[1:1] = [
                ("Task", esc(spec.description)),
                ("Episode", esc(f"{spec.max_steps} actions{budget}; perception preset {spec.preset}, "
                                f"flow {spec.flow}; {spec.n_reference} reference views within "
                                f"{spec.reference_radius_m:g} m of the start; {spec.house_size} houses")),
            ]  # fmt: skip
        else:
            items.append(("Task version", "not the registered one (this evl-bench cannot describe it)"))
        names = self.cache.get_many("figures", [recs, self.n_boot], images.curve_figures(recs, self.n_boot))
        figs = _figs(names, f"{t} {s}: mIoU and accuracy against steps and against annotations")
        agents = "".join(
            link(f"../{agent_page(a)}", f"{a} ({len(v)})") + " " for a, v in by_agent(recs).items()
        )
        hs = sorted(
            {(house_size(d["task_id"]), d["house_seed"]) for d in recs if d.get("house_seed") is not None}
        )
        houses = "".join(link(f"../{house_page(*h)}", f"house {h[1]}") + " " for h in hs)
        board = blocks_html(self.section_blocks(key), lambda a, b: f"../{task_page(a, b)}",
                            lambda a: f"../{agent_page(a)}", shift=-1)  # fmt: skip
        body = (
            f"<h1>{esc(t)} · {esc(s)}</h1>\n{facts(items)}\n<h2>Leaderboard</h2>\n{board}\n"
            f'<h2>Figures</h2>\n{figs}\n<h2>Agents</h2>\n<p class="chips">{agents}</p>\n'
            f'<h2>Houses</h2>\n<p class="chips">{houses}</p>'
        )
        return page(f"{t} · {s}", body, "../", [(None, f"{t} · {s}")])

    def agent(self, agent: str, recs: list[dict[str, Any]]) -> str:
        parts = [f"<h1>{esc(agent)}</h1>", f"<p>{inline(describe_agent(agent, recs))}</p>"]
        by_section = sections(recs)
        summary = []
        for (t, s), srecs in by_section.items():
            miou = [self.rows[_ek(d)]["miou"] for d in srecs if d["status"] in SCORED]
            summary.append([f"{t} · {s}", len(srecs), _num(float(sum(miou) / len(miou)) if miou else None),
                            agent_version(srecs)])  # fmt: skip
        anchors = [f"#{slug(f'{t}__{s}')}" for t, s in by_section]
        parts.append(table(["Task · split", "Episodes", "mIoU (mean)", "Agent version (code)"], summary,
                           lambda i, j: anchors[i] if j == 0 else None))  # fmt: skip
        for (t, s), srecs in by_section.items():
            rows = [self.rows[_ek(d)] for d in srecs]
            parts.append(f'<h2 id="{slug(f"{t}__{s}")}">{link(f"../{task_page(t, s)}", f"{t} · {s}")}</h2>')
            refs = sorted({shown_reference(d.get("agent_ref")) for d in srecs if d.get("agent_ref")})
            command, needs = reproduce_command(t, s, srecs)
            parts.append(facts([
                ("Agent version (code)", esc(agent_version(srecs))),
                ("Loaded as", esc(", ".join(refs) or "–")),
                ("Runs again with", f'<code class="command">{esc(command)}</code>' + (f"<br>{esc(needs)}" if needs else "")),
                ("Privileged", esc(", ".join(sorted({", ".join(sorted(d["privileged"])) or "none" for d in srecs})))),
                ("Isolation", esc(isolation_words(srecs))),
                ("Records", esc(f"{len(srecs)} episodes ({sum(d['status'] == 'ok' for d in srecs)} ok), schema "
                                f"{', '.join(sorted({str(d.get('schema_version', 1)) for d in srecs}))}, "
                                f"dated {records_date(srecs)}")),
            ]))  # fmt: skip
            draw = images.curve_figures(srecs, self.n_boot)
            names = self.cache.get_many("agent-curves", [srecs, self.n_boot], draw)
            parts.append(_figs(names, f"{agent} on {t} {s}: mIoU and accuracy"))
            auc = f"AUC@{auc_horizon(protocol_of(t, srecs[0].get('protocol')))}"
            cols = ["Episode", "House", "Start", "Status", "mIoU", "Acc", "mIoU@10", auc, "#Annotate", "#Collect",
                    "#Collisions", "Steps", "Wall time (s)"]  # fmt: skip
            table_rows = [[r["episode"], _num(r["house_seed"]), _num(r["start_index"]), r["status"], _num(r["miou"]),
                           _num(r["acc"]), _num(r["miou_top10"]), _num(r["auc"]), r["n_annotations"],
                           r["n_collects"], _num(r["n_collisions"]), r["n_steps"], _num(r["wall_time_s"], 0)]
                          for r in rows]  # fmt: skip

            def href(i: int, j: int, srecs: list[dict[str, Any]] = srecs) -> str | None:
                d = srecs[i]
                if j == 0:
                    return f"../{episode_page(d['task_id'], d['split'], d['agent'], d['episode'])}"
                if j == 1 and d.get("house_seed") is not None:
                    return f"../{house_page(house_size(d['task_id']), d['house_seed'])}"
                return None

            parts.append(table(cols, table_rows, href))
        return page(agent, "\n".join(parts), "../", [(None, agent)])

    def episode(self, d: dict[str, Any], neighbours: Sequence[dict[str, Any]]) -> str:
        t, s, a, e = _ek(d)
        r = self.rows[_ek(d)]
        hs = house_size(t)
        house = (link(f"../{house_page(hs, d['house_seed'])}", f"house {d['house_seed']}")
                 if d.get("house_seed") is not None else "–")  # fmt: skip
        auc_n = r["auc_n"]
        items = [
            ("Agent", link(f"../{agent_page(a)}", a)),
            ("Task · split", link(f"../{task_page(t, s)}", f"{t} · {s}")),
            ("House, start", f"{house}, start {esc(_num(d.get('start_index')))}"),
            ("Status", esc(d["status"] + (f": {d['error']}" if d.get("error") else ""))),
            ("mIoU, Acc, mIoU@10", esc(f"{_num(r['miou'])}, {_num(r['acc'])}, {_num(r['miou_top10'])}")),
            (f"AUC@{auc_n}", esc(_num(r["auc"]))),
            ("Steps, #Annotate, #Collect, #Collisions",
             esc(f"{d['n_steps']}, {d['n_annotations']}, {d['n_collects']}, {_num(r['n_collisions'])}")),
            ("Privileged", esc(", ".join(sorted(d["privileged"])) or "none")),
            ("Agent version (code)", esc(agent_version([d]))),
            ("Isolation, records schema", esc(f"{isolation_words([d])}, {d.get('schema_version', 1)}")),
            ("Recorded", esc(f"{(d.get('created') or '–')[:19]}, {_num(d.get('wall_time_s'), 0)} s")),
        ]  # fmt: skip
        if has_path(d):
            items.append(("Annotate at steps", esc(", ".join(map(str, d["annotated_steps"])) or "none")))
            items.append(("Collect at steps", esc(", ".join(map(str, d["collected_steps"])) or "none")))
        pos = next(i for i, n in enumerate(neighbours) if n is d)
        steps = []
        for label, i in (("previous", pos - 1), ("next", pos + 1)):
            if 0 <= i < len(neighbours):
                n = neighbours[i]
                steps.append(
                    link(f"../{episode_page(t, s, a, n['episode'])}", f"{label}: episode {n['episode']}")
                )
        others = [
            o for o in (self.by_key.get((t, s, b, e)) for b in self._agents_of(t, s)) if o and o is not d
        ]
        same = " ".join(link(f"../{episode_page(t, s, o['agent'], e)}", o["agent"]) for o in others)
        if has_path(d):
            name = self.trajectories.get(_ek(d))
            note = self.trajectory_notes.get(_ek(d), "no trajectory map")
            traj = _img(name, f"trajectory map of {a} on {t} {s} episode {e}", note)
        else:
            try:
                trajectory_of(d)
                why = "the episode ended in a benchmark error"
            except NoPath as err:
                why = str(err)
            traj = f'<p class="note">No trajectory map: {esc(why)}.</p>'
        body = (
            f"<h1>{esc(a)} · {esc(t)} · {esc(s)} · episode {e}</h1>\n{facts(items)}\n"
            f'<p class="chips">{" ".join(steps)}</p>\n'
            f"<h2>Trajectory and annotated views</h2>\n{traj}\n"
            f"<h2>mIoU curve</h2>\n{curve_svg(d.get('curve') or [])}\n"
            f'<h2>The same episode, other agents</h2>\n<p class="chips">{same or "none"}</p>'
        )
        trail = [(f"../{task_page(t, s)}", f"{t} · {s}"), (f"../{agent_page(a)}", a), (None, f"episode {e}")]
        return page(f"{a} · {t} {s} episode {e}", body, "../", trail)

    def _agents_of(self, t: str, s: str) -> list[str]:
        return self.section_agents[(t, s)]

    def house(self, size: str, seed: int, recs: list[dict[str, Any]]) -> str:
        from evl_bench.world.house import generate_house

        spec = generate_house(seed, size=size)
        summary = spec.summary()
        sheet = self.house_image(spec)
        splits = sorted({(d["task_id"], d["split"]) for d in recs})
        items = [
            ("Size", esc(f"{size}: {summary['footprint_m2']} m² footprint, {summary['floor_m2']} m² floor")),
            ("Rooms", esc(", ".join(r.replace("_", " ") for r in summary["rooms"]))),
            (
                "Doors, windows, objects",
                esc(f"{summary['doors']}, {summary['windows']}, {summary['objects']}"),
            ),
            ("Task splits", " ".join(link(f"../{task_page(t, s)}", f"{t} · {s}") for t, s in splits)),
        ]
        recs = sorted(recs, key=lambda d: (d["task_id"], d["split"], d["agent"], d["episode"]))
        rows = [[d["agent"], f"{d['task_id']} · {d['split']}", d["episode"], d.get("start_index"), d["status"],
                 _num(self.rows[_ek(d)]["miou"]), d["n_annotations"]] for d in recs]  # fmt: skip

        def href(i: int, j: int) -> str | None:
            d = recs[i]
            return {0: f"../{agent_page(d['agent'])}", 1: f"../{task_page(d['task_id'], d['split'])}",
                    2: f"../{episode_page(*_ek(d))}"}.get(j)  # fmt: skip

        body = (
            f"<h1>House {seed} ({esc(size)})</h1>\n{facts(items)}\n"
            + (
                "<h2>Floor plan and example views</h2>\n"
                if self.render
                else f'<h2>Floor plan</h2>\n<p class="note">Example views {NO_RENDER}.</p>\n'
            )
            + f"{_img(sheet, f'floor plan of house {seed}')}\n"
            f"<h2>Episodes in this house</h2>\n"
            + table(["Agent", "Task · split", "Episode", "Start", "Status", "mIoU", "#Annotate"], rows, href)
        )
        return page(f"house {seed}", body, "../", [(None, f"house {seed}")])


def _ek(d: dict[str, Any]) -> EpisodeKey:
    return (d["task_id"], d["split"], d["agent"], int(d["episode"]))


def build_site(
    records: list[dict[str, Any]],
    out: str | Path,
    *,
    bundles: Sequence[Bundle] = (),
    verified: frozenset[tuple[str, str, str]] = frozenset(),
    command: str = "evl-bench report",
    render: bool = True,
    n_boot: int = stats.N_BOOT,
    log: Callable[[str], None] = lambda msg: None,
) -> BuildStats:
    """Write the site of ``records`` (as ``scoring.leaderboard.load_results`` gives them) into ``out``.

    ``render=False`` leaves out what needs the render device (trajectory maps, house views); the pages
    say so. ReportError for an output folder it must not touch.
    """
    t0 = time.perf_counter()
    out = Path(out)
    prepare_out(out)
    blocks = leaderboard_blocks(records, bundles, command, n_boot, verified=verified)
    parts = partition(records)
    shown = parts.official + parts.self_reported
    site = Site(shown, blocks, images.ImageCache(out), render, n_boot, log)
    site.draw_rendered()
    pages: dict[str, str] = {}
    log(f"pages: {len(site.sections)} task splits, {len(site.houses)} houses, {len(shown)} episodes")
    for key in site.sections:
        pages[task_page(*key)] = site.task(key)
    for size, seed in sorted(site.houses):
        pages[house_page(size, seed)] = site.house(size, seed, site.houses[(size, seed)])
    for agent, recs in by_agent(shown).items():
        pages[agent_page(agent)] = site.agent(agent, recs)
        for srecs in sections(recs).values():
            for d in srecs:
                pages[episode_page(*_ek(d))] = site.episode(d, srecs)
        log(f"  {len(pages)} pages so far ({agent}: {len(recs)} episodes)")
    pages["index.html"] = site.index()
    for rel, text in pages.items():
        path = out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    pruned = site.cache.prune()
    n_bytes = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    return BuildStats(out, len(pages), site.cache.drawn, site.cache.reused, pruned, n_bytes,
                      time.perf_counter() - t0)  # fmt: skip
