"""The solver pipeline: initialisation (chordal or given) → RS (Algorithm 1) → PS (Algorithm 2).

Gauge: the poses of the file's ``FIX`` lines — or pose 0 when there are none — are the anchor and
keep the file's VERTEX values (identity/origin without VERTEX lines), so results stay in the
input's frame.  Every stage is timed; the costs are the objective minimised (f, or F with the
full information) and always f as well, so results compare with the paper's Table II.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.pgo.chordal import chordal_rotations, positions
from swarmpose.pgo.cost import FULL, ISOTROPIC, CostParts, objective, sesync_cost
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linearise import LEVER_ESTIMATE
from swarmpose.pgo.pattern import PosePattern
from swarmpose.pgo.ps import COST_THRESHOLD, pose_synchronisation
from swarmpose.pgo.rs import DELTA_THRESHOLD, MAX_ITERATIONS, rotation_synchronisation
from swarmpose.problem.graph import PoseGraph

METHODS = ("chordal", "rs", "rs+ps", "ps")
INITS = ("chordal", "file")


@dataclass(frozen=True)
class Anchor:
    """The gauge: which poses are free, and the values the others keep."""

    free: np.ndarray
    t: np.ndarray
    R: np.ndarray


@dataclass(frozen=True)
class Solution:
    """Poses, costs, iteration counts and wall times (s) of one pipeline run."""

    method: str
    init: str
    information: str
    t: np.ndarray
    R: np.ndarray
    cost: CostParts
    sesync: CostParts
    initial_cost: CostParts
    iterations: dict[str, int]
    converged: bool
    time_s: dict[str, float] = field(default_factory=dict)


def anchor_of(graph: PoseGraph) -> Anchor:
    """The anchor of the module docstring."""
    fixed = list(graph.fixed) or [0]
    free = np.ones(graph.n, dtype=bool)
    free[fixed] = False
    if graph.initial_R is not None and graph.initial_t is not None:
        return Anchor(free, np.array(graph.initial_t, dtype=np.float64), np.array(graph.initial_R, dtype=np.float64))
    if len(fixed) > 1:
        raise SwarmposeError("FIX of several poses needs their VERTEX lines")
    d = graph.dimension
    return Anchor(free, np.zeros((graph.n, d)), np.broadcast_to(np.eye(d), (graph.n, d, d)).copy())


def _check_options(graph: PoseGraph, method: str, init: str, information: str, lever: str, source: str | None) -> None:
    """Raise :class:`SwarmposeError` for an unknown or impossible combination of options."""
    if method not in METHODS:
        raise SwarmposeError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
    if init not in INITS:
        raise SwarmposeError(f"unknown initialisation {init!r} (choose from {', '.join(INITS)})")
    if method == "chordal" and init != "chordal":
        raise SwarmposeError("method chordal is an initialisation itself; it takes no --init")
    if information != ISOTROPIC and lever != LEVER_ESTIMATE:
        raise SwarmposeError("the measurement lever arm (eq. 52) is for the isotropic objective only")
    if init == "file" and graph.initial_R is None:
        raise SwarmposeError(f"{source or 'input'}: no VERTEX lines to start from (--init file)")
    if information == FULL:
        check_full_information(graph, source)


def check_full_information(graph: PoseGraph, source: str | None = None) -> None:
    """Raise :class:`SwarmposeError` unless every measurement has a positive-definite information
    matrix, which the full-information objective (Appendix A) needs and reading does not check
    (the isotropic objective needs only the SE-Sync weights); names the first bad edge's line."""
    hint = "the full-information objective (--information full) needs"
    default = f"use the default --information {ISOTROPIC} (the SE-Sync weights τ, κ)"
    if graph.information is None:
        raise SwarmposeError(f"{source or 'input'}: {hint} information matrices and this graph has none; {default}")
    smallest = np.linalg.eigvalsh(graph.information)[:, 0]
    bad = np.flatnonzero(smallest <= 0.0)
    if bad.size:
        k = int(bad[0])
        name = source or "input"
        where = f"{name}:{graph.lines[k]}: edge" if graph.lines is not None else f"{name}: measurement {k}"
        raise SwarmposeError(f"{where} information matrix is not positive definite (smallest eigenvalue "
                             f"{smallest[k]:.3g}) and {hint} positive-definite ones; {default}")


def _initial_poses(graph: PoseGraph, init: str, anchor: Anchor, pattern: PosePattern,
                   translations: LaplacianSystem) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` to start from: chordal rotations and their positions (13), or the anchor's values
    (the file's VERTEX lines)."""
    if init != "chordal":
        return anchor.R.copy(), anchor.t.copy()
    R = chordal_rotations(graph, anchor.R, anchor.free, pattern)
    return R, positions(graph, R, anchor.t, anchor.free, translations)


def solve(
    graph: PoseGraph,
    method: str = "rs+ps",
    init: str = "chordal",
    information: str = ISOTROPIC,
    delta_threshold: float = DELTA_THRESHOLD,
    cost_threshold: float = COST_THRESHOLD,
    max_iterations: int = MAX_ITERATIONS,
    lever: str = LEVER_ESTIMATE,
    source: str | None = None,
) -> Solution:
    """Run ``method`` (one of :data:`METHODS`) from ``init`` (one of :data:`INITS`).

    ``chordal`` is the initialisation alone; ``rs`` adds Algorithm 1 and positions (13); ``rs+ps``
    adds Algorithm 2; ``ps`` is Algorithm 2 straight from the initialisation.  Raises :class:`SwarmposeError`
    for a disconnected graph, impossible options or (:func:`check_full_information`) non-PD information.
    """
    _check_options(graph, method, init, information, lever, source)
    start = time.perf_counter()
    graph.check_connected(source)
    anchor = anchor_of(graph)
    pattern = PosePattern(graph.n, graph.i, graph.j, anchor.free)
    translations = LaplacianSystem(graph.n, graph.i, graph.j, graph.tau, anchor.free, pattern)
    R, t = _initial_poses(graph, init, anchor, pattern, translations)
    initial_cost = objective(graph, t, R, information)
    times = {"init": time.perf_counter() - start, "rs": 0.0, "ps": 0.0}
    iterations = {"rs": 0, "ps": 0}
    converged = True
    cost = initial_cost if method == "chordal" else None
    if method in ("rs", "rs+ps"):
        mark = time.perf_counter()
        rs = rotation_synchronisation(graph, R, anchor.free, delta_threshold, max_iterations, pattern, translations)
        R = rs.R
        t = positions(graph, R, anchor.t, anchor.free, translations)
        iterations["rs"], converged = rs.iterations, rs.converged
        times["rs"] = time.perf_counter() - mark
    if method in ("rs+ps", "ps"):
        mark = time.perf_counter()
        ps = pose_synchronisation(
            graph, t, R, anchor.free, information, delta_threshold, cost_threshold, max_iterations, lever,
            translations, pattern,
        )
        t, R, cost = ps.t, ps.R, ps.cost
        iterations["ps"], converged = ps.iterations, converged and ps.converged
        times["ps"] = time.perf_counter() - mark
    times["total"] = time.perf_counter() - start
    final = objective(graph, t, R, information) if cost is None else cost
    return Solution(
        method=method,
        init=init,
        information=information,
        t=t,
        R=R,
        cost=final,
        sesync=final if information == ISOTROPIC else sesync_cost(graph, t, R),
        initial_cost=initial_cost,
        iterations=iterations,
        converged=converged,
        time_s=times,
    )
