"""What a g2o or scenario file holds: size, connectivity, degrees, Laplacian spectrum, consistency."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarmpose.consensus.consistency import minimal_violation
from swarmpose.problem.graph import components, degree_stats, laplacian, laplacian_extremes
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.formats.g2o import read_g2o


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
