"""``swarmpose observe``: the observer process (:func:`swarmpose.tools.observe.watch.observe`)."""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Callable
from typing import Any

from swarmpose.files import write_atomically
from swarmpose.runtime import zconfig
from swarmpose.runtime.arguments import output_file, positive, positive_int
from swarmpose.runtime.security import add_security_options, security_from_args
from swarmpose.tools.exports import TeamFiles, add_team_file_options, add_truth_option, export_team, recording
from swarmpose.tools.observe.observer import ObserveOptions, Observer
from swarmpose.tools.observe.watch import observe, status_line, summary_line
from swarmpose.tools.progress import Progress
from swarmpose.tools.verdicts import EXIT_CODES_EPILOG, TeamResult


def add_observe_options(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``observe``, ``spawn`` and ``demo``: the judgement and the outputs."""
    p.add_argument("--tol", type=positive, default=1e-6, help="converged when relative distance < TOL (all alive)")
    p.add_argument("--timeout", type=positive, default=60.0, metavar="S", help="give up after S seconds (exit 3)")
    add_truth_option(p)
    add_output_options(p)


def add_output_options(p: argparse.ArgumentParser) -> None:
    """``--dashboard``, ``--json PATH``, ``--quiet``."""
    p.add_argument("--dashboard", action="store_true",
                   help="live terminal dashboard (on a terminal; piped output gets progress lines instead)")
    p.add_argument("--json", default=None, metavar="PATH", type=output_file,
                   help="write the final report as JSON to PATH (- for standard output)")
    p.add_argument("--quiet", action="store_true", help="no progress on standard error")
    add_team_file_options(p)


def write_report(path: str | None, report: dict[str, Any]) -> None:
    """The report as indented JSON at ``path`` (``-``: standard output; None: nowhere)."""
    if not path:
        return
    text = json.dumps(report, indent=2) + "\n"
    if path == "-":
        sys.stdout.write(text)
    else:
        write_atomically(path, text)


def live_view(args: argparse.Namespace) -> tuple[bool, Progress]:
    """Whether to show the dashboard (asked for, and standard output is a terminal), and the progress
    lines (silent with ``--quiet`` or while the dashboard shows)."""
    dashboard = bool(args.dashboard) and sys.stdout.isatty()
    return dashboard, Progress(quiet=args.quiet or dashboard)


def progress_tick(progress: Progress) -> list[Callable[[Observer], None]]:
    """The observer callback that shows :func:`status_line` (none when silent)."""
    if progress.quiet:
        return []

    def tick(observer: Observer) -> None:
        progress.update(status_line(observer))

    return [tick]


def text_printer(args: argparse.Namespace) -> Callable[..., None]:
    """``print`` to standard output, or to standard error when the JSON document goes to standard output."""
    stream = sys.stderr if getattr(args, "json", None) == "-" else sys.stdout
    return functools.partial(print, file=stream)


def print_summary(report: dict[str, Any], args: argparse.Namespace) -> None:
    """The one-line summary: on standard output, unless the JSON report goes there."""
    text_printer(args)(summary_line(report))


def finish(result: TeamResult, args: argparse.Namespace, simulated: bool = False) -> TeamResult:
    """After a run: ``ape`` to ``--truth``, the team's files (``--out``, ``--tum``, a simulation's
    ``--bag``), the ``--json`` report; the result with the report as written."""
    result, written = export_team(result, TeamFiles.from_namespace(args), getattr(args, "truth", None), simulated)
    write_report(args.json, result.report)
    say = text_printer(args)
    for path in written:
        say(f"wrote {path}")
    return result


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("observe", help="watch a team and judge convergence to its equilibrium",
                       epilog=EXIT_CODES_EPILOG)
    p.add_argument("--namespace", default="default", help="key-space namespace of the team (swarmpose/<ns>/...)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="router endpoint (repeatable; or connect/endpoints in --config)")
    p.add_argument("--config", default=None, metavar="FILE.json5", help="Zenoh configuration applied first")
    add_security_options(p)
    p.add_argument("--scenario", default=None, help="adds ground truth (the graph itself comes from the network)")
    p.add_argument("--expect", type=positive_int, default=None, metavar="N", help="wait for N agents before judging")
    p.add_argument("--lease-ms", type=positive_int, default=zconfig.DEFAULT_LEASE_MS, metavar="MS",
                   help="Zenoh link lease of the observer's session (as the team's: a saturated host misses "
                        "short ones)")
    add_observe_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    options = ObserveOptions(namespace=args.namespace, connect=tuple(args.connect or ()), config_file=args.config,
                             security=security_from_args(args), lease_ms=args.lease_ms, tol=args.tol,
                             timeout_s=args.timeout, expected_agents=args.expect, scenario_path=args.scenario)
    dashboard, progress = live_view(args)
    try:
        with recording(TeamFiles.from_namespace(args)) as record:
            result = observe(options, dashboard=dashboard, on_tick=progress_tick(progress) + record)
    finally:
        progress.close()
    result = finish(result, args)
    print_summary(result.report, args)
    return result.exit_code
