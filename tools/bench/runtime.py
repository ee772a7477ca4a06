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
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.bench.measures import bytes_received, cpu_seconds, messages_per_s, pss_mib
from swarmpose.tools.launch.processes import ProcessGroup
from swarmpose.tools.launch.spawn import SpawnOptions, spawn
from swarmpose.tools.scenarios import generators
from swarmpose.tools.simulation.consensus import run_sync

# --rate auto: agents × rate ≤ this many updates/s, capped at 100 Hz (what a 2-core host sustains:
# README, "Runtime benchmark").
AUTO_UPDATES_PER_S = 500.0
MAX_AUTO_RATE_HZ = 100.0


def auto_rate(agents: int) -> float:
    """The ``--rate auto`` of a team size: 100 Hz up to 5 agents, then 500/agents Hz."""
    return min(MAX_AUTO_RATE_HZ, AUTO_UPDATES_PER_S / agents)


@dataclass(frozen=True)
class RuntimeBench:
    """``bench runtime``: the team sizes, scenario seed, rate (None: auto), tolerance, budget and lease."""

    agents: str = flag("5,20,50,100", "--agents", "comma-separated team sizes")
    seed: int = flag(1, "--seed", "seed of the random-geometric scenarios")
    rate: str = flag("auto", "--rate", "agent rate in Hz, or auto: min(100, 500/agents) Hz, what a 2-core machine "
                     "sustains", metavar="HZ|auto")
    tol: float = flag(1e-6, "--tol", "converged when the relative distance is below TOL", parse=positive)
    timeout: float = flag(300.0, "--timeout", "time budget per team size", metavar="S", parse=positive)
    lease_ms: int = flag(5000, "--lease-ms", "Zenoh link lease of router, agents and observer; 1000 expires on a "
                         "saturated 2-core host")

    def sizes(self) -> list[int]:
        return parse_sizes(self.agents, "--agents")

    def rate_for(self, agents: int) -> float:
        if self.rate == "auto":
            return auto_rate(agents)
        try:
            value = float(self.rate)
        except ValueError:
            raise SwarmposeError(f"--rate must be 'auto' or a number ≥ 0, got {self.rate!r}") from None
        if not value >= 0:
            raise SwarmposeError(f"--rate must be 'auto' or a number ≥ 0, got {self.rate!r}")
        return value


def parse_sizes(text: str, flag_name: str) -> list[int]:
    """Comma-separated positive integers (team sizes, splits)."""
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SwarmposeError(f"{flag_name} {text!r}: expected comma-separated integers") from None
    if not sizes or min(sizes) < 1:
        raise SwarmposeError(f"{flag_name} {text!r}: expected comma-separated integers ≥ 1")
    return sizes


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
        "lease_ms": lease_ms,
        "leave_events": sum(1 for e in report["events"] if e["event"] == "leave"),
    }


def bench_runtime(options: RuntimeBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every team size of ``options`` in turn; ``progress(row)`` after each."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-") as tmp:
        for n in options.sizes():
            row = bench_size(n, options.seed, options.rate_for(n), options.tol, options.timeout, options.lease_ms,
                             Path(tmp))
            rows.append(row)
            if progress is not None:
                progress(row)
    rate: str | float = "auto" if options.rate == "auto" else options.rate_for(0)
    return {"benchmark": "runtime", "tol": options.tol, "rate_hz": rate, "lease_ms": options.lease_ms,
            "results": rows}
