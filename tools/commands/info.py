"""``swarmpose info FILE``: size, connectivity, degrees, spectrum and consistency of a graph."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from swarmpose.consensus.consistency import minimal_violation
from swarmpose.problem.graph import components, degree_stats, laplacian, laplacian_extremes
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.formats.g2o import read_g2o


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="describe a g2o or scenario file")
    p.add_argument("file", help="a .g2o file or a scenario .json file")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run)


def describe(path: str) -> dict[str, Any]:
    """The facts ``info`` prints, as a JSON-ready dict.

    For a g2o file the Laplacian counts every measurement (repeated pairs included), as
    the solvers' cost does; for a scenario it is the consensus graph (each edge once) and
    the minimal-consistency violation of the raw measurements is added.
    """
    is_scenario = Path(path).suffix.lower() == ".json"
    if is_scenario:
        scenario = load_scenario(path)
        graph = scenario.measurements
        i, j = scenario.edges[:, 0], scenario.edges[:, 1]
        kind = "scenario"
    else:
        graph = read_g2o(path)
        i, j = graph.i, graph.j
        kind = "g2o"
    L = laplacian(graph.n, i, j)
    comps = components(graph.n, i, j)
    lam2, lam_max = laplacian_extremes(L) if len(comps) == 1 else (0.0, laplacian_extremes(L)[1])
    out: dict[str, Any] = {
        "file": path,
        "kind": kind,
        "dimension": graph.dimension,
        "n": graph.n,
        "m": graph.m,
        "connected": len(comps) == 1,
        "components": len(comps),
        "degree": degree_stats(L),
        "lambda2": lam2,
        "lambda_max": lam_max,
    }
    if is_scenario:
        out["edges"] = int(len(scenario.edges))
        out["agents"] = len(scenario.agents())
        out["consistency"] = minimal_violation(graph)
        out["has_truth"] = scenario.truth_t is not None
    return out


def _run(args: argparse.Namespace) -> int:
    facts = describe(args.file)
    if args.json:
        print(json.dumps(facts, indent=2))
        return 0
    deg = facts["degree"]
    lines = [
        f"{facts['file']} ({facts['kind']}, {facts['dimension']}-D)",
        f"  poses n = {facts['n']}, measurements m = {facts['m']}"
        + (f", edges = {facts['edges']}, agents = {facts['agents']}" if "edges" in facts else ""),
        f"  connected: {'yes' if facts['connected'] else 'no (%d components)' % facts['components']}",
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
