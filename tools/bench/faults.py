"""``swarmpose bench faults``: time to converge under faults, against the fault-free run.

One 20-agent random-geometric scenario, real processes: fault-free, 30 % and 60 % message
loss, 100 ms delay, two agents killed and restarted, and a router kill + restart.  Time to
converge is counted from the moment the whole team is first alive to the verdict (a fault
schedule holds the verdict back until it has run), and each case is reported as a ratio
to the fault-free run of the same scenario in the same invocation.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmpose.problem.scenario import save_scenario
from swarmpose.runtime.arguments import non_negative, positive, positive_int
from swarmpose.runtime.flags import flag
from swarmpose.runtime.settings import AgentSettings, FaultSettings
from swarmpose.tools.launch.spawn import SpawnOptions, spawn
from swarmpose.tools.scenarios import generators

KILL_RESTART: list[dict[str, Any]] = [
    {"at": 1.0, "action": "kill", "agent": 3}, {"at": 1.0, "action": "kill", "agent": 11},
    {"at": 3.0, "action": "restart", "agent": 3}, {"at": 3.0, "action": "restart", "agent": 11},
]
ROUTER_RESTART: list[dict[str, Any]] = [{"at": 1.0, "action": "kill-router"}, {"at": 2.0, "action": "restart-router"}]
# (name, AgentSettings fault fields, fault schedule)
CASES: tuple[tuple[str, dict[str, Any], list[dict[str, Any]] | None], ...] = (
    ("fault-free", {}, None),
    ("loss 30%", {"loss": 0.3}, None),
    ("loss 60%", {"loss": 0.6}, None),
    ("delay 100 ms", {"delay": "100"}, None),
    ("2 agents killed + restarted", {}, KILL_RESTART),
    ("router restart", {}, ROUTER_RESTART),
)


@dataclass(frozen=True)
class FaultsBench:
    """``bench faults``: the team size, scenario seed, agent rate, tolerance and budget per case."""

    agents: int = flag(20, "--agents", "team size (random-geometric)", parse=positive_int)
    seed: int = flag(3, "--seed", "seed of the scenario and of the injected faults")
    rate: float = flag(50.0, "--rate", "agent rate", metavar="HZ", parse=non_negative)
    tol: float = flag(1e-6, "--tol", "converged when the relative distance is below TOL", parse=positive)
    timeout: float = flag(240.0, "--timeout", "time budget per case", metavar="S", parse=positive)


def _case(path: Path, workdir: Path, name: str, faults_set: dict[str, Any], schedule: list[dict[str, Any]] | None,
          options: FaultsBench) -> dict[str, Any]:
    faults = None
    if schedule is not None:
        faults = workdir / f"faults-{len(list(workdir.iterdir()))}.json"
        faults.write_text(json.dumps(schedule))
    ns = "bf" + "".join(c for c in name if c.isalnum())
    agent = AgentSettings(rate=options.rate, faults=dataclasses.replace(FaultSettings(), **faults_set))
    result = spawn(str(path), SpawnOptions(namespace=ns, logs=str(workdir / f"logs-{ns}"), tol=options.tol,
                                           timeout_s=options.timeout, faults=str(faults) if faults else None,
                                           seed=options.seed, agent=agent))
    code, report = result.exit_code, result.report
    begin = report["first_all_alive_s"]
    seconds = report["verdict_s"] - begin if report["converged"] and begin is not None else None
    return {"case": name, "converged": report["converged"], "exit_code": code, "seconds_to_converge": seconds,
            "iterations_median": report["iterations"]["median"], "distance": report["distance_to_equilibrium"],
            "messages": report["messages"], "faults_applied": report.get("faults_applied", [])}


def bench_faults(options: FaultsBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every case of :data:`CASES` on one scenario; ``progress(row)`` after each."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-faults-") as tmp:
        workdir = Path(tmp)
        path = workdir / "scenario.json"
        save_scenario(generators.random_geometric(options.agents, seed=options.seed), path)
        for name, faults_set, schedule in CASES:
            row = _case(path, workdir, name, faults_set, schedule, options)
            rows.append(row)
            if progress is not None:
                progress({k: row[k] for k in ("case", "converged", "seconds_to_converge", "iterations_median")})
    base = rows[0]["seconds_to_converge"]
    for row in rows:
        s = row["seconds_to_converge"]
        row["ratio_to_fault_free"] = s / base if s is not None and base else None
    return {"benchmark": "faults", "agents": options.agents, "rate_hz": options.rate, "tol": options.tol,
            "results": rows}
