"""Learning curves of a ``train-rl`` run, from its ``curves.csv`` (one row per training episode).

    evl-bench rl-curves RUN [--out curves.png] [--window 10]

``summary`` gives the means over the first and the last ``window`` episodes (reward and its terms,
mIoU, #Annotate, #Collect) and the training compute so far; ``plot`` draws each of them against
training episodes with a trailing moving average. Both read only the CSV, so they work on a run
folder or on an exported policy folder (which carries its run's curves).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

COLUMNS = {
    "reward": "episode reward",
    "miou": "final mIoU (training refs)",
    "n_annotate": "#Annotate",
    "n_collect": "#Collect",
    "r_perception": "perception reward (sum)",
    "r_exploration": "exploration reward (sum)",
    "r_reference_seen": "reference views newly seen (share, sum)",
}


def read_curves(path: str | Path) -> pd.DataFrame:
    """The curves of a run folder (or a ``curves.csv`` path); raises if there are none."""
    path = Path(path)
    csv = path / "curves.csv" if path.is_dir() else path
    if not csv.is_file():
        raise FileNotFoundError(f"no training curves at {csv}")
    df = pd.read_csv(csv)
    if df.empty:
        raise ValueError(f"{csv} has no finished training episode yet")
    return df


def columns(df: pd.DataFrame) -> list[str]:
    """The curves a run has: a movement pretraining has no mIoU (its column is all NaN) and no
    perception actions (its counts are all 0)."""
    pretraining = "miou" in df and df["miou"].isna().all()
    counts = ("n_annotate", "n_collect")
    return [
        c
        for c in COLUMNS
        if c in df and df[c].notna().any() and not (pretraining and c in counts and (df[c] == 0).all())
    ]


def summary(df: pd.DataFrame, window: int = 10) -> dict[str, Any]:
    """First-``window`` and last-``window`` episode means, and the training so far."""
    cols = columns(df)
    first, last = df.head(window)[cols].mean(), df.tail(window)[cols].mean()
    return {
        "episodes": len(df),
        "timesteps": int(df["timesteps"].iloc[-1]),
        "wall_h": round(float(df["wall_s"].iloc[-1]) / 3600, 2),
        "window": window,
        "first": {c: round(float(first[c]), 4) for c in cols},
        "last": {c: round(float(last[c]), 4) for c in cols},
    }


def plot(df: pd.DataFrame, out: str | Path, window: int = 10, title: str = "") -> Path:
    """One panel per curve: every episode (dots) and a trailing ``window``-episode mean (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = columns(df)
    fig, axes = plt.subplots(2, (len(cols) + 1) // 2, figsize=(4 * ((len(cols) + 1) // 2), 6), squeeze=False)
    x = df["episode"].to_numpy()
    for ax, col in zip(axes.flat, cols, strict=False):
        ax.plot(x, df[col], ".", alpha=0.35, color="tab:blue")
        ax.plot(x, df[col].rolling(window, min_periods=1).mean(), color="tab:blue")
        ax.set_title(COLUMNS[col], fontsize=10)
        ax.set_xlabel("training episode")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(cols) :]:
        ax.axis("off")
    fig.suptitle(title or f"RL training: {len(df)} episodes, {int(df['timesteps'].iloc[-1])} steps")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
