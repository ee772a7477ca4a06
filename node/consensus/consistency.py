"""Measurement consistency (consensus paper, Definitions 1–3, eqs. (19)–(20)) and its violations.

Conventions: a measurement ``(t̃_ij, R̃_ij)`` is i's noisy view of ``(R_iᵀ(t_j − t_i), R_iᵀR_j)``
and ``x̃_ij = log(R̃_ij)^∨``.  From ``t_ij = R_iᵀ(t_j − t_i)`` the true pairwise relation is
``t_ij = −R_ij·t_ji``; Definition 3 as printed drops the minus sign, and (20) is the
average of the two sides of the corrected relation.

Every check returns the size of the violation, not a boolean: rotations in radians,
translations in metres.
"""

from __future__ import annotations

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.graph import PoseGraph, adjacency

# §VI: agent 1's measurement of agent 2 is "increased by 2.5 % in magnitude".
BROKEN_EDGE_FACTOR = 1.025


def rotation_vectors(graph: PoseGraph) -> np.ndarray:
    """x̃_ij = log(R̃_ij)^∨ of every measurement: (m, 3) in 3-D, (m, 1) yaw in 2-D."""
    return rotation.log(graph.R)


def minimal_violation(graph: PoseGraph) -> dict[str, float]:
    """Definition 2: ``‖Σ_i Σ_j t̃_ij‖`` and ``‖Σ_i Σ_j x̃_ij‖`` over all directed measurements.

    Both are zero for minimally consistent measurements; raw noisy ones are not.  (What
    decides convergence is the same sum over the offsets δ the dynamics actually use, in
    the global frame — :func:`swarmpose.consensus.equilibrium.minimal_violation`.)
    """
    return {
        "minimal_violation_t": float(np.linalg.norm(graph.t.sum(axis=0))),
        "minimal_violation_x": float(np.linalg.norm(rotation_vectors(graph).sum(axis=0))),
    }


def fuse(
    group: np.ndarray, t: np.ndarray, R: np.ndarray, kappa: np.ndarray | None = None, tau: np.ndarray | None = None,
    groups: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fuse repeated measurements of the same directed pair into one.

    Row ``k`` belongs to group ``group[k]`` (``0..groups-1``).  Translation: the τ-weighted
    mean; rotation: the κ-weighted chordal mean ``project(Σ κ_k R̃_k)``.  Under the isotropic
    noise model both papers and SE-Sync use (Gaussian translation with precision τ,
    Langevin rotation with concentration κ) these are the maximum-likelihood fused
    measurement: ``argmax_R Σ κ_k tr(Rᵀ R̃_k)`` is the projection of ``Σ κ_k R̃_k``.  The fused
    weights are the sums.  A group of one measurement is returned unchanged.

    Returns ``(t, R, kappa, tau)`` with one row per group.
    """
    group = np.asarray(group, dtype=np.int64)
    t = np.asarray(t, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    m, d = t.shape
    kappa = np.ones(m) if kappa is None else np.asarray(kappa, dtype=np.float64)
    tau = np.ones(m) if tau is None else np.asarray(tau, dtype=np.float64)
    g = int(group.max()) + 1 if groups is None else groups
    count = np.bincount(group, minlength=g)
    if np.any(count == 0):
        raise SwarmposeError("a directed pair has no measurement to fuse")
    k_sum = np.bincount(group, weights=kappa, minlength=g)
    t_sum = np.bincount(group, weights=tau, minlength=g)
    t_out = np.zeros((g, d))
    np.add.at(t_out, group, tau[:, None] * t)
    t_out /= t_sum[:, None]
    M = np.zeros((g, d, d))
    np.add.at(M, group, kappa[:, None, None] * R)
    R_out = np.empty((g, d, d))
    single = count == 1
    first = np.full(g, m)
    np.minimum.at(first, group, np.arange(m))
    R_out[single] = R[first[single]]
    t_out[single] = t[first[single]]
    if np.any(~single):
        R_out[~single] = rotation.project(M[~single])
    return t_out, R_out, k_sum, t_sum


def fuse_graph(graph: PoseGraph) -> PoseGraph:
    """The graph with one fused measurement per directed pair (:func:`fuse`), sorted by (i, j)."""
    pairs, group = np.unique(np.stack([graph.i, graph.j], axis=1), axis=0, return_inverse=True)
    t, R, kappa, tau = fuse(group.ravel(), graph.t, graph.R, graph.kappa, graph.tau, len(pairs))
    return PoseGraph(dimension=graph.dimension, n=graph.n, i=pairs[:, 0].copy(), j=pairs[:, 1].copy(),
                     t=t, R=R, kappa=kappa, tau=tau)


def pairwise_rotations(R_ij: np.ndarray, R_ji: np.ndarray) -> np.ndarray:
    """Eq. (19): ``R̃'_ij = R̃_ij·exp(½·log(R̃_ijᵀ R̃_jiᵀ))``, batched.

    The geodesic midpoint of ``R̃_ij`` and ``R̃_jiᵀ``; agent j computing ``R̃'_ji`` from the same
    two measurements gets ``R̃'_ij R̃'_ji = I`` (exactly, while ``R̃_ij R̃_ji`` is less than π from
    I — always the case for realistic noise).
    """
    Rt = np.swapaxes
    half = 0.5 * rotation.log(Rt(R_ij, -1, -2) @ Rt(R_ji, -1, -2))
    return R_ij @ rotation.exp(half)


def pairwise_translations(t_ij: np.ndarray, t_ji: np.ndarray, R_ij: np.ndarray) -> np.ndarray:
    """Eq. (20): ``t̃'_ij = ½(t̃_ij − R_ij·t̃_ji)``, batched.

    ``R_ij`` is the relative rotation used to bring ``t̃_ji`` into i's frame: ``R̃'_ij`` of (19),
    or the known ``R_iᵀR_j`` in translation-only mode.  With ``R_ij R_ji = I`` the results
    satisfy the corrected Definition 3, ``t̃'_ij = −R_ij·t̃'_ji``.
    """
    return 0.5 * (t_ij - np.einsum("...ab,...b->...a", R_ij, t_ji))


def pairwise_rotation_vectors(R_mine: np.ndarray, R_theirs: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """``x̃'_ij`` of the pairwise-consistent rotations (19), with ``x̃'_ji = −x̃'_ij`` exactly.

    Row k: ``R_mine = R̃_ij``, ``R_theirs = R̃_ji``, ``lower = (i < j)``.  The pair's vector is
    computed once, as ``log`` of (19) for the lower-to-higher direction, and negated for the
    other, so the two agents of an edge hold exact negatives (also at θ = π, where ``log``
    may pick either sign) and ``Σ_i Σ_j x̃'_ij`` vanishes to rounding: pairwise ⇒ minimal
    consistency (Definition 2).
    """
    lower = np.asarray(lower, dtype=bool)[:, None, None]
    first = np.where(lower, R_mine, R_theirs)
    second = np.where(lower, R_theirs, R_mine)
    x = rotation.log(pairwise_rotations(first, second))
    return np.where(lower[:, :, 0], x, -x)


def pairwise_violation(graph: PoseGraph) -> dict[str, float]:
    """Definition 3 (corrected): max over edges of ``∠(R̃_ij R̃_ji)`` and ``‖t̃_ij + R̃_ij t̃_ji‖``.

    Evaluated on the fused measurements (one per direction).
    """
    g = fuse_graph(graph)
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(g.i, g.j, strict=True))}
    rev = np.array([index[(int(b), int(a))] for a, b in zip(g.i, g.j, strict=True)], dtype=np.int64)
    closure = g.R @ g.R[rev]
    ang = np.linalg.norm(rotation.log(closure), axis=-1)
    trans = np.linalg.norm(g.t + np.einsum("kab,kb->ka", g.R, g.t[rev]), axis=-1)
    return {"pairwise_violation_t": float(trans.max(initial=0.0)), "pairwise_violation_x": float(ang.max(initial=0.0))}


def _spanning_tree(n: int, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """BFS order from vertex 0 and each vertex's parent (−1 for the root)."""
    from scipy.sparse import csgraph

    order, parent = csgraph.breadth_first_order(adjacency(n, i, j), 0, directed=False, return_predecessors=True)
    if len(order) != n:
        raise SwarmposeError("cycle closure needs a connected measurement graph")
    return order, np.where(parent < 0, -1, parent)


def tree_poses(graph: PoseGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses obtained by chaining fused measurements along a BFS spanning tree from vertex 0.

    Returns ``(t, R, x)``: ``(t_v, R_v) = (t_p, R_p) ∘ (t̃_pv, R̃_pv)`` for parent ``p``, and ``x_v``
    the additive chain ``x_p + x̃_pv`` (used for 2-D windings).  Computed level by level.
    """
    g = fuse_graph(graph)
    order, parent = _spanning_tree(g.n, g.i, g.j)
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(g.i, g.j, strict=True))}
    d = g.dimension
    t = np.zeros((g.n, d))
    R = np.tile(np.eye(d), (g.n, 1, 1))
    x_meas = rotation.log(g.R)
    x = np.zeros((g.n, x_meas.shape[1]))
    depth = np.zeros(g.n, dtype=np.int64)
    for v in order[1:]:
        depth[v] = depth[parent[v]] + 1
    for level in range(1, int(depth.max(initial=0)) + 1):
        vs = np.flatnonzero(depth == level)
        ps = parent[vs]
        ks = np.array([index[(int(p), int(v))] for p, v in zip(ps, vs, strict=True)], dtype=np.int64)
        t[vs] = t[ps] + np.einsum("kab,kb->ka", R[ps], g.t[ks])
        R[vs] = R[ps] @ g.R[ks]
        x[vs] = x[ps] + x_meas[ks]
    return t, R, x


def global_violation(graph: PoseGraph) -> dict[str, float | int]:
    """Definition 1 via cycle closure over a fundamental cycle basis.

    Poses are chained along a spanning tree (:func:`tree_poses`); every fused measurement
    ``(u → v)`` is then compared with the relative pose of the chained poses.  Tree edges
    close by construction; each remaining edge closes its fundamental cycle (and each
    reverse direction its 2-cycle), and every cycle of the graph is a product of these, so
    all are zero iff the measurements are globally consistent.  Reports the largest
    rotation closure angle (rad) and translation closure (m, in u's frame) and the number
    of independent cycles ``m − n + 1`` of the undirected graph.
    """
    g = fuse_graph(graph)
    t, R, _ = tree_poses(g)
    Ru_T = np.swapaxes(R[g.i], -1, -2)
    pred_R = Ru_T @ R[g.j]
    pred_t = np.einsum("kab,kb->ka", Ru_T, t[g.j] - t[g.i])
    ang = np.linalg.norm(rotation.log(np.swapaxes(g.R, -1, -2) @ pred_R), axis=-1)
    trans = np.linalg.norm(pred_t - g.t, axis=-1)
    undirected = len(np.unique(np.sort(np.stack([g.i, g.j], axis=1), axis=1), axis=0))
    return {"global_violation_t": float(trans.max(initial=0.0)), "global_violation_x": float(ang.max(initial=0.0)),
            "cycles": int(undirected - g.n + 1)}


def yaw_windings(graph: PoseGraph) -> np.ndarray:
    """2-D: winding number of every fundamental cycle, ``Σ_cycle x̃ / 2π`` (wrapped yaw offsets).

    Chaining the wrapped yaw offsets ``x̃_ij ∈ (−π, π]`` along a spanning tree and closing each
    non-tree edge ``(u, v)`` gives ``x_u + x̃_uv − x_v = 2πk``; ``k ≠ 0`` means the cycle wraps and
    no yaw assignment in ℝ reproduces all offsets (Remark 1: yaw consensus is linear in ℝ,
    not on the circle).  Evaluated on the directed measurements with ``u < v``.
    """
    if graph.dimension != 2:
        raise SwarmposeError("yaw windings are defined for 2-D graphs only")
    g = fuse_graph(graph)
    _, _, x = tree_poses(g)
    _, parent = _spanning_tree(g.n, g.i, g.j)
    xm = rotation.log(g.R)[:, 0]
    keep = (g.i < g.j) & (parent[g.j] != g.i) & (parent[g.i] != g.j)
    closure = x[g.i[keep], 0] + xm[keep] - x[g.j[keep], 0]
    return np.rint(closure / (2.0 * np.pi)).astype(np.int64)
