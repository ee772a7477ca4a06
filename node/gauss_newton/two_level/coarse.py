"""The coarse space of the two-level preconditioner: each agent's softest internal modes and the
coarse operator ``E = ZᵀHZ`` that every agent holds.

Agent A's columns ``Z_A`` are the m lowest modes of ``N_A v = λ H_AA v`` (N_A: the Hessian of its
internal measurements only; H_AA its block of H), the error modes its block solve cannot see
because they are soft inside the block (GenEO's generalized eigenproblem).  For a vector x that
is H_AA-orthogonal in every block to the modes below τ, ``xᵀHx ≥ τ xᵀDx`` (D = blockdiag H_AA),
so deflating them bounds the condition number of the block-preconditioned system by ~2/τ.
Measured on garage in 4 and 16 blocks from an error dominated by the lowest modes: CG with D⁻¹
alone leaves 76–85 % of the energy after 5000 iterations (``docs/distributed.md``).

``E`` is dense, ``(Σ m_A)²`` (320–1280 unknowns); it is built for every system the team solves,
at the system's own linearisation point (deflated CG needs the E of the H it solves; garage's
second Gauss–Newton step then needs a fifth to a seventh of the iterations, ``docs/distributed.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from swarmpose.gauss_newton.two_level.stages import Exchange, Exchanged, Gather, Gathered, Program
from swarmpose.gauss_newton.two_level.system import Layout, LocalSystem

# Coarse modes: each agent keeps its modes with λ < MODE_THRESHOLD, computing first
# ⌈COARSE_FIRST / K⌉ of them and at most min(⌈COARSE_MOST / K⌉, MODES_MOST) (K agents).  The cap:
# the eigensolve and E's block rows grow like m², which outweighs the hops saved beyond it
# (measured in docs/distributed.md, "The two-level method").
MODE_THRESHOLD = 1e-2
COARSE_FIRST = 320
COARSE_MOST = 1280
MODES_MOST = 80
MODES_FRACTION = 4
# Blocks up to this many unknowns get their coarse modes from a dense generalized eigensolver.
# (LAPACK's subset eigensolver against ARPACK's shift-invert Lanczos for 80 modes, one thread:
# dense is faster at garage's 624-unknown blocks of 16 agents, slower at its 2490 of 4.)
DENSE_MODES_LIMIT = 1500
# Shift of the sparse eigensolver (eigenvalues of (N_A, H_AA) lie in [0, 1]).
SHIFT = -1e-3


def coarse_modes(system: LocalSystem, first: int, most: int, threshold: float = MODE_THRESHOLD) -> np.ndarray:
    """``Z_A``: the lowest eigenvectors of ``N_A v = λ H_AA v``, H_AA-orthonormal, ``(size, m_A)``:
    the ``first`` lowest, and beyond them every one with λ < ``threshold`` (GenEO's selection: the
    two-level condition number grows like 1/threshold), up to ``most``.

    0 ≼ N_A ≼ H_AA, so λ ∈ [0, 1] whatever the units.  At the optimum in 16 blocks 52–60 modes an
    agent are below 1e-2 on parking-garage, 12–18 on torus3D, 5–10 on sphere2500: the threshold
    only grows garage's coarse space (16 agents: 6620 → 2178 hops, 8: 3629 → 1835); keeping only
    the modes below it would cost the others hops (sphere2500/16: 2509 → 4729).  At most a
    ``MODES_FRACTION``-th of the block's unknowns: a coarse space the size of the block is the
    team's whole system gathered at every agent, at every build."""
    n = system.own.shape[0]
    most = min(most, n // MODES_FRACTION)
    first = min(first, most)
    m = first
    while True:
        values, vectors = _lowest_modes(system, m)
        if m == most or values.size == 0 or values[-1] >= threshold:
            keep = max(first, int(np.count_nonzero(values < threshold)))
            return vectors[:, :keep]
        m = min(2 * m, most)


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


def single(values: np.ndarray) -> np.ndarray:
    """``values`` rounded to float32 (and kept as float64): what a float32 exchange delivers, so
    that the sender computes with exactly the numbers its neighbours receive."""
    return np.asarray(values, dtype=np.float32).astype(np.float64)


@dataclass(frozen=True)
class Coarse:
    """The coarse space as agent A holds it: its ``Z_A`` and column offset in the team's coarse
    vector, the Cholesky factor of E (every agent holds the same E), every agent's number of modes,
    and A's rows of HZ: ``HZ (size, c)`` on the coarse unknowns ``columns (c,)`` — its own modes and
    its neighbours' (the only ones its rows of H touch)."""

    Z: np.ndarray
    offset: int
    factor: tuple[np.ndarray, bool] | None
    sizes: dict[int, int]  # m of every agent
    HZ: np.ndarray
    columns: np.ndarray

    def solve(self, c: np.ndarray) -> np.ndarray:
        """``E⁻¹c`` for the team's coarse vector(s) ``c (Σm, w)``."""
        return sla.cho_solve(self.factor, c) if self.factor is not None else np.zeros_like(c)

    def own(self, u: np.ndarray) -> np.ndarray:
        """This agent's rows of ``Z u``."""
        return self.Z @ u[self.offset: self.offset + self.Z.shape[1]]


def coarse_space(layout: Layout, system: LocalSystem, team: list[int], first: int, most: int,
                 precision: str = "double") -> Program[Coarse]:
    """Build the coarse space (two communication stages): exchange the separator rows of Z
    (float32 when ``precision`` is ``single``: Z is rounded first, every agent uses the rounded
    modes), form this agent's rows of HZ and its block row of E, gather the block rows —
    each pair of neighbours' block ``E_AB = E_BAᵀ`` once, from the lower id — and factorise E."""
    local = layout.local
    Z = coarse_modes(system, first, most)
    if precision == "single":
        Z = single(Z)
    received: Exchanged = yield Exchange(layout.separator_rows(Z), same_width=False, precision=precision)
    products = {local.agent: system.own @ Z}
    for b in local.neighbours:
        slots, rows = received[b]
        Zb = rows.reshape(len(slots) * layout.block, rows.shape[1] // layout.block)
        products[b] = system.cross[:, layout.foreign_columns(slots)] @ Zb
    peers = [b for b in local.neighbours if b > local.agent]
    header = [float(Z.shape[1]), float(len(peers)), *map(float, peers)]
    rows_of_all: Gathered = yield Gather(np.concatenate([header, *((Z.T @ products[b]).ravel()
                                                                   for b in [local.agent, *peers])]))
    sizes = {a: int(v[0]) for a, v in zip(team, rows_of_all, strict=True)}
    _check_coarse_rows(team, rows_of_all, sizes)
    offsets = dict(zip(team, np.cumsum([0] + [sizes[a] for a in team])[:-1].tolist(), strict=True))
    E = _assemble(team, rows_of_all, sizes, offsets)
    factor = sla.cho_factor(E) if E.size else None
    order = [local.agent, *local.neighbours]
    columns = np.concatenate([np.arange(offsets[a], offsets[a] + sizes[a]) for a in order]).astype(np.int64)
    return Coarse(Z=Z, offset=offsets[local.agent], factor=factor, sizes=sizes,
                  HZ=np.hstack([products[a] for a in order]), columns=columns)


def _assemble(team: list[int], rows_of_all: list[np.ndarray], sizes: dict[int, int],
              offsets: dict[int, int]) -> np.ndarray:
    """E from the gathered block rows: agent a's diagonal block and ``E_ab`` (b > a) with its transpose."""
    total = sum(sizes.values())
    E = np.zeros((total, total))
    for a, v in zip(team, rows_of_all, strict=True):
        deg = int(v[1])
        at = 2 + deg
        span_a = slice(offsets[a], offsets[a] + sizes[a])
        for n, b in enumerate([a] + [int(x) for x in v[2: 2 + deg]]):
            block = v[at: at + sizes[a] * sizes[b]].reshape(sizes[a], sizes[b])
            at += sizes[a] * sizes[b]
            span_b = slice(offsets[b], offsets[b] + sizes[b])
            if n == 0:
                E[span_a, span_a] = 0.5 * (block + block.T)
            else:
                E[span_a, span_b], E[span_b, span_a] = block, block.T
    return E


def _check_coarse_rows(team: list[int], rows_of_all: list[np.ndarray], sizes: dict[int, int]) -> None:
    """The gathered block rows of E must fit together: sizes, peers in the team listed once with
    ids above the sender's, lengths."""
    members = set(team)
    for a, v in zip(team, rows_of_all, strict=True):
        if v.size < 2 or v[0] != sizes[a] or sizes[a] < 0 or v[1] != int(v[1]) or v[1] < 0 or v.size < 2 + int(v[1]):
            raise ValueError(f"agent {a}'s coarse block row has a malformed header")
        peers = v[2: 2 + int(v[1])]
        if np.any(peers != np.round(peers)) or not set(peers.tolist()) <= members:
            raise ValueError(f"agent {a}'s coarse block row names agents outside the team")
        if np.any(peers <= a) or np.unique(peers).size != peers.size:
            raise ValueError(f"agent {a}'s coarse block row names a peer twice or one below it")
        expected = 2 + peers.size + sizes[a] * (sizes[a] + sum(sizes[int(b)] for b in peers))
        if v.size != expected:
            raise ValueError(f"agent {a}'s coarse block row has {v.size} numbers, expected {expected}")
