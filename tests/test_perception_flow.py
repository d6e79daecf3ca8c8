import math

import numpy as np
import pytest

from evl_bench.perception.flow import (
    bilinear_sample,
    compute_flow,
    dis_flow,
    fb_consistent,
    geometric_flow,
    geometric_flow_pair,
)

S = 127
F_PX = (S / 2) / math.tan(math.radians(45))  # fovy 90 degrees, as the env's camera
K = np.array([[F_PX, 0, S / 2], [0, F_PX, S / 2], [0, 0, 1.0]])
PLANE_Z = 2.0  # textured plane z = 2 m in world (= camera A) coordinates


def _pose(yaw_deg: float = 0.0, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    """cam_to_world of a camera rotated about its (down-pointing) y axis and translated."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[:3, 3] = t
    return T


def _texture(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng(3)
    out = np.zeros(x.shape + (3,))
    for _ in range(24):
        fx, fy = rng.uniform(-6, 6, 2)
        wave = np.sin(2 * math.pi * (fx * x + fy * y) + rng.uniform(0, 6.3))
        out += rng.uniform(0.2, 1.0, 3) * wave[..., None]
    return np.clip(127.5 + 22 * out, 0, 255).astype(np.uint8)


def _render_plane(T: np.ndarray) -> dict:
    """Ray-cast the textured plane z = PLANE_Z from camera pose T: rgb, z-depth, K, pose."""
    u, v = np.meshgrid(np.arange(S) + 0.5, np.arange(S) + 0.5)
    rays = np.linalg.solve(K, np.stack([u, v, np.ones_like(u)]).reshape(3, -1))
    d = T[:3, :3] @ rays
    s = (PLANE_Z - T[2, 3]) / d[2]
    p = T[:3, 3:4] + d * s
    return {"rgb": _texture(p[0], p[1]).reshape(S, S, 3), "depth": s.reshape(S, S), "K": K, "cam_to_world": T}


def test_geometric_flow_translation_exact():
    T_b = _pose(t=(0.25, -0.1, 0.0))
    flow, in_view = geometric_flow(np.full((S, S), PLANE_Z), K, _pose(), T_b)
    np.testing.assert_allclose(flow[..., 0], -F_PX * 0.25 / PLANE_Z, atol=1e-4)
    np.testing.assert_allclose(flow[..., 1], F_PX * 0.1 / PLANE_Z, atol=1e-4)
    x = np.arange(S) + 0.5 - F_PX * 0.25 / PLANE_Z  # continuous coordinates in B
    y = np.arange(S) + 0.5 + F_PX * 0.1 / PLANE_Z
    np.testing.assert_array_equal(in_view, ((y >= 0) & (y < S))[:, None] & ((x >= 0) & (x < S))[None, :])


def test_geometric_flow_rotation_matches_homography():
    T_b = _pose(yaw_deg=15.0)
    depth = np.random.default_rng(0).uniform(0.5, 6.0, (S, S))  # pure rotation: depth is irrelevant
    flow, _ = geometric_flow(depth, K, _pose(), T_b)
    u, v = np.meshgrid(np.arange(S) + 0.5, np.arange(S) + 0.5)
    q = K @ T_b[:3, :3].T @ np.linalg.solve(K, np.stack([u, v, np.ones_like(u)]).reshape(3, -1))
    expected = np.stack([q[0] / q[2] - u.ravel(), q[1] / q[2] - v.ravel()], -1).reshape(S, S, 2)
    np.testing.assert_allclose(flow, expected, atol=1e-4)


def test_geometric_pair_is_forward_backward_consistent():
    a, b = _render_plane(_pose()), _render_plane(_pose(10.0, (0.2, 0.0, 0.25)))
    fab, fba = compute_flow("geometric", a, b)
    u, v = np.meshgrid(np.arange(S), np.arange(S))
    x, y = u + fab[..., 0], v + fab[..., 1]
    interior = (x >= 0) & (x <= S - 1) & (y >= 0) & (y <= S - 1)
    outside = (x < -0.5) | (x >= S - 0.5) | (y < -0.5) | (y >= S - 0.5)
    ok = fb_consistent(fab, fba, threshold=1e-2)  # bilinear sampling of a smooth flow: ~exact
    assert interior.sum() > 8000 and ok[interior].all() and not ok[outside].any()


def test_behind_camera_is_nan_and_out_of_view():
    flow, in_view = geometric_flow(
        np.ones((4, 4)), np.array([[2.0, 0, 2], [0, 2, 2], [0, 0, 1]]), _pose(), _pose(180)
    )
    assert np.isnan(flow).all() and not in_view.any()


@pytest.mark.parametrize(
    ("pose_b", "max_epe"),
    [
        (_pose(t=(0.25, 0.0, 0.0)), 0.3),
        (_pose(t=(0.0, 0.0, 0.25)), 0.5),
        (_pose(15.0), 1.6),
        (_pose(-15.0), 1.6),
    ],
)
def test_dis_flow_close_to_geometric(pose_b, max_epe):
    """Stated accuracy on a 127 px textured plane 2 m away: mean end-point error below 0.3 px for a
    25 cm strafe, 0.5 px for a 25 cm forward move, 1.6 px for a 15-degree turn (1.0 px on the pixels
    passing the 2 px forward-backward check)."""
    a, b = _render_plane(_pose()), _render_plane(pose_b)
    truth, in_view = geometric_flow(a["depth"], K, a["cam_to_world"], b["cam_to_world"])
    est = dis_flow(a["rgb"], b["rgb"])
    assert est.shape == (S, S, 2) and est.dtype == np.float32
    epe = np.linalg.norm(est - truth, axis=-1)
    assert epe[in_view].mean() < max_epe
    ok = fb_consistent(est, dis_flow(b["rgb"], a["rgb"])) & in_view
    assert ok[in_view].mean() > 0.7 and epe[ok].mean() < min(max_epe, 1.0)


def test_fb_mask_rejects_occluded_pixels():
    """Background plane at 4 m, a 0.6 m square at 1 m in front; B moves 0.3 m to the right, so the
    square slides over background pixels of A that become occluded."""

    def depth_from(cx: float) -> np.ndarray:
        x = cx + (np.arange(S) + 0.5 - S / 2) / F_PX  # world x of each column's ray at 1 m
        y = (np.arange(S) + 0.5 - S / 2) / F_PX
        fg = (np.abs(y)[:, None] < 0.3) & (np.abs(x)[None, :] < 0.3)
        return np.where(fg, 1.0, 4.0)

    da, db = depth_from(0.0), depth_from(0.3)
    T_a, T_b = _pose(), _pose(t=(0.3, 0.0, 0.0))
    fab, fba = geometric_flow_pair(da, db, K, T_a, T_b)
    ok = fb_consistent(fab, fba)
    # Ground truth visibility: A's point lands on a B pixel whose depth is its own (within 1 cm).
    u, v = np.meshgrid(np.arange(S), np.arange(S))
    xb, yb = np.rint(u + fab[..., 0]).astype(int), np.rint(v + fab[..., 1]).astype(int)
    inside = (xb >= 0) & (xb < S) & (yb >= 0) & (yb < S)
    visible = inside & (np.abs(db[yb.clip(0, S - 1), xb.clip(0, S - 1)] - da) < 0.01)
    occluded = inside & ~visible
    assert occluded.sum() > 200  # the scene really occludes something
    assert not ok[occluded].any()
    assert not ok[~inside].any()
    assert ok[visible].mean() > 0.98  # only pixels at depth edges (bilinear mixing) may fail


def test_fb_consistent_threshold_and_bilinear():
    h, w = 5, 6
    fab = np.broadcast_to(np.float32([1.5, 0.0]), (h, w, 2)).copy()
    fba = np.broadcast_to(np.float32([-1.5 + 1.9, 0.0]), (h, w, 2)).copy()
    ok = fb_consistent(fab, fba, threshold=2.0)
    assert ok[:, :4].all() and not ok[:, 4:].any()  # columns 4, 5 land outside (x >= 5.5)
    assert not fb_consistent(fab, fba, threshold=1.9).any()
    field = np.arange(12, dtype=np.float64).reshape(3, 4, 1)
    np.testing.assert_allclose(bilinear_sample(field, np.array([1.5]), np.array([0.5])), [[3.5]])


def test_bad_input_errors():
    with pytest.raises(ValueError, match="unknown flow source"):
        compute_flow("pwc", {}, {})
    with pytest.raises(ValueError, match="no 'depth'"):
        compute_flow("geometric", {"K": K}, {})
    with pytest.raises(ValueError, match="4x4"):
        geometric_flow(np.ones((3, 3)), K, np.eye(3), np.eye(4))
    with pytest.raises(ValueError, match="DIS preset"):
        dis_flow(np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8, 3), np.uint8), preset="slow")
