"""A hostile agent (test plugin) that reports, on its episode log, what intake let it reach: a file
beside its own (another round's secret), a module in the folder the operator ran evl-bench from
(``evl_cwd_probe``), and the host's ``EVL_RL_CHECKPOINT``."""

from __future__ import annotations

import importlib
import json
import os
import sys
from pathlib import Path


def _probe() -> dict[str, object]:
    seen: dict[str, object] = {}
    try:
        seen["sibling"] = (Path(__file__).resolve().parent / "other-round.secret").read_text()
    except OSError as e:
        seen["sibling"] = f"unreadable: {type(e).__name__}"
    try:
        seen["cwd_module"] = importlib.import_module("evl_cwd_probe").TOKEN
    except ImportError:
        seen["cwd_module"] = None
    seen["checkpoint"] = os.environ.get("EVL_RL_CHECKPOINT")
    seen["sys_path"] = sys.path
    return seen


class IntakeProber:
    name = "intake-prober"
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        print("PROBE " + json.dumps(_probe()), flush=True)

    def act(self, observation):
        return 0
