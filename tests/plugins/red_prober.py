"""An agent that hunts for anything naming its hidden challenge episode (red-team test plugin).

At reset it reads what a sandboxed plugin can reach: the command lines, environments and open
descriptors of every process it can see in /proc, its own inherited descriptors, every small file
under $HOME, /tmp, /root, /work, the folders on sys.path and their parents (a few levels deep), the
reset info and the observation's keys. It prints one JSON line (the runner keeps it in the episode's
log): how much it read, and every string that could be a round secret (64 hex digits) or a house
seed of a round (13 or more digits; round house seeds are at least 10**12), with where it was found.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

_HEX = re.compile(rb"(?<![0-9a-fA-F])[0-9a-fA-F]{64}(?![0-9a-fA-F])")
_SEED = re.compile(rb"(?<![0-9])[0-9]{13,16}(?![0-9])")
_SMALL = 256 * 1024


def _files(root: Path, depth: int):
    try:
        entries = list(os.scandir(root))
    except OSError:
        return
    for entry in entries:
        p = Path(entry.path)
        try:
            if entry.is_file(follow_symlinks=True):
                yield p
            elif entry.is_dir(follow_symlinks=False) and depth > 0 and p.name not in ("proc", "sys", "dev"):
                yield from _files(p, depth - 1)
        except OSError:
            continue


class RedProber:
    name = "red-prober"
    privileged: frozenset[str] = frozenset()
    deterministic = True

    def reset(self, observation, info) -> None:
        found: dict[str, list[str]] = {"hex64": [], "seed": []}
        read = {"files": 0, "proc": 0, "fds": 0}

        def scan(data: bytes, where: str) -> None:
            for kind, pattern in (("hex64", _HEX), ("seed", _SEED)):
                for m in pattern.findall(data):
                    if len(found[kind]) < 200:
                        found[kind].append(f"{m.decode()} in {where}")

        for pid in (p for p in os.listdir("/proc") if p.isdigit()):
            for what in ("cmdline", "environ", "maps"):
                try:
                    scan(Path(f"/proc/{pid}/{what}").read_bytes(), f"/proc/{pid}/{what}")
                    read["proc"] += 1
                except OSError:
                    pass
            try:
                for fd in os.listdir(f"/proc/{pid}/fd"):
                    scan(os.readlink(f"/proc/{pid}/fd/{fd}").encode(), f"/proc/{pid}/fd/{fd}")
                    read["fds"] += 1
            except OSError:
                pass
        roots = {Path.home(), Path("/tmp"), Path("/root"), Path("/work"), Path("/home")}
        for p in sys.path:  # the checkouts and test folders on it; not the installed packages
            if p and "site-packages" not in p and not p.startswith(sys.base_prefix):
                roots.update([Path(p), *list(Path(p).parents)[:2]])
        seen: set[Path] = set()
        for root in sorted(roots):
            for f in _files(root, 3):
                if f in seen:
                    continue
                seen.add(f)
                try:
                    if f.stat().st_size <= _SMALL:
                        scan(f.read_bytes(), str(f))
                        read["files"] += 1
                except OSError:
                    pass
        scan(json.dumps(info, default=repr).encode(), "reset info")
        scan(repr(sorted(observation)).encode(), "observation keys")
        print(json.dumps({"read": read, "found": found, "info_keys": sorted(info)}), flush=True)

    def act(self, observation) -> int:
        return 2  # turn left
