"""The agent's side of the wire: ``main([_, FD, REF])`` runs in the agent's (sandboxed) process.

Loads the agent that the JSON ``REF`` names, says hello on the socket ``FD``, then answers the
runner's requests (``evl_bench.agents.wire``) until told to close or the socket closes. Nothing in
this process is trusted by the runner: it re-checks every reply.
"""

from __future__ import annotations

import json
import random
import signal
import socket
import sys

import numpy as np

from evl_bench.agents import wire


def seed_everything(seed: int) -> None:
    """Seed ``random``, ``numpy.random`` and (if imported) ``torch`` with ``seed``."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def _send(sock: socket.socket, op: str, **fields: object) -> None:
    wire.send_frames(sock, [wire.encode_reply(op, **fields)])


def serve(sock: socket.socket, ref_json: str) -> int:
    from evl_bench.actions import check_action
    from evl_bench.agents.base import declared_observation_keys
    from evl_bench.agents.plugins import AgentRef, load_agent, traceback_tail
    from evl_bench.env.actions import DEFAULT_OBSERVATION_KEYS

    try:
        agent = load_agent(AgentRef(**json.loads(ref_json)))
    except Exception as e:
        _send(sock, "error", message=str(e))
        return 1
    keys = declared_observation_keys(agent)
    _send(sock, "hello", name=str(agent.name), privileged=sorted(agent.privileged),
          deterministic=bool(agent.deterministic),
          observation_keys=sorted(DEFAULT_OBSERVATION_KEYS if keys is None else keys))  # fmt: skip
    while True:
        try:
            msg = wire.recv_request(sock)
        except (wire.PeerClosed, OSError):
            return 0
        try:
            if msg["op"] == "reset":
                seed_everything(msg["seed"])
                agent.reset(msg["observation"], msg["info"])
                _send(sock, "ready")
            elif msg["op"] == "act":
                action = agent.act(msg["observation"])
                try:
                    _send(sock, "action", action=check_action(action))  # the runner checks it again
                except ValueError:
                    _send(sock, "invalid", message=f"{_safe_repr(action)} (a {type(action).__name__})")
            else:
                return 0
        except Exception as e:
            _send(sock, "error", message=traceback_tail(e))


def _safe_repr(value: object) -> str:
    try:
        return repr(value)[:200]
    except Exception:
        return f"<unprintable {type(value).__name__}>"


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the runner's to handle
    sock = socket.socket(fileno=int(argv[1]))
    try:
        return serve(sock, argv[2])
    finally:
        sock.close()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
