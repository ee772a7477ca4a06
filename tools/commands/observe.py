"""``swarmpose observe``: the observer process (also run in-process by ``spawn``)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

from swarmpose.runtime import zconfig
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime.security import Security, add_security_options, security_from_args
from swarmpose.tools.observe.observer import EXIT_CONVERGED, EXIT_INCONSISTENT, EXIT_TIMEOUT, ObserveOptions, Observer, TeamFeed
from swarmpose.tools.evaluation.truth import make_reference

EXIT_BY_VERDICT = {"converged": EXIT_CONVERGED, "inconsistent": EXIT_INCONSISTENT, "timeout": EXIT_TIMEOUT}


def add_observe_options(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``observe``, ``spawn`` and ``demo``."""
    p.add_argument("--tol", type=float, default=1e-6, help="converged when relative distance < TOL (all alive)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S", help="give up after S seconds (exit 3)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--dashboard", action="store_true", help="live terminal dashboard")
    out.add_argument("--json", default=None, metavar="PATH", help="write the final report as JSON")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("observe", help="watch a team and judge convergence to its equilibrium")
    p.add_argument("--namespace", default="default")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="router endpoint (repeatable; or connect/endpoints in --config)")
    p.add_argument("--config", default=None, metavar="FILE.json5", help="Zenoh configuration applied first")
    add_security_options(p)
    p.add_argument("--scenario", default=None, help="adds ground truth (the graph itself comes from the network)")
    p.add_argument("--expect", type=int, default=None, metavar="N", help="wait for N agents before judging")
    p.add_argument("--lease-ms", type=int, default=zconfig.DEFAULT_LEASE_MS,
                   help="Zenoh link lease of the observer's session (as the team's: a saturated host misses short ones)")
    add_observe_options(p)
    p.set_defaults(func=run)


def observe(
    connect: list[str], namespace: str, options: ObserveOptions, config_file: str | None = None,
    scenario_path: str | None = None, dashboard: bool = False, json_path: str | None = None,
    abort: Callable[[], str | None] | None = None, on_tick: Callable[[Observer], None] | None = None,
    hold: Callable[[], bool] | None = None, security: Security | None = None, lease_ms: int = zconfig.DEFAULT_LEASE_MS,
) -> tuple[int, dict]:
    """Observe until a verdict; returns (exit code, report).

    ``abort()`` returning a message stops early; ``on_tick(observer)`` runs every poll;
    while ``hold()`` is true a convergence verdict is held back.
    """
    scenario = load_scenario(scenario_path) if scenario_path is not None else None
    conf = zconfig.client_config(connect, config_file, lease_ms, security=security)
    with zconfig.open_session(conf, "observer") as session:
        feed = TeamFeed(session, namespace)
        observer = Observer(feed, options, lambda meas: make_reference(meas, scenario))
        observer.hold = hold
        live = None
        if dashboard:
            from swarmpose.tools.observe.dashboard import Dashboard

            live = Dashboard().__enter__()
        try:
            verdict = None
            reason = None
            while verdict is None:
                verdict = observer.poll()
                if on_tick is not None:
                    on_tick(observer)
                if live is not None:
                    live.update(observer.snapshot())
                if abort is not None and verdict is None:
                    reason = abort()
                    if reason:
                        break
                if verdict is None:
                    time.sleep(options.period_s)
        finally:
            if live is not None:
                live.update(observer.snapshot())
                live.__exit__(None, None, None)
            report = observer.report()
            feed.close()
    if reason:
        report["aborted"] = reason
    if json_path:
        Path(json_path).write_text(json.dumps(report, indent=2) + "\n")
    code = EXIT_BY_VERDICT.get(verdict or "", 1)
    return code, report


def summary_line(report: dict) -> str:
    """One line: verdict, distance, agents, wall time, iterations."""
    it = report.get("iterations", {})
    dist = report.get("distance_to_equilibrium")
    dist_s = f"{dist:.2e}" if isinstance(dist, float) else "n/a"
    return (f"{report.get('verdict') or report.get('aborted', 'stopped')}: distance {dist_s}, "
            f"{report.get('alive')}/{report.get('agents')} alive, {report.get('wall_s', 0):.2f} s, "
            f"iterations {it.get('min')}/{it.get('median')}/{it.get('max')} (min/median/max)")


def run(args: argparse.Namespace) -> int:
    options = ObserveOptions(namespace=args.namespace, tol=args.tol, timeout_s=args.timeout,
                             expected_agents=args.expect)
    code, report = observe(args.connect or [], args.namespace, options, args.config, args.scenario, args.dashboard,
                           args.json, security=security_from_args(args), lease_ms=args.lease_ms)
    print(summary_line(report), file=sys.stderr if args.json is None and not args.dashboard else sys.stdout)
    return code
