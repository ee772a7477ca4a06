"""Edge information matrices in g2o's order, from either family's entries, and the SE-Sync weights.

Every reader gives the information in g2o's order — 3-D ``[x y z qx qy qz]`` (6×6), 2-D
``[x y θ]`` (3×3) — so that the SE-Sync weights and the full-information objective mean the
same thing whatever the file's family:

* g2o: the upper triangle, row-major, as written;
* TORO 2-D: the entries ``I11 I12 I22 I33 I13 I23`` are put in their places (GTSAM's
  ``NoiseFormatTORO``); the angle is the same θ as g2o's;
* TORO 3-D: the upper triangle, row-major, on ``[x y z roll pitch yaw]``.  For the small error
  rotation the three angles are its rotation vector ω, and g2o's quaternion-vector error is
  ``ω/2`` (so is swarmpose's ``½·s(·)``, :mod:`swarmpose.pgo.cost`), so the rotation rows and
  columns are doubled: ``I = S·I_toro·S`` with ``S = diag(1, 1, 1, 2, 2, 2)`` (rotation block ×4,
  cross blocks ×2).

Weights (SE-Sync convention, ``../shared/datasets/README.md``): 3-D ``τ = 3/tr(I_tt⁻¹)``,
``κ = 3/(2·tr(I_RR⁻¹))`` with I_tt, I_RR the translation and quaternion-vector diagonal blocks
(cross blocks ignored); 2-D ``τ = 2/tr(I_tt⁻¹)``, ``κ = I_θθ``.  They need only these blocks to
be invertible and the weights to come out positive and finite — the whole matrix need not be
positive definite (SE-Sync's ``cubicle`` has 5021 indefinite 6×6 matrices with positive τ, κ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmpose.errors import InputError

_TORO2 = np.array([[0, 1, 4], [1, 2, 5], [4, 5, 3]])  # 3×3 position → index of I11 I12 I22 I33 I13 I23
EULER_SCALE = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])  # S of the module docstring


def from_upper(flat: np.ndarray, size: int) -> np.ndarray:
    """``(m, size, size)`` symmetric matrices of ``(m, size(size+1)/2)`` row-major upper triangles."""
    rows, cols = np.triu_indices(size)
    info = np.zeros((flat.shape[0], size, size))
    info[:, rows, cols] = flat
    info[:, cols, rows] = flat
    return info


def from_toro2(flat: np.ndarray) -> np.ndarray:
    """``(m, 3, 3)`` g2o-order matrices of TORO's ``I11 I12 I22 I33 I13 I23``."""
    return np.ascontiguousarray(flat[:, _TORO2])


def from_toro3(flat: np.ndarray) -> np.ndarray:
    """``(m, 6, 6)`` g2o-order matrices of TORO's upper triangles on ``[x y z roll pitch yaw]``."""
    return from_upper(flat, 6) * EULER_SCALE[:, None] * EULER_SCALE[None, :]


def to_upper(info: np.ndarray) -> np.ndarray:
    """The row-major upper triangles of ``(m, size, size)`` matrices (inverse of :func:`from_upper`)."""
    rows, cols = np.triu_indices(info.shape[-1])
    return info[:, rows, cols]


def _trace_of_inverse(blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``tr(B⁻¹)`` of every block (NaN where singular) and which are singular: an eigenvalue
    within ``size·eps·max|λ|`` of zero (numpy's rank tolerance)."""
    magnitudes = np.abs(np.linalg.eigvalsh(blocks))
    with np.errstate(over="ignore", invalid="ignore"):  # entries near the float limit: singular, or no weight
        singular = magnitudes.min(axis=1) <= magnitudes.max(axis=1) * blocks.shape[-1] * np.finfo(np.float64).eps
        trace = np.full(len(blocks), np.nan)
        if (~singular).any():
            trace[~singular] = np.trace(np.linalg.inv(blocks[~singular]), axis1=1, axis2=2)
    return trace, singular


@dataclass(frozen=True)
class _Weight:
    """One weight of an edge family, for its messages: which part, symbol, formula, and the quantity shown."""

    part: str
    symbol: str
    formula: str
    quantity: str
    block: str | None  # the block that must be invertible (None: κ = I_θθ needs no inverse)


_WEIGHTS = {
    3: (_Weight("translation", "τ", "3/tr(I_tt⁻¹)", "tr(I_tt⁻¹)", "I_tt"),
        _Weight("rotation", "κ", "3/(2·tr(I_RR⁻¹))", "tr(I_RR⁻¹)", "I_RR")),
    2: (_Weight("translation", "τ", "2/tr(I_tt⁻¹)", "tr(I_tt⁻¹)", "I_tt"),
        _Weight("rotation", "κ", "I_θθ", "I_θθ", None)),
}


def sesync_weights(path: str, linenos: list[int], info: np.ndarray, dimension: int, tag: str,
                   note: str = "") -> tuple[np.ndarray, np.ndarray]:
    """``(kappa, tau)`` of g2o-order information matrices, or :class:`InputError` at the first edge
    whose block is singular or whose weight is not positive and finite (``note`` ends the message)."""
    d = dimension
    t_trace, t_singular = _trace_of_inverse(info[:, :d, :d])
    if d == 3:
        r_quantity, r_singular = _trace_of_inverse(info[:, 3:, 3:])
    else:
        r_quantity, r_singular = info[:, 2, 2].copy(), np.zeros(len(info), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = float(d) / t_trace
        kappa = 3.0 / (2.0 * r_quantity) if d == 3 else r_quantity
    checks: list[tuple[np.ndarray, _Weight, np.ndarray | None]] = []
    for weight, value, quantity, singular in zip(_WEIGHTS[d], (tau, kappa), (t_trace, r_quantity),
                                                 (t_singular, r_singular), strict=True):
        checks += [(singular, weight, None), (~singular & ~(np.isfinite(value) & (value > 0.0)), weight, quantity)]
    bad = np.any([mask for mask, _, _ in checks], axis=0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        _, weight, shown = next(check for check in checks if check[0][k])
        if shown is None:
            what = f"block {weight.block} is singular: no SE-Sync weight {weight.symbol} = {weight.formula}"
        else:
            what = (f"gives no positive finite SE-Sync weight {weight.symbol} = {weight.formula} "
                    f"({weight.quantity} = {shown[k]:.6g})")
        raise InputError(path, linenos[k], f"{tag} {weight.part} information {what}{note}")
    return kappa, tau
