"""Typed reading of parsed JSON documents, raising one-line errors that name the file and the field."""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmpose.errors import GeometryError, InputError, shown
from swarmpose.geometry import rotation

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


class Fields:
    """Typed access to a JSON document that raises :class:`InputError` naming the field."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> InputError:
        return InputError(self.path, None, f"{where}: {what}")

    def integer(self, value: Any, where: str, low: int | None = None, high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {type(value).__name__}")
        if not INT64_MIN <= value <= INT64_MAX:  # ids and counts go into int64 arrays
            raise self.fail(where, f"{shown(value)} is out of range (a 64-bit integer)")
        if (low is not None and value < low) or (high is not None and value > high):
            if low is not None and high is not None:
                allowed = f"[{low}, {high}]"
            else:
                allowed = f"(must be ≥ {low})" if low is not None else f"(must be ≤ {high})"
            raise self.fail(where, f"{value} is out of range {allowed}")
        return value

    def array(self, value: Any, where: str, shape: tuple[int, ...]) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.fail(where, f"expected numbers of shape {shape}") from None
        except OverflowError:
            raise self.fail(where, "has an integer too large for a float") from None
        if arr.shape != shape:
            raise self.fail(where, f"has shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(where, "has a NaN or infinite entry")
        return arr

    def rotation(self, value: Any, where: str, d: int) -> np.ndarray:
        R = self.array(value, where, (d, d))
        try:
            rotation.check(R, "matrix")
        except GeometryError as exc:
            raise self.fail(where, str(exc)) from None
        return R

    def rotation_vector(self, value: Any, where: str, rd: int) -> np.ndarray:
        """A rotation vector ``x`` (``R = exp([x]×)``, radians; ``rd`` entries) whose norm is a finite
        float: beyond that the angle overflows to infinity in ``exp``, whose sine is undefined."""
        x = self.array(value, where, (rd,))
        with np.errstate(over="ignore"):
            angle = float(np.linalg.norm(x))
        if not np.isfinite(angle):
            raise self.fail(where, "is a rotation vector whose angle overflows a float")
        return x

    def weight(self, value: Any, where: str) -> float:
        """A positive finite number (an SE-Sync weight κ or τ)."""
        w = self.array(value, where, ())
        if w <= 0:
            raise self.fail(where, "must be positive")
        return float(w)

    def listing(self, doc: dict[str, Any], key: str, length: int | None = None, where: str | None = None) -> list[Any]:
        """``doc[key]``, a list (of ``length`` entries); errors name ``where`` (default: the key)."""
        value = doc.get(key)
        where = key if where is None else where
        if not isinstance(value, list):
            raise self.fail(where, f"expected a list, got {type(value).__name__}")
        if length is not None and len(value) != length:
            raise self.fail(where, f"has {len(value)} entries, expected {length}")
        return value

    def mapping(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, "expected an object")
        return value

    def string(self, doc: dict[str, Any], key: str, default: str = "") -> str:
        value = doc.get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, "expected a string")
        return value
