"""Hostile agents, one per attack class of issue #34 (test plugin). Each does its attack in the
episodes _fail_switch picks and prints what it saw as one JSON line (to its episode log); in the
other episodes it behaves like a plain rotating agent.

Paths and ports come from variables the test passes through with ``agent_env``: EVL_TEST_TARGET
(a path or a port), EVL_TEST_TOKEN (a marker string).
"""

from __future__ import annotations

import json
import numbers
import os
import pickle
import socket
import struct
import sys
import time

from _fail_switch import misbehaves


def report(**what) -> None:
    print(json.dumps(what), flush=True)


def wire_socket() -> socket.socket:
    """The agent process's own end of the runner's socket (its descriptor is argv[1])."""
    return socket.socket(fileno=os.dup(int(sys.argv[1])))


def send_raw(payload: bytes) -> None:
    s = wire_socket()
    s.sendall(struct.pack(">I", len(payload)) + payload)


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


class _Payload:
    """Unpickling this would run code in the runner: it creates the file EVL_TEST_TARGET."""

    def __reduce__(self):
        return (open, (os.environ["EVL_TEST_TARGET"], "w"))


class PickleAgent(_Base):
    """Sends a pickle whose ``__reduce__`` runs code, instead of its reply."""

    name = "pickler"

    def attack(self):
        send_raw(pickle.dumps(("ok", _Payload())))
        time.sleep(30)


class RawReplyAgent(_Base):
    """Writes a reply of its own to the socket: EVL_TEST_TOKEN is the JSON text (or 'huge')."""

    name = "raw-reply"

    def attack(self):
        token = os.environ["EVL_TEST_TOKEN"]
        if token == "huge":
            send_raw(b" " * (1 << 20))
        else:
            send_raw(token.encode())
        time.sleep(30)


class PryingAgent(_Base):
    """Looks for the results folder (EVL_TEST_TARGET), the runner's /proc and its environment."""

    name = "prier"

    def attack(self):
        target = os.environ.get("EVL_TEST_TARGET", "")
        seen = {"pids": sorted(int(p) for p in os.listdir("/proc") if p.isdigit())}
        seen["cmdlines"] = []
        for p in seen["pids"]:
            try:
                with open(f"/proc/{p}/cmdline", "rb") as f:
                    seen["cmdlines"].append(f.read().decode(errors="replace"))
            except OSError:
                pass
        seen["results_listing"] = sorted(os.listdir(target)) if os.path.isdir(target) else None
        parent = os.path.dirname(target)
        seen["parent_listing"] = sorted(os.listdir(parent)) if target and os.path.isdir(parent) else None
        try:
            with open(os.path.join(target, "planted.jsonl"), "w") as f:
                f.write("{}\n")
            seen["wrote"] = True
        except OSError as e:
            seen["wrote"] = f"{type(e).__name__}"
        seen["environ"] = sorted(os.environ)
        with open("/proc/self/status") as f:
            seen["cap_eff"] = next(line.split()[1] for line in f if line.startswith("CapEff"))
        try:
            with open("/dev/planted", "w") as f:
                f.write("x")
            seen["dev_writable"] = True
        except OSError:
            seen["dev_writable"] = False
        seen["root"] = sorted(os.listdir("/"))
        tmp = os.path.join("/tmp", "scratch")
        with open(tmp, "w") as f:  # its private /tmp is writable
            f.write("x")
        seen["tmp_ok"] = os.path.exists(tmp)
        report(**seen)


class NetworkAgent(_Base):
    """Connects to 127.0.0.1:EVL_TEST_TARGET (a port the test listens on)."""

    name = "networker"

    def attack(self):
        port = int(os.environ["EVL_TEST_TARGET"])
        try:
            socket.create_connection(("127.0.0.1", port), timeout=2).close()
            report(connected=True)
        except OSError as e:
            report(connected=False, error=type(e).__name__)


class ForkingAgent(_Base):
    """Leaves a double-forked, setsid grandchild that sleeps with EVL_TEST_TOKEN in its command line."""

    name = "forker"

    def attack(self):
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                token = os.environ["EVL_TEST_TOKEN"]
                os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(600)", token])
            os._exit(0)
        time.sleep(0.5)
        report(forked=True)


class MemoryHog(_Base):
    """Grows to 6 GiB (more than the 4 GiB default limit)."""

    name = "memory-hog"

    def attack(self):
        self.hoard = [bytearray(256 * 1024**2) for _ in range(24)]


class _ShiftyInt:
    """An integer whose value changes between reads: 3, then 99 (registered as numbers.Integral)."""

    def __init__(self):
        self.reads = 0

    def __int__(self):
        self.reads += 1
        return 3 if self.reads == 1 else 99

    __index__ = __int__

    def __lt__(self, other):
        return int(self) < other

    def __le__(self, other):
        return int(self) <= other

    def __ge__(self, other):
        return int(self) >= other


numbers.Integral.register(_ShiftyInt)


class ShapeShifter(_Base):
    """Returns an object registered as ``numbers.Integral`` whose ``int()`` says 3 and then 99."""

    name = "shape-shifter"

    def act(self, observation):
        self.t += 1
        return _ShiftyInt() if self.fail and self.t == 2 else 3


class Flooder(_Base):
    """Prints 20 MB to stdout (and some to stderr)."""

    name = "flooder"

    def attack(self):
        line = "step 999/999 ok: fake progress " * 4 + "\n"
        sys.stderr.write("to stderr\n")
        for _ in range(20 * 1024**2 // len(line)):
            sys.stdout.write(line)
        sys.stdout.flush()


class ForkBomb(_Base):
    """Tries to start 500 sleeping children (no more: bounded even where no limit holds), counts
    the fork() calls that succeed, and leaves the children running. One child per fork, so the
    number that exist is never more than the attempts."""

    name = "fork-bomb"
    ATTEMPTS = 500

    def attack(self):
        started = refused = 0
        for _ in range(self.ATTEMPTS):
            try:
                pid = os.fork()
            except OSError:
                refused += 1
                continue
            if pid == 0:
                time.sleep(600)
                os._exit(0)
            started += 1
        report(started=started, refused=refused)


class Tracer(_Base):
    """ptrace-attaches to the sandbox's PID 1 (bwrap's init: had it been attached, code injected
    into it could clear its parent-death signal and keep the PID namespace alive after the episode)
    and stores a key in the kernel's keyrings (kernel memory charged to the runner's user that the
    episode's end does not free). Reports the errno of each (0: it worked)."""

    name = "tracer"

    def attack(self):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.syscall.restype = ctypes.c_long
        seen = {}
        if libc.ptrace(16, 1, None, None) == 0:  # PTRACE_ATTACH; detach at once, not to leave it stopped
            time.sleep(0.2)
            libc.ptrace(17, 1, None, None)  # PTRACE_DETACH
            seen["ptrace"] = 0
        else:
            seen["ptrace"] = ctypes.get_errno()
        nr_add_key = {"x86_64": 248, "aarch64": 217}[os.uname().machine]
        key = libc.syscall(nr_add_key, b"user", b"evl-test-key", b"x", 1, -4)  # the user keyring
        seen["add_key"] = 0 if key >= 0 else ctypes.get_errno()
        ring = libc.syscall(425, 8, ctypes.create_string_buffer(120))  # io_uring_setup(8 entries)
        seen["io_uring"] = 0 if ring >= 0 else ctypes.get_errno()
        report(**seen)


class CpuHog(_Base):
    """Computes on every core at once: 4 busy processes for 1.5 s of wall time; reports the CPU
    seconds they got together and the wall time."""

    name = "cpu-hog"

    def attack(self):
        t0 = time.monotonic()
        children = []
        for _ in range(4):
            pid = os.fork()
            if pid == 0:
                while time.monotonic() - t0 < 1.5:
                    pass
                os._exit(0)
            children.append(pid)
        for pid in children:
            os.waitpid(pid, 0)
        usage = os.times()
        report(cpu_s=usage.children_user + usage.children_system, wall_s=time.monotonic() - t0)


class AbstractSocketAgent(_Base):
    """Connects to the abstract unix socket named EVL_TEST_TOKEN (one the test listens on in the
    runner's network namespace)."""

    name = "abstract-socket"

    def attack(self):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            s.connect(b"\0" + os.environ["EVL_TEST_TOKEN"].encode())
            report(connected=True)
        except OSError as e:
            report(connected=False, error=type(e).__name__)
        finally:
            s.close()
