"""The curves' figures: one colour per agent everywhere, legend outside the data, labelled final values,
mIoU and accuracy panels, deterministic PNGs; and the leaderboard's rows in rank order."""

from __future__ import annotations

import argparse
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from evl_bench.runner.records import EpisodeRecord, append, results_path  # noqa: E402
from evl_bench.scoring import stats  # noqa: E402
from evl_bench.scoring.commands import register  # noqa: E402
from evl_bench.scoring.curves import (  # noqa: E402
    agent_colour,
    agent_linestyle,
    curve_figure,
    draw_curves,
    render_curves,
    spread_labels,
    write_curves,
)
from evl_bench.scoring.leaderboard import rank_order, render_leaderboard  # noqa: E402
from evl_bench.scoring.palette import KNOWN_COLOURS, OTHER_COLOURS, RL_SHADES  # noqa: E402

FS = "evl/FixedSteps-v0"
KNOWN = ["random", "rotate", "bounce", "frontier", "space-filler",
         "rl-full-12k-sampled", "rl-full-29k-sampled", "rl-full-51k-sampled"]  # fmt: skip


def rec(agent: str, episode: int, points: list[tuple[int, int, float, float]], *, split: str = "val",
        privileged: tuple[str, ...] = (), house: int | None = None) -> dict:  # fmt: skip
    """A v1 record whose curve is ``points`` as (step, n_ann, miou, acc); its final metrics the last point's."""
    s, a, m, c = points[-1]
    return EpisodeRecord(
        FS, "h1", split, episode, agent, metrics={"miou": m, "acc": c, "miou_top10": m},
        n_annotations=a, n_collects=0, n_steps=s, privileged=list(privileged),
        house_seed=100 + episode if house is None else house,
        curve=[{"step": s, "n_ann": a, "n_coll": 0, "miou": m, "acc": c} for s, a, m, c in points],
        schema_version=1,
    ).to_dict()  # fmt: skip


def records(agents: dict[str, float]) -> list[dict]:
    """Two episodes per agent, each rising from 0.05 to about ``final`` (mIoU; accuracy 0.5 above it)."""
    return [
        rec(a, e, [(0, 0, 0.05, 0.55), (4, 2, (0.05 + f) / 2, 0.5 + f / 2), (8, 3 + e, f + 0.01 * (e - 0.5), 0.5 + f)])
        for a, f in agents.items()
        for e in (0, 1)
    ]  # fmt: skip


def line_colours(recs: list[dict]) -> dict[str, str]:
    fig, ax = plt.subplots()
    draw_curves(ax, recs, "step", "miou", n_boot=50)
    out = {str(line.get_label()): matplotlib.colors.to_hex(line.get_color()) for line in ax.get_lines()}
    plt.close(fig)
    return {k: v.upper() for k, v in out.items() if not k.startswith("_")}


# ---- palette ---------------------------------------------------------------------------------


def test_known_agents_have_distinct_fixed_colours_and_variants_share_their_base_hue():
    colours = [agent_colour(a) for a in KNOWN]
    assert len(set(colours)) == len(KNOWN) and colours == [KNOWN_COLOURS[a] for a in KNOWN]
    assert agent_colour("frontier") == "#0072B2" and agent_colour("space-filler") == "#D55E00"
    for base in ("bounce", "space-filler", "frontier"):
        assert agent_colour(f"{base}-random-perception") == agent_colour(base)
        assert (agent_linestyle(f"{base}-random-perception"), agent_linestyle(base)) == ("--", "-")


def test_other_names_get_a_colour_from_the_name_alone():
    # a function of the name only: pinned, so that a change of the scheme is a visible decision
    assert agent_colour("my-agent") == agent_colour("my-agent") == "#88CCEE"
    assert agent_colour("rl-agent-sampled") in RL_SHADES
    assert {agent_colour(f"agent-{i}") for i in range(40)} <= set(OTHER_COLOURS)
    assert len({agent_colour(f"agent-{i}") for i in range(40)}) > 4  # spread over the palette
    assert re.fullmatch(r"#[0-9A-F]{6}", agent_colour("x"))


def test_a_figure_draws_each_agent_in_its_colour_whatever_else_it_shows():
    alone = line_colours(records({"zeta": 0.3}))
    crowd = line_colours(records({"alpha": 0.2, "frontier": 0.4, "zeta": 0.3, "bounce": 0.1}))
    assert alone["zeta"] == crowd["zeta"] == agent_colour("zeta")
    assert crowd["frontier"] == "#0072B2" and crowd["bounce"] == agent_colour("bounce")


# ---- label placement ---------------------------------------------------------------------------


def test_spread_labels_pushes_close_labels_apart_symmetrically_and_keeps_far_ones():
    assert spread_labels([0.5, 0.5], 0.1, 0.0, 1.0).tolist() == pytest.approx([0.45, 0.55])
    assert spread_labels([0.9, 0.1, 0.5], 0.1, 0.0, 1.0).tolist() == pytest.approx([0.9, 0.1, 0.5])
    p = spread_labels([0.30, 0.31, 0.32, 0.8], 0.05, 0.0, 1.0)
    assert np.diff(np.sort(p)).min() >= 0.05 - 1e-12 and p[3] == pytest.approx(0.8)
    assert p[:3].mean() == pytest.approx(0.31)  # least squares: the group stays centred
    top = spread_labels([1.0, 1.0, 0.99], 0.1, 0.0, 1.0)
    assert top.max() <= 1.0 + 1e-12 and np.diff(np.sort(top)).min() >= 0.1 - 1e-12
    crowded = spread_labels(np.zeros(11), 0.5, 0.0, 1.0)  # cannot fit: the gap shrinks to fit [lo, hi]
    assert crowded.min() >= -1e-12 and crowded.max() <= 1 + 1e-12


# ---- figures -----------------------------------------------------------------------------------


def test_figure_has_mIoU_and_accuracy_panels_a_legend_outside_and_labelled_final_values():
    recs = records({"frontier": 0.40, "bounce": 0.395, "rotate": 0.39, "random": 0.1})
    recs += records({"space-filler": 0.5})[:1]  # one of two episodes: flagged in the legend
    recs = [dict(r, privileged=["floor_plan"]) if r["agent"] == "space-filler" else r for r in recs]
    fig = curve_figure(recs, "n_ann", n_boot=50)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    top, bottom = fig.axes
    assert top.get_ylabel() == "mIoU on the reference views" and bottom.get_ylabel() == "pixel accuracy"
    assert bottom.get_xlabel() == "annotations"
    title, note = (t.get_text() for t in fig.texts)
    assert title == fig.get_suptitle() == "evl/FixedSteps-v0 · val split (2 episodes, 2 houses)"
    assert note.startswith("mean over episodes; shaded: 95 % bootstrap band over houses")
    legend = fig.legends[0]
    box = legend.get_window_extent(renderer)
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(renderer)), "the legend covers data"
    assert [t.get_text() for t in legend.get_texts()][:2] == [
        "space-filler (floor plan; only 1 of 2 episodes)", "frontier"
    ]  # fmt: skip
    for ax, y, finals in (
        (top, "miou", {"frontier": 0.40, "bounce": 0.395}),
        (bottom, "acc", {"rotate": 0.89}),
    ):
        labels = {t.get_text(): t for t in ax.texts}
        for agent, value in finals.items():
            assert f"{value:.3f} {agent}" in labels, (y, sorted(labels))
            assert labels[f"{value:.3f} {agent}"].get_color() == agent_colour(agent)
        boxes = sorted(
            (Text.get_window_extent(t, renderer) for t in ax.texts), key=lambda b: b.y0
        )  # no leader
        assert all(a.y1 <= b.y0 + 0.5 for a, b in zip(boxes, boxes[1:], strict=False)), "labels overlap"
        assert all(b.x0 > ax.get_window_extent(renderer).x1 for b in boxes), "labels lie on the data"
    plt.close(fig)


def test_render_curves_writes_steps_and_annotations_figures_per_section_deterministically(tmp_path):
    recs = records({"frontier": 0.4, "rotate": 0.2}) + [
        dict(r, split="challenge:r1") for r in records({"frontier": 0.3})
    ]
    first = render_curves(recs, n_boot=50)
    assert list(first) == [
        "evl__FixedSteps-v0__challenge-r1__vs_steps.png", "evl__FixedSteps-v0__challenge-r1__vs_annotations.png",
        "evl__FixedSteps-v0__val__vs_steps.png", "evl__FixedSteps-v0__val__vs_annotations.png",
    ]  # fmt: skip
    assert render_curves(list(reversed(recs)), n_boot=50) == first  # byte for byte, whatever the order
    for data in first.values():
        assert data.startswith(b"\x89PNG") and b"tEXt" not in data and b"tIME" not in data
        assert 5_000 < len(data) < 150_000
    val = [r for r in recs if r["split"] == "val"]
    assert [p.name for p in write_curves(val, tmp_path, n_boot=50)] == list(first)[2:]
    assert write_curves(val, tmp_path, n_boot=50, check=True) == []
    (tmp_path / "evl__FixedSteps-v0__val__vs_steps.png").write_bytes(b"old")
    assert write_curves(val, tmp_path, n_boot=50, check=True) == [
        tmp_path / "evl__FixedSteps-v0__val__vs_steps.png"
    ]


def test_a_section_without_scored_episodes_still_gets_its_figures():
    failed = EpisodeRecord(FS, "h1", "val", 0, "a", status="error", error="boom", house_seed=100).to_dict()
    figures = render_curves([failed], n_boot=20)
    assert list(figures) == [
        "evl__FixedSteps-v0__val__vs_steps.png",
        "evl__FixedSteps-v0__val__vs_annotations.png",
    ]


def test_leaderboard_check_fails_on_stale_figures(tmp_path, capsys):
    root, png = tmp_path / "results", tmp_path / "png"
    for r in records({"frontier": 0.4, "rotate": 0.2}):
        append(results_path(root, r["task_id"], r["agent"], r["split"]), r)
    parser = argparse.ArgumentParser(prog="evl-bench")
    register(parser.add_subparsers(dest="command", required=True), None)

    def cli(*extra: str) -> int:
        args = parser.parse_args(
            ["leaderboard", "--results", str(root), "--n-boot", "50", "--curves", str(png), *extra]
        )
        return args.func(args)

    (tmp_path / "file").write_text("")
    args = parser.parse_args(["leaderboard", "--results", str(root), "--curves", str(tmp_path / "file")])
    assert args.func(args) == 2 and "is a file; give a folder" in capsys.readouterr().err
    assert cli() == 0 and len(list(png.glob("*.png"))) == 2
    assert cli("--check") == 0
    (png / "evl__FixedSteps-v0__val__vs_annotations.png").write_bytes(b"old")
    capsys.readouterr()
    assert cli("--check") == 1
    err = capsys.readouterr().err
    assert "differ from what the result files give (evl__FixedSteps-v0__val__vs_annotations.png)" in err
    assert "LEADERBOARD.md differs" not in err


def test_band_over_houses_ends_at_the_leaderboards_interval():
    rng = np.random.default_rng(1)
    values = rng.random((12, 5))
    houses = np.repeat(np.arange(4), 3)
    m, lo, hi = stats.bootstrap_band(values, n_boot=500, seed=3, clusters=houses)
    est = stats.cluster_bootstrap_ci(values[:, -1], houses, n_boot=500, seed=3)
    assert (m[-1], lo[-1], hi[-1]) == pytest.approx((est.value, est.lo, est.hi))
    m1, lo1, hi1 = stats.bootstrap_band(values, n_boot=500, seed=3, clusters=np.zeros(12))
    assert m1 == pytest.approx(values.mean(axis=0)) and np.isnan(lo1).all() and np.isnan(hi1).all()
    plain = stats.bootstrap_band(values, n_boot=500, seed=3)
    idx = stats.bootstrap_indices(12, 500, 3)
    assert plain[1] == pytest.approx(
        np.minimum(np.quantile(values[idx].mean(axis=1), 0.025, axis=0), plain[0])
    )


# ---- leaderboard rank order ----------------------------------------------------------------------


def test_rank_order_sorts_by_rank_keeping_the_mean_order_within_a_rank():
    assert rank_order([1, 2, 1, 4]) == [0, 2, 1, 3]
    assert rank_order([1, 1, 3]) == [0, 1, 2]


def test_leaderboard_rows_read_in_rank_order():
    """z beats y on every house, but not x, whose mean is just below y's (a wide spread): by mean the
    ranks would read 1=, 2, 1=."""

    def agent(name: str, mious: list[float]) -> list[dict]:
        return [rec(name, e, [(0, 0, 0.0, 0.5), (256, 4, m, 0.8)]) for e, m in enumerate(mious)]

    recs = agent("z", [0.6] * 4) + agent("y", [0.5] * 4) + agent("x", [0.0, 0.98, 0.0, 0.98])
    text = render_leaderboard(recs, n_boot=500)
    rows = [line.split(" | ")[:3] for line in text.splitlines() if re.match(r"\| \d", line)]
    assert rows == [["| 1=", "z", "0.600 [0.600, 0.600]"], ["| 1=", "x", "0.490 [0.000, 0.980]"],
                    ["| 2", "y", "0.500 [0.500, 0.500]"]]  # fmt: skip
    assert "Rows are sorted by rank, then by mean mIoU" in text


# ---- figures that scale --------------------------------------------------------------------------

LONG = [f"rl-learnt-perception-exploreref-lr3e-4-194k-eps5e-3-{k}k-sampled" for k in (2, 4, 6, 8, 10, 12)]


def test_rl_exports_are_one_family_lighter_to_darker_by_steps_with_a_marker_per_recipe():
    from evl_bench.scoring.palette import agent_marker

    a = [f"rl-full-explore33k-eps5e-3-{k}k-sampled" for k in (37, 45, 51)]
    b = [f"rl-full-explore33k-{k}k-sampled" for k in (5, 11, 19)]
    colours = [agent_colour(n) for n in a + b]
    assert len(set(colours)) == 6  # all distinct
    lightness = [sum(int(c[i : i + 2], 16) for i in (1, 3, 5)) for c in colours]
    assert lightness[0] > lightness[1] > lightness[2] and lightness[3] > lightness[4] > lightness[5]
    assert len({agent_marker(n) for n in a}) == 1 and len({agent_marker(n) for n in b}) == 1
    assert agent_marker(a[0]) != agent_marker(b[0])
    assert agent_colour("rl-full-51k-sampled") == KNOWN_COLOURS["rl-full-51k-sampled"]  # the known ones stay
    assert agent_marker("rl-full-51k-sampled") is None and agent_marker("frontier") is None
    assert agent_colour("rl-agent-sampled") in RL_SHADES  # no steps in the name: a shade by its hash


def test_short_names_keep_the_start_and_the_end_and_only_shorten_long_names():
    from evl_bench.scoring.palette import short_name

    assert short_name("space-filler-random-perception") == "space-filler-random-perception"  # 30: whole
    name = "rl-full-explore33k-eps5e-3-51k-sampled"
    assert short_name(name) == "rl-full-explore…-3-51k-sampled" and len(short_name(name)) == 30
    assert len({short_name(n) for n in LONG}) == len(LONG)  # the ends tell the exports apart


def test_a_figure_of_twenty_long_named_agents_clips_no_legend_entry_or_label(tmp_path):
    from PIL import Image

    from evl_bench.scoring.curves import legend_columns

    names = LONG + [f"agent-with-a-rather-long-name-{i:02d}-of-a-crowded-figure" for i in range(14)]
    recs = records({n: 0.1 + 0.015 * i for i, n in enumerate(names)})
    fig = curve_figure(recs, "step", n_boot=20)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    texts = [t for t in fig.legends[0].get_texts()] + [t for ax in fig.axes for t in ax.texts]
    assert len(fig.legends[0].get_texts()) == 21 and sum(len(ax.texts) for ax in fig.axes) == 40
    drawn = fig.get_tightbbox(renderer)  # inches: what the PNG holds
    for t in texts:
        box = t.get_window_extent(renderer).transformed(fig.dpi_scale_trans.inverted())
        assert drawn.x0 <= box.x0 and box.x1 <= drawn.x1 and drawn.y0 <= box.y0 and box.y1 <= drawn.y1, (
            t.get_text()
        )
    plt.close(fig)
    # the PNG holds the whole drawing: it is as wide as the tight box (not the fixed 9.6 in)
    data = render_curves(recs, n_boot=20)["evl__FixedSteps-v0__val__vs_steps.png"]
    (tmp_path / "f.png").write_bytes(data)
    with Image.open(tmp_path / "f.png") as im:
        assert abs(im.width - round((drawn.width + 0.24) * 100)) <= 2
    assert legend_columns(["x" * 90]) == 1 and legend_columns(["frontier"]) == 3


def test_an_agent_name_is_never_read_as_mathtext():
    recs = records({"$\\frac{a}{b}$": 0.3, "a$b": 0.2})
    fig = curve_figure(recs, "step", n_boot=20)
    FigureCanvasAgg(fig).draw()  # a name parsed as mathtext would raise or render as math
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "\\$\\frac{a}{b}\\$" in labels and "a\\$b" in labels
    plt.close(fig)
