"""SAPIEN renderer: frame contract, deterministic pixels, no background, depth against geometry."""

from __future__ import annotations

import dataclasses
import io
import logging
import math

import numpy as np
import pytest

from evl_bench.taxonomy import CLASS_ID, UNKNOWN
from evl_bench.world import render as render_module
from evl_bench.world.geometry import CameraConfig, Pose2D
from evl_bench.world.house import generate_house
from evl_bench.world.render import FIRST_FRAME_NOTE, MeshBuilder, announce_first_frame, wall_pieces

CAM = CameraConfig(width=32, height=32)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_first_frame_note_goes_to_a_terminal_only_when_logging_is_not_configured(monkeypatch, caplog):
    # a script run in a shell (no logging set up, stderr a terminal): one line on stderr
    monkeypatch.setattr(render_module._log, "hasHandlers", lambda: False)
    tty = _Terminal()
    announce_first_frame(tty)
    assert tty.getvalue() == FIRST_FRAME_NOTE + "\n"
    # piped output: nothing printed, the INFO record only
    piped = io.StringIO()
    with caplog.at_level(logging.INFO, logger=render_module.__name__):
        announce_first_frame(piped)
    assert piped.getvalue() == "" and [r.getMessage() for r in caplog.records] == [FIRST_FRAME_NOTE]
    # logging configured (pytest, an application): the record goes to its handlers, not to the terminal
    monkeypatch.undo()
    tty = _Terminal()
    announce_first_frame(tty)
    assert tty.getvalue() == ""


def test_wall_pieces_cut_holes_exactly():
    pieces = wall_pieces(4.0, 2.5, [(1.0, 2.0, 0.0, 2.0), (3.0, 3.5, 0.8, 2.0)])
    assert pieces == [
        (0.0, 1.0, 0.0, 2.5),
        (1.0, 2.0, 2.0, 2.5),
        (2.0, 3.0, 0.0, 2.5),
        (3.0, 3.5, 0.0, 0.8),
        (3.0, 3.5, 2.0, 2.5),
        (3.5, 4.0, 0.0, 2.5),
    ]
    area = sum((b - a) * (z1 - z0) for a, b, z0, z1 in pieces)
    assert area == pytest.approx(4.0 * 2.5 - 2.0 - 0.6)


def test_mesh_builder_box_faces_point_outwards_and_uvs_tile():
    mb = MeshBuilder()
    mb.box((1.0, 2.0, 3.0), (0.5, 0.25, 1.0), tile=0.5)
    v, t, n, uv = mb.arrays()
    assert v.shape == (24, 3) and t.shape == (12, 3)
    centres = v.reshape(6, 4, 3).mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", centres - [1.0, 2.0, 3.0], n[::4]) > 0)
    tri = v[t]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", cross, n[t[:, 0]]) > 0)  # counter-clockwise seen from outside
    assert np.ptp(uv[:4, 0]) == pytest.approx(1.0 / 0.5)  # top face 1 m wide -> 2 repeats


@pytest.fixture(scope="module")
def renderer():
    from evl_bench.world.render import get_renderer

    return get_renderer()


@pytest.fixture(scope="module")
def tiny(renderer):
    spec = generate_house(0, "tiny")
    return spec, renderer.load(spec, CAM)


def _room_poses(spec, per_room=3):
    from evl_bench.world.draw import clearance

    poses = []
    for r in spec.rooms:
        x0, y0, x1, y1 = r.rect
        cands = [
            (x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)) for fx in (0.25, 0.5, 0.75) for fy in (0.25, 0.5, 0.75)
        ]
        free = [(x, y) for x, y in cands if clearance(spec, x, y) > 0.2][:per_room]
        poses += [Pose2D(x, y, k * math.pi / 3) for x, y in free for k in range(6)]
    return poses


@pytest.mark.render
def test_a_renderer_announces_its_first_frame_once(tiny, monkeypatch, caplog):
    spec, scene = tiny
    monkeypatch.setattr(scene._r, "rendered_a_frame", False)  # as a renderer that has drawn nothing yet
    pose = _room_poses(spec, per_room=1)[0]
    with caplog.at_level(logging.INFO, logger=render_module.__name__):
        scene.render(pose)
        scene.render(pose)
    assert [r.getMessage() for r in caplog.records] == [FIRST_FRAME_NOTE]


@pytest.mark.render
def test_frame_contract(tiny):
    spec, scene = tiny
    p = _room_poses(spec, 1)[0]
    f = scene.render(p)
    assert f.rgb.shape == (32, 32, 3) and f.rgb.dtype == np.uint8
    assert f.labels.shape == (32, 32) and f.labels.dtype == np.uint8
    assert f.depth.shape == (32, 32) and f.depth.dtype == np.float32
    assert np.array_equal(f.K, CAM.intrinsics()) and np.array_equal(f.cam_to_world, CAM.cam_to_world(p))
    assert f.pose == p
    assert f.rgb.std() > 5 and f.rgb.mean() > 40  # lit and textured, not a flat dark image


@pytest.mark.render
def test_no_background_pixels_from_poses_inside_rooms(tiny):
    spec, scene = tiny
    poses = _room_poses(spec)
    assert len(poses) >= 12
    seen = set()
    for p in poses:
        f = scene.render(p)
        assert not (f.labels == UNKNOWN).any(), p
        assert f.labels.max() < 40 and (f.depth > 0).all()
        seen |= set(np.unique(f.labels).tolist())
    assert {CLASS_ID["wall"], CLASS_ID["floor"], CLASS_ID["ceiling"]} <= seen
    assert len(seen) >= 8


@pytest.mark.render
def test_pixels_are_deterministic_across_scene_reloads(renderer):
    spec = generate_house(1, "tiny")
    p = _room_poses(spec, 1)[1]
    a = renderer.load(spec, CAM).render(p)
    again = renderer.load(generate_house(1, "tiny"), CAM)
    b, c = again.render(p), again.render(p)
    for x, y in ((a, b), (b, c)):
        assert (
            np.array_equal(x.rgb, y.rgb)
            and np.array_equal(x.labels, y.labels)
            and np.array_equal(x.depth, y.depth)
        )


@pytest.mark.render
def test_scenes_of_several_houses_render_side_by_side(renderer):
    """One renderer, many scenes: loading a house leaves the scenes loaded before intact."""
    specs = [generate_house(2, "tiny"), generate_house(3, "tiny")]
    poses = [_room_poses(s, 1)[0] for s in specs]
    alone = [renderer.load(s, CAM).render(p) for s, p in zip(specs, poses, strict=True)]
    both = [renderer.load(s, CAM) for s in specs]
    for _ in range(2):
        for scene, p, ref in zip(both, poses, alone, strict=True):
            f = scene.render(p)
            assert np.array_equal(f.rgb, ref.rgb) and np.array_equal(f.labels, ref.labels)
            assert np.array_equal(f.depth, ref.depth)
    assert not np.array_equal(alone[0].rgb, alone[1].rgb)
    both[0].close()
    with pytest.raises(RuntimeError, match="closed"):
        both[0].render(poses[0])


def _ray_box_depth(cam: CameraConfig, pose: Pose2D, box) -> np.ndarray:
    """z-depth of every pixel ray to the inside of an axis-aligned box (x0, y0, z0, x1, y1, z1)."""
    j, i = np.mgrid[0 : cam.height, 0 : cam.width]
    pix = np.stack([i + 0.5, j + 0.5, np.ones_like(i, dtype=float)], -1)
    d_cam = pix @ np.linalg.inv(cam.intrinsics()).T  # z = 1
    T = cam.cam_to_world(pose)
    d = d_cam @ T[:3, :3].T
    o = T[:3, 3]
    lo, hi = np.array(box[:3]), np.array(box[3:])
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (hi - o) / d, (lo - o) / d)
    return np.min(np.where(np.isfinite(t) & (t > 0), t, np.inf), axis=-1)  # z = 1 in camera, so t is depth


@pytest.mark.render
def test_depth_agrees_with_geometry_of_an_empty_room(renderer):
    spec = generate_house(4, "tiny")
    room = spec.rooms[0]
    empty = dataclasses.replace(spec, rooms=[room], doors=[], windows=[], groups=[], lights=spec.lights[:1])
    scene = renderer.load(empty, CAM)
    x0, y0, x1, y1 = room.rect
    for k, (fx, fy) in enumerate([(0.5, 0.5), (0.3, 0.6), (0.7, 0.35)]):
        pose = Pose2D(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0), 0.4 + k * 2.1)
        f = scene.render(pose)
        expect = _ray_box_depth(CAM, pose, (x0, y0, 0.0, x1, y1, spec.wall_height))
        assert np.abs(f.depth - expect).max() < 0.01
        assert set(np.unique(f.labels)) <= {CLASS_ID["wall"], CLASS_ID["floor"], CLASS_ID["ceiling"]}
    # facing the east wall from the centre: the centre pixels see it at exactly the distance
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    f = scene.render(Pose2D(cx, cy, 0.0))
    assert f.depth[15:17, 15:17] == pytest.approx(x1 - cx, abs=2e-3)
    assert (f.labels[15:17, 15:17] == CLASS_ID["wall"]).all()


@pytest.mark.render
def test_bare_scene_renders_one_box(renderer):
    f = renderer.bare_scene(CAM).render(Pose2D(0.0, 0.0, 0.0))
    assert (f.labels == CLASS_ID["misc"]).any() and (f.labels == UNKNOWN).any()
