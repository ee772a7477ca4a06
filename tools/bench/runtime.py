"""``swarmpose bench runtime``: real agent processes on random-geometric teams of several sizes.

For each size, in one run: seconds from launch to converged and from all-alive to
converged; per-agent iterations to converge against the synchronous simulator's
iterations for the same tolerance (ratio); delivered state messages per second; bytes per
state message; CPU seconds and PSS per agent (read from /proc just before the team is
stopped), and the count of leave events (an agent's lease that expired in a team where nobody
left).  Each size runs at ``--rate auto`` unless a rate is given: every agent slows down while the
states it receives queue up (:mod:`swarmpose.runtime.pacing`), so one rule serves every team size — a team
asked for more updates than the machine delivers converges more slowly, not faster (README, "Runtime
benchmark").
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.consensus.problem import build_problem
from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import save_scenario
from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag
from swarmpose.runtime.lease import AUTO as AUTO_LEASE
from swarmpose.runtime.lease import lease_flag
from swarmpose.runtime.pacing import AUTO, rate_flag
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.bench.measures import bytes_received, cpu_seconds, messages_per_s, pss_mib
from swarmpose.tools.launch.processes import ProcessGroup
from swarmpose.tools.launch.spawn import SpawnOptions, spawn
from swarmpose.tools.scenarios import generators
from swarmpose.tools.simulation.consensus import run_sync


@dataclass(frozen=True)
class RuntimeBench:
    """``bench runtime``: the team sizes, scenario seed, rate (auto or Hz), tolerance, budget and lease."""

    agents: str = flag("5,20,50,100", "--agents", "comma-separated team sizes")
    seed: int = flag(1, "--seed", "seed of the random-geometric scenarios")
    rate: float | str = flag(AUTO, "--rate", "agent rate in Hz, or auto: each agent up to 100 Hz, slower while "
                             "the states it receives queue", metavar="HZ|auto", parse=rate_flag)
    tol: float = flag(1e-6, "--tol", "converged when the relative distance is below TOL", parse=positive)
    timeout: float = flag(300.0, "--timeout", "time budget per team size", metavar="S", parse=positive)
    lease_ms: int | str = flag(AUTO_LEASE, "--lease-ms", "Zenoh link lease of router, agents and observer, in ms; "
                               "auto = spawn's, fitted to the team and the host's cores and load",
                               metavar="MS|auto", parse=lease_flag)

    def sizes(self) -> list[int]:
        return parse_sizes(self.agents, "--agents")


def parse_sizes(text: str, flag_name: str) -> list[int]:
    """Comma-separated positive integers (team sizes, splits)."""
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SwarmposeError(f"{flag_name} {text!r}: expected comma-separated integers") from None
    if not sizes or min(sizes) < 1:
        raise SwarmposeError(f"{flag_name} {text!r}: expected comma-separated integers ≥ 1")
    return sizes


def bench_size(agents: int, seed: int, rate: float | str, tol: float, timeout: float, lease_ms: int | str,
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

    options = SpawnOptions(namespace=f"bench{agents}", logs=str(workdir / f"logs{agents}"), tol=tol, timeout_s=timeout,
                           agent=AgentSettings(rate=rate, lease_ms=lease_ms))
    launched = time.monotonic()
    result = spawn(str(path), options, before_stop=sample)
    code, report = result.exit_code, result.report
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
        "launch_to_all_alive_s": report["launch_to_all_alive_s"],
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
        "iterations_per_s": (median_iter / report["converged_after_all_alive_s"]
                             if median_iter and report["converged_after_all_alive_s"] else None),
        "lease_ms": report["lease_ms"],
        "leave_events": sum(1 for e in report["events"] if e["event"] == "leave"),
        # everyone at once is the observer's own session expiring, not the agents'
        "agents_that_left": len({e["agent"] for e in report["events"] if e["event"] == "leave"}),
        "most_leaves_at_once": _most_at_once(report["events"], "leave"),
    }


def _most_at_once(events: list[dict[str, Any]], kind: str, within_s: float = 1.0) -> int:
    """The largest number of ``kind`` events within ``within_s`` of each other (0 if none)."""
    times = sorted(e["t"] for e in events if e["event"] == kind)
    start, most = 0, 0
    for end, t in enumerate(times):
        while t - times[start] > within_s:
            start += 1
        most = max(most, end - start + 1)
    return most


def bench_runtime(options: RuntimeBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every team size of ``options`` in turn; ``progress(row)`` after each."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-") as tmp:
        for n in options.sizes():
            row = bench_size(n, options.seed, options.rate, options.tol, options.timeout, options.lease_ms,
                             Path(tmp))
            rows.append(row)
            if progress is not None:
                progress(row)
    # "lease_ms": as asked (a number, or "auto"); each row says the lease its team used
    return {"benchmark": "runtime", "tol": options.tol, "rate_hz": options.rate, "lease_ms": options.lease_ms,
            "results": rows}
