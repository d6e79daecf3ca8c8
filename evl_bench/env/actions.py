"""The action space of the task, in the paper's order, and the privileged information an agent may declare."""

from __future__ import annotations

from typing import Any

import numpy as np

ACTIONS = ("MoveForward", "MoveLeft", "MoveRight", "RotateLeft", "RotateRight", "Annotate", "Collect")
MOVE_FORWARD, MOVE_LEFT, MOVE_RIGHT, ROTATE_LEFT, ROTATE_RIGHT, ANNOTATE, COLLECT = range(7)
NUM_MOVES = 5  # actions 0..4 are movements
PRIVILEGED = frozenset({"pose", "depth", "floor_plan"})


def check_action(action: Any) -> int:
    """The action as an int, or ValueError naming the valid ones."""
    if isinstance(action, np.ndarray) and action.shape == ():
        action = action.item()
    if (
        isinstance(action, bool)
        or not isinstance(action, (int, np.integer))
        or not 0 <= int(action) < len(ACTIONS)
    ):
        raise ValueError(
            f"invalid action {action!r}: expected an int in 0..{len(ACTIONS) - 1} ({', '.join(ACTIONS)})"
        )
    return int(action)
