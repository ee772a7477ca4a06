"""Wrong loop closures for tests and benchmarks (``swarmpose scenario corrupt``, docs/robust.md).

A seeded fraction of the *non-odometry* measurements — odometry being a measurement between
consecutive vertex ids, the convention of the datasets and of :func:`swarmpose.pgo.noise.chain` —
is replaced by (or, with ``add``, joined by as many new measurements between random pairs of
poses carrying) random relative poses: a rotation uniform on SO(d) (Haar measure,
:func:`swarmpose.geometry.rotation.random`) and a translation uniform in ``[−e, e]`` per axis, e
the extent (max − min) of the graph's positions along that axis — every relative translation of
two poses in the graph's bounding box lies in that box.  What changed is returned as a list for
the ``OUT.outliers.json`` side file (scoring only: no estimator reads it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation, so2, so3
from swarmpose.geometry.pose import inverse
from swarmpose.pgo.noise import chain
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.scenario import Scenario

REPLACED, ADDED = "replaced", "added"


@dataclass(frozen=True)
class Corruption:
    """The corrupted graph and its outliers: ``{"edge", "from", "to", "change"}`` in edge order."""

    graph: PoseGraph
    outliers: list[dict[str, Any]]


def vertex_ids(graph: PoseGraph) -> np.ndarray:
    """The file's vertex id of every pose."""
    return np.arange(graph.n) if graph.ids is None else np.asarray(graph.ids)


def is_odometry(graph: PoseGraph) -> np.ndarray:
    """``(m,)`` bool: the measurement joins consecutive vertex ids."""
    ids = vertex_ids(graph)
    return np.abs(ids[graph.i] - ids[graph.j]) == 1


def extent(graph: PoseGraph) -> np.ndarray:
    """Per-axis max − min of the positions: the VERTEX guess, else the measurements chained."""
    t = graph.initial_t if graph.initial_t is not None else chain(graph)[0]
    return np.ptp(t, axis=0)


def random_translations(rng: np.random.Generator, span: np.ndarray, count: int) -> np.ndarray:
    """``count`` translations uniform in ``[−span, span]`` per axis, ``(count, d)``."""
    return rng.uniform(-1.0, 1.0, size=(count, span.size)) * span


def corrupt(graph: PoseGraph, fraction: float, seed: int, add: bool = False) -> Corruption:
    """Replace (or ``add``) ``round(fraction · #non-odometry)`` random measurements (module docstring)."""
    if not (np.isfinite(fraction) and 0.0 <= fraction <= 1.0):
        raise SwarmposeError(f"the outlier fraction must be in [0, 1], got {fraction}")
    graph.check_connected()
    rng = np.random.default_rng(seed)
    candidates = np.flatnonzero(~is_odometry(graph))
    count = int(round(fraction * candidates.size))
    span = extent(graph)
    if add:
        return _add(graph, rng, candidates, count, span)
    chosen = np.sort(rng.choice(candidates, size=count, replace=False))
    t, R = graph.t.copy(), graph.R.copy()
    R[chosen] = rotation.random(rng, graph.dimension, count)
    t[chosen] = random_translations(rng, span, count)
    return Corruption(replace(graph, t=t, R=R), _listing(graph, chosen, REPLACED))


def _random_pairs(rng: np.random.Generator, ids: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` pose pairs (i, j) with ids neither equal nor consecutive."""
    if ids.size < 3:
        raise SwarmposeError("adding outliers needs at least 3 poses (pairs that are not odometry)")
    i, j = np.zeros(count, dtype=np.int64), np.zeros(count, dtype=np.int64)
    todo = np.arange(count)
    while todo.size:
        i[todo] = rng.integers(ids.size, size=todo.size)
        j[todo] = rng.integers(ids.size, size=todo.size)
        todo = todo[np.abs(ids[i[todo]] - ids[j[todo]]) <= 1]
    return i, j


def _add(graph: PoseGraph, rng: np.random.Generator, candidates: np.ndarray, count: int,
         span: np.ndarray) -> Corruption:
    """``count`` new measurements after the file's, each with the weights of a random loop closure."""
    i, j = _random_pairs(rng, vertex_ids(graph), count)
    like = rng.choice(candidates, size=count) if candidates.size else np.zeros(count, dtype=np.int64)
    R = rotation.random(rng, graph.dimension, count)
    t = random_translations(rng, span, count)
    info = None if graph.information is None else np.concatenate([graph.information, graph.information[like]])
    source = graph.rotation_source
    grown = replace(
        graph,
        i=np.concatenate([graph.i, i]), j=np.concatenate([graph.j, j]),
        t=np.concatenate([graph.t, t]), R=np.concatenate([graph.R, R]),
        kappa=np.concatenate([graph.kappa, graph.kappa[like]]), tau=np.concatenate([graph.tau, graph.tau[like]]),
        information=info,
        rotation_source=None if source is None else np.concatenate([source, _rotation_fields(R)]),
        lines=None if graph.lines is None else np.concatenate([graph.lines, np.full(count, -1)]),
    )
    return Corruption(grown, _listing(grown, np.arange(graph.m, graph.m + count), ADDED))


def _rotation_fields(R: np.ndarray) -> np.ndarray:
    """What a g2o file writes for ``R``: quaternions ``(qx, qy, qz, qw)`` in 3-D, yaws in 2-D."""
    return so3.to_quaternion(R) if R.shape[-1] == 3 else so2.log(R)


def _listing(graph: PoseGraph, edges: np.ndarray, change: str) -> list[dict[str, Any]]:
    """The side file's entries of ``edges`` (indices among the EDGE lines, vertex ids)."""
    ids = vertex_ids(graph)
    return [{"edge": int(k), "from": int(ids[graph.i[k]]), "to": int(ids[graph.j[k]]), "change": change}
            for k in edges]


def corrupt_scenario(scenario: Scenario, fraction: float, seed: int, add: bool = False) -> tuple[Scenario, list[dict]]:
    """:func:`corrupt` on a scenario's measurements, keeping the schema's rules: every edge is measured
    both ways (an added outlier ``a → b`` comes with its exact inverse ``b → a``, ``derived``, and the
    pair joins ``edges``), and ``derived`` stays true only of exact inverses (a replaced measurement
    and any derived inverse of it lose the flag)."""
    result = corrupt(scenario.measurements, fraction, seed, add)
    old = scenario.measurements
    derived = np.zeros(old.m, dtype=bool) if scenario.derived is None else scenario.derived.copy()
    if not add:
        changed = np.array([o["edge"] for o in result.outliers], dtype=np.int64)
        pairs = set(zip(old.i[changed].tolist(), old.j[changed].tolist(), strict=True))
        derived[changed] = False
        derived &= ~np.array([(b, a) in pairs for a, b in zip(old.i.tolist(), old.j.tolist(), strict=True)], dtype=bool)
        return replace(scenario, measurements=result.graph, derived=derived), result.outliers
    g = result.graph
    new = np.arange(old.m, g.m)
    t_inv, R_inv = inverse(g.t[new], g.R[new])
    both = replace(g, i=np.concatenate([g.i, g.j[new]]), j=np.concatenate([g.j, g.i[new]]),
                   t=np.concatenate([g.t, t_inv]), R=np.concatenate([g.R, R_inv]),
                   kappa=np.concatenate([g.kappa, g.kappa[new]]), tau=np.concatenate([g.tau, g.tau[new]]),
                   information=None, rotation_source=None, lines=None)
    flags = np.concatenate([derived, np.zeros(new.size, dtype=bool), np.ones(new.size, dtype=bool)])
    known = {(int(a), int(b)) for a, b in scenario.edges}
    extra = sorted({(min(a, b), max(a, b)) for a, b in zip(g.i[new].tolist(), g.j[new].tolist(), strict=True)}
                   - known)
    edges = np.concatenate([scenario.edges, np.array(extra, dtype=np.int64).reshape(-1, 2)])
    listing = result.outliers + _listing(both, np.arange(g.m, both.m), ADDED)
    return replace(scenario, measurements=both, derived=flags, edges=edges), listing
