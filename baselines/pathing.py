"""Following a geodesic shortest path with the paper's discrete actions (shared by frontier and space filler).

The goal is given by its geodesic distance field on a :class:`NavGrid`. Each step the follower looks at
the 24 headings reachable by k rotations of 15 degrees followed by one MoveForward, simulates the move on
the grid (blocked moves are discarded) and measures the decrease of the (bilinearly interpolated) field.
It turns toward the heading with the largest decrease and walks forward once the current heading is
within ``tolerance_m`` of the best; this descends the distance field, i.e. follows the geodesic shortest
path, while the camera looks where the agent goes. When no forward move makes progress it tries a strafe,
and reports being stuck (None) when nothing does. Every executed move lowers the field by at least
``min_progress_m``, so the follower cannot cycle.
"""

from __future__ import annotations

import numpy as np

from baselines.perception import MOVE_FORWARD, MOVE_LEFT, MOVE_RIGHT, ROTATE_LEFT, ROTATE_RIGHT
from evl_bench.world.geometry import TURN_STEP_RAD, Pose2D
from evl_bench.world.navigation import NavGrid, wrap_angle

HEADINGS = tuple(range(-11, 13))  # rotation counts; +12 and -12 are the same heading


def descend(
    grid: NavGrid,
    field: np.ndarray,
    pose: Pose2D,
    tolerance_m: float = 0.015,
    min_progress_m: float = 0.02,
) -> int | None:
    """Next movement action that descends ``field`` from ``pose``, or None when no move makes progress."""
    here = grid.field_at(field, pose.xy)
    gains = {}
    for k in HEADINGS:
        turned = Pose2D(pose.x, pose.y, wrap_angle(pose.yaw + k * TURN_STEP_RAD))
        moved, blocked = grid.step(turned, MOVE_FORWARD)
        gains[k] = -np.inf if blocked else here - grid.field_at(field, moved.xy)
    best = max(HEADINGS, key=lambda k: (gains[k], -abs(k)))
    if gains[best] >= min_progress_m:
        if gains[0] >= max(gains[best] - tolerance_m, min_progress_m):
            return MOVE_FORWARD
        return ROTATE_LEFT if best > 0 else ROTATE_RIGHT
    for action in (MOVE_LEFT, MOVE_RIGHT):
        moved, blocked = grid.step(pose, action)
        if not blocked and here - grid.field_at(field, moved.xy) >= min_progress_m:
            return action
    return None
