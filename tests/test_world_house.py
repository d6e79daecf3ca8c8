"""House generator: determinism, sizes, class coverage, overlaps, connectivity; textures; mesh helpers."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import ndimage

from evl_bench.taxonomy import MPCAT40
from evl_bench.world.house import ROOM_TYPES, HouseSpec, generate_house
from evl_bench.world.splits import split_seeds
from evl_bench.world.textures import make_texture, spec_hash, texture_file

TRAIN_LIKE = split_seeds("train")  # the 61 train houses themselves
# groups appended on purpose over walls / openings / ceiling (not placed by the collision search)
UNCHECKED = {"door_frame", "window_frame", "beam", "ceiling_lamp", "blinds"}


@pytest.fixture(scope="module")
def houses() -> list[HouseSpec]:
    return [generate_house(s) for s in TRAIN_LIKE]


def test_same_seed_same_spec_and_json_round_trip():
    a, b = generate_house(7), generate_house(7)
    assert a.to_json() == b.to_json()
    back = HouseSpec.from_json(a.to_json())
    assert back == a and back.to_json() == a.to_json()
    json.loads(a.to_json())  # plain JSON
    assert generate_house(8).to_json() != a.to_json()


def test_spec_is_stable_across_processes():
    code = "from evl_bench.world.house import generate_house; print(generate_house(3).to_json())"
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == generate_house(3).to_json()


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="size"):
        generate_house(0, "huge")
    with pytest.raises(ValueError, match="seed"):
        generate_house(-1)


def test_house_sizes_and_room_types(houses):
    for h in houses:
        area = h.width * h.depth
        assert 60 <= area <= 200, (h.seed, area)
        assert 4 <= len(h.rooms) <= 10
        assert {r.type for r in h.rooms} <= set(ROOM_TYPES)
        assert {"living_room", "kitchen", "bathroom", "bedroom"} <= {r.type for r in h.rooms}
        assert h.bounds() == (0.0, 0.0, h.width, h.depth)


def test_tiny_houses_are_small():
    for s in range(5):
        h = generate_house(s, "tiny")
        assert 2 <= len(h.rooms) <= 3
        assert h.width * h.depth < 35
        assert sum(len(g.parts) for g in h.groups) < 40


def test_class_coverage(houses):
    per_house = [h.classes() for h in houses]
    union = set().union(*per_house)
    assert union <= set(MPCAT40)
    assert len(union) >= 28, sorted(union)
    assert min(len(c) for c in per_house) >= 12


def test_every_evaluation_house_has_at_least_12_classes():
    for seed in split_seeds("val") + split_seeds("test"):
        assert len(generate_house(seed).classes()) >= 12, seed


def _aabb2(g):
    b = g.aabb()
    return (b[0], b[1], b[3], b[4])


def _overlap(a, b, eps=1e-6):
    return all(
        a[i] < b[i + len(a) // 2] - eps and b[i] < a[i + len(a) // 2] - eps for i in range(len(a) // 2)
    )


def test_furniture_does_not_overlap_or_leave_its_room(houses):
    for h in houses[:20]:
        placed = [g for g in h.groups if g.kind not in UNCHECKED]
        boxes = [g.aabb() for g in placed]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not _overlap(boxes[i], boxes[j]), (h.seed, placed[i].kind, placed[j].kind)
        walls = h.wall_rects()
        for g in h.groups:
            if g.blocks:
                assert not any(_overlap(_aabb2(g), w) for w in walls), (h.seed, g.kind)
                x0, y0, x1, y1 = h.rooms[g.room].rect
                a = _aabb2(g)
                assert x0 - 1e-6 <= a[0] and a[2] <= x1 + 1e-6 and y0 - 1e-6 <= a[1] and a[3] <= y1 + 1e-6


def test_doors_connect_all_rooms_and_are_wide_enough(houses):
    for h in houses:
        adj = {i: set() for i in range(len(h.rooms))}
        for d in h.doors:
            assert d.width >= 0.9 - 1e-9
            for r in (d.a, d.b):  # the opening touches both rooms' floors
                x0, y0, x1, y1 = h.rooms[r].rect
                dx0, dy0, dx1, dy1 = d.rect
                assert (
                    dx0 >= x0 - 1e-6 and dx1 <= x1 + 1e-6
                    if d.axis == "x"
                    else dy0 >= y0 - 1e-6 and dy1 <= y1 + 1e-6
                )
                assert any(abs(a - b) < 1e-6 for a in (dy0, dy1, dx0, dx1) for b in (y0, y1, x0, x1))
            adj[d.a].add(d.b)
            adj[d.b].add(d.a)
        seen, todo = {0}, [0]
        while todo:
            for j in adj[todo.pop()] - seen:
                seen.add(j)
                todo.append(j)
        assert seen == set(adj), h.seed


def _free_grid(h: HouseSpec, cell=0.05, radius=0.18):
    nx, ny = int(math.ceil(h.width / cell)), int(math.ceil(h.depth / cell))
    X, Y = np.meshgrid((np.arange(nx) + 0.5) * cell, (np.arange(ny) + 0.5) * cell, indexing="ij")
    floor = np.zeros((nx, ny), bool)
    for x0, y0, x1, y1 in h.floor_rects():
        floor |= (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
    dist = np.full((nx, ny), np.inf)
    for cx, cy, hx, hy, yaw in h.footprints():
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * (X - cx) + s * (Y - cy), -s * (X - cx) + c * (Y - cy)
        dist = np.minimum(dist, np.hypot(np.maximum(np.abs(lx) - hx, 0), np.maximum(np.abs(ly) - hy, 0)))
    return floor & (dist > radius)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_walkable_floor_is_one_component_through_every_door(seed):
    h = generate_house(seed)
    free = _free_grid(h)
    lab, n = ndimage.label(free)
    assert n == 1
    for d in h.doors:  # the middle of every opening is walkable
        x, y = (d.rect[0] + d.rect[2]) / 2, (d.rect[1] + d.rect[3]) / 2
        assert free[int(x / 0.05), int(y / 0.05)]


def test_footprints_cover_walls_and_leave_door_gaps():
    h = generate_house(4)
    fps = h.footprints()
    assert all(len(f) == 5 for f in fps)
    wall_area = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in h.wall_rects())
    door_area = sum((d.rect[2] - d.rect[0]) * (d.rect[3] - d.rect[1]) for d in h.doors)
    cell_area = sum((r.cell[2] - r.cell[0]) * (r.cell[3] - r.cell[1]) for r in h.rooms)
    room_area = sum(r.area for r in h.rooms)
    assert wall_area + door_area == pytest.approx(cell_area - room_area, abs=1e-6)


# -- textures -------------------------------------------------------------------------------------

TEX = [
    {"kind": "wood", "color": (0.5, 0.3, 0.2), "seed": 1, "planks": 6},
    {"kind": "tiles", "color": (0.8, 0.8, 0.8), "grout": (0.4, 0.4, 0.4), "n": 4, "seed": 2},
    {"kind": "carpet", "color": (0.3, 0.3, 0.5), "seed": 3},
    {"kind": "wallpaper", "color": (0.9, 0.9, 0.8), "color2": (0.5, 0.2, 0.2), "pattern": 1, "seed": 4},
    {"kind": "landscape", "seed": 5},
]


@pytest.mark.parametrize("spec", TEX, ids=lambda s: s["kind"])
def test_textures_are_deterministic_images(spec):
    a, b = make_texture(spec), make_texture(spec)
    assert a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3
    assert np.array_equal(a, b)
    assert a.std() > 2  # not flat
    assert not np.array_equal(a, make_texture({**spec, "seed": spec["seed"] + 1}))


def test_texture_files_are_content_addressed_and_never_rewritten(tmp_path, monkeypatch):
    monkeypatch.setenv("EVL_BENCH_CACHE", str(tmp_path))
    p = texture_file(TEX[0])
    assert p.name == spec_hash(TEX[0]) + ".png" and p.parent == tmp_path / "textures"
    mtime = p.stat().st_mtime_ns
    assert texture_file(TEX[0]) == p and p.stat().st_mtime_ns == mtime
    assert texture_file(TEX[1]) != p


def test_unknown_texture_kind():
    with pytest.raises(ValueError, match="unknown texture kind"):
        make_texture({"kind": "velvet"})


def test_house_textures_all_exist(tmp_path, monkeypatch):
    h = generate_house(0, "tiny")
    for m in h.materials.values():
        if m.texture is not None:
            make_texture(m.texture)  # every spec is a valid texture


def test_importing_world_does_not_import_sapien():
    code = "import sys, evl_bench.world, evl_bench.world.draw, evl_bench.world.commands; print('sapien' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_doctor_fails_with_the_fix_when_no_render_device(monkeypatch, capsys):
    import argparse

    pytest.importorskip("sapien")
    from evl_bench.world import commands, render

    def broken():
        raise RuntimeError("failed to find a rendering device")

    monkeypatch.setattr(render, "check_render_device", broken)
    assert commands.cmd_doctor(argparse.Namespace()) == 1
    err = capsys.readouterr().err
    assert (
        "failed to find a rendering device" in err
        and "scripts/setup.sh" in err
        and "bookworm-backports" in err
    )


def test_commands_register_doctor_and_draw_house():
    import argparse

    from evl_bench.world import commands

    ap = argparse.ArgumentParser()
    commands.register(ap.add_subparsers())
    a = ap.parse_args(["draw-house", "--seed", "3", "--out", "x"])
    assert a.func is commands.cmd_draw_house and a.seed == 3 and a.size == "full"
    assert ap.parse_args(["doctor"]).func is commands.cmd_doctor
