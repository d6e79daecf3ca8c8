"""Running an agent in its own process, in a sandbox, behind a strict wire protocol.

The agent is loaded in a fresh interpreter (``evl_bench.agents.child``), by default inside
a bubblewrap sandbox (``evl_bench.agents.sandbox``), and talks to the environment's process over one
socket in lock step (``evl_bench.agents.wire``: length-prefixed JSON and raw numpy buffers, no
pickle). Only plain data goes to the agent, so ground truth, reference views and the house layout
never reach it; what comes back is decoded strictly and every action is checked here again.

The agent's stdout and stderr go to a size-capped log file (``log_path``), never to the runner's
console; the last lines are kept in memory for error messages.

Failures surface as exceptions in the environment's process, each a subclass of AgentFailure:
AgentError (the agent raised, with its traceback, or its process died, e.g. at a limit),
AgentTimeout (no answer within the step timeout or the episode's agent-time budget; the process
is killed), InvalidAction (not an action: ``evl_bench.actions.check_action``) and ProtocolViolation (a reply that breaks
the protocol).
"""

from __future__ import annotations

import json
import multiprocessing
import multiprocessing.connection
import os
import select
import selectors
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from evl_bench.actions import NUM_ACTIONS, check_action
from evl_bench.agents import wire
from evl_bench.agents.base import OBSERVATION_KEYS, PRIVILEGED, valid_name
from evl_bench.agents.cgroups import SandboxGroup
from evl_bench.agents.child import seed_everything
from evl_bench.agents.plugins import AgentRef, resolve
from evl_bench.agents.sandbox import (
    AGENT_OOM_SCORE_ADJ,
    RUNNER_OOM_SCORE_ADJ,
    SANDBOX_TMPFS,
    SandboxConfig,
    SandboxUnavailable,
    agent_env,
    agent_file_binds,
    bwrap_command,
    confined,
    python_paths,
    require_sandbox,
    rlimits,
    seccomp_filter,
    set_limits,
    venv_binds,
)
from evl_bench.env.actions import DEFAULT_OBSERVATION_KEYS

__all__ = [
    "AgentError", "AgentFailure", "AgentInfo", "AgentProcess", "AgentTimeout", "InvalidAction",
    "ProtocolViolation", "START_TIMEOUT_S", "check_plain", "exit_with_parent", "run_sandboxed_episode",
    "seed_everything",
]  # fmt: skip

#: How long an agent may take to import and construct (torch imports alone take seconds).
START_TIMEOUT_S = 120.0
_TAIL_BYTES = 4096


class AgentFailure(RuntimeError):
    """Something the agent did wrong; it ends the current episode (scored as it stands)."""


class AgentError(AgentFailure):
    """The agent raised an exception (the message holds its traceback) or its process died."""


class AgentTimeout(AgentFailure):
    """The agent did not answer within the time limit; its process has been killed."""


class InvalidAction(AgentFailure):
    """``act`` returned something that ``check_action`` refuses (not an int in 0..6)."""


class ProtocolViolation(AgentFailure):
    """The agent's process sent a message that breaks the wire protocol."""


@dataclass(frozen=True)
class AgentInfo:
    """What an agent declares about itself, as reported by its process."""

    name: str
    privileged: frozenset[str]
    deterministic: bool
    #: What it reads (declared; the default: every key but the opt-in ones).
    observation_keys: frozenset[str] = DEFAULT_OBSERVATION_KEYS


def check_plain(value: Any, where: str = "value") -> None:
    """Raise TypeError unless ``value`` is plain data (what may be sent to an agent)."""
    wire.pack_tree(value, [], where)


def exit_with_parent() -> None:
    """End this (spawned) process as soon as its parent dies, even while it hangs (pool workers)."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch() -> None:
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _extra_modules(ref: AgentRef) -> list[str]:
    """Top-level modules the agent's code lives in (bound into the sandbox wherever they are)."""
    if ref.kind == "module":
        return [ref.target.split(".")[0]]
    if ref.kind == "entry-point":
        from evl_bench.agents.plugins import list_agents

        return [e.value.split(":")[0].split(".")[0].strip() for e in list_agents() if e.name == ref.target]
    return []


class _OutputSink:
    """Reads the agent's stdout/stderr from the read end ``fd`` of their pipe; writes the first
    ``cap`` bytes to ``path`` (created on the first byte), counts the rest, and keeps the last bytes
    for error messages. Its thread never blocks in a read (a selector with a wake-up pipe), so
    ``close`` returns promptly even while a surviving process still holds the pipe's write end."""

    def __init__(self, fd: int, path: str | os.PathLike | None, cap: int):
        self.fd, self.path, self.cap = fd, Path(path) if path else None, cap
        self.written = self.dropped = 0
        self.tail = b""
        self._file: Any = None
        self._eof = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(fd, False)
        self._thread = threading.Thread(target=self._pump, daemon=True, name="agent-output")
        self._thread.start()

    def _pump(self) -> None:
        with selectors.DefaultSelector() as sel:
            sel.register(self.fd, selectors.EVENT_READ)
            sel.register(self._wake_r, selectors.EVENT_READ)
            stop = False
            while not stop:
                ready = {key.fd for key, _ in sel.select()}
                stop = self._wake_r in ready
                if self.fd in ready or stop:
                    if not self._drain():
                        break
        self._eof.set()

    def _drain(self) -> bool:
        """Take what the pipe holds now (at most 1 MiB, so that a writer that never stops cannot
        keep the thread from seeing ``close``); False at its end (every writer gone)."""
        for _ in range(16):
            try:
                chunk = os.read(self.fd, 65536)
            except BlockingIOError:
                return True
            except OSError:
                return False
            if not chunk:
                return False
            self._take(chunk)
        return True

    def _take(self, chunk: bytes) -> None:
        self.tail = (self.tail + chunk)[-_TAIL_BYTES:]
        keep = chunk[: max(0, self.cap - self.written)]
        if keep and self.path is not None:
            if self._file is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "ab", buffering=0)  # noqa: SIM115 - closed in close()
            self._file.write(keep)
        self.written += len(keep)
        self.dropped += len(chunk) - len(keep)

    def settle(self, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until the pipe has ended: every byte written is in ``tail``."""
        self._eof.wait(timeout)

    def close(self) -> None:
        """Stop reading (what the pipe holds now is taken first) and close everything."""
        if self._thread.is_alive():
            os.write(self._wake_w, b"x")
            self._thread.join(timeout=2)
        if self._thread.is_alive():
            return  # cannot happen (the thread never blocks); it stays a daemon, nothing waits on it
        if self._file is not None:
            if self.dropped:
                self._file.write(
                    f"\n[evl-bench: agent output truncated: {self.dropped} more bytes dropped after the "
                    f"first {self.cap}]\n".encode()
                )
            self._file.close()
            self._file = None
        for fd in (self.fd, self._wake_r, self._wake_w):
            os.close(fd)
        self.fd = self._wake_r = self._wake_w = -1

    def last_lines(self, n: int = 8) -> str:
        return "\n".join(self.tail.decode("utf-8", "replace").splitlines()[-n:])


class _BwrapStatus:
    """What bubblewrap reports on its ``--json-status-fd`` (read without blocking): first
    ``{"child-pid": N, ...}`` (the sandbox's init, as a host pid), and ``{"exit-code": N}`` once the
    sandboxed command has ended, only where bwrap got as far as running it. Only bwrap's monitor,
    outside the sandbox, holds the write end."""

    def __init__(self, fd: int):
        self.fd = fd
        self.seen: dict[str, Any] = {}
        self._buf = b""
        self._lock = threading.Lock()
        os.set_blocking(fd, False)

    def read(self) -> dict[str, Any]:
        with self._lock:
            while self.fd >= 0:
                try:
                    chunk = os.read(self.fd, 4096)
                except BlockingIOError:
                    break
                if not chunk:
                    break
                self._buf += chunk
            self.seen.update(parse_status(self._buf))
            return self.seen

    def close(self) -> None:
        with self._lock:
            if self.fd >= 0:
                os.close(self.fd)
                self.fd = -1


def parse_status(data: bytes) -> dict[str, Any]:
    """The JSON objects bwrap wrote to its status descriptor (one per line), merged; a line cut off
    or not JSON is skipped."""
    out: dict[str, Any] = {}
    for line in data.split(b"\n"):
        try:
            obj = json.loads(line)
        except ValueError:
            continue
        if isinstance(obj, dict):
            out.update(obj)
    return out


def process_memory(text: str) -> int:
    """Bytes a process holds that no other limit counts: its resident anonymous and shared memory
    (file pages are the page cache's). From ``/proc/PID/status`` (``RssAnon`` + ``RssShmem``: cheap,
    but pages a fork shares count in every process) or ``/proc/PID/smaps_rollup`` (``Pss_Anon`` +
    ``Pss_Shmem``: each shared page split among its sharers, so the sandbox's sum is exact)."""
    keys = ("Pss_Anon:", "Pss_Shmem:") if "Pss_Anon:" in text else ("RssAnon:", "RssShmem:")
    total = 0
    for line in text.splitlines():
        if line.startswith(keys):
            total += int(line.split()[1]) * 1024
    return total


def tmpfs_used(path: str) -> int:
    """Bytes in use on the file system at ``path`` (0 where it cannot be read)."""
    try:
        st = os.statvfs(path)
    except OSError:
        return 0
    return (st.f_blocks - st.f_bfree) * st.f_frsize


class _MemoryWatch:
    """The runner's bound on a sandbox's memory where no memory cgroup holds it: every ``interval``
    seconds it sums ``measure(False)`` (its processes' memory and its tmpfs use, by the cheap count,
    never less than the exact one) and, where that passes ``budget`` bytes, ``measure(True)`` (the
    exact count, costing milliseconds per GiB: the next look waits ten times as long as it took);
    it calls ``stop()`` once the exact sum passes the budget. ``peak``: the largest sum seen."""

    def __init__(self, budget: int, measure: Any, stop: Any, interval: float = 0.05):
        self.budget, self.measure, self.stop, self.interval = budget, measure, stop, interval
        self.peak = 0
        self.exceeded: int | None = None  # the sum that passed the budget
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="agent-memory")
        self._thread.start()

    def _watch(self) -> None:
        wait = self.interval
        while not self._done.wait(wait):
            total, wait = self.measure(False), self.interval
            if total > self.budget:
                t0 = time.monotonic()
                total = self.measure(True)
                wait = max(self.interval, 10 * (time.monotonic() - t0))
            self.peak = max(self.peak, total)
            if total > self.budget:
                self.exceeded = total
                self.stop()
                return

    def close(self) -> None:
        self._done.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5)


class AgentProcess:
    """An agent living in its own (by default sandboxed) process; ``start()`` loads it and returns
    its AgentInfo. One process serves one episode in the runner (a fresh sandbox each time).

    ``episode_budget``: seconds of agent time (reset + every act) per episode, None for no budget.
    ``log_path``: where the agent's output goes (None: kept only for error messages).
    """

    def __init__(
        self,
        ref: AgentRef | str,
        step_timeout: float = 60.0,
        start_timeout: float = START_TIMEOUT_S,
        sandbox: SandboxConfig | None = None,
        episode_budget: float | None = None,
        log_path: str | os.PathLike | None = None,
    ):
        if step_timeout <= 0:
            raise ValueError(f"step_timeout must be positive, got {step_timeout}")
        if episode_budget is not None and episode_budget <= 0:
            raise ValueError(f"episode_budget must be positive, got {episode_budget}")
        self.ref = resolve(ref) if isinstance(ref, str) else ref
        self.step_timeout = float(step_timeout)
        self.start_timeout = max(float(start_timeout), self.step_timeout)
        self.sandbox = sandbox if sandbox is not None else SandboxConfig()
        self.episode_budget = episode_budget
        self.log_path = log_path
        self.info: AgentInfo | None = None
        self.used_s = 0.0  # agent time in the current episode
        self._proc: subprocess.Popen | None = None
        self._sock: socket.socket | None = None
        self._out: _OutputSink | None = None
        self._group: SandboxGroup | None = None
        self._status: _BwrapStatus | None = None  # bwrap's status descriptor
        self._init: int | None = None  # a pidfd of the sandbox's init (bwrap's PID 1)
        self._watch: _MemoryWatch | None = None
        self._root: str | None = None  # the sandbox's root, seen from here (``_sandbox_root``)
        self.memory_peak = 0  # the largest memory the watcher saw the sandbox use (bytes)

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def command(self, fd: int) -> tuple[list[str], dict[str, str]]:
        """The command line (and environment) that starts the agent's side on descriptor ``fd``."""
        sandboxed = self.sandbox.mode == "bwrap"
        pythonpath, binds = python_paths(_extra_modules(self.ref))
        env, env_paths = agent_env(self.sandbox, pythonpath, sandboxed)
        ref = self.ref
        if ref.kind == "file":
            binds += agent_file_binds(Path(ref.target), self.sandbox.hidden)
        binds += env_paths + [Path(p).resolve() for p in self.sandbox.ro_paths]
        python = sys.executable
        if self.sandbox.python is not None:  # another environment (a submission's venv): bound whole
            python = self.sandbox.python
            binds += venv_binds(python)
        boot = "import sys; from evl_bench.agents.child import main; sys.exit(main(sys.argv))"
        argv = [python, "-B", "-s", "-c", boot, str(fd), json.dumps(asdict(ref))]
        if not sandboxed:
            return argv, env
        return bwrap_command(confined(argv), self.sandbox, binds, env, named=env_paths), {}

    def start(self) -> AgentInfo:
        if self.sandbox.mode == "bwrap":
            require_sandbox()  # SandboxUnavailable: the benchmark's failure, not the agent's
        _protect_this_process()
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        out_r, out_w = os.pipe()
        fds = [theirs.fileno(), out_w]
        status_r = -1
        try:
            argv, env = self.command(theirs.fileno())
            if self.sandbox.mode == "bwrap":  # bwrap reads its arguments from a pipe, so that the
                # sandbox's PID 1 shows no host paths in its command line; its seccomp program too
                cut = argv.index("--")  # the options go through the pipe, the command stays here
                status_r, status_w = os.pipe()
                fds.append(status_w)
                options = [*argv[1:cut], "--json-status-fd", str(status_w)]
                program = seccomp_filter()
                if program is not None:
                    seccomp_fd = _pipe_with(program)
                    fds.append(seccomp_fd)
                    options += ["--seccomp", str(seccomp_fd)]
                data = b"".join(a.encode() + b"\0" for a in options)
                if len(data) > 60_000:
                    raise AgentError(f"the sandbox's command line is too long ({len(data)} bytes)")
                args_fd = _pipe_with(data)
                fds.append(args_fd)
                argv = [argv[0], "--args", str(args_fd), *argv[cut:]]
            lim = self.sandbox.limits
            limits = rlimits(lim)
            self._group = group = _sandbox_group(lim.processes, lim.threads, lim.memory_budget_bytes)
            oom = str(AGENT_OOM_SCORE_ADJ).encode()

            def preexec() -> None:  # the child joins its group before it execs: no agent code outside
                if group is not None:
                    group.join()
                _write_oom_score_adj(oom)
                set_limits(limits)

            try:
                self._proc = subprocess.Popen(
                    argv, env=env, stdin=subprocess.DEVNULL, stdout=out_w, stderr=out_w,
                    pass_fds=fds, start_new_session=True, preexec_fn=preexec,
                )  # fmt: skip
            except subprocess.SubprocessError as e:  # preexec failed: joining the group or a limit
                self._close_group()
                raise SandboxUnavailable(f"the agent's process could not be confined: {e}") from None
            except BaseException:
                self._close_group()
                raise
        except BaseException:
            os.close(out_r)
            if status_r >= 0:
                os.close(status_r)
            raise
        finally:
            theirs.close()
            for fd in fds[1:]:  # the output's write end, the pipes bwrap reads its options, seccomp
                os.close(fd)  # program and writes its status to
        self._sock = ours
        self._out = _OutputSink(out_r, self.log_path, self.sandbox.limits.log_bytes)
        if status_r >= 0:
            self._status = _BwrapStatus(status_r)
        if group is None or group.memory is None:
            self._watch = _MemoryWatch(self.sandbox.limits.memory_budget_bytes, self._memory_used, self._stop)
        msg = self._request(None, self.start_timeout, "loading the agent", budgeted=False)
        self._pin_init()
        if msg["op"] == "error":
            self.kill()
            raise AgentError(_clean(msg["message"]))
        if msg["op"] != "hello":
            self.kill()
            raise ProtocolViolation(f"the agent's process answered {msg['op']!r} to loading, not 'hello'")
        if (
            not valid_name(msg["name"]) or not set(msg["privileged"]) <= PRIVILEGED
            or not set(msg["observation_keys"]) <= OBSERVATION_KEYS
        ):  # checked here again  # fmt: skip
            self.kill()
            raise ProtocolViolation(f"the agent's process said hello with name {_clean(msg['name'])!r}, "
                                    f"privileged {[_clean(p) for p in msg['privileged']]} and observation "
                                    f"keys {[_clean(k) for k in msg['observation_keys']]}")  # fmt: skip
        self.info = AgentInfo(
            msg["name"],
            frozenset(msg["privileged"]),
            msg["deterministic"],
            frozenset(msg["observation_keys"]),
        )
        return self.info

    def reset(self, observation: dict[str, Any], info: dict[str, Any], seed: int, space: Any = None) -> None:
        """Start an episode: seed the agent's process, then ``agent.reset(observation, info)``
        with ``info["seed"] = seed``. ``space``: the observation space to check the observation by."""
        self.used_s = 0.0
        wire.check_observation(observation, space)
        info = {**info, "seed": int(seed)}
        frames = wire.encode_request("reset", seed=int(seed), observation=observation, info=info)
        self._expect(self._request(frames, self.step_timeout, "reset()"), "ready", "reset()")

    def act(self, observation: dict[str, Any], space: Any = None) -> int:
        wire.check_observation(observation, space)
        msg = self._expect(self._request(wire.encode_request("act", observation=observation), self.step_timeout, "act()"), "action", "act()")  # fmt: skip
        try:  # the runner's own check of what decode_reply made an exact int
            return check_action(msg["action"])
        except ValueError as e:
            raise InvalidAction(f"act() returned {msg['action']}; {e}") from None

    def close(self) -> None:
        """Ask the agent process to exit, then end it and everything in its sandbox."""
        if self._proc is None:
            return
        if self._proc.poll() is None and self._sock is not None:
            try:
                wire.send_frames(self._sock, wire.encode_request("close"), time.monotonic() + 1)
                self._proc.wait(timeout=2)
            except (OSError, subprocess.TimeoutExpired, wire.ReplyTimeout):
                pass
        self.kill()

    def kill(self) -> None:
        """End everything of the agent's and wait for its process: with bwrap, the sandbox's init by
        its host pid (the kernel then ends its whole PID namespace), whatever it did to the init's
        parent-death signal; the process group the runner started; what is left in its cgroups."""
        proc = self._proc
        if proc is None:
            return
        if self._watch is not None:
            self._watch.close()
            self.memory_peak = max(self.memory_peak, self._watch.peak)
            self._watch = None
        self._stop()
        self._proc = None
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # cannot happen: it was sent SIGKILL, and it is our child
            proc.kill()
            proc.wait()
        self._close_group()
        if self._init is not None:
            os.close(self._init)
            self._init = None
        if self._status is not None:
            self._status.close()
            self._status = None
        self._root = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self._out is not None:
            self._out.close()

    def _stop(self) -> None:
        """SIGKILL the sandbox's init, the agent's process (group) and its cgroups (any thread)."""
        proc = self._proc
        if self._init is not None:
            try:
                signal.pidfd_send_signal(self._init, signal.SIGKILL)
            except OSError:
                pass
        else:
            pid = self._init_pid()
            if pid is not None:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
        if proc is not None:
            for kill in (os.killpg, os.kill):  # its group, and itself should it have left the group
                try:
                    kill(proc.pid, signal.SIGKILL)
                except OSError:
                    pass
        if self._group is not None:
            self._group.kill()

    def _init_pid(self) -> int | None:
        """The host pid of the sandbox's init, while it is bwrap's child (never a reused pid)."""
        if self._status is None or self._proc is None:
            return None
        pid = self._status.read().get("child-pid")
        if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 1:
            return None
        try:
            fields = dict(
                line.split(":", 1)
                for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                if ":" in line
            )
        except OSError:
            return None
        return pid if fields.get("PPid", "").strip() == str(self._proc.pid) else None

    def _pin_init(self) -> None:
        """Hold a pidfd of the sandbox's init: killing it later can reach no other process."""
        pid = self._init_pid()
        if pid is None or self._init is not None:
            return
        try:
            fd = os.pidfd_open(pid)
        except OSError:
            return
        if self._init_pid() == pid:  # still bwrap's child after the pidfd was opened
            self._init = fd
        else:
            os.close(fd)

    def _memory_used(self, exact: bool = False) -> int:
        """What the sandbox holds now: its processes' memory (``process_memory``, from
        ``smaps_rollup`` where ``exact``) and its tmpfs."""
        total, procs = 0, self._member_dirs()
        for d in procs:
            try:
                with open(f"{d}/smaps_rollup" if exact else f"{d}/status") as f:
                    total += process_memory(f.read())
            except (OSError, ValueError):
                pass
        root = self._sandbox_root() if self.sandbox.mode == "bwrap" else None
        if root is not None:
            total += sum(tmpfs_used(f"{root}{m}") for m in SANDBOX_TMPFS)
        return total

    def _sandbox_root(self) -> str | None:
        """``/proc/INIT/root``, the sandbox's root seen from here, once bwrap has made it: its
        ``/proc`` is the sandbox's own (its PID 1 is the init). While bwrap sets it up, the init's
        root is another, whose /proc and /tmp are not the agent's."""
        if self._root is not None:
            init_fd = self._init
            if init_fd is None or select.select([init_fd], [], [], 0)[0]:  # the init has ended
                return None
            return self._root
        init = self._init_pid()
        if init is None:
            return None
        root = f"/proc/{init}/root"
        try:
            if os.readlink(f"{root}/proc/1/ns/pid") != os.readlink(f"/proc/{init}/ns/pid"):
                return None
        except OSError:
            return None
        if self._init is not None:  # pinned: the init cannot change its root again (no capability left)
            self._root = root
        return root

    def _member_dirs(self) -> list[str]:
        """The ``/proc`` folders of the sandbox's processes: those its init's own ``/proc`` shows
        (its PID namespace), else those in its cgroups, else those of the agent's session."""
        if self.sandbox.mode == "bwrap":
            root = self._sandbox_root()
            if root is None:
                return []
            try:
                return [f"{root}/proc/{n}" for n in os.listdir(f"{root}/proc") if n.isdigit()]
            except OSError:
                return []
        if self._group is not None:
            return [f"/proc/{p}" for p in self._group.pids()]
        proc = self._proc
        return [] if proc is None else [f"/proc/{p}" for p in _session_pids(proc.pid)]

    def _close_group(self) -> None:
        """Kill what is left in the agent's cgroups (nothing, normally: its PID namespace is gone;
        in process mode a setsid grandchild) and remove them."""
        group, self._group = self._group, None
        if group is not None:
            group.close()

    def output_tail(self) -> str:
        return self._out.last_lines() if self._out is not None else ""

    def __enter__(self) -> AgentProcess:
        if self._proc is None:
            self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _expect(self, msg: dict[str, Any], op: str, what: str) -> dict[str, Any]:
        if msg["op"] == op:
            return msg
        if msg["op"] == "error":
            raise AgentError(f"{what} raised:\n{_clean(msg['message'])}")
        if msg["op"] == "invalid" and op == "action":
            raise InvalidAction(
                f"act() returned {_clean(msg['message'])}; expected an int in 0..{NUM_ACTIONS - 1}"
            )
        self.kill()
        raise ProtocolViolation(f"the agent's process answered {msg['op']!r} to {what}")

    def _request(
        self, frames: list | None, timeout: float, what: str, budgeted: bool = True
    ) -> dict[str, Any]:
        if self._proc is None or self._sock is None:
            raise AgentError(f"the agent process is not running ({what})")
        limit, by_budget = timeout, False
        if budgeted and self.episode_budget is not None:
            left = self.episode_budget - self.used_s
            if left < limit:
                limit, by_budget = max(left, 0.0), True
        t0 = time.monotonic()
        try:
            if frames is not None:
                wire.send_frames(self._sock, frames, t0 + limit)
            return wire.recv_reply(self._sock, t0 + limit)
        except wire.ReplyTimeout:
            self.kill()
            if by_budget:
                raise AgentTimeout(
                    f"the agent used up its per-episode budget of {self.episode_budget:g} s of agent time "
                    f"during {what} and was stopped"
                ) from None
            raise AgentTimeout(
                f"the agent did not answer {what} within {timeout:g} s and was stopped"
            ) from None
        except wire.ProtocolError as e:
            self.kill()
            raise ProtocolViolation(f"the agent's process broke the protocol during {what}: {e}") from None
        except (wire.PeerClosed, OSError):
            proc = self._proc
            try:
                code = proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                code = None
            if self._out is not None:
                self._out.settle(1.0)
            tail = _clean(self.output_tail())
            # bwrap's own failure: it ended and never reported the command's exit (it got no
            # further than making the sandbox, so no agent code ran and all output is bwrap's)
            failed_sandbox = (
                code is not None and self._status is not None and "exit-code" not in self._status.read()
            )
            over = self._over_budget()
            self.kill()
            if over is not None:
                raise AgentError(
                    f"the agent exceeded its memory budget of {over} during {what} and was stopped"
                ) from None
            if failed_sandbox:
                first = tail.splitlines()[0] if tail else f"exit code {code}"
                raise SandboxUnavailable(f"bwrap failed to make the sandbox: {first}") from None
            how = _how_it_ended(code)
            raise AgentError(
                f"the agent process ended during {what} ({how})"
                + (f"; its last output:\n{tail}" if tail else "")
            ) from None
        finally:
            if budgeted:
                self.used_s += time.monotonic() - t0

    def _over_budget(self) -> str | None:
        """The memory budget (as text) where the sandbox was stopped at it, else None."""
        budget = self.sandbox.limits.memory_budget_bytes
        if self._watch is not None and self._watch.exceeded is not None:
            return f"{_size(budget)} (its processes and tmpfs held {_size(self._watch.exceeded)})"
        if self._group is not None and self._group.oom_killed():
            return f"{_size(budget)} (its memory cgroup's limit)"
        return None


def _size(n: int) -> str:
    """``n`` bytes in whole GiB where it is that, else in MiB."""
    return f"{n // 1024**3} GiB" if n and n % 1024**3 == 0 else f"{n / 1024**2:.0f} MiB"


def _write_oom_score_adj(value: bytes, pid: str = "self") -> bool:
    """Set ``/proc/PID/oom_score_adj`` (plain system calls: also between fork and exec)."""
    try:
        fd = os.open(f"/proc/{pid}/oom_score_adj", os.O_WRONLY)
    except OSError:
        return False
    try:
        os.write(fd, value)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


_protected: list[int] = []


def _protect_this_process() -> None:
    """Rate the process that drives agents (the runner, the environment) below them for the
    kernel's OOM killer: ``RUNNER_OOM_SCORE_ADJ`` where this process may lower its rating (root),
    never raising it; once per process."""
    if os.getpid() in _protected:
        return
    _protected.append(os.getpid())
    try:
        now = int(Path("/proc/self/oom_score_adj").read_text())
    except (OSError, ValueError):
        return
    if now > RUNNER_OOM_SCORE_ADJ:
        _write_oom_score_adj(str(RUNNER_OOM_SCORE_ADJ).encode())


def _session_pids(sid: int) -> list[int]:
    """The processes of session ``sid`` (a plain child process's own session, ``--no-sandbox``)."""
    out = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 4 and fields[3] == str(sid):
            out.append(int(name))
    return out


def _pipe_with(data: bytes) -> int:
    """The read end of a pipe holding ``data`` (at most a pipe's buffer: 64 KiB)."""
    r, w = os.pipe()
    try:
        os.write(w, data)
    finally:
        os.close(w)
    return r


def _sandbox_group(processes: int, cpus: int, memory_bytes: int) -> SandboxGroup | None:
    """Fresh cgroups for one agent sandbox (None where none can be made here)."""
    try:
        return SandboxGroup.create(processes, cpus, memory_bytes)
    except OSError as e:
        raise SandboxUnavailable(f"could not make the agent's cgroups: {e}") from None


_CONTROL = dict.fromkeys(
    [
        *(c for c in range(32) if c not in (9, 10)),
        *range(127, 160),  # C0, DEL, C1
        *range(0x202A, 0x202F),
        *range(0x2066, 0x206A),
    ]
)  # bidirectional overrides


def _clean(text: str) -> str:
    """The agent's text without control characters (no terminal escapes reach the runner's console)
    and without bidirectional overrides (no line shows other text than it holds)."""
    return text.translate(_CONTROL)


def _how_it_ended(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        name = signal.Signals(-code).name if -code in signal.Signals._value2member_map_ else str(-code)
        hint = {"SIGXCPU": ": CPU-time limit", "SIGXFSZ": ": file-size limit", "SIGKILL": ""}.get(name, "")
        return f"killed by {name}{hint}"
    return f"exit code {code}"


def run_sandboxed_episode(
    ref: AgentRef | str,
    env: Any,
    reset_kwargs: dict[str, Any],
    seed: int,
    steps: int | None = None,
    sandbox: SandboxConfig | None = None,
    step_timeout: float = 60.0,
) -> list[int]:
    """Drive ``env`` for one episode with the agent ``ref`` in a fresh sandboxed process and return
    its actions (for checks such as ``check_agent``). AgentFailure propagates; the sandbox is always
    torn down. ``steps`` caps the number of actions."""
    with AgentProcess(ref, step_timeout=step_timeout, sandbox=sandbox) as proc:
        space = getattr(env, "observation_space", None)
        obs, info = env.reset(**reset_kwargs)
        proc.reset(obs, info, seed, space)
        actions: list[int] = []
        while steps is None or len(actions) < steps:
            action = proc.act(obs, space)
            actions.append(action)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        return actions
