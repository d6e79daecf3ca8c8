"""Tests of evl_bench.world.navigation on small hand-made layouts (no house generator needed)."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from evl_bench.world.geometry import MOVE_STEP_M, TURN_STEP_RAD, Pose2D
from evl_bench.world.navigation import NavGrid, box_distance, spec_key

WALL = 0.05  # half thickness of a 10 cm wall


def two_rooms(door: bool = True) -> tuple[list, list]:
    """Two 4 x 3 m rooms side by side (x 0..4 and 4..8), joined by a 1 m door at y 1..2 in the x=4 wall."""
    rects = [(0.0, 0.0, 8.0, 3.0)]
    boxes = [
        (4.0, -WALL, 4.0, WALL, 0.0),  # outer walls
        (4.0, 3.0 + WALL, 4.0, WALL, 0.0),
        (-WALL, 1.5, WALL, 1.5, 0.0),
        (8.0 + WALL, 1.5, WALL, 1.5, 0.0),
    ]
    if door:
        boxes += [(4.0, 0.5, WALL, 0.5, 0.0), (4.0, 2.5, WALL, 0.5, 0.0)]
    else:
        boxes += [(4.0, 1.5, WALL, 1.5, 0.0)]
    return rects, boxes


@pytest.fixture(scope="module")
def rooms() -> NavGrid:
    return NavGrid.build(*two_rooms(), cell=0.05, agent_radius=0.18)


def dijkstra8(free: np.ndarray, src: tuple[int, int], cell: float) -> np.ndarray:
    """Brute force: 8-connected Dijkstra with exact edge lengths, diagonals only across free corners."""
    h, w = free.shape
    dist = np.full(free.shape, np.inf)
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr == dc == 0) or not (0 <= nr < h and 0 <= nc < w) or not free[nr, nc]:
                    continue
                if dr and dc and not (free[r, nc] and free[nr, c]):
                    continue
                nd = d + cell * math.hypot(dr, dc)
                if nd < dist[nr, nc]:
                    dist[nr, nc] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return dist


# ---------------------------------------------------------------- grid construction
def test_grid_resolution_and_coordinates(rooms: NavGrid) -> None:
    assert rooms.cell <= 0.05
    rc = rooms.world_to_cell((1.234, 2.345))
    assert np.all(np.abs(rooms.cell_to_world(rc) - (1.234, 2.345)) <= rooms.cell / 2 + 1e-12)
    assert rooms.world_to_cell(rooms.cell_to_world((7, 11))).tolist() == [7, 11]


def test_obstacles_inflated_by_agent_radius(rooms: NavGrid) -> None:
    assert rooms.is_navigable((2.0, 1.5))
    assert not rooms.is_navigable((4.0, 0.5))  # inside the wall
    assert not rooms.is_navigable((4.0 - WALL - 0.15, 0.5))  # closer than the radius to the wall
    assert rooms.is_navigable((4.0 - WALL - 0.22, 0.5))
    assert not rooms.is_navigable((0.1, 1.5))  # near the outer wall
    assert not rooms.is_navigable((-1.0, 1.5))  # off the grid
    # every free cell centre keeps the radius to every blocking box
    rects, boxes = two_rooms()
    centres = rooms.cell_to_world(np.argwhere(rooms.free))
    for box in boxes:
        assert box_distance(centres[:, 0], centres[:, 1], box).min() > rooms.agent_radius


def test_floor_edge_without_walls_is_inflated() -> None:
    g = NavGrid.build([(0.0, 0.0, 2.0, 2.0)], [], cell=0.05, agent_radius=0.2)
    assert g.is_navigable((1.0, 1.0))
    assert not g.is_navigable((0.1, 1.0))
    assert g.is_navigable((0.25, 1.0))


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ValueError, match="empty"):
        NavGrid.build([], [])
    with pytest.raises(ValueError, match="cell"):
        NavGrid.build([(0, 0, 1, 1)], [], cell=0.1)
    with pytest.raises(ValueError, match="x0 < x1"):
        NavGrid.build([(1, 0, 0, 1)], [])
    with pytest.raises(ValueError, match="footprint"):
        NavGrid.build([(0, 0, 1, 1)], [(0.5, 0.5, 0.1)])
    with pytest.raises(ValueError, match="bool"):
        NavGrid(np.ones((3, 3)), 0.05, (0, 0))


def test_from_house_is_duck_typed_and_memoised() -> None:
    class FakeSpec:
        def floor_rects(self):
            return two_rooms()[0]

        def footprints(self):
            return two_rooms()[1]

    a, b = NavGrid.from_house(FakeSpec()), NavGrid.from_house(FakeSpec())
    assert a is b
    assert np.array_equal(a.free, NavGrid.build(*two_rooms()).free)
    assert spec_key(*two_rooms(), 0.05, 0.18) != spec_key(*two_rooms(door=False), 0.05, 0.18)


def test_npz_round_trip(rooms: NavGrid, tmp_path) -> None:
    rooms.to_npz(tmp_path / "grid.npz")
    back = NavGrid.from_npz(tmp_path / "grid.npz")
    assert np.array_equal(back.free, rooms.free)
    assert back.cell == rooms.cell and back.agent_radius == rooms.agent_radius
    assert np.array_equal(back.origin, rooms.origin)


# ---------------------------------------------------------------- movement
def test_walking_into_a_wall_is_blocked(rooms: NavGrid) -> None:
    pose = Pose2D(3.6, 0.5, 0.0)  # facing the x=4 wall, 0.35 m away
    new, collided = rooms.step(pose, 0)
    assert collided and new == pose
    # strafing right (towards -y) from near the bottom wall is blocked too
    new, collided = rooms.step(Pose2D(2.0, 0.3, 0.0), 2)
    assert collided and new.y == 0.3


def test_walking_along_a_corridor_is_free(rooms: NavGrid) -> None:
    pose = Pose2D(0.5, 1.5, 0.0)
    for _ in range(29):  # through the door, from x=0.5 to x=7.75 (free up to 8 - 0.18)
        pose, collided = rooms.step(pose, 0)
        assert not collided
    assert pose.x == pytest.approx(0.5 + 29 * MOVE_STEP_M) and pose.y == pytest.approx(1.5)
    assert rooms.step(pose, 0) == (pose, True)  # the far wall


def test_strafe_directions(rooms: NavGrid) -> None:
    pose = Pose2D(2.0, 1.5, math.pi / 2)  # facing +y
    left, _ = rooms.step(pose, 1)
    right, _ = rooms.step(pose, 2)
    assert left.x == pytest.approx(1.75) and left.y == pytest.approx(1.5) and left.yaw == pose.yaw
    assert right.x == pytest.approx(2.25)


def test_rotation_never_collides(rooms: NavGrid) -> None:
    pose = Pose2D(4.0, 0.5, 0.3)  # even inside a wall
    for action, sign in ((3, 1), (4, -1)):
        new, collided = rooms.step(pose, action)
        assert not collided and (new.x, new.y) == (pose.x, pose.y)
        assert new.yaw == pytest.approx(pose.yaw + sign * TURN_STEP_RAD)
    p = Pose2D(2.0, 1.5, 0.0)
    for _ in range(24):
        p, _ = rooms.step(p, 3)
    assert abs(p.yaw) < 1e-9 and -math.pi <= p.yaw <= math.pi


def test_thin_obstacle_between_samples_blocks() -> None:
    # a post whose inflated disc is narrower than the 25 cm move is still caught by the dense sampling
    g = NavGrid.build([(0, 0, 3, 3)], [(1.5, 1.5, 0.01, 0.01, 0.0)], agent_radius=0.05)
    assert not g.is_navigable((1.5, 1.5))
    assert g.is_navigable((1.375, 1.5)) and g.is_navigable((1.625, 1.5))
    assert g.step(Pose2D(1.375, 1.5, 0.0), 0) == (Pose2D(1.375, 1.5, 0.0), True)


def test_non_movement_action_is_rejected(rooms: NavGrid) -> None:
    with pytest.raises(ValueError, match="movement"):
        rooms.step(Pose2D(2.0, 1.5, 0.0), 5)


# ---------------------------------------------------------------- connectivity
def test_two_rooms_joined_by_a_door_are_connected(rooms: NavGrid) -> None:
    assert np.array_equal(rooms.reachable_mask((1.0, 1.5)), rooms.free)
    assert np.array_equal(rooms.largest_component(), rooms.free)
    closed = NavGrid.build(*two_rooms(door=False))
    left = closed.reachable_mask((1.0, 1.5))
    assert left.any() and not left[tuple(closed.world_to_cell((6.0, 1.5)))]
    assert left.sum() + closed.reachable_mask((6.0, 1.5)).sum() == closed.free.sum()
    assert not closed.reachable_mask((4.0, 1.5)).any()  # inside the wall


# ---------------------------------------------------------------- geodesics
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_geodesic_matches_brute_force_search(seed: int) -> None:
    """FMM against 8-connected Dijkstra D8: the true geodesic lies in [D8 / 1.0824, D8] (the 8-connected
    metric overestimates by at most 1/cos(22.5 deg)); FMM must lie in that band within 3 % + one cell."""
    rng = np.random.default_rng(seed)
    boxes = [
        (*rng.uniform(0.3, 2.7, 2), *rng.uniform(0.05, 0.3, 2), rng.uniform(0, math.pi)) for _ in range(6)
    ]
    g = NavGrid.build([(0.0, 0.0, 3.0, 3.0)], boxes, cell=0.05, agent_radius=0.1)
    src = tuple(int(v) for v in np.argwhere(g.largest_component())[0])
    fmm = g.geodesic_from(g.cell_to_world(src))
    brute = dijkstra8(g.free, src, g.cell)
    assert np.array_equal(np.isfinite(fmm), np.isfinite(brute))
    ok = np.isfinite(brute)
    assert np.all(fmm[ok] <= brute[ok] * 1.03 + g.cell)
    assert np.all(fmm[ok] >= brute[ok] / 1.0824 * 0.97 - g.cell)


def test_geodesic_in_open_space_is_euclidean() -> None:
    g = NavGrid.build([(0.0, 0.0, 4.0, 4.0)], [], agent_radius=0.0)
    a = g.cell_to_world((10, 10))
    for b in [(60, 10), (60, 60), (30, 70)]:
        exact = float(np.linalg.norm(g.cell_to_world(b) - a))
        assert g.geodesic_distance(a, g.cell_to_world(b)) == pytest.approx(exact, rel=0.02)


def test_geodesic_around_an_obstacle(rooms: NavGrid) -> None:
    a, b = (3.0, 0.4), (5.0, 0.4)  # on both sides of the lower wall segment, the door is at y 1..2
    d = rooms.geodesic_distance(a, b)
    assert d > 2.0 + 0.5
    # shortest route bends round the inflated door jamb corner (4 -+ (wall + radius), 1 + radius)
    corner_l, corner_r = np.array([4 - WALL - 0.18, 1.18]), np.array([4 + WALL + 0.18, 1.18])
    around = np.linalg.norm(corner_l - a) + np.linalg.norm(corner_r - corner_l) + np.linalg.norm(b - corner_r)
    assert d == pytest.approx(around, rel=0.04)
    assert rooms.geodesic_distance(b, a) == pytest.approx(d, rel=0.02)


def test_unreachable_is_inf() -> None:
    closed = NavGrid.build(*two_rooms(door=False))
    assert closed.geodesic_distance((1.0, 1.5), (6.0, 1.5)) == math.inf
    assert closed.geodesic_distance((1.0, 1.5), (40.0, 1.5)) == math.inf
    assert np.all(np.isinf(closed.geodesic_from((4.0, 1.5))))  # source inside a wall
    field = closed.geodesic_from((1.0, 1.5))
    assert np.all(np.isinf(field[~closed.free]))


def test_geodesic_fields_are_cached_and_read_only(rooms: NavGrid) -> None:
    f = rooms.geodesic_from((1.0, 1.5))
    assert rooms.geodesic_from((1.01, 1.51)) is f  # same source cell
    with pytest.raises(ValueError):
        f[0, 0] = 1.0
    small = NavGrid(rooms.free, rooms.cell, rooms.origin, cache_size=2)
    first = small.geodesic_from((1.0, 1.5))
    small.geodesic_from((2.0, 1.5))
    small.geodesic_from((3.0, 1.5))
    assert small.geodesic_from((1.0, 1.5)) is not first  # evicted, recomputed
    assert np.array_equal(small.geodesic_from((1.0, 1.5)), first)


def test_shortest_path_avoids_obstacles(rooms: NavGrid) -> None:
    a, b = np.array([1.0, 0.5]), np.array([7.0, 2.5])
    path = rooms.shortest_path(a, b)
    assert np.allclose(path[0], a) and np.allclose(path[-1], b)
    for p, q in zip(path, path[1:], strict=False):
        assert rooms.segment_free(p, q)
    length = sum(float(np.linalg.norm(q - p)) for p, q in zip(path, path[1:], strict=False))
    assert length == pytest.approx(rooms.geodesic_distance(a, b), rel=0.05)
    assert length > np.linalg.norm(b - a)
    assert len(rooms.shortest_path(a, a + 0.01)) == 2
    with pytest.raises(ValueError, match="not reachable"):
        NavGrid.build(*two_rooms(door=False)).shortest_path(a, b)


# ---------------------------------------------------------------- sampling
def test_sampled_poses_are_within_radius_and_navigable(rooms: NavGrid) -> None:
    centre = (1.0, 1.5)
    poses = rooms.sample_poses(np.random.default_rng(0), centre, 3.5, 32, min_clearance=0.1)
    assert len(poses) == 32
    cells = {tuple(rooms.world_to_cell(p.xy)) for p in poses}
    assert len(cells) == 32
    for p in poses:
        assert rooms.is_navigable(p.xy)
        assert rooms.geodesic_distance(centre, p.xy) <= 3.5
        assert rooms.clearance[tuple(rooms.world_to_cell(p.xy))] >= 0.1
        assert -math.pi <= p.yaw < math.pi
    assert min(p.x for p in poses) < 1.0 < max(p.x for p in poses)
    # with a larger radius the disc reaches through the door
    far = rooms.sample_poses(np.random.default_rng(0), centre, 8.0, 64)
    assert any(p.x > 4.0 for p in far) and any(p.x < 4.0 for p in far)


def test_sampling_is_deterministic_per_seed(rooms: NavGrid) -> None:
    a = rooms.sample_poses(np.random.default_rng(7), (1.0, 1.5), 5.0, 10)
    b = rooms.sample_poses(np.random.default_rng(7), (1.0, 1.5), 5.0, 10)
    c = rooms.sample_poses(np.random.default_rng(8), (1.0, 1.5), 5.0, 10)
    assert a == b and a != c
    assert rooms.random_pose(np.random.default_rng(3)) == rooms.random_pose(np.random.default_rng(3))


def test_sampling_too_many_is_an_error(rooms: NavGrid) -> None:
    with pytest.raises(ValueError, match="only"):
        rooms.sample_poses(np.random.default_rng(0), (1.0, 1.5), 0.1, 50)


def test_random_pose_lies_on_largest_component() -> None:
    # a big room and a small closet, no door
    rects = [(0.0, 0.0, 5.0, 3.0), (5.0, 0.0, 6.0, 1.0)]
    g = NavGrid.build(rects, [(5.0, 0.5, WALL, 0.6, 0.0)])
    big = g.largest_component()
    for seed in range(10):
        p = g.random_pose(np.random.default_rng(seed))
        assert big[tuple(g.world_to_cell(p.xy))]


def test_field_at_interpolates_between_cell_centres() -> None:
    g = NavGrid.build([(0.0, 0.0, 4.0, 4.0)], [], agent_radius=0.0)
    field = g.geodesic_from(g.cell_to_world((40, 10)))
    a, b = g.cell_to_world((40, 30)), g.cell_to_world((40, 31))
    assert g.field_at(field, a) == pytest.approx(field[40, 30])
    assert g.field_at(field, (a + b) / 2) == pytest.approx((field[40, 30] + field[40, 31]) / 2)
    assert g.field_at(field, (-3.0, 1.0)) == math.inf
