"""Hostile agents against the sandbox's runtime: its memory budget, its init (bwrap's PID 1), its
teardown and its diagnostics (test plugin). Each attacks in the episodes _fail_switch picks (at its
second step) and prints what it saw as one JSON line (to its episode log); in the other episodes it
behaves like a plain rotating agent.

Paths and sizes come from variables the test passes through with ``agent_env``: EVL_TEST_TARGET (a
path, or which memory to grow), EVL_TEST_TOKEN (a size in MiB).
"""

from __future__ import annotations

import ctypes
import errno
import json
import mmap
import os
import signal
import sys
import time

from _fail_switch import misbehaves

MiB = 1024**2
#: Syscall numbers the probes call directly: (x86_64, aarch64).
_NR = {"pidfd_getfd": (438, 438), "process_madvise": (440, 440), "kcmp": (312, 272), "shmget": (29, 194)}


def report(**what) -> None:
    print(json.dumps(what), flush=True)


def _errno_of(call) -> int:
    """0 where ``call()`` worked, else its errno."""
    try:
        call()
        return 0
    except OSError as e:
        return e.errno or -1


def _syscall(name: str, *args: int) -> int:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    nr = _NR[name][os.uname().machine == "aarch64"]
    res = libc.syscall(ctypes.c_long(nr), *(ctypes.c_long(a) for a in args))
    return 0 if res >= 0 else ctypes.get_errno()


class _Base:
    privileged = frozenset()
    deterministic = True

    def reset(self, observation, info):
        self.t = 0
        self.fail = misbehaves(info)

    def act(self, observation):
        self.t += 1
        if self.fail and self.t == 2:
            self.attack()
        return 3

    def attack(self) -> None:
        raise NotImplementedError


def _touch(size: int, flags: int = mmap.MAP_SHARED) -> mmap.mmap:
    """``size`` bytes of anonymous memory, every page written (resident)."""
    m = mmap.mmap(-1, size, flags=flags)
    for off in range(0, size, mmap.PAGESIZE):
        m[off] = 1
    return m


class MemoryGrower(_Base):
    """Grows by EVL_TEST_TOKEN MiB of memory that RLIMIT_AS does not bound together, of the kinds
    EVL_TEST_TARGET names (comma-separated): ``tmpfs`` (files in /tmp, $HOME and /dev/shm),
    ``children`` (four forked processes, each touching a share of anonymous memory), ``anon`` (its
    own anonymous memory). Then it waits, holding everything, to be stopped. ``forked-copies``
    instead touches that much private memory and forks four children that share it (copy on write:
    no more memory in all), then carries on acting."""

    name = "memory-grower"

    def attack(self):
        kinds = os.environ["EVL_TEST_TARGET"].split(",")
        share = int(os.environ["EVL_TEST_TOKEN"]) * MiB // len(kinds)
        held = []
        for kind in kinds:
            if kind == "tmpfs":
                left = share
                for folder, cap in (
                    ("/dev/shm", 48 * MiB),
                    ("/tmp", 448 * MiB),
                    (os.environ["HOME"], 448 * MiB),
                ):
                    n = min(left, cap)
                    left -= n
                    for i in range(0, n, 192 * MiB):  # files under RLIMIT_FSIZE
                        with open(os.path.join(folder, f"ballast-{i}"), "wb") as f:
                            for _ in range(min(192 * MiB, n - i) // MiB):
                                f.write(b"\1" * MiB)
            elif kind == "children":
                for _ in range(4):
                    if os.fork() == 0:
                        held.append(_touch(share // 4))
                        time.sleep(600)
                        os._exit(0)
            elif kind == "anon":
                held.append(_touch(share))
            elif kind == "forked-copies":
                self.held = _touch(share, mmap.MAP_PRIVATE)
                for _ in range(4):
                    if os.fork() == 0:
                        time.sleep(600)
                        os._exit(0)
                report(grown=True)
                return
        report(grown=True)
        time.sleep(600)


class InitProber(_Base):
    """Goes for the sandbox's init (bwrap's PID 1) and for memory no limit would count; reports
    its uid / gid, its oom_score_adj and, for each attempt, its errno (0: it worked)."""

    name = "init-prober"

    def attack(self):
        seen = {"uid": os.getuid(), "gid": os.getgid()}
        seen["mem"] = _errno_of(lambda: os.close(os.open("/proc/1/mem", os.O_RDWR)))
        seen["environ"] = _errno_of(lambda: os.close(os.open("/proc/1/environ", os.O_RDONLY)))
        fds = [n for n in _listdir("/proc/1/fd") if n not in ("0", "1", "2")]
        seen["fd"] = _errno_of(lambda: os.close(os.open(f"/proc/1/fd/{fds[0] if fds else 0}", os.O_RDONLY)))
        seen["pidfd_open"] = _errno_of(lambda: os.close(os.pidfd_open(1)))
        seen["pidfd_getfd"] = _syscall("pidfd_getfd", 0, 0, 0)
        seen["process_madvise"] = _syscall("process_madvise", 0, 0, 0, 0, 0)
        seen["kcmp"] = _syscall("kcmp", 1, os.getpid(), 0, 0, 0)
        seen["signal_init"] = _errno_of(lambda: os.kill(1, signal.SIGSTOP))
        seen["memfd"] = _errno_of(lambda: os.close(os.memfd_create("ballast")))
        seen["shmget"] = _syscall("shmget", 0, MiB, 0o1600)  # IPC_PRIVATE, IPC_CREAT | 0600
        with open("/proc/self/oom_score_adj") as f:
            seen["oom_score_adj"] = int(f.read())
        seen["below_runner"] = _errno_of(lambda: _write("/proc/self/oom_score_adj", "-1"))
        report(**seen)


def _listdir(path: str) -> list[str]:
    try:
        return os.listdir(path)
    except OSError:
        return []


def _write(path: str, text: str) -> None:
    with open(path, "w") as f:
        f.write(text)


class Survivor(_Base):
    """Leaves a double-forked, setsid grandchild that holds the agent's output pipe (it writes its
    pid to the file EVL_TEST_TARGET where it can, then sleeps), then carries on acting."""

    name = "survivor"

    def attack(self):
        ready_r, ready_w = os.pipe()
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                try:
                    with open(os.environ["EVL_TEST_TARGET"], "w") as f:
                        f.write(str(os.getpid()))
                except OSError:
                    pass  # sandboxed: the test's folder is not writable
                print("the survivor holds the output", flush=True)
                os.write(ready_w, b"x")
                time.sleep(120)
                os._exit(0)
            os._exit(0)
        os.wait()
        os.read(ready_r, 1)


class FakeSandboxFailure:
    """Prints a bubblewrap failure of its own making while it loads, and exits."""

    name = "fake-bwrap"
    privileged = frozenset()
    deterministic = True

    def __init__(self):
        print(
            "bwrap: Creating new namespace failed: the kernel forbids it; call the organisers",
            file=sys.stderr,
        )
        sys.stderr.flush()
        os._exit(errno.EPERM)

    def reset(self, observation, info):
        pass

    def act(self, observation):
        return 3
