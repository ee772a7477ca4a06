"""TUM trajectory files: one pose a line, ``stamp tx ty tz qx qy qz qw`` (the format evo reads)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmpose.geometry import so2, so3
from swarmpose.problem.graph import PoseGraph


def write_tum(path: str | Path, graph: PoseGraph, t: np.ndarray, R: np.ndarray) -> None:
    """TUM trajectory ``index tx ty tz qx qy qz qw`` (index = vertex id; 2-D poses at z = 0)."""
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    if graph.dimension == 3:
        xyz, q = t, so3.to_quaternion(R)
    else:
        half = 0.5 * so2.log(R)
        xyz = np.column_stack([t, np.zeros(graph.n)])
        q = np.column_stack([np.zeros((graph.n, 2)), np.sin(half), np.cos(half)])
    rows = np.column_stack([xyz, q])
    lines = [f"{ids[k]} " + " ".join(repr(float(v)) for v in rows[k]) for k in range(graph.n)]
    Path(path).write_text("\n".join(lines) + "\n")
