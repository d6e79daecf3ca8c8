"""Cgroups per agent sandbox: a process-count cap that holds for a root runner too, a CPU cap and a
memory cap.

The kernel exempts a root runner from RLIMIT_NPROC, so without a cgroup nothing bounds the
processes an agent starts; and OMP_NUM_THREADS does not stop an agent from computing on every core
(or on in the background while the environment steps). ``SandboxGroup.create(processes, cpus)``
makes ``evl-bench/<unique>`` in the ``pids`` controller (``pids.max`` = processes) and the ``cpu``
controller (a CFS quota of ``cpus`` CPUs) and, given ``memory_bytes``, the ``memory`` controller
(``memory.max`` / ``memory.limit_in_bytes``: every process's memory and the sandbox's tmpfs pages
together, no swap), each in cgroup2 where this process's cgroup can delegate it, else in its cgroup
v1 hierarchy (for memory only where this process sits in that hierarchy's root: a memory group a
manager put it in, a container's or a job system's, is the manager's, and a group made inside it
would keep the manager from removing it); ``join()`` runs in the child between fork and exec, so the
agent's first instruction already runs inside the groups; ``close()`` kills whatever is left in
them and removes them.

``process_limit()`` / ``cpu_limit()`` / ``memory_limit()`` name what caps the agent here ("cgroup2",
"cgroup-v1"; "rlimit" for the processes of a non-root runner without a writable cgroup; "watcher"
for memory without a memory cgroup: the runner's own watcher; "none"); every record says them
(``isolation.process_limit``, ``isolation.cpu_limit``, ``isolation.memory_limit``).
"""

from __future__ import annotations

import functools
import itertools
import os
import signal
import time
from pathlib import Path

GROUP_PARENT = "evl-bench"
_counter = itertools.count()


def _own_cgroups(text: str) -> dict[str, str]:
    """``/proc/self/cgroup`` as {controller (or "" for cgroup2): path}."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        parts = line.split(":", 2)
        if len(parts) == 3:
            for name in parts[1].split(",") if parts[1] else [""]:
                out[name] = parts[2]
    return out


def _mounts(text: str) -> list[tuple[str, str, str, set[str]]]:
    """``/proc/self/mountinfo`` cgroup mounts as (fstype, mount point, root, super options)."""
    out = []
    for line in text.splitlines():
        fields = line.split()
        if " - " not in line or len(fields) < 5:
            continue
        sep = fields.index("-")
        fstype, opts = fields[sep + 1], set(fields[sep + 3].split(",")) if len(fields) > sep + 3 else set()
        if fstype in ("cgroup", "cgroup2"):
            out.append((fstype, fields[4].replace("\\040", " "), fields[3], opts))
    return out


def _group_dir(mount: str, root: str, own: str) -> Path:
    """The folder of this process's cgroup ``own`` in a hierarchy mounted at ``mount`` (from ``root``)."""
    rel = own[len(root) :] if root != "/" and own.startswith(root) else own
    return Path(mount) / rel.lstrip("/")


def _write(path: Path, text: str) -> None:
    with open(path, "w") as f:
        f.write(text)


_CFS_PERIOD_US = 100_000
#: A file each controller's group has (a probe that the controller is really there).
_PROBE_FILE = {("pids", "cgroup2"): "pids.max", ("pids", "cgroup-v1"): "pids.max",
               ("cpu", "cgroup2"): "cpu.max", ("cpu", "cgroup-v1"): "cpu.cfs_quota_us",
               ("memory", "cgroup2"): "memory.max", ("memory", "cgroup-v1"): "memory.limit_in_bytes"}  # fmt: skip
#: Settings written only where the kernel has them (no swap accounting: no ``memory.swap.max``).
_OPTIONAL = {"memory.swap.max", "memory.oom.group", "memory.memsw.limit_in_bytes"}


def _candidates(controller: str) -> list[tuple[str, Path]]:
    """(version, the folder to make ``evl-bench/`` in) for each hierarchy of ``controller``,
    cgroup2 first."""
    try:
        own = _own_cgroups(Path("/proc/self/cgroup").read_text())
        mounts = _mounts(Path("/proc/self/mountinfo").read_text())
    except OSError:
        return []
    out = []
    for fstype, point, root, _opts in mounts:
        if fstype == "cgroup2" and "" in own:
            out.append(("cgroup2", _group_dir(point, root, own[""])))
    for fstype, point, root, opts in mounts:
        if fstype == "cgroup" and controller in opts and controller in own:
            if controller == "memory" and own[controller] != root:
                continue  # a manager's memory group (the module docstring)
            out.append(("cgroup-v1", _group_dir(point, root, own[controller])))
    return out


def _prepare(version: str, base: Path, controller: str) -> Path:
    """``base/evl-bench``, made ready for ``controller`` groups under it (OSError where it cannot be)."""
    parent = base / GROUP_PARENT
    if version == "cgroup2":
        if controller not in (base / "cgroup.controllers").read_text().split():
            raise OSError(f"no {controller} controller in {base}")
        if controller not in (base / "cgroup.subtree_control").read_text().split():
            _write(base / "cgroup.subtree_control", f"+{controller}")  # only where base holds no process
        parent.mkdir(exist_ok=True)
        if controller not in (parent / "cgroup.subtree_control").read_text().split():
            _write(parent / "cgroup.subtree_control", f"+{controller}")
    else:
        parent.mkdir(exist_ok=True)
    return parent


@functools.cache
def _hierarchy(controller: str = "pids") -> tuple[str, Path] | None:
    """(version, the ``evl-bench`` folder) of the first hierarchy of ``controller`` where a group
    can be made, joined and removed here; None where there is none."""
    for version, base in _candidates(controller):
        made = not (base / GROUP_PARENT).exists()
        try:
            parent = _prepare(version, base, controller)
            probe = parent / f"probe-{os.getpid()}"
            probe.mkdir(exist_ok=True)
            try:
                if not (probe / _PROBE_FILE[controller, version]).exists():
                    raise OSError(f"no {controller} controller in {probe}")
                with open(probe / "cgroup.procs", "w"):  # the child must be able to join
                    pass
            finally:
                probe.rmdir()
            _sweep(parent)
            return version, parent
        except OSError:
            if made:  # leave no folder of ours where no group can be made
                try:
                    (base / GROUP_PARENT).rmdir()
                except OSError:
                    pass
            continue
    return None


def _sweep(parent: Path) -> None:
    """Remove the empty groups of runners that are gone (one killed mid-episode leaves its group:
    its processes died with the sandbox, the folder stays). A group in use is never empty."""
    for group in parent.glob("*-*-*"):
        pid = group.name.split("-", 1)[0]
        if not pid.isdigit() or not group.is_dir():
            continue
        try:
            os.kill(int(pid), 0)
            continue  # its runner lives
        except ProcessLookupError:
            pass
        except OSError:
            continue
        try:
            group.rmdir()  # fails (EBUSY) where a process is still in it
        except OSError:
            pass


def process_limit() -> str:
    """What caps the number of an agent's processes here: "cgroup2", "cgroup-v1", "rlimit"
    (RLIMIT_NPROC: a non-root runner) or "none" (a root runner without a writable pids cgroup)."""
    found = _hierarchy("pids")
    if found is not None:
        return found[0]
    return "rlimit" if os.getuid() != 0 else "none"


def cpu_limit() -> str:
    """What caps the CPU an agent's processes use together: "cgroup2", "cgroup-v1" or "none"."""
    found = _hierarchy("cpu")
    return found[0] if found is not None else "none"


def memory_limit() -> str:
    """What caps the memory an agent's processes and tmpfs use together: "cgroup2", "cgroup-v1" or
    "watcher" (no memory cgroup here: the runner's watcher sums it and stops the sandbox)."""
    found = _hierarchy("memory")
    return found[0] if found is not None else "watcher"


def _settings(controller: str, version: str, processes: int, cpus: int, memory: int = 0) -> dict[str, str]:
    if controller == "pids":
        return {"pids.max": str(int(processes))}
    if controller == "memory":
        if version == "cgroup2":  # memory.oom.group: an OOM kill ends the whole sandbox
            return {"memory.max": str(int(memory)), "memory.swap.max": "0", "memory.oom.group": "1"}
        return {"memory.limit_in_bytes": str(int(memory)), "memory.memsw.limit_in_bytes": str(int(memory))}
    quota = str(int(cpus) * _CFS_PERIOD_US)
    if version == "cgroup2":
        return {"cpu.max": f"{quota} {_CFS_PERIOD_US}"}
    return {"cpu.cfs_period_us": str(_CFS_PERIOD_US), "cpu.cfs_quota_us": quota}


def oom_kills(text: str) -> int:
    """The OOM kills a memory group's ``memory.events`` (cgroup2) or ``memory.oom_control`` (v1) counts."""
    counts = dict(line.split(None, 1) for line in text.splitlines() if len(line.split()) == 2)
    return max(int(counts.get(k, "0")) for k in ("oom_kill", "oom_group_kill"))


class SandboxGroup:
    """One agent sandbox's cgroups (see the module docstring): one folder per hierarchy."""

    def __init__(self, dirs: list[Path], memory: Path | None = None):
        self.dirs = dirs
        self.memory = memory  # the group that holds the memory cap, if any
        self._procs = [os.fsencode(d / "cgroup.procs") for d in dirs]

    @classmethod
    def create(cls, processes: int, cpus: int, memory_bytes: int | None = None) -> SandboxGroup | None:
        """New groups capped at ``processes`` tasks, ``cpus`` CPUs and (given) ``memory_bytes``;
        None where no cgroup can be made here. OSError where one could be made before but not now
        (the benchmark's failure)."""
        name = f"{os.getpid()}-{next(_counter)}-{os.urandom(4).hex()}"
        group = cls([])
        try:
            for controller in ("pids", "cpu", "memory"):
                found = _hierarchy(controller) if controller != "memory" or memory_bytes else None
                if found is None:
                    continue
                version, parent = found
                path = parent / name
                if path not in group.dirs:
                    path.mkdir()
                    group.dirs.append(path)
                for file, value in _settings(controller, version, processes, cpus, memory_bytes or 0).items():
                    if file not in _OPTIONAL or (path / file).exists():
                        _write(path / file, value)
                if controller == "memory":
                    group.memory = path
        except OSError:
            group.close(timeout=1)
            raise
        return cls(group.dirs, group.memory) if group.dirs else None

    def oom_killed(self) -> bool:
        """Whether the kernel killed a process of the group at its memory cap."""
        if self.memory is None:
            return False
        for file in ("memory.events", "memory.oom_control"):
            try:
                return oom_kills((self.memory / file).read_text()) > 0
            except (OSError, ValueError):
                continue
        return False

    def kill(self) -> None:
        """SIGKILL every process in the groups (they stay; ``close`` removes them)."""
        for d in self.dirs:
            if (d / "cgroup.kill").exists():  # cgroup2 (Linux 5.14+): kills the group at once
                try:
                    _write(d / "cgroup.kill", "1")
                except OSError:
                    pass
        for pid in self.pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def join(self) -> None:
        """Move the calling process into the groups (in the child, between fork and exec)."""
        pid = str(os.getpid()).encode()
        for procs in self._procs:
            fd = os.open(procs, os.O_WRONLY)
            try:
                os.write(fd, pid)
            finally:
                os.close(fd)

    def pids(self) -> list[int]:
        out: set[int] = set()
        for d in self.dirs:
            try:
                out.update(int(p) for p in (d / "cgroup.procs").read_text().split())
            except (OSError, ValueError):
                pass
        return sorted(out)

    def close(self, timeout: float = 10.0) -> bool:
        """Kill every process left in the groups and remove them; False where one could not be
        removed within ``timeout`` (it is left behind; the run goes on)."""
        deadline = time.monotonic() + timeout
        left = list(self.dirs)
        while left:
            for d in list(left):
                try:
                    d.rmdir()
                    left.remove(d)
                except FileNotFoundError:
                    left.remove(d)
                except OSError:
                    pass
            if not left:
                break
            if time.monotonic() > deadline:
                return False
            self.kill()
            time.sleep(0.01)
        return True
