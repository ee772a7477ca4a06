"""Two-level preconditioned conjugate gradients on the team's normal equations, one block per agent.

Block iterations (``swarmpose.gauss_newton.block.step``, ``swarmpose.gauss_newton.block.chordal``)
converge at a rate set by λ_min(D⁻¹H), D = blockdiag(H): 1e-7 on parking-garage, so they cannot
reach its optimum.  This module solves each linear system the team meets — the chordal
relaxation, the positions (13) and every Gauss–Newton step of PS — with conjugate gradients
preconditioned by

    M⁻¹ = D⁻¹ + Z E⁻¹ Zᵀ,   E = Zᵀ H Z,

the additive two-level Schwarz preconditioner with a GenEO-like coarse space: each agent's
``Z_A`` are the m lowest modes of ``N_A v = λ H_AA v`` (N_A: the Hessian of the agent's internal
measurements; H_AA its block of H), the error modes its block solve cannot see because they are
soft inside the block.  Measured on garage in 4 and 16 blocks from an error dominated by the
lowest modes: CG with D⁻¹ alone leaves 76–85 % of the energy after 5000 iterations; with 240–320
coarse unknowns it is below 1e-6 after 133–282 (:func:`coarse_modes`: how many modes).

What each agent holds: its rows of H (``LocalSystem``: own × own, own × foreign, and N_A), its
``Z_A``, and E — a dense ``(Σ m_A)²`` matrix (320–1280 unknowns), the coarse problem, not the
measurements.
The iteration is written as a generator that yields its communication (:mod:`swarmpose.gauss_newton.two_level.stages`):
``Exchange`` (separator rows of a vector to the neighbours) and ``Gather`` (a few numbers from
every agent, relayed neighbour to neighbour).  Every decision (stop, accept) is taken from
gathered numbers reduced with ``math.fsum`` — exactly rounded, so every agent takes the same one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from swarmpose.gauss_newton.two_level.stages import Exchange, Exchanged, Gather, Gathered, Program
from swarmpose.pgo.linalg import NotPositiveDefiniteError, SparseCholesky
from swarmpose.pgo.linearise import BlockSystem
from swarmpose.problem.local_graph import LocalGraph

# A solve stops when its last CG_WINDOW iterations lowered the quadratic model by at most
# CG_RELATIVE of what the solve has lowered it so far (or an absolute amount the caller gives).
CG_RELATIVE = 1e-8
CG_WINDOW = 5
CG_MAX_ITERATIONS = 2000
# Coarse modes: each agent keeps its modes with λ < MODE_THRESHOLD, computing first
# ⌈COARSE_FIRST / K⌉ of them and at most min(⌈COARSE_MOST / K⌉, MODES_MOST) (K agents).  The cap:
# the eigensolve and E's block rows grow like m², which outweighs the hops saved beyond it
# (measured in docs/distributed.md, "The two-level method").
MODE_THRESHOLD = 1e-2
COARSE_FIRST = 320
COARSE_MOST = 1280
MODES_MOST = 80
# Blocks up to this many unknowns get their coarse modes from a dense generalized eigensolver.
DENSE_MODES_LIMIT = 3000
# Shift of the sparse eigensolver (eigenvalues of (N_A, H_AA) lie in [0, 1]).
SHIFT = -1e-3


@dataclass(frozen=True)
class Layout:
    """How an agent's free unknowns map onto its poses: ``block`` unknowns per free own pose.

    Vectors are ``(n_own, w)`` arrays, pose-major over the agent's free own poses (the anchor,
    pose 0, is not an unknown); separator rows are ``(s, block·w)`` over ``local.sends`` ∪ (sorted),
    with zeros for a held pose."""

    local: LocalGraph
    free: np.ndarray  # (k,) own poses that move
    block: int

    @property
    def size(self) -> int:
        return int(self.free.sum()) * self.block

    @cached_property
    def separator_ids(self) -> np.ndarray:
        """Own poses some neighbour agent needs (sorted): the rows every exchange carries."""
        sends = list(self.local.sends.values())
        return np.unique(np.concatenate(sends)) if sends else np.zeros(0, dtype=np.int64)

    @cached_property
    def separator_slots(self) -> np.ndarray:
        """Positions of :attr:`separator_ids` among the agent's own poses."""
        return self.local.own_slots(self.separator_ids)

    def separator_rows(self, vector: np.ndarray) -> np.ndarray:
        """The rows of ``vector`` ``(size, w)`` for the separator poses, ``(s, block·w)``."""
        w = vector.shape[1]
        full = np.zeros((self.local.k, self.block, w))
        full[self.free] = vector.reshape(int(self.free.sum()), self.block, w)
        return full[self.separator_slots].reshape(self.separator_ids.size, self.block * w)

    def foreign_vector(self, received: dict[int, tuple[np.ndarray, np.ndarray]], w: int) -> np.ndarray:
        """The neighbours' separator rows placed on the foreign unknowns, ``(q·block, w)``."""
        out = np.zeros((self.local.q, self.block * w))
        for slots, rows in received.values():
            out[slots] = rows
        return out.reshape(self.local.q * self.block, w)


@dataclass(frozen=True)
class LocalSystem:
    """An agent's rows of the team's normal matrix H: ``own`` (own × own), ``cross`` (own ×
    foreign, foreign pose-major with ``block`` columns each), ``internal`` (N_A: own × own, the
    internal measurements only)."""

    own: sp.csr_matrix
    cross: sp.csr_matrix
    internal: sp.csr_matrix


class SystemBuilder:
    """Assembles :class:`LocalSystem` and gradients for one block size; patterns built once."""

    def __init__(self, layout: Layout) -> None:
        local, g = layout.local, layout.local.graph
        self.layout = layout
        mask = np.concatenate([layout.free, np.ones(local.q, dtype=bool)])
        self._n_own = layout.size
        self._all = BlockSystem(g.n, g.i, g.j, mask, layout.block)
        self._internal_edges = (g.i < local.k) & (g.j < local.k)
        own_mask = np.concatenate([layout.free, np.zeros(local.q, dtype=bool)])
        self._inside = BlockSystem(g.n, g.i[self._internal_edges], g.j[self._internal_edges], own_mask, layout.block)

    def system(self, jacobian: np.ndarray, weight: np.ndarray) -> LocalSystem:
        H = self._all.hessian(jacobian, weight)
        n = self._n_own
        inside = self._internal_edges
        return LocalSystem(own=H[:n, :n].tocsr(), cross=H[:n, n:].tocsr(),
                           internal=self._inside.hessian(jacobian[inside], weight[inside]))

    def gradient(self, jacobian: np.ndarray, weight: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """The agent's rows of the team's gradient, ``(size, w)``."""
        g = self._all.gradient(jacobian, weight, residual if residual.ndim == 3 else residual[:, :, None])
        return g[: self._n_own]


def coarse_modes(system: LocalSystem, first: int, most: int, threshold: float = MODE_THRESHOLD) -> np.ndarray:
    """``Z_A``: the lowest eigenvectors of ``N_A v = λ H_AA v``, H_AA-orthonormal, ``(size, m_A)``:
    the ``first`` lowest, and beyond them every one with λ < ``threshold`` (GenEO's selection: the
    two-level condition number grows like 1/threshold), up to ``most``.

    0 ≼ N_A ≼ H_AA, so λ ∈ [0, 1] whatever the units.  At the optimum in 16 blocks 52–60 modes an
    agent are below 1e-2 on parking-garage, 12–18 on torus3D, 5–10 on sphere2500: the threshold
    only grows garage's coarse space (16 agents: 6620 → 2178 hops, 8: 3629 → 1835); keeping only
    the modes below it would cost the others hops (sphere2500/16: 2509 → 4729)."""
    n = system.own.shape[0]
    m = min(first, most, n)
    while True:
        values, vectors = _lowest_modes(system, m)
        if m == min(most, n) or values.size == 0 or values[-1] >= threshold:
            keep = max(min(first, n), int(np.count_nonzero(values < threshold)))
            return vectors[:, :keep]
        m = min(2 * m, most, n)


def _lowest_modes(system: LocalSystem, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The m lowest eigenpairs of ``(N_A, H_AA)``, ascending.

    Dense (LAPACK) up to :data:`DENSE_MODES_LIMIT` unknowns.  Beyond, shift-invert Lanczos
    (ARPACK) about σ = −10⁻³: ``N_A − σH_AA`` is positive definite although N_A is singular.
    (Plain Lanczos for the largest μ = 1 − λ of ``(H_AA − N_A, H_AA)`` missed two of the six
    rigid-motion modes, an eigenvalue of multiplicity six, in one run of three; shift-invert
    found all of them.)"""
    n = system.own.shape[0]
    if m == 0:
        return np.zeros(0), np.zeros((n, 0))
    if n <= DENSE_MODES_LIMIT or m >= n - 1:
        return sla.eigh(system.internal.toarray(), system.own.toarray(), subset_by_index=[0, m - 1])
    start = np.random.default_rng(0).normal(size=n)  # fixed: every run computes the same modes
    values, vectors = spla.eigsh(system.internal.tocsc(), k=m, M=system.own.tocsc(), sigma=SHIFT, which="LM",
                                 v0=start)
    order = np.argsort(values)
    return values[order], vectors[:, order]


@dataclass(frozen=True)
class Coarse:
    """The coarse space: this agent's ``Z_A``, its column offset in the team's coarse vector, the
    Cholesky factor of E (every agent holds the same E) and every agent's number of modes."""

    Z: np.ndarray
    offset: int
    factor: tuple[np.ndarray, bool] | None
    sizes: dict[int, int]  # m of every agent

    def solve(self, c: np.ndarray) -> np.ndarray:
        return sla.cho_solve(self.factor, c) if self.factor is not None else np.zeros_like(c)


def coarse_space(layout: Layout, system: LocalSystem, team: list[int], first: int, most: int) -> Program[Coarse]:
    """Build the coarse space (two communication stages): exchange the separator rows of Z,
    form this agent's block row of E, gather every agent's block row, assemble and factorise E."""
    local = layout.local
    Z = coarse_modes(system, first, most)
    received: Exchanged = yield Exchange(layout.separator_rows(Z), same_width=False)
    blocks = [Z.T @ (system.own @ Z)]
    columns = layout.block
    for b in local.neighbours:
        slots, rows = received[b]
        Zb = rows.reshape(len(slots) * layout.block, rows.shape[1] // layout.block)
        cols = (slots[:, None] * columns + np.arange(columns)).ravel()
        blocks.append(Z.T @ (system.cross[:, cols] @ Zb))
    header = [float(Z.shape[1]), float(len(local.neighbours)), *map(float, local.neighbours)]
    rows_of_all: Gathered = yield Gather(np.concatenate([header, *(blk.ravel() for blk in blocks)]))
    sizes = {a: int(v[0]) for a, v in zip(team, rows_of_all, strict=True)}
    _check_coarse_rows(team, rows_of_all, sizes)
    offsets = dict(zip(team, np.cumsum([0] + [sizes[a] for a in team])[:-1].tolist(), strict=True))
    total = sum(sizes.values())
    E = np.zeros((total, total))
    for a, v in zip(team, rows_of_all, strict=True):
        deg = int(v[1])
        peers = [a] + [int(x) for x in v[2: 2 + deg]]
        at = 2 + deg
        for b in peers:
            count = sizes[a] * sizes[b]
            E[offsets[a]: offsets[a] + sizes[a], offsets[b]: offsets[b] + sizes[b]] = v[at: at + count].reshape(
                sizes[a], sizes[b])
            at += count
    E = 0.5 * (E + E.T)
    factor = sla.cho_factor(E) if total else None
    return Coarse(Z=Z, offset=offsets[local.agent], factor=factor, sizes=sizes)


def _check_coarse_rows(team: list[int], rows_of_all: list[np.ndarray], sizes: dict[int, int]) -> None:
    """The gathered block rows of E must fit together (sizes, peers in the team, lengths)."""
    members = set(team)
    for a, v in zip(team, rows_of_all, strict=True):
        if v.size < 2 or v[0] != sizes[a] or sizes[a] < 0 or v[1] != int(v[1]) or v[1] < 0 or v.size < 2 + int(v[1]):
            raise ValueError(f"agent {a}'s coarse block row has a malformed header")
        peers = v[2: 2 + int(v[1])]
        if not set(peers.tolist()) <= members or np.any(peers != np.round(peers)):
            raise ValueError(f"agent {a}'s coarse block row names agents outside the team")
        expected = 2 + peers.size + sizes[a] * (sizes[a] + sum(sizes[int(b)] for b in peers))
        if v.size != expected:
            raise ValueError(f"agent {a}'s coarse block row has {v.size} numbers, expected {expected}")


class BlockSolver:
    """``H_AA⁻¹`` of the agent's block (CHOLMOD, symbolic analysis once, refactorised per system).

    H_AA is positive definite in a connected team (every group of own poses meets a foreign pose
    or the anchor, :func:`swarmpose.problem.local_graph.build_local_graph`).  Should rounding make a pivot
    non-positive, a ridge of 1e-12·max|H_AA| is added: D⁻¹ is only the preconditioner, and any
    symmetric positive definite one leaves CG's solution exact.
    """

    def __init__(self) -> None:
        self._factor: SparseCholesky | None = None

    def factorise(self, own: sp.csr_matrix) -> None:
        if own.shape[0] == 0:
            self._factor = None
            return
        try:
            self._factor = SparseCholesky(own) if self._factor is None else self._factor.refactor(own)
        except NotPositiveDefiniteError:
            ridge = sp.identity(own.shape[0], format="csr") * (1e-12 * abs(own).max())
            self._factor = SparseCholesky((own + ridge).tocsr())

    def solve(self, r: np.ndarray) -> np.ndarray:
        return self._factor.solve(r) if self._factor is not None else np.zeros_like(r)


def pcg(layout: Layout, system: LocalSystem, block: BlockSolver, coarse: Coarse, rhs: np.ndarray,
        absolute: float = 0.0, relative: float = CG_RELATIVE,
        max_iterations: int = CG_MAX_ITERATIONS) -> Program[tuple[np.ndarray, int]]:
    """Solve ``H x = rhs`` (the agent's rows ``rhs (size, w)``, w columns at once) by conjugate
    gradients with M⁻¹ = D⁻¹ + Z E⁻¹ Zᵀ; returns the agent's rows of x and the iteration count.

    Chronopoulos–Gear ordering, so that an iteration costs one exchange (the separator rows of
    the preconditioned residual z, for w = Hz) and one gather (rᵀz, zᵀw, zᵀq and Zᵀw from every
    agent): the search direction's product follows from q ← w + βq, its coarse part from
    Zᵀq ← Zᵀw + βZᵀq, and pᵀq = zᵀw + 2β zᵀq + β² pᵀq (H symmetric); the coarse residual c = Zᵀr,
    gathered once, follows r.  Every agent then holds the same c, so E⁻¹c is the same everywhere.

    Stopping.  Iteration k lowers the quadratic model by ``½α_k rᵀz`` (per column); the sum of the
    last ``CG_WINDOW`` of these estimates the energy of the error left (Hestenes–Stiefel).  The
    solve stops when, for every column, it is ≤ ``max(relative·(decrease so far), absolute)`` —
    on fsum-reduced gathered numbers only, so every agent stops at the same iteration."""
    w = rhs.shape[1]
    x = np.zeros_like(rhs)
    r = rhs.copy()
    m = coarse.Z.shape[1]
    parts: Gathered = yield Gather((coarse.Z.T @ r).ravel(), size=lambda a: coarse.sizes[a] * w)
    c = np.concatenate([v.reshape(v.size // w, w) for v in parts])

    def preconditioned(r: np.ndarray) -> np.ndarray:
        return block.solve(r) + coarse.Z @ coarse.solve(c)[coarse.offset: coarse.offset + m]

    def total(values: list[np.ndarray], at: int) -> np.ndarray:
        return np.array([math.fsum(float(v[at + col]) for v in values) for col in range(w)])

    z = preconditioned(r)
    p, q, Cq = np.zeros_like(r), np.zeros_like(r), np.zeros_like(c)
    pq, rz_old = np.zeros(w), np.zeros(w)
    decreases: list[np.ndarray] = []
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        received: Exchanged = yield Exchange(layout.separator_rows(z))
        Hz = system.own @ z + system.cross @ layout.foreign_vector(received, w)
        parts = yield Gather(np.concatenate([np.sum(r * z, 0), np.sum(z * Hz, 0), np.sum(z * q, 0),
                                             (coarse.Z.T @ Hz).ravel()]), size=lambda a: (3 + coarse.sizes[a]) * w)
        rz, zw, zq = total(parts, 0), total(parts, w), total(parts, 2 * w)
        Cw = np.concatenate([v[3 * w:].reshape((v.size - 3 * w) // w, w) for v in parts])
        beta = np.divide(rz, rz_old, out=np.zeros(w), where=rz_old > 0)
        p, q, Cq = z + beta * p, Hz + beta * q, Cw + beta * Cq
        pq = zw + 2.0 * beta * zq + beta**2 * pq
        alpha = np.divide(rz, pq, out=np.zeros(w), where=pq > 0)
        x += alpha * p
        r -= alpha * q
        c = c - alpha * Cq
        decreases.append(0.5 * alpha * rz)
        done = np.sum(decreases, 0)
        recent = np.sum(decreases[-CG_WINDOW:], 0)
        if len(decreases) >= CG_WINDOW and np.all(recent <= np.maximum(relative * done, absolute)):
            break
        if np.all(rz <= 0):
            break
        z = preconditioned(r)
        rz_old = rz
    return x, iterations


class TeamSolver:
    """The team's solver for one family of systems (one block size): the agent's
    :class:`SystemBuilder`, its block factor, and the coarse space, built at the first solve and
    kept (a preconditioner only has to stay fixed within a solve)."""

    def __init__(self, layout: Layout, team: list[int], first: int, most: int) -> None:
        self.layout, self.team, self.first, self.most = layout, team, first, most
        self.builder = SystemBuilder(layout)
        self.block = BlockSolver()
        self.coarse: Coarse | None = None

    def solve(self, jacobian: np.ndarray, weight: np.ndarray, residual: np.ndarray,
              absolute: float = 0.0) -> Program[tuple[np.ndarray, int]]:
        """The agent's rows of the least-squares step ``−H⁻¹g`` of measurements with Jacobians
        ``(m, b', 2b)``, weights and residuals ``(m, b'[, w])``; returns ``(step (size, w), iterations)``."""
        system = self.builder.system(jacobian, weight)
        rhs = -self.builder.gradient(jacobian, weight, residual)
        self.block.factorise(system.own)
        if self.coarse is None:
            self.coarse = yield from coarse_space(self.layout, system, self.team, self.first, self.most)
        return (yield from pcg(self.layout, system, self.block, self.coarse, rhs, absolute=absolute))
