"""The sandbox an agent process runs in: bubblewrap namespaces and resource limits.

``bwrap_command(...)`` builds the command line. The sandbox has new PID, IPC, UTS, network (none at
all: only its own loopback), mount, cgroup and user namespaces; read-only views of the system's
libraries, the Python installation and environment, the importable parts of each ``sys.path``
folder and the agent's own folder; a private tmpfs ``/tmp`` and ``$HOME``; an environment cleared
down to ``ENV_ALLOW`` plus the thread variables; nothing of the results folder (but a path the
host spells inside it in a passed-through variable, a checkpoint under ``results/rl-training``,
bound alone), of the runner's files or of its ``/proc``. ``--die-with-parent`` and the PID
namespace end every process in it when its first process is killed, which the runner does at the
end of every episode. A seccomp filter
(``seccomp_filter``) refuses ptrace, process_vm_readv / writev, pidfds and process_madvise, memory
no limit counts (memfd, SysV shared memory), the kernel keyrings, bpf, userfaultfd and io_uring.

Limits (``Limits``) are set with ``setrlimit`` in the child before it execs bwrap (they are inherited
by everything in the sandbox): address space, file size, open files, processes and CPU seconds.
The kernel does not enforce RLIMIT_NPROC for root, so the process count is capped by a pids cgroup
per sandbox (``evl_bench.agents.cgroups``: cgroup2 or v1, joined before bwrap execs); where none can
be made and the runner is root, nothing caps it, and records say so (``isolation.process_limit``).
The same module caps the CPU all its processes use together at ``threads`` CPUs (a CFS quota), and
their memory at ``memory_budget_bytes`` (``memory.max``) where a memory cgroup can be made; elsewhere
the runner's watcher (``evl_bench.agents.isolation``) sums the sandbox's memory and tmpfs use and
stops it at the budget. Records say which (``isolation.memory_limit``).

The agent runs as ``SANDBOX_UID`` inside its user namespace, and a Landlock domain of its own
(``LANDLOCK_BOOT``, applied before any of its code runs) keeps it from reaching bubblewrap's init:
the kernel refuses it ``/proc/1/mem``, ``/proc/1/fd`` and signals to it; records say whether the
kernel offered Landlock (``isolation.landlock``).
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import json
import os
import resource
import shutil
import struct
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from evl_bench.agents.cgroups import cpu_limit, memory_limit, process_limit

GiB, MiB = 1024**3, 1024**2
SHM_BYTES = 64 * MiB
SANDBOX_HOME = "/home/agent"
#: The agent's uid and gid inside the sandbox ("nobody"): not root even there.
SANDBOX_UID = 65534
#: What counts against an agent's memory budget besides its processes: its tmpfs mounts.
SANDBOX_TMPFS = ("/tmp", SANDBOX_HOME, "/dev/shm")
#: How much worse than the runner the kernel's OOM killer rates an agent's processes (set before
#: exec, inherited; lowering it takes CAP_SYS_RESOURCE), and the runner's own rating where allowed.
AGENT_OOM_SCORE_ADJ, RUNNER_OOM_SCORE_ADJ = 1000, -500
#: Variables an agent process gets: these are set (never passed through)...
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
#: ... and these are passed through from the runner when set (the RL agent's checkpoint / backbone;
#: a path in them is made visible read-only). More with ``--agent-env NAME``.
ENV_ALLOW = ("EVL_RL_CHECKPOINT", "EVL_RL_BACKBONE", "ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA", "LANG", "TZ")
#: System folders bound read-only (where they exist); everything else of ``/`` is absent.
SYSTEM_DIRS = ("/usr", "/lib", "/lib64", "/lib32", "/bin", "/sbin")
SYSTEM_FILES = ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/localtime", "/etc/passwd", "/etc/group",
                "/etc/nsswitch.conf", "/etc/hosts", "/etc/alternatives")  # fmt: skip
#: A per-episode budget of agent time (reset + every act, in seconds). Measured by
#: benchmarks/costs/runner.py --agent-time (sandboxed, FixedBudget val 0, first 48 steps): the RL
#: agent 22.9 ms/step, the frontier baseline 35.6 ms/step, i.e. 69 s and 107 s for the task's 3000-step
#: cap; the most any committed episode used is 67.5 s (rl-full-51k-sampled, FixedBudget val). 1200 s
#: is ~11x the frontier's extrapolated worst case.
DEFAULT_EPISODE_BUDGET_S = 1200.0


class SandboxUnavailable(RuntimeError):
    """No sandbox can be made here; the message says why and what to do."""


@dataclass(frozen=True)
class Limits:
    """Resource limits of an agent process (each applies to every process in its sandbox)."""

    memory_bytes: int = 4 * GiB  # RLIMIT_AS (address space)
    processes: int = 64  # tasks (threads too): the sandbox's pids cgroup, and RLIMIT_NPROC
    open_files: int = 256  # RLIMIT_NOFILE
    file_bytes: int = 256 * MiB  # RLIMIT_FSIZE (largest file it may write)
    tmp_bytes: int = 512 * MiB  # size of each of its tmpfs (/tmp and $HOME)
    log_bytes: int = 1 * MiB  # agent stdout/stderr kept per episode; the rest is dropped
    threads: int = 1  # OMP / MKL / OpenBLAS threads, and the CPUs its cgroup's quota allows in all
    cpu_seconds: int = 1800  # RLIMIT_CPU per process: the episode budget plus start-up and slack
    # all its processes' memory and its tmpfs together: a memory cgroup, else the runner's watcher
    memory_budget_bytes: int = 4 * GiB

    def as_record(self) -> dict[str, int]:
        return {k: int(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class SandboxConfig:
    """How agent processes are isolated: ``mode`` "bwrap" (the sandbox) or "process" (a plain
    child process: no namespaces, the limits only; for debugging with ``--no-sandbox``)."""

    mode: str = "bwrap"
    limits: Limits = field(default_factory=Limits)
    env_pass: tuple[str, ...] = ()  # more variables passed through (names)
    ro_paths: tuple[str, ...] = ()  # more paths the agent may read
    hidden: tuple[str, ...] = ()  # paths that stay invisible even under a bound folder (results)
    # the results folder (one of ``hidden``): a path the host names inside it is bound alone (``agent_env``)
    results: str | None = None
    python: str | None = None  # the agent's interpreter (None: this one); its environment is bound read-only

    def __post_init__(self) -> None:
        if self.mode not in ("bwrap", "process"):
            raise ValueError(f"isolation mode must be 'bwrap' or 'process', got {self.mode!r}")

    def as_record(self) -> dict[str, Any]:
        seccomp = self.mode == "bwrap" and seccomp_filter() is not None
        return {
            "mode": self.mode,
            **self.limits.as_record(),
            "process_limit": process_limit(),
            "cpu_limit": cpu_limit(),
            "memory_limit": memory_limit(),
            "seccomp": seccomp,
            "landlock": self.mode == "bwrap" and landlock_abi() > 0,
        }


def sandbox_problem() -> str | None:
    """Why no bubblewrap sandbox can be made here (None when one can)."""
    return _sandbox_problem()


@functools.cache
def _sandbox_problem() -> str | None:
    if not sys.platform.startswith("linux"):
        return f"the agent sandbox needs Linux (this is {sys.platform})"
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        return "bubblewrap (bwrap) is not installed; install it (apt-get install bubblewrap, or scripts/setup.sh)"
    probe = [bwrap, *_namespace_args(), *_system_binds(), "--proc", "/proc", "--dev", "/dev", "true"]
    try:
        out = subprocess.run(probe, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"bwrap failed to start: {e}"
    if out.returncode != 0:
        why = " ".join(out.stderr.split())[:200]
        return f"bwrap cannot make a sandbox here (user namespaces disabled?): {why}"
    return None


#: Syscalls the sandbox refuses (EPERM), by machine: ptrace, process_vm_readv / writev,
#: process_madvise / process_mrelease, kcmp and the pidfd calls (pidfd_open, pidfd_getfd,
#: pidfd_send_signal): bwrap's init, PID 1 of the sandbox, could be read, written or robbed of its
#: descriptors, and code injected into it could clear its parent-death signal; memfd_create,
#: memfd_secret and SysV shmget (memory in no mount and no process's resident set: nothing would
#: count it against the memory budget); add_key / request_key / keyctl (the kernel's keyrings are
#: not torn down with the sandbox and are charged to the runner's user); and, as container runtimes
#: do, the kernel interfaces most used to attack the kernel itself, which no agent needs: bpf,
#: userfaultfd, io_uring.
_IO_URING = {"io_uring_setup": 425, "io_uring_enter": 426, "io_uring_register": 427}
_PIDFD = {"pidfd_send_signal": 424, "pidfd_open": 434, "pidfd_getfd": 438, "process_madvise": 440,
          "memfd_secret": 447, "process_mrelease": 448}  # fmt: skip
DENIED_SYSCALLS = {
    "x86_64": (0xC000003E, {"ptrace": 101, "process_vm_readv": 310, "process_vm_writev": 311,
                            "add_key": 248, "request_key": 249, "keyctl": 250, "kcmp": 312,
                            "memfd_create": 319, "shmget": 29,
                            "bpf": 321, "userfaultfd": 323, **_IO_URING, **_PIDFD}),
    "aarch64": (0xC00000B7, {"ptrace": 117, "process_vm_readv": 270, "process_vm_writev": 271,
                             "add_key": 217, "request_key": 218, "keyctl": 219, "kcmp": 272,
                             "memfd_create": 279, "shmget": 194,
                             "bpf": 280, "userfaultfd": 282, **_IO_URING, **_PIDFD}),
}  # fmt: skip
_BPF_LD_ABS, _BPF_JEQ, _BPF_JGE, _BPF_RET = 0x20, 0x15, 0x35, 0x06
_RET_ALLOW, _RET_EPERM, _RET_ENOSYS = 0x7FFF0000, 0x00050000 | 1, 0x00050000 | 38
_X32_BIT = 0x40000000


def seccomp_filter(machine: str | None = None) -> bytes | None:
    """The sandbox's seccomp program (classic BPF, for bwrap ``--seccomp``): refuses
    ``DENIED_SYSCALLS`` with EPERM and every syscall of another ABI (i386, x32) with ENOSYS; None on
    a machine without a table (the record says ``seccomp: false``)."""
    known = DENIED_SYSCALLS.get(machine or os.uname().machine)
    if known is None:
        return None
    arch, numbers = known
    nrs = sorted(numbers.values())
    # 0 ld arch; 1 jeq arch (skip 1); 2 ret ENOSYS; 3 ld nr; 4 jge x32 -> deny; 5.. jeq nr -> deny;
    # then ret allow; ret deny.
    prog = [
        (_BPF_LD_ABS, 0, 0, 4),
        (_BPF_JEQ, 1, 0, arch),
        (_BPF_RET, 0, 0, _RET_ENOSYS),
        (_BPF_LD_ABS, 0, 0, 0),
    ]
    checks = [_X32_BIT, *nrs]
    for i, k in enumerate(checks):
        to_deny = len(checks) - i  # the checks after this one, then ret allow
        prog.append((_BPF_JGE if i == 0 else _BPF_JEQ, to_deny, 0, k))
    prog += [(_BPF_RET, 0, 0, _RET_ALLOW), (_BPF_RET, 0, 0, _RET_EPERM)]
    return b"".join(struct.pack("=HBBI", *ins) for ins in prog)


def require_sandbox() -> None:
    problem = sandbox_problem()
    if problem is not None:
        raise SandboxUnavailable(problem)


#: Landlock's syscalls (one number on every machine) and what the agent's domain handles: making
#: character and block devices (refused everywhere; it has no capability for them anyway) and, from
#: ABI 6, signals and abstract sockets beyond the domain. Any domain of its own keeps the agent from
#: ptrace-like access (``/proc/1/mem``, ``/proc/1/fd``, ``pidfd_getfd``) to processes outside it:
#: bubblewrap's init.
_LANDLOCK_CREATE_RULESET, _LANDLOCK_RESTRICT_SELF, _LANDLOCK_VERSION = 444, 446, 1
LANDLOCK_BOOT = f"""\
import ctypes, os, struct, sys
libc = ctypes.CDLL(None, use_errno=True)
libc.syscall.restype = ctypes.c_long
L = ctypes.c_long
abi = libc.syscall(L({_LANDLOCK_CREATE_RULESET}), None, L(0), L({_LANDLOCK_VERSION}))
if abi > 0:
    attr = struct.pack("=QQQ", (1 << 6) | (1 << 11), 0, 3)[: 24 if abi >= 6 else 8]
    fd = libc.syscall(L({_LANDLOCK_CREATE_RULESET}), ctypes.create_string_buffer(attr, len(attr)), L(len(attr)), L(0))
    if fd < 0 or libc.prctl(38, L(1), L(0), L(0), L(0)) != 0 or libc.syscall(L({_LANDLOCK_RESTRICT_SELF}), L(fd), L(0)) != 0:
        sys.exit(f"evl-bench: the agent could not be confined (Landlock, errno {{ctypes.get_errno()}})")
    os.close(fd)
os.execv(sys.argv[1], sys.argv[1:])
"""


def landlock_abi() -> int:
    """The Landlock ABI version this kernel offers (0: none, the agent's init stays reachable)."""
    return _landlock_abi()


@functools.cache
def _landlock_abi() -> int:
    if not sys.platform.startswith("linux"):
        return 0
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.syscall.restype = ctypes.c_long
        L = ctypes.c_long
        return max(0, int(libc.syscall(L(_LANDLOCK_CREATE_RULESET), None, L(0), L(_LANDLOCK_VERSION))))
    except (OSError, AttributeError):
        return 0


def confined(argv: list[str]) -> list[str]:
    """``argv`` run through ``LANDLOCK_BOOT`` by this interpreter, isolated (``-I -S``: no site, no
    ``.pth`` file, nothing of the agent's runs before the domain is in force)."""
    return [sys.executable, "-I", "-S", "-c", LANDLOCK_BOOT, *argv]


def _namespace_args() -> list[str]:
    # --cap-drop ALL: run by root, bwrap would leave the agent every capability inside its namespaces
    # (enough to unmount what hides the results folder).
    # --uid / --gid: the agent is not root even inside its user namespace.
    uid = str(SANDBOX_UID)
    return ["--unshare-all", "--unshare-user", "--disable-userns", "--cap-drop", "ALL", "--die-with-parent",
            "--new-session", "--hostname", "agent", "--uid", uid, "--gid", uid]  # fmt: skip


def _system_binds() -> list[str]:
    args: list[str] = []
    for d in SYSTEM_DIRS:
        p = Path(d)
        if p.is_symlink():
            args += ["--symlink", os.readlink(p), d]
        elif p.is_dir():
            args += ["--ro-bind", d, d]
    for f in SYSTEM_FILES:
        if os.path.exists(f):
            args += ["--ro-bind", f, f]
    return args


def _is_python_install(path: Path) -> bool:
    roots = {Path(p).resolve() for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    return any(path == r or r in path.parents for r in roots)


def importable_parts(folder: Path) -> list[Path]:
    """What Python can import from ``folder``: its packages (sub-folders with ``__init__.py``) and
    its modules (``.py``, extension modules); a checkout's ``results/`` or ``.git`` is not among them,
    nor a link to anything outside ``folder`` (bound, a link shows its target: ``key.py -> ~/.ssh/id_rsa``)."""
    out: list[Path] = []
    try:
        entries = sorted(folder.iterdir())
        real = folder.resolve()
    except OSError:
        return out
    for p in entries:
        if p.is_symlink() and not (_under(p.resolve(), real) and _importable_name(p.resolve())):
            continue
        if p.is_dir() and (p / "__init__.py").is_file():
            out.append(p)
        elif p.is_file() and _importable_name(p):
            out.append(p)
    return out


#: The one ``.pth`` file of a submission's venv that the host writes (``challenge.submission.install``).
HOST_PTH = "_evl_bench_host.pth"
#: The host's own list of the folders a submission's venv falls back on (the host's packages, an
#: editable checkout), written by ``install`` beside the venv, where nothing the submission installs
#: can write: what ``venv_binds`` binds, whatever files the venv holds.
HOST_BINDS = "evl-bench-host-paths.json"


def venv_binds(python: str) -> list[Path]:
    """What the sandbox binds for an agent run by another environment's interpreter (a submission's
    venv): the environment whole, and the importable parts of every folder of the host's own list
    (``HOST_BINDS`` beside the venv), as for the host's own ``sys.path`` folders. No file inside the
    venv decides a mount: its ``.pth`` files (``HOST_PTH`` included) may have come with a wheel."""
    venv = Path(python).absolute().parent.parent
    binds = [venv]
    try:
        listed = json.loads((venv.parent / HOST_BINDS).read_text())
    except (OSError, ValueError):
        return binds
    for entry in listed if isinstance(listed, list) else []:
        if isinstance(entry, str) and os.path.isabs(entry) and Path(entry).is_dir():
            binds += importable_parts(Path(entry).resolve())
    return binds


def _importable_name(p: Path) -> bool:
    return p.suffix in (".py", ".so", ".pth") or p.is_dir()


def _module_location(name: str) -> Path | None:
    """The folder (package) or file (module) a top-level module would be imported from; None for a
    namespace package: any folder on ``sys.path`` is one (a checkout's ``results/``, ``docs/``), and an
    agent reference names it at will (``results.x:Agent``), so it is never bound whole."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or (spec.submodule_search_locations is not None and spec.origin in (None, "namespace")):
        return None
    if spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations))).resolve()
    return Path(spec.origin).resolve() if spec.origin and os.path.isabs(spec.origin) else None


def python_paths(extra_modules: Iterable[str] = ()) -> tuple[list[str], list[Path]]:
    """(the agent's PYTHONPATH, the paths to bind read-only for it).

    The Python installation and environment are bound whole. Every other ``sys.path`` folder (a
    PYTHONPATH entry, a checkout) goes on the agent's PYTHONPATH with only its importable parts
    bound; the packages of ``extra_modules`` (evl_bench, an entry point's module: an editable install
    finds them outside ``sys.path``) are bound wherever they are."""
    binds: list[Path] = [Path(p).resolve() for p in {sys.prefix, sys.base_prefix, sys.exec_prefix}]
    binds.append(Path(sys.executable).resolve().parent)
    pythonpath: list[str] = []
    for entry in sys.path:
        if not entry or not os.path.isdir(entry):
            continue  # '' (the working folder) and zip / hook entries
        path = Path(entry).resolve()
        if _is_python_install(path):
            continue
        pythonpath.append(str(path))
        binds += importable_parts(path)
    for name in ("evl_bench", *extra_modules):
        loc = _module_location(name)
        if loc is not None:
            binds.append(loc)
    package = _module_location("evl_bench")
    if package is not None and (package.parent / "tasks").is_dir():  # a checkout's public task specs
        binds.append(package.parent / "tasks")
    return pythonpath, binds


def _under(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def _outermost(paths: Iterable[Path]) -> list[Path]:
    """``paths`` without those inside another of them (the outer one's mount covers them), by depth."""
    out: list[Path] = []
    for p in sorted(set(paths), key=lambda p: len(p.parts)):
        if not any(_under(p, o) for o in out):
            out.append(p)
    return out


def _inside_results(named: Iterable[Path], config: SandboxConfig) -> list[Path]:
    """The named paths strictly inside the results folder, in no other hidden folder, holding none."""
    if config.results is None:
        return []
    results = Path(config.results).resolve()
    hidden = [Path(h).resolve() for h in config.hidden]
    out = []
    for n in (Path(n).resolve() for n in named):  # a link is judged by where it leads
        if (
            n != results
            and _under(n, results)
            and n.exists()
            and not any(_under(h, n) or (_under(n, h) and not _under(results, h)) for h in hidden)
        ):
            out.append(n)
    return out


def _spelled_inside(raw: str, folder: Path) -> Path | None:
    """The path ``raw`` names strictly inside ``folder`` (resolved), where it reaches it through the
    folder itself with no symbolic link from there down; else None. A link elsewhere that points
    into the results folder (one a plugin's checkout ships) is not a path the host named in it."""
    spelled = Path(os.path.abspath(raw))
    for i in range(len(spelled.parts) - 1, 0, -1):  # the longest prefix that is the folder
        if Path(*spelled.parts[:i]).resolve() != folder:
            continue
        path = folder
        for part in spelled.parts[i:]:
            path = path / part
            if path.is_symlink():
                return None
        return path if Path(raw).resolve() == path else None  # a '..' after a link went elsewhere
    return None


def bwrap_command(
    argv: list[str],
    config: SandboxConfig,
    binds: Iterable[Path],
    env: dict[str, str],
    keep_fds: Iterable[int] = (),
    named: Iterable[Path] = (),
) -> list[str]:
    """The bwrap command line that runs ``argv`` in the sandbox with environment ``env`` only.

    ``binds`` never reach into a hidden folder. Of ``named`` (the paths ``agent_env`` took from the
    host's passed-through variables), those inside the results folder (``config.results``) and in no
    other hidden folder are bound there alone, read-only: the rest of that folder stays invisible."""
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        raise SandboxUnavailable("bubblewrap (bwrap) is not installed")
    size = str(config.limits.tmp_bytes)
    args = [bwrap, *_namespace_args(), "--clearenv", *_system_binds(), "--proc", "/proc", "--dev", "/dev"]
    # /dev read-only but for a small /dev/shm: a tmpfs is memory that RLIMIT_AS does not count.
    args += ["--size", str(SHM_BYTES), "--tmpfs", "/dev/shm", "--remount-ro", "/dev"]
    # The private tmpfs first: a bound path under /tmp (a test's folder) is mounted on top of it.
    args += ["--size", size, "--tmpfs", "/tmp", "--size", size, "--tmpfs", SANDBOX_HOME]
    hidden = _outermost({Path(h).resolve() for h in config.hidden})
    seen: set[Path] = set()
    for p in sorted({Path(b) for b in binds}, key=lambda p: len(p.parts)):
        if p in seen or not p.exists() or any(_under(p, s) and s.is_dir() for s in seen):
            continue
        if any(_under(p, h) for h in hidden):
            continue  # nothing inside the results folder is bound but what the host named (below)
        seen.add(p)
        args += ["--ro-bind", str(p), str(p)]
    alone = _outermost(_inside_results(named, config))
    for h in hidden:  # a results folder under a bound folder stays invisible
        if not (any(_under(h, s) for s in seen) and h.exists()):
            continue
        if not h.is_dir():
            args += ["--ro-bind", "/dev/null", str(h)]
            continue
        # a small, read-only tmpfs (bwrap's default is half the machine's memory, writable), with the
        # host's named paths inside it bound before it is made read-only
        args += ["--size", "4096", "--tmpfs", str(h)]
        for n in [n for n in alone if _under(n, h)]:
            alone.remove(n)
            args += ["--ro-bind", str(n), str(n)]
        args += ["--remount-ro", str(h)]
    for n in alone:  # inside a results folder that no bound folder holds
        args += ["--ro-bind", str(n), str(n)]
    args += ["--remount-ro", "/", "--chdir", SANDBOX_HOME]
    for k, v in env.items():
        args += ["--setenv", k, v]
    del keep_fds  # inherited descriptors stay open in bwrap's child (pass_fds)
    return [*args, "--", *argv]


def agent_env(
    config: SandboxConfig, pythonpath: list[str], sandboxed: bool
) -> tuple[dict[str, str], list[Path]]:
    """The agent's environment variables, and the paths named in passed-through ones (to bind): never
    one holding a hidden folder, nor one inside one but for a path the host spelled inside the results
    folder (``config.results``), such as ``EVL_RL_CHECKPOINT=results/rl-training/rl-full-51k``.

    An agent run by its own environment's interpreter (``config.python``: a submission's venv) gets
    none of the host's variables, neither ``ENV_ALLOW`` nor ``env_pass``: whatever the host's shell
    holds (a checkpoint, a path) is the host's, not the submission's."""
    threads = str(config.limits.threads)
    env = {k: threads for k in THREAD_VARS}
    env.update(PYTHONPATH=os.pathsep.join(pythonpath), PYTHONDONTWRITEBYTECODE="1",
               OMP_WAIT_POLICY="PASSIVE")  # fmt: skip
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    env["HOME"] = SANDBOX_HOME if sandboxed else os.environ.get("HOME", "/tmp")
    env["TMPDIR"] = "/tmp"
    paths: list[Path] = []
    hidden = [Path(h).resolve() for h in config.hidden]
    results = Path(config.results).resolve() if config.results is not None else None
    passed = () if config.python is not None else (*ENV_ALLOW, *config.env_pass)
    for name in passed:
        value = os.environ.get(name)
        if value is None or name in env:
            continue  # the sandbox's own variables (HOME, PATH, ...) are never passed through
        if os.sep in value and os.path.exists(value):
            path = Path(value).resolve()
            value = str(path)  # the sandbox's working folder is $HOME
            plain = path.is_file() or path.is_dir()  # never a socket, a FIFO or a device
            if plain and not any(_under(h, path) or _under(path, h) for h in hidden):
                paths.append(path)
            elif plain and results is not None and _spelled_inside(os.environ[name], results) == path:
                paths += _inside_results([path], config)  # spelled inside the results folder: bound alone
        env[name] = value
    return env, paths


def agent_file_binds(file: Path, hidden: Iterable[str]) -> list[Path]:
    """What to bind for an agent given as a file: the file and the importable parts of its folder
    (``importable_parts``: its sibling modules and packages), never the folder whole, whose other
    files (another round's secret, the runner's files, data) are not the agent's. ``hidden`` folders
    stay hidden by ``bwrap_command`` even where a package holds one."""
    del hidden  # never bound: bwrap_command keeps every hidden folder out of what it binds
    file = file.resolve()
    return [file, *importable_parts(file.parent)]


def rlimits(limits: Limits) -> list[tuple[int, int]]:
    """``(resource, value)`` pairs for ``limits`` (computed in the parent: after fork, before exec,
    a multi-threaded process may only make plain system calls)."""
    nproc = limits.processes
    if os.getuid() != 0:  # RLIMIT_NPROC counts every process of the user, the runner's too
        nproc += _count_own_processes()
    out = []
    for what, value in (
        (resource.RLIMIT_AS, limits.memory_bytes),
        (resource.RLIMIT_FSIZE, limits.file_bytes),
        (resource.RLIMIT_NOFILE, limits.open_files),
        (resource.RLIMIT_NPROC, nproc),
        (resource.RLIMIT_CPU, limits.cpu_seconds),
        (resource.RLIMIT_CORE, 0),
    ):
        hard = resource.getrlimit(what)[1]
        out.append((what, value if hard == resource.RLIM_INFINITY else min(value, hard)))
    return out


def set_limits(pairs: list[tuple[int, int]]) -> None:
    """Apply ``rlimits(...)`` to this process (called in the child between fork and exec)."""
    for what, value in pairs:
        resource.setrlimit(what, (value, value))


def _count_own_processes() -> int:
    """Tasks (threads included: RLIMIT_NPROC counts them) that this user runs now."""
    uid = os.getuid()
    n = 0
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if p.stat().st_uid == uid:
                    n += len(os.listdir(p / "task"))
            except OSError:
                pass
    return n
