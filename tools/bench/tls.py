"""``swarmpose bench tls``: what transport security costs a team, as ratios to plain TCP.

The same random-geometric scenario runs as real processes from a one-host ``deploy plan``
on loopback, once per variant: ``plain`` (TCP), ``tls`` (TLS + mutual TLS) and ``secure``
(TLS + mutual TLS + user/password + access control), each ``--repeats`` times in
alternation.  Per variant: median seconds from launch to converged and from all-alive to
converged, and delivered state messages per second (all agents' ``received`` counters over
the time from the first join to the verdict), and the CPU the router and agents use once
converged (they keep exchanging at their rate): CPU seconds per second over a window after
the verdict, i.e. cores busy, which waiting for a loaded machine does not inflate; then
each as a ratio to ``plain``.  With ``--rate 0`` agents update as fast as they can, so
messages/s measures the cost of encryption and access control rather than the agents' rate.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.arguments import non_negative, positive, positive_int
from swarmpose.runtime.flags import flag
from swarmpose.tools.bench.measures import cpu_seconds, messages_per_s
from swarmpose.tools.deployment.inventory import SecuritySpec
from swarmpose.tools.deployment.runner import PlanGroup, observer_command, write_loopback_plan
from swarmpose.tools.scenarios import generators

VARIANTS = {
    "plain": SecuritySpec(),
    "tls": SecuritySpec(tls=True, mtls=True),
    "secure": SecuritySpec(tls=True, mtls=True, auth=True, acl=True),
}
ROUTER_START_TIMEOUT_S = 15.0
OBSERVER_EXIT_GRACE_S = 30.0
CPU_WINDOW_S = 3.0


def _cpu_seconds(pids: list[int]) -> float:
    """CPU seconds used so far by those of ``pids`` still alive."""
    total = 0.0
    for pid in pids:
        try:
            total += cpu_seconds(pid)
        except OSError:
            continue
    return total


@dataclass(frozen=True)
class TlsBench:
    """``bench tls``: team size, scenario seed, agent rate, repeats, tolerance and budget per run."""

    agents: int = flag(20, "--agents", "team size (random-geometric)", parse=positive_int)
    seed: int = flag(3, "--seed", "seed of the scenario")
    rate: float = flag(100.0, "--rate", "agents' rate; 0 = as fast as possible", metavar="HZ", parse=non_negative)
    repeats: int = flag(3, "--repeats", "runs of each variant, in alternation (medians reported)", parse=positive_int)
    tol: float = flag(1e-6, "--tol", "converged when the relative distance is below TOL", parse=positive)
    timeout: float = flag(120.0, "--timeout", "time budget per run", metavar="S", parse=positive)


def run_once(scenario: Scenario, security: SecuritySpec, workdir: Path, rate: float, tol: float,
             timeout: float) -> dict:
    """One team from launch to verdict; the observer's report plus the derived figures."""
    plan_dir = workdir / "plan"
    plan = write_loopback_plan(scenario, plan_dir, security, namespace=f"bench{workdir.name}", rate=rate)
    host = plan["hosts"][0]
    report_path = workdir / "report.json"
    with PlanGroup(str(workdir / "logs")) as group:
        router = group.start_planned("router", host["router"], plan_dir / host["dir"])
        group.wait_for_line(router, "listening on", ROUTER_START_TIMEOUT_S)
        for agent, argv in host["agent_commands"].items():
            group.start_planned(f"agent-{agent}", argv, plan_dir / host["dir"])
        observer = group.start_planned("observer", observer_command(plan, str(report_path), timeout, tol),
                                       plan_dir / "observer")
        try:
            observer.popen.wait(timeout=timeout + OBSERVER_EXIT_GRACE_S)
        except subprocess.TimeoutExpired:
            pass  # the report is written before the session closes; a stuck exit is stopped below
        crashed = [c for c in group.crashed() if c.name != "observer"]
        if crashed:
            raise SwarmposeError(f"bench tls: {crashed[0].name} exited: {crashed[0].tail(3)}")
        team = [c.popen.pid for c in group.children.values() if c.name != "observer"]
        before, started = _cpu_seconds(team), time.monotonic()
        time.sleep(CPU_WINDOW_S)
        cpu_cores = (_cpu_seconds(team) - before) / (time.monotonic() - started)
    if not report_path.exists():
        raise SwarmposeError(f"bench tls: the observer wrote no report: {observer.tail(3)}")
    report = json.loads(report_path.read_text())
    return {
        "converged": bool(report["converged"]),
        "launch_to_converged_s": report["verdict_s"] if report["converged"] else None,
        "all_alive_to_converged_s": report["converged_after_all_alive_s"],
        "messages_per_s": messages_per_s(report),
        "cpu_cores_converged": cpu_cores,
        "dropped": report["messages"]["dropped"],
    }


def _median(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r[key] is not None]
    return statistics.median(values) if values else None


def _ratio(value: float | None, base: float | None) -> float | None:
    return value / base if value is not None and base else None


def bench_tls(options: TlsBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Each variant ``options.repeats`` times, in alternation; medians and ratios to plain TCP."""
    if options.repeats < 1:
        raise SwarmposeError("--repeats must be at least 1")
    scenario = generators.random_geometric(options.agents, seed=options.seed)
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in VARIANTS}
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-tls-") as tmp:
        for k in range(options.repeats):
            for name, security in VARIANTS.items():
                workdir = Path(tmp) / f"{name}{k}"
                workdir.mkdir()
                row = run_once(scenario, security, workdir, options.rate, options.tol, options.timeout)
                runs[name].append(row)
                if progress is not None:
                    progress({"variant": name, "repeat": k, **row})
    keys = ("launch_to_converged_s", "all_alive_to_converged_s", "messages_per_s", "cpu_cores_converged")
    medians = {name: {key: _median(rows, key) for key in keys} for name, rows in runs.items()}
    base = medians["plain"]
    ratios = {name: {key: _ratio(m[key], base[key]) for key in keys} for name, m in medians.items()}
    return {"benchmark": "tls", "agents": options.agents, "seed": options.seed, "rate_hz": options.rate,
            "tol": options.tol, "repeats": options.repeats, "median": medians, "ratio_to_plain": ratios, "runs": runs}
