"""``swarmpose info FILE``: size, connectivity, degrees, spectrum and consistency of a graph
(:func:`swarmpose.tools.evaluation.describe.describe`)."""

from __future__ import annotations

import argparse

from swarmpose.runtime.arguments import output_file
from swarmpose.tools.commands.observe import write_report
from swarmpose.tools.evaluation.describe import describe


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="describe a g2o or scenario file")
    p.add_argument("file", help="a .g2o file or a scenario .json file")
    p.add_argument("--json", default=None, metavar="PATH", type=output_file,
                   help="write the facts as JSON to PATH (- for standard output, instead of the text)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    facts = describe(args.file)
    write_report(args.json, facts)
    if args.json == "-":
        return 0
    deg = facts["degree"]
    lines = [
        f"{facts['file']} ({facts['kind']}, {facts['dimension']}-D)",
        f"  poses n = {facts['n']}, measurements m = {facts['m']}"
        + (f", edges = {facts['edges']}, agents = {facts['agents']}" if "edges" in facts else ""),
        "  connected: " + ("yes" if facts["connected"] else f"no ({facts['components']} components)"),
        f"  degree min/median/max: {deg['min']:g} / {deg['median']:g} / {deg['max']:g}",
        f"  Laplacian λ2 = {facts['lambda2']:.6g}, λmax = {facts['lambda_max']:.6g}",
    ]
    if "consistency" in facts:
        c = facts["consistency"]
        lines.append(
            f"  minimal consistency (raw): ‖ΣΣ t̃_ij‖ = {c['minimal_violation_t']:.3g}, "
            f"‖ΣΣ x̃_ij‖ = {c['minimal_violation_x']:.3g}"
        )
    print("\n".join(lines))
    return 0
