"""An agent's rows of the team's normal equations: which unknowns it owns (:class:`Layout`), its
blocks of H (:class:`LocalSystem`) and their assembly from its measurements (:class:`SystemBuilder`).

Every linear system of the two-level method — the chordal relaxation, the positions (13) and
each Gauss–Newton step of PS — is ``H x = −g`` over the free poses of the team.  No agent holds
H: agent A holds its rows, ``H_AA`` (own × own), ``H_A,foreign`` (own × the neighbours' separator
poses) and ``N_A`` (the Hessian of its internal measurements alone, for the coarse space,
:mod:`swarmpose.gauss_newton.two_level.coarse`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from swarmpose.pgo.linearise import BlockSystem
from swarmpose.problem.local_graph import LocalGraph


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

    def foreign_columns(self, slots: np.ndarray) -> np.ndarray:
        """Columns of ``LocalSystem.cross`` for the foreign poses at ``slots`` (``block`` each)."""
        return (np.asarray(slots, dtype=np.int64)[:, None] * self.block + np.arange(self.block)).ravel()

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
