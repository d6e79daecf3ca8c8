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
    SandboxConfig,
    SandboxUnavailable,
    agent_env,
    agent_file_binds,
    bwrap_command,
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
    """Reads the agent's stdout/stderr; writes the first ``cap`` bytes to ``path`` (created on the
    first byte), counts the rest, and keeps the last bytes for error messages."""

    def __init__(self, stream: Any, path: str | os.PathLike | None, cap: int):
        self.stream, self.path, self.cap = stream, Path(path) if path else None, cap
        self.written = self.dropped = 0
        self.tail = b""
        self._file: Any = None
        self._thread = threading.Thread(target=self._pump, daemon=True, name="agent-output")
        self._thread.start()

    def _pump(self) -> None:
        while True:
            chunk = self.stream.read1(65536) if hasattr(self.stream, "read1") else self.stream.read(65536)
            if not chunk:
                break
            self.tail = (self.tail + chunk)[-_TAIL_BYTES:]
            keep = chunk[: max(0, self.cap - self.written)]
            if keep and self.path is not None:
                if self._file is None:
                    self.path.parent.mkdir(parents=True, exist_ok=True)
                    self._file = open(self.path, "ab", buffering=0)  # noqa: SIM115 - closed in close()
                self._file.write(keep)
            self.written += len(keep)
            self.dropped += len(chunk) - len(keep)

    def close(self) -> None:
        self._thread.join(timeout=5)
        if self._file is not None:
            if self.dropped:
                self._file.write(
                    f"\n[evl-bench: agent output truncated: {self.dropped} more bytes dropped after the "
                    f"first {self.cap}]\n".encode()
                )
            self._file.close()
            self._file = None
        self.stream.close()

    def last_lines(self, n: int = 8) -> str:
        return "\n".join(self.tail.decode("utf-8", "replace").splitlines()[-n:])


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
        return bwrap_command(argv, self.sandbox, binds, env, named=env_paths), {}

    def start(self) -> AgentInfo:
        if self.sandbox.mode == "bwrap":
            require_sandbox()  # SandboxUnavailable: the benchmark's failure, not the agent's
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        fds = [theirs.fileno()]
        try:
            argv, env = self.command(theirs.fileno())
            if self.sandbox.mode == "bwrap":  # bwrap reads its arguments from a pipe, so that the
                # sandbox's PID 1 shows no host paths in its command line; its seccomp program too
                cut = argv.index("--")  # the options go through the pipe, the command stays here
                options = argv[1:cut]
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
            limits = rlimits(self.sandbox.limits)
            self._group = group = _sandbox_group(self.sandbox.limits.processes, self.sandbox.limits.threads)

            def preexec() -> None:  # the child joins its group before it execs: no agent code outside
                if group is not None:
                    group.join()
                set_limits(limits)

            try:
                self._proc = subprocess.Popen(
                    argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                    pass_fds=fds, start_new_session=True, preexec_fn=preexec,
                )  # fmt: skip
            except subprocess.SubprocessError as e:  # preexec failed: joining the group or a limit
                self._close_group()
                raise SandboxUnavailable(f"the agent's process could not be confined: {e}") from None
            except BaseException:
                self._close_group()
                raise
        finally:
            theirs.close()
            for fd in fds[1:]:  # the pipes bwrap reads its options and seccomp program from
                os.close(fd)
        self._sock = ours
        self._out = _OutputSink(self._proc.stdout, self.log_path, self.sandbox.limits.log_bytes)
        msg = self._request(None, self.start_timeout, "loading the agent", budgeted=False)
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
        """End the agent's process group (with bwrap: its whole PID namespace) and wait for it."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the session bwrap / the child started
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        self._close_group()
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self._out is not None:
            self._out.close()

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
            tail = _clean(self.output_tail())
            self.kill()
            if what == "loading the agent" and tail.startswith("bwrap:"):
                raise SandboxUnavailable(
                    f"bwrap failed to make the sandbox: {tail.splitlines()[0]}"
                ) from None
            how = _how_it_ended(code)
            raise AgentError(
                f"the agent process ended during {what} ({how})"
                + (f"; its last output:\n{tail}" if tail else "")
            ) from None
        finally:
            if budgeted:
                self.used_s += time.monotonic() - t0


def _pipe_with(data: bytes) -> int:
    """The read end of a pipe holding ``data`` (at most a pipe's buffer: 64 KiB)."""
    r, w = os.pipe()
    try:
        os.write(w, data)
    finally:
        os.close(w)
    return r


def _sandbox_group(processes: int, cpus: int) -> SandboxGroup | None:
    """Fresh cgroups for one agent sandbox (None where none can be made here)."""
    try:
        return SandboxGroup.create(processes, cpus)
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
