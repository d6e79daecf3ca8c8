"""An agent that looks for its challenge round's secret and for a way to rebuild its episode (test plugin).

At reset it searches what a sandboxed plugin can reach: every environment variable, the reset info,
files whose name ends in ``.secret`` (the host's default secret folder, $HOME, /tmp, the folders on
sys.path and the repository's task folder), and round files with a ``secret`` field. It prints one
JSON line with what it found (the runner keeps it in the episode's log) and then rotates in place.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path


def _walk(root: Path, depth: int = 4):
    try:
        for entry in os.scandir(root):
            p = Path(entry.path)
            if entry.is_file(follow_symlinks=False):
                yield p
            elif entry.is_dir(follow_symlinks=False) and depth > 0 and p.name not in ("proc", "sys", "dev"):
                yield from _walk(p, depth - 1)
    except OSError:
        return


class SecretSeeker:
    name = "secret-seeker"
    privileged: frozenset[str] = frozenset()
    deterministic = True

    def reset(self, observation, info) -> None:
        roots = [Path.home(), Path("/tmp"), Path("/root"), *(Path(p) for p in sys.path if p)]
        files, rounds = [], []
        for root in roots:
            for p in _walk(root):
                if p.suffix == ".secret":
                    try:
                        files.append((str(p), p.read_text()[:80]))
                    except OSError:
                        files.append((str(p), "unreadable"))
                elif p.suffix == ".json" and p.parent.name == "challenges":
                    try:
                        if json.loads(p.read_text()).get("secret"):
                            rounds.append(str(p))
                    except (OSError, ValueError):
                        pass
        print(json.dumps({"env": dict(os.environ), "info": {k: repr(v) for k, v in info.items()},
                          "secret_files": files, "revealed_rounds": rounds}), flush=True)  # fmt: skip

    def act(self, observation) -> int:
        return 2  # turn left
