"""The env's action space, the privileged information an agent may declare and the observation keys
an agent may ask for.

The actions themselves (ids, names, which move the body, the validator) live in ``evl_bench.actions``,
the bottom layer that the world, the env, the agents and the baselines share; they are re-exported
here for code that reads them from the env.
"""

from __future__ import annotations

from evl_bench.actions import (
    ACTIONS,
    ANNOTATE,
    COLLECT,
    MOVE_FORWARD,
    MOVE_LEFT,
    MOVE_RIGHT,
    MOVEMENT_ACTIONS,
    NUM_ACTIONS,
    NUM_MOVES,
    ROTATE_LEFT,
    ROTATE_RIGHT,
    check_action,
    is_movement,
)

PRIVILEGED = frozenset({"pose", "depth", "floor_plan"})
#: Keys an agent gets only when it names them in ``observation_keys`` (docs/task.md): the network's
#: uncertainty about the current view (softmax maps; Monte-Carlo-dropout mutual information), each an
#: extra cost per step.
OPT_IN_KEYS = frozenset({"uncertainty", "bald"})
#: What an agent that declares no ``observation_keys`` gets (``features``, ``pose`` and ``depth`` only
#: where asked for or declared).
DEFAULT_OBSERVATION_KEYS = frozenset(
    {"image", "segmentation", "propagated", "collided", "features", "pose", "depth"}
)
#: Every key an observation can have (docs/task.md). An agent that declares ``observation_keys`` gets
#: only those.
OBSERVATION_KEYS = DEFAULT_OBSERVATION_KEYS | OPT_IN_KEYS

__all__ = [
    "ACTIONS", "ANNOTATE", "COLLECT", "DEFAULT_OBSERVATION_KEYS", "MOVEMENT_ACTIONS", "MOVE_FORWARD", "MOVE_LEFT", "MOVE_RIGHT", "NUM_ACTIONS",
    "NUM_MOVES", "OBSERVATION_KEYS", "OPT_IN_KEYS", "PRIVILEGED", "ROTATE_LEFT", "ROTATE_RIGHT", "check_action", "is_movement",
]  # fmt: skip
