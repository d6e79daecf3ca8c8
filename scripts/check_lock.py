"""Check that requirements.lock agrees with pyproject.toml: every dependency, every extra's requirement and
the build requirements are locked at a version inside its range, every locked package carries hashes, the lock is for a Python
that requires-python allows, torch is a CPU build and no CUDA package is locked.

    python scripts/check_lock.py        # prints each problem; exit 1 when there is one

tests/test_lock.py runs it; scripts/lock.sh regenerates the lock and runs it.
"""

from __future__ import annotations

import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
CUDA_PACKAGES = re.compile(r"^(nvidia-.*|triton|cuda-.*)$")


@dataclass(frozen=True)
class Locked:
    name: str  # canonical
    version: Version
    marker: Marker | None
    hashes: int


def parse_lock(text: str) -> tuple[str | None, list[Locked]]:
    """The lock's ``# python: X.Y`` header and its entries (``name==version [; marker]`` plus ``--hash`` lines)."""
    python = next((m.group(1) for m in re.finditer(r"^# python: ([0-9.]+)", text, re.M)), None)
    entries: list[Locked] = []
    for block in re.split(r"\n(?=\S)", text.replace("\\\n", " ")):
        line = block.split("#", 1)[0].strip() if not block.startswith("#") else ""
        if not line:
            continue
        hashes = len(re.findall(r"--hash=sha256:[0-9a-f]{64}", line))
        req = Requirement(re.sub(r"\s--hash=\S+", "", line).strip())
        pins = [s for s in req.specifier if s.operator == "=="]
        if len(pins) != 1:
            raise ValueError(f"requirements.lock: {req} is not one exact version")
        entries.append(Locked(canonicalize_name(req.name), Version(pins[0].version), req.marker, hashes))
    return python, entries


def requirements(pyproject: dict) -> list[tuple[str, Requirement]]:
    """(where, requirement) for the dependencies, every optional dependency and the build requirements of
    pyproject.toml (scripts/setup.sh installs evl-bench with --no-build-isolation, from the lock's setuptools)."""
    project = pyproject["project"]
    out = [("dependencies", Requirement(r)) for r in project.get("dependencies", [])]
    out += [("build-system", Requirement(r)) for r in pyproject.get("build-system", {}).get("requires", [])]
    for extra, reqs in project.get("optional-dependencies", {}).items():
        out += [(f"extra {extra!r}", Requirement(r)) for r in reqs]
    return out


def problems(pyproject: dict, lock_text: str) -> list[str]:
    """Every way the lock disagrees with pyproject.toml (empty when it agrees)."""
    python, entries = parse_lock(lock_text)
    out: list[str] = []
    if python is None:
        return ["requirements.lock: no '# python: X.Y' line (regenerate it with scripts/lock.sh)"]
    if Version(python) not in SpecifierSet(pyproject["project"]["requires-python"]):
        out.append(f"requirements.lock is for Python {python}, outside requires-python")
    env = {"python_version": python, "python_full_version": f"{python}.0", "sys_platform": "linux"}
    env |= {"platform_system": "Linux", "platform_machine": "x86_64", "implementation_name": "cpython"}
    env |= {"platform_python_implementation": "CPython", "os_name": "posix"}
    locked = {e.name: e for e in entries if e.marker is None or e.marker.evaluate(env)}
    for where, req in requirements(pyproject):
        if req.marker is not None and not req.marker.evaluate(env | {"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        if name not in locked:
            out.append(f"{req} ({where}) is not in requirements.lock")
        elif not req.specifier.contains(locked[name].version, prereleases=True):
            out.append(f"{req} ({where}): requirements.lock has {locked[name].version}")
    for e in entries:
        if e.hashes == 0:
            out.append(f"requirements.lock: {e.name}=={e.version} has no --hash")
        if CUDA_PACKAGES.match(e.name):
            out.append(f"requirements.lock holds the CUDA package {e.name} (a CUDA torch build)")
    torch = locked.get("torch")
    if torch is not None and torch.version.local != "cpu":
        out.append(f"requirements.lock: torch=={torch.version} is not a CPU build (+cpu)")
    opencv = sorted(n for n in locked if n.startswith("opencv-"))
    if len(opencv) > 1:
        out.append(f"requirements.lock holds {len(opencv)} OpenCV packages ({', '.join(opencv)}): keep one")
    return out


def main() -> int:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    found = problems(pyproject, (ROOT / "requirements.lock").read_text())
    for p in found:
        print(p, file=sys.stderr)
    if found:
        print("fix pyproject.toml or run scripts/lock.sh", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
