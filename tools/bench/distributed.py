"""``swarmpose bench distributed``: the gauss-newton estimator as agent processes on benchmark graphs.

Part 1: garage, sphere2500 and torus3D split into 4, 8 and 16 robot-trajectory agents
(``scenario from-g2o --agents K``), real processes over Zenoh: whether the relative cost gap
to the centralized RS+PS optimum reaches the tolerance within the time budget, the gap over
time, communication rounds (median agent iterations), bytes received per agent, wall time.
Part 2: the paper ring and a random-geometric team (one pose per agent), both estimators
side by side, with the error to ground truth.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.options import METHODS, GaussNewtonOptions
from swarmpose.problem.scenario import save_scenario
from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.bench.measures import DEFAULT_DATASETS_DIR, bytes_received
from swarmpose.tools.bench.runtime import parse_sizes
from swarmpose.tools.launch.spawn import SpawnOptions, spawn
from swarmpose.tools.scenarios import generators

DATASETS = ("parking-garage.g2o", "sphere2500.g2o", "torus3D.g2o")


@dataclass(frozen=True)
class DistributedBench:
    """``bench distributed``: which graphs and splits, the method, rate, tolerance and budget."""

    datasets: str = flag(str(DEFAULT_DATASETS_DIR), "--datasets", "folder of the g2o files", metavar="DIR")
    graphs: str = flag(",".join(DATASETS), "--graphs", "comma-separated g2o files in DIR")
    agents: str = flag("4,8,16", "--agents", "comma-separated splits")
    tol: float = flag(1e-6, "--tol", "converged when the relative cost gap is below TOL", parse=positive)
    timeout: float = flag(600.0, "--timeout", "time budget per run", metavar="S", parse=positive)
    gn_method: str = flag("two-level", "--gn-method", "the gauss-newton method of the dataset runs and teams "
                          "(block: barrier-free updates)", choices=METHODS)
    rate: float | None = flag(None, "--rate", "agent update rate (default: 100 for block, 0 = as fast as "
                              "messages come for two-level)", metavar="HZ")
    skip_datasets: bool = flag(False, "--skip-datasets", "only the small teams", switch=True)
    skip_teams: bool = flag(False, "--skip-teams", "only the dataset splits", switch=True)


def _run(path: Path, workdir: Path, estimator: str, options: DistributedBench) -> dict[str, Any]:
    ns = f"bd{len(list(workdir.glob('logs-*')))}"
    method = options.gn_method if estimator == "gauss-newton" else "block"
    family_options = GaussNewtonOptions(gn_method=method) if estimator == "gauss-newton" else None
    agent = AgentSettings(estimator=estimator, family_options=family_options, rate=options.rate)
    rate = agent.rate_hz()
    try:
        result = spawn(str(path), SpawnOptions(namespace=ns, logs=str(workdir / f"logs-{ns}"), tol=options.tol,
                                               timeout_s=options.timeout, agent=agent))
        code, report = result.exit_code, result.report
    except SwarmposeError as exc:  # an agent failed: record it, go on with the other cases
        return {"estimator": estimator, "converged": False, "error": str(exc)}
    start = report.get("first_all_alive_s") or 0.0
    return {
        "estimator": estimator, "gn_method": method if estimator == "gauss-newton" else None, "rate_hz": rate,
        "agents": report["agents"], "converged": report["converged"], "exit_code": code,
        "relative_gap": report.get("relative_gap"), "distance": report["distance_to_equilibrium"],
        "cost": report.get("cost"), "cost_centralized": report.get("cost_centralized"),
        "seconds_after_all_alive": (report["verdict_s"] - start) if report.get("verdict_s") else None,
        "rounds_median": report["iterations"]["median"],
        "bytes_received_per_agent": bytes_received(report) / max(len(report["faults"]), 1),
        "gap_over_time": [(round(h["t"] - start, 2), h["log10_distance"]) for h in report["history"]][::5],
        "error_to_truth": {k: v for k, v in (report.get("error_to_truth") or {}).items() if k != "alignment"} or None,
    }


def bench_distributed(options: DistributedBench,
                      progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """The dataset splits, then the small one-pose teams with both estimators; ``progress(row)`` after each."""
    results: dict[str, list[dict[str, Any]]] = {"datasets": [], "teams": []}
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-distributed-") as tmp:
        workdir = Path(tmp)
        if not options.skip_datasets:
            for name in (g.strip() for g in options.graphs.split(",") if g.strip()):
                source = Path(options.datasets) / name
                for k in parse_sizes(options.agents, "--agents"):
                    path = workdir / f"{source.stem}-{k}.json"
                    save_scenario(generators.from_g2o(source, agents=k), path)
                    row = {"dataset": name, **_run(path, workdir, "gauss-newton", options)}
                    results["datasets"].append(row)
                    if progress is not None:
                        progress(row)
        teams = () if options.skip_teams else (
            ("paper-ring-5", generators.paper_ring(5, seed=1)),
            ("random-geometric-12", generators.random_geometric(12, seed=4, noise_t=0.05, noise_r_deg=2.0)))
        for label, scenario in teams:
            path = workdir / f"{label}.json"
            save_scenario(scenario, path)
            for estimator in ("consensus", "gauss-newton"):
                row = {"team": label, **_run(path, workdir, estimator, options)}
                results["teams"].append(row)
                if progress is not None:
                    progress(row)
    return {"benchmark": "distributed", "tol": options.tol, "timeout_s": options.timeout, **results}
