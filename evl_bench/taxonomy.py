"""The Matterport3D 40-category taxonomy (mpcat40) that every evl-bench house is labelled with.

Class ids are 0..39 in the mpcat40 order (mpcat40 index minus one: mpcat40's 0 'void' and 41
'unlabeled' do not exist here, since every pixel of a closed procedural house has a class).
Label maps use ``UNKNOWN`` (255) for pixels whose label is not known (propagation failures);
losses and metrics ignore it.
"""

from __future__ import annotations

MPCAT40: tuple[str, ...] = (
    "wall", "floor", "chair", "door", "table", "picture", "cabinet", "cushion", "window", "sofa",
    "bed", "curtain", "chest_of_drawers", "plant", "sink", "stairs", "ceiling", "toilet", "stool",
    "towel", "mirror", "tv_monitor", "shower", "column", "bathtub", "counter", "fireplace",
    "lighting", "beam", "railing", "shelving", "blinds", "gym_equipment", "seating", "board_panel",
    "furniture", "appliances", "clothes", "objects", "misc",
)  # fmt: skip
NUM_CLASSES: int = len(MPCAT40)
UNKNOWN: int = 255
CLASS_ID: dict[str, int] = {name: i for i, name in enumerate(MPCAT40)}

assert NUM_CLASSES == 40


def class_id(name: str) -> int:
    """Return the class id of an mpcat40 name; raises KeyError with the valid names otherwise."""
    try:
        return CLASS_ID[name]
    except KeyError:
        raise KeyError(f"{name!r} is not an mpcat40 class; valid: {', '.join(MPCAT40)}") from None


def palette() -> list[tuple[int, int, int]]:
    """A fixed, distinguishable RGB colour per class (for drawing label maps)."""
    import colorsys

    cols = []
    for i in range(NUM_CLASSES):
        h = (i * 0.618033988749895) % 1.0
        s = 0.55 + 0.45 * ((i * 7) % 3) / 2
        v = 0.65 + 0.35 * ((i * 5) % 2)
        r, g, b = colorsys.hsv_to_rgb(h, s, v)
        cols.append((int(r * 255), int(g * 255), int(b * 255)))
    return cols
