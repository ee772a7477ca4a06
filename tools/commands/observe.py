"""``swarmpose observe``: the observer process (:func:`swarmpose.tools.observe.watch.observe`)."""

from __future__ import annotations

import argparse
import json
import sys

from swarmpose.files import write_atomically
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import add_security_options, security_from_args
from swarmpose.tools.observe.observer import ObserveOptions
from swarmpose.tools.observe.watch import observe, summary_line


def add_observe_options(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``observe``, ``spawn`` and ``demo``."""
    p.add_argument("--tol", type=float, default=1e-6, help="converged when relative distance < TOL (all alive)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S", help="give up after S seconds (exit 3)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--dashboard", action="store_true", help="live terminal dashboard")
    out.add_argument("--json", default=None, metavar="PATH", help="write the final report as JSON")


def write_report(path: str | None, report: dict) -> None:
    """The report as indented JSON at ``path`` (when given)."""
    if path:
        write_atomically(path, json.dumps(report, indent=2) + "\n")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("observe", help="watch a team and judge convergence to its equilibrium")
    p.add_argument("--namespace", default="default", help="key-space namespace of the team (swarmpose/<ns>/...)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="router endpoint (repeatable; or connect/endpoints in --config)")
    p.add_argument("--config", default=None, metavar="FILE.json5", help="Zenoh configuration applied first")
    add_security_options(p)
    p.add_argument("--scenario", default=None, help="adds ground truth (the graph itself comes from the network)")
    p.add_argument("--expect", type=int, default=None, metavar="N", help="wait for N agents before judging")
    p.add_argument("--lease-ms", type=int, default=zconfig.DEFAULT_LEASE_MS,
                   help="Zenoh link lease of the observer's session "
                        "(as the team's: a saturated host misses short ones)")
    add_observe_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    options = ObserveOptions(namespace=args.namespace, connect=tuple(args.connect or ()), config_file=args.config,
                             security=security_from_args(args), lease_ms=args.lease_ms, tol=args.tol,
                             timeout_s=args.timeout, expected_agents=args.expect, scenario_path=args.scenario)
    result = observe(options, dashboard=args.dashboard)
    write_report(args.json, result.report)
    print(summary_line(result.report), file=sys.stderr if args.json is None and not args.dashboard else sys.stdout)
    return result.exit_code
