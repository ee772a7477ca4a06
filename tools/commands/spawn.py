"""``swarmpose spawn`` and ``swarmpose demo``: a whole team as local processes (:mod:`swarmpose.tools.launch`)."""

from __future__ import annotations

import argparse

from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.commands.observe import add_observe_options, write_report
from swarmpose.tools.launch.demo import demo, truth_line
from swarmpose.tools.launch.spawn import SpawnOptions, TeamAborted, spawn
from swarmpose.tools.observe.watch import summary_line


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("spawn", help="run a scenario as local processes: router, agents, observer")
    p.add_argument("scenario", help="scenario .json file (its agents: one process each)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--router", choices=["embedded"], default="embedded",
                       help="start a router on a free loopback port (default)")
    where.add_argument("--connect", default=None, metavar="ENDPOINT", help="use this router instead")
    p.add_argument("--namespace", default="default", help="key-space namespace of the team (swarmpose/<ns>/...)")
    p.add_argument("--logs", default=None, metavar="DIR", help="directory for the children's logs")
    p.add_argument("--faults", default=None, metavar="FILE.json",
                   help="fault schedule: kill/restart/stop/cont agents, kill/restart the router (see README)")
    p.add_argument("--seed", type=int, default=None, help="seed of the injected faults (agent i gets SEED·1000+i)")
    AgentSettings.add_arguments(p)
    add_observe_options(p)
    p.set_defaults(func=run_spawn)

    d = sub.add_parser("demo", help="the paper's 5-agent ring, full pose, with the live dashboard")
    d.add_argument("--agents", type=int, default=5, help="agents on the ring (at least 3)")
    d.add_argument("--seed", type=int, default=1, help="seed of the ring's scenario")
    d.add_argument("--no-dashboard", action="store_true", help="no live dashboard, only the summary")
    d.add_argument("--json", default=None, metavar="PATH", help="write the observer's report as JSON")
    d.add_argument("--timeout", type=float, default=60.0, metavar="S", help="give up after S seconds (exit 3)")
    d.set_defaults(func=run_demo)


def run_spawn(args: argparse.Namespace) -> int:
    options = SpawnOptions(namespace=args.namespace, connect=args.connect, logs=args.logs, faults=args.faults,
                           seed=args.seed, agent=AgentSettings.from_namespace(args), tol=args.tol,
                           timeout_s=args.timeout)
    try:
        result = spawn(args.scenario, options, dashboard=args.dashboard)
    except TeamAborted as exc:
        write_report(args.json, exc.result.report)
        raise
    write_report(args.json, result.report)
    if not args.dashboard:
        print(summary_line(result.report))
    return result.exit_code


def run_demo(args: argparse.Namespace) -> int:
    try:
        result = demo(args.agents, args.seed, args.timeout, dashboard=not args.no_dashboard)
    except TeamAborted as exc:
        write_report(args.json, exc.result.report)
        raise
    write_report(args.json, result.report)
    print(summary_line(result.report))
    line = truth_line(result.report)
    if line:
        print(line)
    return result.exit_code
