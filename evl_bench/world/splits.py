"""Fixed house seeds of the benchmark splits, sized like the paper's Matterport3D split (61 / 11 / 18).

train = seeds 1000..1060, val = 2000..2010, test = 3000..3017. The seed blocks are disjoint by
construction and never change: results on a split are comparable across versions only because of it.
"""

from __future__ import annotations

SPLIT_SIZES = {"train": 61, "val": 11, "test": 18}
_FIRST_SEED = {"train": 1000, "val": 2000, "test": 3000}

SPLITS: dict[str, tuple[int, ...]] = {
    name: tuple(range(_FIRST_SEED[name], _FIRST_SEED[name] + size)) for name, size in SPLIT_SIZES.items()
}


def split_seeds(name: str) -> list[int]:
    """House seeds of split ``name`` ("train", "val" or "test")."""
    try:
        return list(SPLITS[name])
    except KeyError:
        raise ValueError(f"unknown split {name!r}; choose one of {sorted(SPLITS)}") from None


def split_of(seed: int) -> str | None:
    """Name of the split a house seed belongs to, or None for seeds outside every split."""
    return next((name for name, seeds in SPLITS.items() if seed in seeds), None)
