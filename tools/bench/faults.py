"""``swarmpose bench faults``: time to converge under faults, against the fault-free run.

One 20-agent random-geometric scenario, real processes: fault-free, 30 % and 60 % message
loss, 100 ms delay, two agents killed and restarted, and a router kill + restart.  Time to
converge is counted from the moment the whole team is first alive to the verdict (a fault
schedule holds the verdict back until it has run), and each case is reported as a ratio
to the fault-free run of the same scenario in the same invocation.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios import generators
from swarmpose.tools.commands.spawn import spawn, spawn_options

KILL_RESTART = [{"at": 1.0, "action": "kill", "agent": 3}, {"at": 1.0, "action": "kill", "agent": 11},
                {"at": 3.0, "action": "restart", "agent": 3}, {"at": 3.0, "action": "restart", "agent": 11}]
ROUTER_RESTART = [{"at": 1.0, "action": "kill-router"}, {"at": 2.0, "action": "restart-router"}]
CASES = (
    ("fault-free", {}, None),
    ("loss 30%", {"loss": 0.3}, None),
    ("loss 60%", {"loss": 0.6}, None),
    ("delay 100 ms", {"delay": "100"}, None),
    ("2 agents killed + restarted", {}, KILL_RESTART),
    ("router restart", {}, ROUTER_RESTART),
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("faults", help="time to converge under loss, delay, crashes and a router restart")
    p.add_argument("--agents", type=int, default=20)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--rate", type=float, default=50.0, metavar="HZ")
    p.add_argument("--tol", type=float, default=1e-6)
    p.add_argument("--timeout", type=float, default=240.0, metavar="S", help="per case")
    p.add_argument("--json", default=None, metavar="PATH")
    p.set_defaults(func=run)


def _case(path: Path, workdir: Path, name: str, flags: dict, schedule: list | None, args: argparse.Namespace) -> dict:
    faults = None
    if schedule is not None:
        faults = workdir / f"faults-{len(list(workdir.iterdir()))}.json"
        faults.write_text(json.dumps(schedule))
    ns = "bf" + "".join(c for c in name if c.isalnum())
    spawn_args = spawn_options(namespace=ns, logs=str(workdir / f"logs-{ns}"), rate=args.rate, tol=args.tol,
                               timeout=args.timeout, faults=str(faults) if faults else None, seed=args.seed, **flags)
    code, report = spawn(str(path), spawn_args, dashboard=False, json_path=None)
    begin = report["first_all_alive_s"]
    seconds = report["verdict_s"] - begin if report["converged"] and begin is not None else None
    return {"case": name, "converged": report["converged"], "exit_code": code, "seconds_to_converge": seconds,
            "iterations_median": report["iterations"]["median"], "distance": report["distance_to_equilibrium"],
            "messages": report["messages"], "faults_applied": report.get("faults_applied", [])}


def run(args: argparse.Namespace) -> int:
    rows = []
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-faults-") as tmp:
        workdir = Path(tmp)
        path = workdir / "scenario.json"
        save_scenario(generators.random_geometric(args.agents, seed=args.seed), path)
        for name, flags, schedule in CASES:
            row = _case(path, workdir, name, flags, schedule, args)
            rows.append(row)
            print(json.dumps({k: row[k] for k in ("case", "converged", "seconds_to_converge", "iterations_median")}),
                  file=sys.stderr, flush=True)
    base = rows[0]["seconds_to_converge"]
    for row in rows:
        s = row["seconds_to_converge"]
        row["ratio_to_fault_free"] = s / base if s is not None and base else None
    out = {"benchmark": "faults", "agents": args.agents, "rate_hz": args.rate, "tol": args.tol, "results": rows}
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        print(text)
    return 0 if all(r["converged"] for r in rows) else 1
