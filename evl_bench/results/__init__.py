"""Results as data: episode records as a pandas frame, score matrices, CSV export.

``load(path)`` reads a results folder, one results file or a submitted bundle (a folder with a
``manifest.json`` or a ``.tar.gz``), runs the same cheap checks as the leaderboard, and returns one
row per episode (:data:`COLUMNS`). ``score_matrix`` turns one task and split of it into an
episodes x agents matrix; ``rliable_scores`` gives that matrix in the form ``rliable`` takes.
The names load lazily (from ``evl_bench.results.frame``), so that ``evl-bench --help`` imports no
pandas.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from evl_bench.results.frame import COLUMNS, load, records_frame, rliable_scores, score_matrix

__all__ = ["COLUMNS", "load", "records_frame", "rliable_scores", "score_matrix"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("evl_bench.results.frame"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
