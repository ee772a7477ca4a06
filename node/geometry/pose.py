"""Rigid-body poses ``(t, R)`` in SE(2) or SE(3), batched over leading axes.

A pose maps body coordinates to the global frame: ``p_global = R·p_body + t``.  The
relative pose of j seen from i is ``(R_iᵀ(t_j − t_i), R_iᵀR_j)`` (consensus paper §II,
and g2o's convention).  The Gauss–Newton paper writes the relative rotation as
``Z_i^j = R_jᵀR_i``, the transpose of this ``R_ij``; conversion happens in the solvers.
"""

from __future__ import annotations

import numpy as np


def _T(R: np.ndarray) -> np.ndarray:
    return np.swapaxes(R, -1, -2)


def compose(t1: np.ndarray, R1: np.ndarray, t2: np.ndarray, R2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t1, R1) ∘ (t2, R2) = (t1 + R1·t2, R1·R2)``."""
    return t1 + np.einsum("...ij,...j->...i", R1, t2), R1 @ R2


def inverse(t: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t, R)⁻¹ = (−Rᵀ·t, Rᵀ)``."""
    Rt = _T(R)
    return -np.einsum("...ij,...j->...i", Rt, t), Rt


def relative(ti: np.ndarray, Ri: np.ndarray, tj: np.ndarray, Rj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative pose of j in i's frame: ``(R_iᵀ(t_j − t_i), R_iᵀR_j)``."""
    Rit = _T(Ri)
    return np.einsum("...ij,...j->...i", Rit, tj - ti), Rit @ Rj
