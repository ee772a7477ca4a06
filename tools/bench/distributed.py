"""``swarmpose bench distributed``: the gauss-newton estimator as agent processes on benchmark graphs.

Part 1: garage, sphere2500 and torus3D split into 4, 8 and 16 robot-trajectory agents
(``scenario from-g2o --agents K``), real processes over Zenoh: whether the relative cost gap
to the centralized RS+PS optimum reaches the tolerance within the time budget, the gap over
time, communication rounds (median agent iterations), bytes received per agent, wall time.
Part 2: the paper ring and a random-geometric team (one pose per agent), both estimators
side by side, with the error to ground truth.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios import generators
from swarmpose.runtime.main import DEFAULT_RATE_HZ
from swarmpose.runtime.families import GN_METHODS
from swarmpose.tools.bench.measures import bytes_received
from swarmpose.tools.commands.spawn import spawn, spawn_options

DATASETS = ("parking-garage.g2o", "sphere2500.g2o", "torus3D.g2o")
DEFAULT_DATASETS_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "datasets"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("distributed", help="gauss-newton agent processes on benchmark graphs and small teams")
    p.add_argument("--datasets", default=str(DEFAULT_DATASETS_DIR), metavar="DIR")
    p.add_argument("--graphs", default=",".join(DATASETS), help="comma-separated g2o files in DIR")
    p.add_argument("--agents", default="4,8,16", help="comma-separated splits")
    p.add_argument("--tol", type=float, default=1e-6)
    p.add_argument("--timeout", type=float, default=600.0, metavar="S", help="time budget per run")
    p.add_argument("--gn-method", choices=GN_METHODS, default="two-level",
                   help="the gauss-newton method of the dataset runs and teams (block: barrier-free updates)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="agent update rate (default: 100 for block, 0 = as fast as messages come for two-level)")
    p.add_argument("--skip-datasets", action="store_true", help="only the small teams")
    p.add_argument("--skip-teams", action="store_true", help="only the dataset splits")
    p.add_argument("--json", default=None, metavar="PATH")
    p.set_defaults(func=run)


def _run(path: Path, workdir: Path, estimator: str, args: argparse.Namespace) -> dict:
    ns = f"bd{len(list(workdir.glob('logs-*')))}"
    method = args.gn_method if estimator == "gauss-newton" else "block"
    rate = args.rate if args.rate is not None else (0.0 if method == "two-level" else DEFAULT_RATE_HZ)
    spawn_args = spawn_options(namespace=ns, logs=str(workdir / f"logs-{ns}"), estimator=estimator, rate=rate,
                               gn_method=method, tol=args.tol, timeout=args.timeout)
    try:
        code, report = spawn(str(path), spawn_args, dashboard=False, json_path=None)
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


def run(args: argparse.Namespace) -> int:
    results: dict[str, list] = {"datasets": [], "teams": []}
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-distributed-") as tmp:
        workdir = Path(tmp)
        if not args.skip_datasets:
            for name in (g.strip() for g in args.graphs.split(",") if g.strip()):
                source = Path(args.datasets) / name
                for k in (int(a) for a in args.agents.split(",")):
                    path = workdir / f"{source.stem}-{k}.json"
                    save_scenario(generators.from_g2o(source, agents=k), path)
                    row = {"dataset": name, **_run(path, workdir, "gauss-newton", args)}
                    results["datasets"].append(row)
                    print(json.dumps(row)[:400], file=sys.stderr, flush=True)
        teams = () if args.skip_teams else (
            ("paper-ring-5", generators.paper_ring(5, seed=1)),
            ("random-geometric-12", generators.random_geometric(12, seed=4, noise_t=0.05, noise_r_deg=2.0)))
        for label, scenario in teams:
            path = workdir / f"{label}.json"
            save_scenario(scenario, path)
            for estimator in ("consensus", "gauss-newton"):
                row = {"team": label, **_run(path, workdir, estimator, args)}
                results["teams"].append(row)
                print(json.dumps(row)[:600], file=sys.stderr, flush=True)
    text = json.dumps({"benchmark": "distributed", "tol": args.tol, "timeout_s": args.timeout, **results}, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        print(text)
    return 0
