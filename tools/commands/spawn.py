"""``swarmpose spawn`` and ``swarmpose demo``: a whole team as local processes.

``spawn`` starts a router on a free loopback port (unless ``--connect`` names one), one
agent process per agent of the scenario, and the observer in-process; it returns the
observer's exit code.  Whatever happens — convergence, Ctrl-C, SIGTERM, a crashed child,
an exception — every child it started is stopped before it returns.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Callable
from pathlib import Path

from swarmpose.runtime.main import add_estimator_options, add_fault_options, fault_arguments, update_rate
from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import load_scenario, save_scenario
from swarmpose.tools.scenarios import generators
from swarmpose.tools.commands.observe import add_observe_options, observe, summary_line
from swarmpose.tools.launch.fault_schedule import AGENT_ACTIONS, FaultEvent, load_schedule
from swarmpose.tools.observe.observer import ObserveOptions, Observer
from swarmpose.tools.launch.processes import ProcessGroup, free_port

ROUTER_START_TIMEOUT_S = 15.0
EXIT_CHILD_CRASHED = 4


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("spawn", help="run a scenario as local processes: router, agents, observer")
    p.add_argument("scenario")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--router", choices=["embedded"], default="embedded",
                       help="start a router on a free loopback port (default)")
    where.add_argument("--connect", default=None, metavar="ENDPOINT", help="use this router instead")
    p.add_argument("--namespace", default="default")
    p.add_argument("--logs", default=None, metavar="DIR", help="directory for the children's logs")
    p.add_argument("--faults", default=None, metavar="FILE.json",
                   help="fault schedule: kill/restart/stop/cont agents, kill/restart the router (see README)")
    p.add_argument("--seed", type=int, default=None, help="seed of the injected faults (agent i gets SEED·1000+i)")
    add_estimator_options(p)
    add_fault_options(p)
    add_observe_options(p)
    p.set_defaults(func=run_spawn)

    d = sub.add_parser("demo", help="the paper's 5-agent ring, full pose, with the live dashboard")
    d.add_argument("--agents", type=int, default=5)
    d.add_argument("--seed", type=int, default=1)
    d.add_argument("--no-dashboard", action="store_true")
    d.add_argument("--json", default=None, metavar="PATH")
    d.add_argument("--timeout", type=float, default=60.0, metavar="S")
    d.set_defaults(func=run_demo)


def spawn_options(**overrides) -> argparse.Namespace:
    """``spawn``'s options with their command-line defaults, some overridden (for ``demo`` and benchmarks)."""
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["spawn", "-"])
    for name, value in overrides.items():
        if not hasattr(args, name):
            raise TypeError(f"spawn has no option {name!r}")
        setattr(args, name, value)
    return args


class FaultRunner:
    """Applies a fault schedule to the children, timed from the team's first all-alive moment."""

    def __init__(self, group: ProcessGroup, events: list[FaultEvent]) -> None:
        self.group = group
        self.pending = list(events)
        self.applied: list[dict] = []

    def tick(self, observer: Observer) -> None:
        start = observer.first_all_alive_s
        if start is None:
            return
        now = observer.elapsed()
        while self.pending and now - start >= self.pending[0].at:
            event = self.pending.pop(0)
            if event.action in AGENT_ACTIONS:
                self.group.signal(event.target, AGENT_ACTIONS[event.action],
                                  expected_exit=event.action in ("kill", "term"))
            elif event.action == "kill-router":
                self.group.signal("router", AGENT_ACTIONS["kill"])
            else:
                self.group.restart(event.target)
            self.applied.append({"at": event.at, "t": now, "action": event.action, "agent": event.agent})

    def running(self) -> bool:
        return bool(self.pending)


def spawn(scenario_path: str, args: argparse.Namespace, dashboard: bool, json_path: str | None,
          before_stop: Callable[[ProcessGroup, dict], None] | None = None) -> tuple[int, dict]:
    """Start the team, observe it, stop it; returns (exit code, observer report).

    ``before_stop(group, report)`` runs after the verdict while every child still runs
    (benchmarks sample the children's CPU time and memory there).
    """
    scenario = load_scenario(scenario_path)
    agents = scenario.agents()
    schedule = load_schedule(args.faults, agents) if args.faults else []
    if any(e.action.endswith("router") for e in schedule) and args.connect:
        raise SwarmposeError("a fault schedule that kills the router needs spawn's own router (no --connect)")
    with ProcessGroup(args.logs) as group:
        if args.connect:
            endpoint = args.connect
        else:
            endpoint = f"tcp/127.0.0.1:{free_port()}"
            router = group.start("router", ["router", "--listen", endpoint, "--lease-ms", str(args.lease_ms)])
            group.wait_for_line(router, "listening on", ROUTER_START_TIMEOUT_S)
        common = ["--scenario", str(scenario_path), "--connect", endpoint, "--namespace", args.namespace,
                  "--estimator", args.estimator, "--gn-init", args.gn_init, "--gn-method", args.gn_method,
                  "--mode", args.mode, "--translation-law", args.translation_law,
                  "--consistency", args.consistency, "--rate", str(update_rate(args)), "--lease-ms", str(args.lease_ms)]
        if args.step_size is not None:
            common += ["--step-size", str(args.step_size)]
        common += fault_arguments(args)
        for a in agents:
            seed = ["--seed", str(args.seed * 1000 + a)] if args.seed is not None else []
            group.start(f"agent-{a}", ["agent", "--id", str(a), *common, *seed])
        faults = FaultRunner(group, schedule)

        def abort() -> str | None:
            crashed = group.crashed()
            if crashed:
                c = crashed[0]
                return f"{c.name} exited with code {c.popen.returncode}: {c.tail(3)}"
            return None

        options = ObserveOptions(namespace=args.namespace, tol=args.tol, timeout_s=args.timeout,
                                 expected_agents=len(agents))
        code, report = observe([endpoint], args.namespace, options, scenario_path=str(scenario_path),
                               dashboard=dashboard, json_path=None, abort=abort, on_tick=faults.tick,
                               hold=faults.running, lease_ms=args.lease_ms)
        report["logs"] = str(group.log_dir)
        report["faults_applied"] = faults.applied
        if before_stop is not None:
            before_stop(group, report)
    if json_path:
        Path(json_path).write_text(json.dumps(report, indent=2) + "\n")
    if report.get("aborted"):
        raise SwarmposeError(f"spawn stopped every process: {report['aborted']}")
    return code, report


def run_spawn(args: argparse.Namespace) -> int:
    code, report = spawn(args.scenario, args, args.dashboard, args.json)
    if not args.dashboard:
        print(summary_line(report))
    return code


def run_demo(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="swarmpose-demo-") as tmp:
        path = Path(tmp) / "paper-ring.json"
        save_scenario(generators.paper_ring(args.agents, seed=args.seed), path)
        spawn_args = spawn_options(namespace="demo", logs=str(Path(tmp) / "logs"), timeout=args.timeout)
        code, report = spawn(str(path), spawn_args, dashboard=not args.no_dashboard, json_path=args.json)
    print(summary_line(report))
    err = report.get("error_to_truth")
    if err:
        print(f"error to truth (RMS, frame-free): rotation {err['rotation_deg']['rms']:.1f}°, "
              f"translation {err['translation_m']['rms']:.2f} m, edge-wise relative rotation "
              f"{err['relative_rotation_deg']['rms']:.1f}° (measurement noise "
              f"{err['measurement_relative_rotation_deg']['rms']:.1f}°: the axis-angle consensus bias, see README)")
    return code
