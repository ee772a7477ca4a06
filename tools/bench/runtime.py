"""``swarmpose bench runtime``: real agent processes on random-geometric teams of several sizes.

For each size, in one run: seconds from launch to converged and from all-alive to
converged; per-agent iterations to converge against the synchronous simulator's
iterations for the same tolerance (ratio); delivered state messages per second; bytes per
state message; CPU seconds and PSS per agent (read from /proc just before the team is
stopped).  Each size runs at ``--rate auto`` unless a rate is given: 2 cores carry about
500 agent updates/s with their deliveries and room to spare, and a team asked for more
converges more slowly, not faster: rates spread out by degree and messages to starved
agents are dropped (README, "Runtime benchmark").
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios import generators
from swarmpose.tools.bench.measures import bytes_received, cpu_seconds, messages_per_s, pss_mib
from swarmpose.tools.commands.spawn import spawn, spawn_options
from swarmpose.tools.launch.processes import ProcessGroup
from swarmpose.tools.simulation.consensus import build_problem, run_sync

# --rate auto: agents × rate ≤ this many updates/s, capped at 100 Hz.  100 agents on 2 cores:
# 5 Hz converged 102 s after all alive (ratio 0.57), 10 Hz 262 s (ratio 2.9, the box saturated),
# 20 Hz crawled (rates 0.8–12 Hz by degree).
AUTO_UPDATES_PER_S = 500.0
MAX_AUTO_RATE_HZ = 100.0


def auto_rate(agents: int) -> float:
    """The ``--rate auto`` of a team size: 100 Hz up to 5 agents, then 500/agents Hz."""
    return min(MAX_AUTO_RATE_HZ, AUTO_UPDATES_PER_S / agents)


def _rate(text: str) -> float | None:
    if text == "auto":
        return None
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"--rate must be 'auto' or ≥ 0, got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("runtime", help="agent processes over Zenoh: time to converge, messages, CPU, memory")
    p.add_argument("--agents", default="5,20,50,100", help="comma-separated team sizes")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--rate", type=_rate, default=None, metavar="HZ|auto",
                   help="agent rate; auto (default): min(100, 500/agents) Hz, what this 2-core machine sustains")
    p.add_argument("--tol", type=float, default=1e-6)
    p.add_argument("--timeout", type=float, default=300.0, metavar="S", help="per team size")
    p.add_argument("--lease-ms", type=int, default=5000,
                   help="Zenoh link lease of router, agents and observer; 1000 expires on a saturated 2-core host")
    p.add_argument("--json", default=None, metavar="PATH")
    p.set_defaults(func=run)


def bench_size(agents: int, seed: int, rate: float, tol: float, timeout: float, lease_ms: int,
               workdir: Path) -> dict:
    """One team size: spawn it, observe it to ``tol``, sample its processes."""
    scenario = generators.random_geometric(agents, seed=seed)
    path = workdir / f"rg{agents}.json"
    save_scenario(scenario, path)
    problem = build_problem(scenario)
    sim = run_sync(problem, steps=100000, tol=tol)
    samples: dict[str, list[float]] = {"cpu": [], "pss": []}

    def sample(group: ProcessGroup, report: dict) -> None:
        for name, child in group.children.items():
            if name.startswith("agent-") and child.popen.poll() is None:
                samples["cpu"].append(cpu_seconds(child.popen.pid))
                samples["pss"].append(pss_mib(child.popen.pid))

    args = spawn_options(namespace=f"bench{agents}", logs=str(workdir / f"logs{agents}"), rate=rate, tol=tol,
                         timeout=timeout, lease_ms=lease_ms)
    launched = time.monotonic()
    code, report = spawn(str(path), args, dashboard=False, json_path=None, before_stop=sample)
    wall = time.monotonic() - launched
    msgs = report["messages"]
    median_iter = report["iterations"]["median"]
    return {
        "agents": agents,
        "edges": int(len(scenario.edges)),
        "converged": bool(report["converged"]),
        "exit_code": code,
        "distance": report["distance_to_equilibrium"],
        "launch_to_converged_s": report["verdict_s"] if report["converged"] else None,
        "all_alive_to_converged_s": report["converged_after_all_alive_s"],
        "iterations_median": median_iter,
        "sim_sync_iterations": int(sim.iterations),
        "iteration_ratio": (median_iter / sim.iterations) if median_iter and sim.converged else None,
        "messages_per_s": messages_per_s(report),
        "bytes_per_state_message": bytes_received(report) / max(msgs["received"], 1),
        "dropped": msgs["dropped"],
        "cpu_s_per_agent": float(np.mean(samples["cpu"])) if samples["cpu"] else None,
        "pss_mib_per_agent": float(np.mean(samples["pss"])) if samples["pss"] else None,
        "wall_s": wall,
        "rate_hz": rate,
        "lease_ms": lease_ms,
        "leave_events": sum(1 for e in report["events"] if e["event"] == "leave"),
    }


def run(args: argparse.Namespace) -> int:
    sizes = [int(s) for s in args.agents.split(",") if s.strip()]
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-") as tmp:
        for n in sizes:
            rate = auto_rate(n) if args.rate is None else args.rate
            row = bench_size(n, args.seed, rate, args.tol, args.timeout, args.lease_ms, Path(tmp))
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    out = {"benchmark": "runtime", "tol": args.tol, "rate_hz": "auto" if args.rate is None else args.rate, "lease_ms": args.lease_ms, "results": rows}
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        print(text)
    return 0 if all(r["converged"] for r in rows) else 1
