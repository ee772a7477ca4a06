"""Distributed chordal initialisation: block Gauss–Seidel / SOR / Jacobi sweeps of the chordal systems.

The centralized initialisation (:mod:`swarmpose.pgo.chordal`) solves two linear least-squares problems:

1. rotations relaxed to ℝ^{d×d} (Martinec–Pajdla): ``min Σ_k κ_k‖X_j − R̃_kᵀX_i‖²_F`` over
   ``X_v = M_vᵀ`` with pose 0 held, then each ``M_v`` projected onto SO(d);
2. positions (13) for those rotations: ``min Σ_k τ_k‖t_j − t_i − R_it̃_k‖²``.

Pose 0 is held in the relaxation only (without it the minimiser is X = 0); the positions' gauge,
a common shift, stays free (:mod:`swarmpose.problem.local_graph`).  The unknowns split by agent, so — as DGS
(Choudhary et al., 2017) does with its linearised chordal problem — each agent solves its own
block exactly with the neighbours' latest values held: a sparse Cholesky factorisation of its
block, computed once, since the matrices do not change between sweeps.  An update moves the block
by ``scale·(x_block − x)``:

* serial updates with current values (``scale`` = ω ∈ (0, 2)) are block Gauss–Seidel (ω = 1) or
  block SOR, which converge to the centralized solution for every SPD (and consistent positive
  semidefinite) system — the fixed point is the same normal equations';
* synchronous updates are block Jacobi.  Every measurement couples at most two blocks, so
  ``H ≼ 2·blockdiag(H)`` and the iteration's eigenvalues ``1 − scale·λ(D⁻¹H)`` lie in [−1, 1)
  for scale = 1 — a bipartite mode (λ = 2) never decays — and in [0, 1) for scale = ½;
* asynchronous updates with stale values converge for scale ≤ 1, not for ω > 1
  (``docs/distributed.md``).

Messages carry ``M`` of the separator poses during the rotation phase (the unprojected blocks:
projecting before the sweeps converge would change the fixed point) and ``(t, R)`` with projected
rotations afterwards.  Changes are scale-free: the RMS entry change of M (a rotation's entries
are O(1)), the RMS position change over the RMS measured translation length.
"""

from __future__ import annotations

import numpy as np

from swarmpose.geometry.rotation import project
from swarmpose.pgo.chordal import positions
from swarmpose.pgo.laplacian import LaplacianSystem
from swarmpose.pgo.linalg import SparseCholesky
from swarmpose.pgo.linearise import BlockSystem
from swarmpose.problem.local_graph import LocalGraph


class DistributedChordal:
    """Agent A's chordal-initialisation state: relaxed rotations ``M (k, d, d)``, then ``R``, ``t``.

    :meth:`rotation_step` takes the neighbours' ``M`` (``(q, d, d)``, aligned with
    ``local.foreign``); :meth:`finish_rotations` projects; :meth:`translation_step` takes their
    ``t (q, d)`` and projected ``R (q, d, d)``.  Each step returns the scale-free change of the block.
    """

    def __init__(self, local: LocalGraph, t: np.ndarray, R: np.ndarray) -> None:
        self.local = local
        d, g = local.dimension, local.graph
        self.M = np.array(R, dtype=np.float64, copy=True).reshape(local.k, d, d)
        self.R: np.ndarray | None = None
        self.t = np.array(t, dtype=np.float64, copy=True).reshape(local.k, d)
        self._free = local.free(anchor=True)
        self._moving = self._free[: local.k]
        self._free_t = local.free(anchor=False)
        self._moving_t = self._free_t[: local.k]
        Rt = np.swapaxes(g.R, 1, 2)
        self._jacobian = np.concatenate([-Rt, np.broadcast_to(np.eye(d), (g.m, d, d))], axis=2)  # ∂/∂[X_i, X_j]
        self._weight = g.kappa[:, None, None] * np.eye(d)
        self._rotations: tuple[BlockSystem, SparseCholesky] | None = None
        self._positions: LaplacianSystem | None = None
        lengths = np.einsum("ka,ka->k", g.t, g.t)
        self._length = float(np.sqrt(lengths.mean())) if lengths.size and lengths.mean() > 0 else 1.0

    def rotation_step(self, foreign_M: np.ndarray, scale: float = 1.0) -> float:
        """Solve the chordal block of the agent's poses with the foreign ``M`` held; RMS entry change."""
        if not self._moving.any():
            return 0.0
        d, g = self.local.dimension, self.local.graph
        if self._rotations is None:
            system = BlockSystem(g.n, g.i, g.j, self._free, d)
            self._rotations = system, SparseCholesky(system.hessian(self._jacobian, self._weight))
        system, factor = self._rotations
        held = np.concatenate([self.M, np.asarray(foreign_M, dtype=np.float64).reshape(-1, d, d)])
        held[self._free] = 0.0
        X_held = np.swapaxes(held, 1, 2)
        # Residual X_j − R̃ᵀX_i at X_free = 0: only the held ends (d right-hand sides).
        residual = X_held[g.j] - np.swapaxes(g.R, 1, 2) @ X_held[g.i]
        X = -factor.solve(system.gradient(self._jacobian, self._weight, residual))
        target = np.swapaxes(X.reshape(-1, d, d), 1, 2)
        change = scale * (target - self.M[self._moving])
        self.M[self._moving] += change
        return float(np.sqrt(np.mean(change**2)))

    def finish_rotations(self) -> np.ndarray:
        """Project the relaxed blocks onto SO(d) (the anchor keeps its rotation); returns ``R``."""
        self.R = self.M.copy()
        self.R[self._moving] = project(self.M[self._moving])
        return self.R

    def translation_step(self, foreign_t: np.ndarray, foreign_R: np.ndarray, scale: float = 1.0) -> float:
        """Positions (13) of the agent's poses with the foreign ``(t, R)`` held; RMS change / length."""
        if self.R is None:
            raise RuntimeError("finish_rotations() must run before translation_step()")
        if not self._moving_t.any():
            return 0.0
        d, g = self.local.dimension, self.local.graph
        if self._positions is None:
            self._positions = LaplacianSystem(g.n, g.i, g.j, g.tau, self._free_t)
        t_all = np.concatenate([self.t, np.asarray(foreign_t, dtype=np.float64).reshape(-1, d)])
        R_all = np.concatenate([self.R, np.asarray(foreign_R, dtype=np.float64).reshape(-1, d, d)])
        target = positions(g, R_all, t_all, self._free_t, self._positions)[: self.local.k]
        change = scale * (target - self.t)
        self.t = self.t + change
        return float(np.sqrt(np.mean(np.einsum("ka,ka->k", change, change)))) / self._length
