"""``swarmpose simulate SCENARIO``: run a team in-process and judge it (:func:`swarmpose.tools.simulation.simulate`).

Exit codes: 0 converged; 3 not converged within ``--steps`` (consistent, just slow); 4 inconsistent
measurements or diverged.
"""

from __future__ import annotations

import argparse
from typing import Any

from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime.arguments import output_file
from swarmpose.runtime.flags import add_flags, from_namespace
from swarmpose.tools.commands.observe import finish
from swarmpose.tools.exports import add_team_file_options
from swarmpose.tools.progress import Progress
from swarmpose.tools.simulation import SimulateOptions, simulate
from swarmpose.tools.simulation.events import AsyncOptions
from swarmpose.tools.verdicts import EXIT_CODES_EPILOG


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run a team in-process (consensus: sync or async, against Theorem 3; "
                       "gauss-newton: against the centralized optimum)", epilog=EXIT_CODES_EPILOG)
    p.add_argument("scenario", help="scenario .json file")
    add_flags(p, SimulateOptions)
    p.add_argument("--json", default=None, metavar="PATH", type=output_file,
                   help="write the full report as JSON to PATH (- for standard output)")
    p.add_argument("--quiet", action="store_true", help="no progress on standard error")
    add_team_file_options(p)
    add_flags(p, AsyncOptions)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    options = from_namespace(SimulateOptions, args, asynchronous=from_namespace(AsyncOptions, args))
    progress = Progress(quiet=args.quiet)
    try:
        result = simulate(scenario, options, source=args.scenario, progress=progress.update)
    finally:
        progress.close()
    result = finish(result, args, simulated=True)
    doc = result.report
    if args.json == "-":
        return result.exit_code
    if options.estimator == "gauss-newton":
        _print_gauss_newton(doc)
    else:
        _print_consensus(doc)
    return result.exit_code


def _print_gauss_newton(doc: dict[str, Any]) -> None:
    verdict = "converged" if doc["converged"] else "not converged"
    if doc.get("method") == "two-level":
        print(f"gauss-newton (two-level): {verdict} after {doc['gauss_newton_steps']} Gauss–Newton steps, "
              f"{doc['cg_iterations']} CG iterations, {doc['hops']} hops, ", end="")
    else:
        print(f"gauss-newton ({doc['schedule']}): {verdict} after {doc['rounds']} rounds, ", end="")
    print(f"cost {doc['cost']:.10g} vs centralized {doc['cost_centralized']:.10g} "
          f"(relative gap {doc['relative_gap']:.2e})")


def _print_consensus(doc: dict[str, Any]) -> None:
    c = doc["consistency"]
    law = f", law ({doc['translation_law']})" if doc["translation_law"] else ""
    print(f"{doc['scenario']}: {doc['mode']} mode{law}, {doc['consistency_option']} measurements, "
          f"{doc['schedule']} schedule, ε = {doc['step_size']:.4g}")
    print(f"  {doc['diagnosis']} ({doc['seconds']:.2f} s)")
    if "rejected" in doc:
        edges = ", ".join(f"({e['from']}, {e['to']})" for e in doc["rejected"]) or "none"
        print(f"  dropped by the pairwise test: {edges}")
    print(f"  minimal consistency of the offsets: ‖Σδ_t‖ = {c['minimal_violation_t']:.3g}, "
          f"‖Σδ_x‖ = {c['minimal_violation_x']:.3g}")
    err = doc["error_to_truth"]
    if err is not None:
        print(f"  error to truth (aligned): rotation RMS {err['rotation_deg']['rms']:.3g}°, translation RMS "
              f"{err['translation_m']['rms']:.3g} m; edge-wise relative rotation RMS "
              f"{err['relative_rotation_deg']['rms']:.3g}° (measurements "
              f"{err['measurement_relative_rotation_deg']['rms']:.3g}°)")
