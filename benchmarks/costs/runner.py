"""What the agent sandbox and its wire protocol cost, as ratios measured in one run.

1. Start-up per episode: starting an agent process and loading a small agent, in the bubblewrap
   sandbox against a plain child process (the same protocol), alternated.
2. Per-step round trip: ``act(observation)`` of a trivial agent with a cpu-preset observation
   (64x64 image, segmentation, propagated labels, depth and pose) through the new protocol
   (length-prefixed JSON + raw numpy buffers over a socket, sandboxed and not) against the old
   pickle pipe (``multiprocessing.Pipe``, kept here only to measure it), in alternating blocks.
3. Per-episode overhead on a real cpu-preset episode (``--episode``): the random baseline on one
   FixedSteps val episode, sandboxed and with ``--no-sandbox``, alternated (minutes).
4. Agent time per episode (``--agent-time``): agent-side seconds per step of the RL agent and the
   frontier baseline on the first ``--steps`` steps of a real FixedBudget val episode, extrapolated
   to the task's 3000-step cap (what the per-episode budget default is chosen from).
5. The sandbox's runtime limits (``--limits``): start-up, per-step round trip and (with
   ``--episode``) the real episode of 3, each with the limits on (the Landlock boot before the
   agent's interpreter, the memory watcher, the uid, bwrap's status descriptor) and with the Landlock
   boot and the watcher off (``without_runtime_limits``: the sandbox as it was before them),
   alternated in one run.
6. The memory bound (``--memory``): a hostile agent (tests/plugins/limit_agents.py MemoryGrower)
   grows by ``--grow`` MiB of tmpfs files, forked children's and its own anonymous memory in a
   sandbox with the default budget; prints the largest sum the watcher saw before it stopped the
   sandbox, the largest drop of MemAvailable (/proc/meminfo, sampled every 10 ms) and how the step
   ended.

    PYTHONPATH=. python benchmarks/costs/runner.py                      # 1 and 2 (a minute)
    PYTHONPATH=. python benchmarks/costs/runner.py --episode --agent-time   # 1 to 4 (~10 min)
    PYTHONPATH=. python benchmarks/costs/runner.py --limits --episode   # 1, 2, 3 and 5 (~10 min)
    PYTHONPATH=. python benchmarks/costs/runner.py --memory             # 1, 2 and 6 (2 minutes)

Prints each measurement of the parts it runs, sandboxed and not, and their ratio. Takes: about a
minute for 1 and 2, ~10 minutes for all four (the usage lines above).
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / "tests"), str(REPO / "tests" / "plugins")]

from evl_bench.agents import isolation  # noqa: E402
from evl_bench.agents.isolation import AgentError, AgentProcess, AgentTimeout  # noqa: E402
from evl_bench.agents.sandbox import SandboxConfig, sandbox_problem  # noqa: E402

TRIVIAL = str(REPO / "tests" / "plugins" / "good_agent.py") + ":GoodAgent"
MODES = ("bwrap", "process")


def cpu_observation(rng: np.random.Generator) -> dict[str, Any]:
    s = 64
    return {
        "image": rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
        "segmentation": rng.integers(0, 40, (s, s), dtype=np.uint8),
        "propagated": rng.integers(0, 256, (s, s), dtype=np.uint8),
        "collided": 0,
        "depth": rng.random((s, s), dtype=np.float32),
        "pose": np.zeros(3, np.float32),
    }


# --------------------------------------------------------------------------- the old pickle pipe
def _old_pipe_child(conn: Any, spec: str) -> None:
    """The agent side of the pre-#34 protocol: pickled tuples through a multiprocessing pipe."""
    from evl_bench.agents.plugins import load_agent

    agent = load_agent(spec)
    conn.send(("ok", agent.name))
    while True:
        msg = conn.recv()
        if msg[0] == "reset":
            agent.reset(msg[1], msg[2])
            conn.send(("ok", None))
        elif msg[0] == "act":
            conn.send(("ok", int(agent.act(msg[1]))))
        else:
            return


class OldPipe:
    def __init__(self, spec: str):
        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_old_pipe_child, args=(child, spec), daemon=True)
        self.proc.start()
        child.close()
        self.conn.recv()

    def reset(self, obs: dict[str, Any], info: dict[str, Any], seed: int, space: Any = None) -> None:
        self.conn.send(("reset", obs, {**info, "seed": seed}))
        self.conn.recv()

    def act(self, obs: dict[str, Any], space: Any = None) -> int:
        self.conn.send(("act", obs))
        return self.conn.recv()[1]

    def close(self) -> None:
        self.conn.send(("close",))
        self.proc.join()


# --------------------------------------------------------------------------- the runtime limits off
class _NoWatch:
    """Stands in for the memory watcher (``without_runtime_limits``)."""

    peak, exceeded = 0, None

    def __init__(self, *args: Any, **kw: Any):
        pass

    def close(self) -> None:
        pass


@contextlib.contextmanager
def without_runtime_limits() -> Iterator[None]:
    """The sandbox without the Landlock boot and the memory watcher (the costs the runtime limits
    add; the uid and bwrap's status descriptor cost nothing measurable and stay)."""
    saved = isolation.confined, isolation._MemoryWatch
    isolation.confined = lambda argv: argv  # type: ignore[assignment]
    isolation._MemoryWatch = _NoWatch  # type: ignore[assignment, misc]
    try:
        yield
    finally:
        isolation.confined, isolation._MemoryWatch = saved  # type: ignore[misc]


def _setting(limits: bool) -> contextlib.AbstractContextManager[None]:
    return contextlib.nullcontext() if limits else without_runtime_limits()


LIMIT_SETTINGS = {"limits on": True, "limits off": False}


# --------------------------------------------------------------------------- measurements
def limits_startup(n: int) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {k: [] for k in LIMIT_SETTINGS}
    for _ in range(n):
        for label, on in LIMIT_SETTINGS.items():
            with _setting(on):
                t0 = time.perf_counter()
                proc = AgentProcess(TRIVIAL, sandbox=SandboxConfig(mode="bwrap"))
                proc.start()
                proc.close()
                out[label].append(time.perf_counter() - t0)
    return out


def time_acts(agents: dict, obs: dict, blocks: int, steps: int) -> dict[str, list[float]]:
    """Seconds per ``act`` of each started agent, in ``blocks`` alternating blocks of ``steps`` calls
    (so that a machine's drift falls on every agent alike); closes the agents."""
    per_step: dict[str, list[float]] = {k: [] for k in agents}
    try:
        for _ in range(blocks):
            for label, agent in agents.items():
                t0 = time.perf_counter()
                for _ in range(steps):
                    agent.act(obs)
                per_step[label].append((time.perf_counter() - t0) / steps)
    finally:
        for agent in agents.values():
            agent.close()
    return per_step


def limits_round_trips(blocks: int, steps: int) -> dict[str, list[float]]:
    obs = cpu_observation(np.random.default_rng(0))
    agents = {}
    for label, on in LIMIT_SETTINGS.items():
        with _setting(on):
            agent = AgentProcess(TRIVIAL, sandbox=SandboxConfig(mode="bwrap"))
            agent.start()
        agent.reset(obs, {}, seed=0)
        agents[label] = agent
    return time_acts(agents, obs, blocks, steps)


def limits_episode() -> dict[str, dict[str, float]]:
    from evl_bench.runner.records import iter_records
    from evl_bench.runner.run import RunConfig, run

    out = {}
    for label, on in LIMIT_SETTINGS.items():
        with tempfile.TemporaryDirectory(prefix="evlbench") as tmp, _setting(on):
            config = RunConfig(agent="random", task_id="evl/FixedSteps-v0", split="val", episodes="0",
                               results_dir=tmp, progress=False)  # fmt: skip
            summary = run(config)
            (d,) = iter_records(summary.path)
            out[label] = {"episode_s": d["wall_time_s"], "agent_s": d["timing"]["agent_s"],
                          "start_s": d["timing"]["agent_start_s"], "miou": d["metrics"]["miou"],
                          "steps": d["n_steps"]}  # fmt: skip
    return out


def _mem_available() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return int(line.split()[1]) * 1024
    return 0


def memory_bound(grow_mib: int) -> dict[str, Any]:
    """Run the MemoryGrower (all three kinds) against the default budget; what it reached."""
    import fake_env

    os.environ.update(EVL_TEST_TARGET="tmpfs,children,anon", EVL_TEST_TOKEN=str(grow_mib))
    os.environ.pop("EVL_TEST_FAIL_SEEDS", None)  # it grows in every episode
    env = fake_env.make("fake/Tiny-v0")
    spec = str(REPO / "tests" / "plugins" / "limit_agents.py") + ":MemoryGrower"
    config = SandboxConfig(mode="bwrap", env_pass=("EVL_TEST_TARGET", "EVL_TEST_TOKEN"))
    proc = AgentProcess(spec, sandbox=config, step_timeout=120)
    proc.start()
    obs, info = env.reset(options={"split": "val", "episode": 0})
    proc.reset(obs, info, seed=0)
    proc.act(obs)
    base, low, done = _mem_available(), [_mem_available()], threading.Event()

    def sample() -> None:
        while not done.wait(0.01):
            low[0] = min(low[0], _mem_available())

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t0 = time.perf_counter()
    try:
        proc.act(obs)  # the step it grows in
        ended = "it answered (not stopped)"
    except (AgentError, AgentTimeout) as e:
        ended = f"{type(e).__name__}: {e}"
    took = time.perf_counter() - t0
    done.set()
    sampler.join()
    proc.close()
    return {"budget": config.limits.memory_budget_bytes, "peak": proc.memory_peak, "drop": base - low[0],
            "ended": ended, "seconds": took}  # fmt: skip


def startup(n: int) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {m: [] for m in MODES}
    for _ in range(n):
        for mode in MODES:
            t0 = time.perf_counter()
            proc = AgentProcess(TRIVIAL, sandbox=SandboxConfig(mode=mode))
            proc.start()
            proc.close()
            out[mode].append(time.perf_counter() - t0)
    return out


def round_trips(blocks: int, steps: int) -> dict[str, list[float]]:
    rng = np.random.default_rng(0)
    obs = cpu_observation(rng)
    makers = {
        "new, bwrap": lambda: AgentProcess(TRIVIAL, sandbox=SandboxConfig(mode="bwrap")),
        "new, process": lambda: AgentProcess(TRIVIAL, sandbox=SandboxConfig(mode="process")),
        "old pickle pipe": lambda: OldPipe(TRIVIAL),
    }
    agents = {}
    for label, make in makers.items():
        agent = make()
        if isinstance(agent, AgentProcess):
            agent.start()
        agent.reset(obs, {}, seed=0)
        agents[label] = agent
    return time_acts(agents, obs, blocks, steps)


def real_episode() -> dict[str, dict[str, float]]:
    from evl_bench.runner.records import iter_records
    from evl_bench.runner.run import RunConfig, run

    out = {}
    for mode in MODES:
        with tempfile.TemporaryDirectory(prefix="evlbench") as tmp:
            config = RunConfig(agent="random", task_id="evl/FixedSteps-v0", split="val", episodes="0",
                               results_dir=tmp, progress=False, sandbox=mode == "bwrap")  # fmt: skip
            t0 = time.perf_counter()
            summary = run(config)
            total = time.perf_counter() - t0
            (d,) = iter_records(summary.path)
            out[mode] = {"run_s": total, "episode_s": d["wall_time_s"], "agent_s": d["timing"]["agent_s"],
                         "start_s": d["timing"]["agent_start_s"], "miou": d["metrics"]["miou"],
                         "steps": d["n_steps"]}  # fmt: skip
    return out


def agent_time(steps: int) -> dict[str, float]:
    """Agent seconds per step of the RL agent and the frontier baseline on a real episode."""
    import evl_bench.env as evl
    from evl_bench.runner.episode import episode_seed

    out = {}
    task = "evl/FixedBudget-v0"
    for spec in ("rl-agent", "frontier"):
        proc = AgentProcess(spec, sandbox=SandboxConfig(mode="bwrap"))
        info = proc.start()
        env = evl.make(task, privileged=info.privileged)
        try:
            obs, reset_info = env.reset(options={"split": "val", "episode": 0})
            t0 = time.perf_counter()
            proc.reset(obs, reset_info, seed=episode_seed(task, "val", 0), space=env.observation_space)
            agent_s = time.perf_counter() - t0
            for _ in range(steps):
                t0 = time.perf_counter()
                action = proc.act(obs, env.observation_space)
                agent_s += time.perf_counter() - t0
                obs, _, term, trunc, _ = env.step(action)
                if term or trunc:
                    break
            out[spec] = agent_s / steps
        finally:
            proc.close()
            env.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--starts", type=int, default=5, help="start-ups per mode (alternated)")
    p.add_argument("--blocks", type=int, default=5, help="alternating blocks of round trips")
    p.add_argument(
        "--steps", type=int, default=200, help="round trips per block / real steps for --agent-time"
    )
    p.add_argument("--episode", action="store_true", help="also time a real cpu-preset episode both ways")
    p.add_argument(
        "--agent-time", action="store_true", help="also measure the RL agent's and frontier's agent time"
    )
    p.add_argument("--limits", action="store_true", help="also time the runtime limits on against off")
    p.add_argument("--memory", action="store_true", help="also run a growing agent against the memory budget")
    p.add_argument("--grow", type=int, default=6144, help="MiB the --memory agent grows by (default 6144)")
    args = p.parse_args()
    problem = sandbox_problem()
    if problem is not None:
        raise SystemExit(f"error: {problem}")

    s = startup(args.starts)
    med = {m: statistics.median(v) for m, v in s.items()}
    print(f"start-up per episode (median of {args.starts}, alternated):")
    for m in MODES:
        print(f"  {m:10} {med[m] * 1000:8.0f} ms")
    print(
        f"  sandbox / plain process: {med['bwrap'] / med['process']:.2f}x (+{(med['bwrap'] - med['process']) * 1000:.0f} ms)"
    )

    rt = round_trips(args.blocks, args.steps)
    med = {k: statistics.median(v) for k, v in rt.items()}
    print(
        f"\nper-step round trip, act() on a cpu-preset observation (median of {args.blocks} blocks of {args.steps}):"
    )
    for k, v in med.items():
        print(f"  {k:16} {v * 1e6:8.0f} us")
    old = med["old pickle pipe"]
    print(
        f"  new (bwrap) / old pipe: {med['new, bwrap'] / old:.2f}x; new (process) / old pipe: {med['new, process'] / old:.2f}x"
    )

    if args.episode:
        ep = real_episode()
        print("\none real episode each way (random, evl/FixedSteps-v0 val 0, cpu preset):")
        for m in MODES:
            e = ep[m]
            print(f"  {m:10} episode {e['episode_s']:7.1f} s, agent start {e['start_s']:5.2f} s, agent time "
                  f"{e['agent_s']:5.2f} s, {e['steps']} steps, mIoU {e['miou']:.4f}")  # fmt: skip
        b, q = ep["bwrap"], ep["process"]
        d = (b["start_s"] + b["agent_s"]) - (q["start_s"] + q["agent_s"])
        print(
            f"  sandbox overhead per episode (agent start + agent time): {d:+.2f} s, "
            f"{d / q['episode_s'] * 100:+.2f} % of the plain-process episode; same mIoU: {b['miou'] == q['miou']}"
        )
        print(
            "  (the episodes' wall times differ by the environment's own work on a shared machine, not the sandbox)"
        )

    if args.limits:
        ls = {k: statistics.median(v) for k, v in limits_startup(args.starts).items()}
        on, off = ls["limits on"], ls["limits off"]
        print(f"\nsandbox start-up, runtime limits on / off (median of {args.starts}, alternated):")
        print(
            f"  on {on * 1000:.0f} ms, off {off * 1000:.0f} ms: {on / off:.2f}x ({(on - off) * 1000:+.0f} ms)"
        )
        lr = {k: statistics.median(v) for k, v in limits_round_trips(args.blocks, args.steps).items()}
        on, off = lr["limits on"], lr["limits off"]
        print(
            f"per-step round trip, runtime limits on / off (median of {args.blocks} blocks of {args.steps}):"
        )
        print(f"  on {on * 1e6:.0f} us, off {off * 1e6:.0f} us: {on / off:.2f}x ({(on - off) * 1e6:+.0f} us)")
        if args.episode:
            le = limits_episode()
            print("one real episode, runtime limits on / off (random, evl/FixedSteps-v0 val 0, cpu preset):")
            for k, e in le.items():
                print(f"  {k:10} episode {e['episode_s']:7.1f} s, agent start {e['start_s']:5.2f} s, agent time "
                      f"{e['agent_s']:5.2f} s, {e['steps']} steps, mIoU {e['miou']:.4f}")  # fmt: skip
            a, b = le["limits on"], le["limits off"]
            d = (a["start_s"] + a["agent_s"]) - (b["start_s"] + b["agent_s"])
            print(f"  runtime limits' cost per episode (agent start + agent time): {d:+.2f} s, "
                  f"{d / b['episode_s'] * 100:+.2f} % of the episode; same mIoU: {a['miou'] == b['miou']}")  # fmt: skip

    if args.memory:
        m = memory_bound(args.grow)
        gib = 1024**3
        print(f"\na hostile agent growing by {args.grow} MiB (tmpfs files, 4 children, its own memory):")
        mib = 1024**2
        print(f"  budget {m['budget'] / gib:.2f} GiB; the watcher's largest sum {m['peak'] / mib:.0f} MiB "
              f"({(m['peak'] - m['budget']) / mib:+.0f} MiB over the budget); largest MemAvailable drop "
              f"{m['drop'] / mib:.0f} MiB; stopped after {m['seconds']:.1f} s")  # fmt: skip
        print(f"  the step ended: {m['ended']}")

    if args.agent_time:
        at = agent_time(args.steps)
        print(f"\nagent time per step on the first {args.steps} steps of FixedBudget val 0 (sandboxed):")
        for k, v in at.items():
            print(f"  {k:10} {v * 1000:7.1f} ms/step -> {v * 3000:6.1f} s for the 3000-step cap")


if __name__ == "__main__":
    main()
