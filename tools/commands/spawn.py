"""``swarmpose spawn`` and ``swarmpose demo``: a whole team as local processes (:mod:`swarmpose.tools.launch`)."""

from __future__ import annotations

import argparse

from swarmpose.runtime.arguments import non_negative_int, number, output_dir, positive
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.commands.observe import (
    add_observe_options,
    add_output_options,
    finish,
    live_view,
    print_summary,
    progress_tick,
    write_report,
)
from swarmpose.tools.exports import TeamFiles, recording
from swarmpose.tools.launch.demo import consensus_equilibrium_error, demo, truth_lines
from swarmpose.tools.launch.spawn import SpawnOptions, TeamAborted, spawn
from swarmpose.tools.verdicts import EXIT_CODES_EPILOG


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("spawn", help="run a scenario as local processes: router, agents, observer",
                       epilog=EXIT_CODES_EPILOG)
    p.add_argument("scenario", help="scenario .json file (its agents: one process each)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--router", choices=["embedded"], default="embedded",
                       help="start a router on a free loopback port (default)")
    where.add_argument("--connect", default=None, metavar="ENDPOINT", help="use this router instead")
    p.add_argument("--namespace", default="default", help="key-space namespace of the team (swarmpose/<ns>/...)")
    p.add_argument("--logs", default=None, metavar="DIR", type=output_dir, help="directory for the children's logs")
    p.add_argument("--faults", default=None, metavar="FILE.json",
                   help="fault schedule: kill/restart/stop/cont agents, kill/restart the router (see README)")
    p.add_argument("--seed", type=non_negative_int, default=None,
                   help="seed of the injected faults (agent i gets SEED·1000+i)")
    AgentSettings.add_arguments(p)
    add_observe_options(p)
    p.set_defaults(func=run_spawn)

    d = sub.add_parser("demo", help="the paper's 5-agent ring, full pose, with the live dashboard",
                       epilog=EXIT_CODES_EPILOG)
    d.add_argument("--agents", type=number(3, integer=True), default=5, help="agents on the ring (at least 3)")
    d.add_argument("--seed", type=non_negative_int, default=1, help="seed of the ring's scenario")
    d.add_argument("--estimator", choices=["consensus", "gauss-newton"], default="consensus",
                   help="consensus (the paper's law) or gauss-newton (maximum likelihood; also shows the consensus "
                        "equilibrium's error on the same ring)")
    d.add_argument("--no-dashboard", action="store_true", help="no live dashboard, only progress and the summary")
    d.add_argument("--timeout", type=positive, default=60.0, metavar="S", help="give up after S seconds (exit 3)")
    add_output_options(d)
    d.set_defaults(func=run_demo, dashboard=None)


def run_spawn(args: argparse.Namespace) -> int:
    options = SpawnOptions(namespace=args.namespace, connect=args.connect, logs=args.logs, faults=args.faults,
                           seed=args.seed, agent=AgentSettings.from_namespace(args), tol=args.tol,
                           timeout_s=args.timeout)
    dashboard, progress = live_view(args)
    try:
        with recording(TeamFiles.from_namespace(args)) as record:
            result = spawn(args.scenario, options, dashboard=dashboard, on_tick=progress_tick(progress) + record)
    except TeamAborted as exc:
        write_report(args.json, exc.result.report)
        raise
    finally:
        progress.close()
    result = finish(result, args)
    print_summary(result.report, args)
    return result.exit_code


def run_demo(args: argparse.Namespace) -> int:
    args.dashboard = not args.no_dashboard
    dashboard, progress = live_view(args)
    try:
        with recording(TeamFiles.from_namespace(args)) as record:
            result = demo(args.agents, args.seed, args.timeout, dashboard=dashboard,
                          on_tick=progress_tick(progress) + record, estimator=args.estimator)
    except TeamAborted as exc:
        write_report(args.json, exc.result.report)
        raise
    finally:
        progress.close()
    result = finish(result, args)
    print_summary(result.report, args)
    consensus = consensus_equilibrium_error(args.agents, args.seed) if args.estimator == "gauss-newton" else None
    for line in truth_lines(result.report, consensus):
        print(line)
    return result.exit_code
