"""Reading and writing g2o pose-graph files (SE(3) and SE(2)).

Supported lines: ``VERTEX_SE3:QUAT id x y z qx qy qz qw``,
``EDGE_SE3:QUAT i j x y z qx qy qz qw`` + 21 upper-triangular information entries
(row-major, order ``[x y z qx qy qz]``), ``VERTEX_SE2 id x y θ``,
``EDGE_SE2 i j dx dy dθ I11 I12 I13 I22 I23 I33``, ``FIX id ...``, ``#`` comments and
blank lines.  Every malformed line raises :class:`InputError` ``FILE:LINE: what``.

Weights follow the SE-Sync convention (``../shared/datasets/README.md``): for SE(3),
``τ = 3 / tr(I_tt⁻¹)`` and ``κ = 3 / (2·tr(I_RR⁻¹))`` with I_tt, I_RR the translation and
quaternion-vector diagonal blocks (cross blocks ignored); for SE(2), ``τ = 2 / tr(I_tt⁻¹)``
and ``κ = I_θθ``.  The cost is then ``Σ κ‖R_j − R_i R̃_ij‖²_F + τ‖t_j − t_i − R_i t̃_ij‖²``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmpose.errors import GeometryError, InputError
from swarmpose.files import write_atomically
from swarmpose.geometry import so2, so3
from swarmpose.problem.graph import PoseGraph

VERTEX3, EDGE3, VERTEX2, EDGE2, FIX = "VERTEX_SE3:QUAT", "EDGE_SE3:QUAT", "VERTEX_SE2", "EDGE_SE2", "FIX"
FIELDS = {VERTEX3: 9, EDGE3: 31, VERTEX2: 5, EDGE2: 12}
DIMENSION = {VERTEX3: 3, EDGE3: 3, VERTEX2: 2, EDGE2: 2}
_TRIU6 = np.triu_indices(6)
_TRIU3 = np.triu_indices(3)
# Names of the fields after the tag, numbered from 1 in error messages (as in "has N fields").
FIELD_NAMES = {
    VERTEX3: ["id", "x", "y", "z", "qx", "qy", "qz", "qw"],
    EDGE3: ["i", "j", "x", "y", "z", "qx", "qy", "qz", "qw"]
    + [f"I{r + 1}{c + 1}" for r, c in zip(*_TRIU6, strict=True)],
    VERTEX2: ["id", "x", "y", "theta"],
    EDGE2: ["i", "j", "dx", "dy", "dtheta"] + [f"I{r + 1}{c + 1}" for r, c in zip(*_TRIU3, strict=True)],
}


def _parse_block(path: str, linenos: list[int], rows: list[list[str]], tag: str) -> np.ndarray:
    """Parse the numeric fields of all lines of one tag; on failure name the first bad line."""
    try:
        values = np.array(rows, dtype=np.float64)
    except ValueError:
        for lineno, row in zip(linenos, rows, strict=True):
            for field_index, token in enumerate(row):
                try:
                    float(token)
                except ValueError:
                    raise InputError(path, lineno,
                                     f"{tag} field {_field(tag, field_index)} is not a number: {token!r}") from None
        raise  # pragma: no cover - np.array failed although every token parses
    bad = ~np.isfinite(values)
    if bad.any():
        first = int(np.flatnonzero(bad.any(axis=1))[0])
        col = int(np.flatnonzero(bad[first])[0])
        raise InputError(path, linenos[first], f"{tag} field {_field(tag, col)} is not finite: {rows[first][col]!r}")
    return values


def _field(tag: str, index: int) -> str:
    """``'4 (y)'`` for the 0-based ``index`` of a field after the tag."""
    return f"{index + 1} ({FIELD_NAMES[tag][index]})"


def _integer_ids(path: str, linenos: list[int], values: np.ndarray, tag: str, what: str) -> np.ndarray:
    ids = values.astype(np.int64)
    bad = (ids != values) | (values < 0)
    if bad.any():
        bad = bad.reshape(len(values), -1)
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        value = float(values.reshape(len(values), -1)[k][bad[k]][0])
        raise InputError(path, linenos[k], f"{tag} {what} must be a non-negative integer, got {value:g}")
    return ids


def _unpack_information(flat: np.ndarray, size: int) -> np.ndarray:
    triu = _TRIU6 if size == 6 else _TRIU3
    info = np.zeros((flat.shape[0], size, size))
    info[:, triu[0], triu[1]] = flat
    info[:, triu[1], triu[0]] = flat
    return info


def _check_positive_definite(path: str, linenos: list[int], info: np.ndarray, tag: str) -> None:
    eig = np.linalg.eigvalsh(info)
    bad = eig[:, 0] <= 0.0
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(path, linenos[k], f"{tag} information matrix is not positive definite "
                                           f"(smallest eigenvalue {eig[k, 0]:.3g})")


@dataclass
class _Tagged:
    """The lines of one tag: their numbers and their fields after the tag."""

    linenos: list[int] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)


def _read_text(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise InputError(path, None, f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(path, None, "not a text file") from None


def _scan(path: str, text: str) -> tuple[dict[str, _Tagged], list[tuple[int, list[str]]], int]:
    """Every line grouped by tag (field counts and dimension checked), the FIX lines, the dimension."""
    groups = {tag: _Tagged() for tag in FIELDS}
    fixed: list[tuple[int, list[str]]] = []
    dimension: int | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        tag = tokens[0]
        if tag == FIX:
            if len(tokens) < 2:
                raise InputError(path, lineno, "FIX needs at least one vertex id")
            fixed.append((lineno, tokens[1:]))
            continue
        if tag not in FIELDS:
            raise InputError(path, lineno, f"unknown tag {tag!r} (supported: {', '.join(FIELDS)}, FIX)")
        if len(tokens) != FIELDS[tag]:
            raise InputError(path, lineno, f"{tag} has {len(tokens) - 1} fields, expected {FIELDS[tag] - 1}")
        if dimension is None:
            dimension = DIMENSION[tag]
        elif DIMENSION[tag] != dimension:
            raise InputError(path, lineno, f"{tag} mixes {DIMENSION[tag]}-D with {dimension}-D lines")
        groups[tag].linenos.append(lineno)
        groups[tag].rows.append(tokens[1:])
    if dimension is None:
        raise InputError(path, None, "no VERTEX or EDGE lines")
    return groups, fixed, dimension


def _edge_ends(path: str, edges: _Tagged, values: np.ndarray, tag: str) -> np.ndarray:
    """``(m, 2)`` vertex ids of the edges (non-negative integers, no self-loop)."""
    ends = _integer_ids(path, edges.linenos, values[:, 0:2], tag, "vertex id")
    loops = ends[:, 0] == ends[:, 1]
    if loops.any():
        k = int(np.flatnonzero(loops)[0])
        raise InputError(path, edges.linenos[k], f"{tag} is a self-loop on vertex {ends[k, 0]}")
    return ends


def _vertex_ids(path: str, vertices: _Tagged, values: np.ndarray, tag: str, etag: str, edges: _Tagged,
                ends: np.ndarray) -> np.ndarray:
    """The declared vertex ids (distinct), every edge end among them."""
    vertex_ids = _integer_ids(path, vertices.linenos, values[:, 0], tag, "id")
    order = np.argsort(vertex_ids, kind="stable")
    dup = np.flatnonzero(np.diff(vertex_ids[order]) == 0)
    if dup.size:
        first = order[dup[0] + 1]
        raise InputError(path, vertices.linenos[first], f"duplicate vertex id {vertex_ids[first]}")
    known = np.isin(ends, vertex_ids)
    if not known.all():
        k = int(np.flatnonzero(~known.all(axis=1))[0])
        missing = ends[k][~known[k]][0]
        raise InputError(path, edges.linenos[k], f"{etag} refers to undeclared vertex {missing}")
    return vertex_ids


def _rotations(path: str, linenos: list[int], quaternions: np.ndarray, tag: str) -> np.ndarray:
    """Rotations of g2o quaternions; a (near) zero one names its line."""
    try:
        return so3.from_quaternion(quaternions)
    except GeometryError:
        k = int(np.flatnonzero(np.linalg.norm(quaternions, axis=1) < so3.MIN_QUATERNION_NORM)[0])
        raise InputError(path, linenos[k], f"{tag} quaternion has (near) zero norm") from None


def _measurements(path: str, edges: _Tagged, values: np.ndarray, dimension: int,
                  tag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``t``, ``R``, the information matrices and the SE-Sync weights ``kappa``, ``tau`` of the edges."""
    if dimension == 3:
        t = values[:, 2:5]
        R = _rotations(path, edges.linenos, values[:, 5:9], tag)
        info = _unpack_information(values[:, 9:30], 6)
        _check_positive_definite(path, edges.linenos, info, tag)
        tau = 3.0 / np.trace(np.linalg.inv(info[:, :3, :3]), axis1=1, axis2=2)
        kappa = 3.0 / (2.0 * np.trace(np.linalg.inv(info[:, 3:, 3:]), axis1=1, axis2=2))
    else:
        t = values[:, 2:4]
        R = so2.exp(values[:, 4])
        info = _unpack_information(values[:, 5:11], 3)
        _check_positive_definite(path, edges.linenos, info, tag)
        tau = 2.0 / np.trace(np.linalg.inv(info[:, :2, :2]), axis1=1, axis2=2)
        kappa = info[:, 2, 2].copy()
    return np.ascontiguousarray(t), R, info, kappa, tau


def _initial_poses(path: str, vertices: _Tagged, values: np.ndarray, vertex_ids: np.ndarray, dimension: int,
                   tag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The VERTEX guess in id order: ``t``, ``R`` and the rotations as written (quaternions / yaws)."""
    order = np.argsort(vertex_ids)
    vs = values[order]
    if dimension == 3:
        linenos = [vertices.linenos[k] for k in order]
        return vs[:, 1:4], _rotations(path, linenos, vs[:, 4:8], tag), vs[:, 4:8].copy()
    return vs[:, 1:3], so2.exp(vs[:, 3]), vs[:, 3].copy()


def _fixed(path: str, fixed_lines: list[tuple[int, list[str]]], index: dict[int, int]) -> tuple[int, ...]:
    """Pose indices of the FIX lines' vertex ids."""
    fixed: list[int] = []
    for lineno, tokens in fixed_lines:
        for token in tokens:
            if not token.isdigit():
                raise InputError(path, lineno, f"FIX vertex id is not a non-negative integer: {token!r}")
            if int(token) not in index:
                raise InputError(path, lineno, f"FIX refers to unknown vertex {token}")
            fixed.append(index[int(token)])
    return tuple(sorted(set(fixed)))


def read_g2o(path: str | Path) -> PoseGraph:
    """Read a g2o file into a :class:`PoseGraph` (poses renumbered ``0..n-1`` in id order)."""
    path = str(path)
    groups, fixed_lines, dimension = _scan(path, _read_text(path))
    vtag, etag = (VERTEX3, EDGE3) if dimension == 3 else (VERTEX2, EDGE2)
    vertices, edges = groups[vtag], groups[etag]
    if not edges.rows:
        raise InputError(path, None, f"no {etag} lines")
    edge_values = _parse_block(path, edges.linenos, edges.rows, etag)
    ends = _edge_ends(path, edges, edge_values, etag)
    vertex_values = vertex_ids = None
    if vertices.rows:
        vertex_values = _parse_block(path, vertices.linenos, vertices.rows, vtag)
        vertex_ids = _vertex_ids(path, vertices, vertex_values, vtag, etag, edges, ends)
        ids = np.sort(vertex_ids)
    else:
        ids = np.unique(ends)
    t, R, info, kappa, tau = _measurements(path, edges, edge_values, dimension, etag)
    initial_t = initial_R = initial_source = None
    if vertex_values is not None and vertex_ids is not None:
        initial_t, initial_R, initial_source = _initial_poses(path, vertices, vertex_values, vertex_ids, dimension,
                                                               vtag)
    index = {int(v): k for k, v in enumerate(ids)}
    return PoseGraph(
        dimension=dimension, n=len(ids), i=np.searchsorted(ids, ends[:, 0]), j=np.searchsorted(ids, ends[:, 1]),
        t=t, R=R, kappa=kappa, tau=tau, information=info, initial_t=initial_t, initial_R=initial_R,
        fixed=_fixed(path, fixed_lines, index), ids=None if np.array_equal(ids, np.arange(len(ids))) else ids,
        rotation_source=edge_values[:, 5:9].copy() if dimension == 3 else edge_values[:, 4].copy(),
        initial_rotation_source=initial_source,
    )


def _fmt(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def _rotation_fields(dimension: int, R: np.ndarray, source: np.ndarray | None) -> np.ndarray:
    """Quaternions (3-D) or yaws (2-D) to write for ``R``.

    A file's own values (``source``) are written back wherever they still give ``R`` bit for
    bit, so read → write → read is exact; other rows are converted from ``R``.
    """
    fields = so3.to_quaternion(R) if dimension == 3 else so2.log(R)
    if source is not None and source.shape == fields.shape:
        again = so3.from_quaternion(source) if dimension == 3 else so2.exp(source)
        same = (again == R).reshape(len(R), -1).all(axis=1)
        fields = np.where(same.reshape((-1,) + (1,) * (fields.ndim - 1)), source, fields)
    return fields


def write_g2o(path: str | Path, graph: PoseGraph, t: np.ndarray | None = None, R: np.ndarray | None = None) -> None:
    """Write ``graph`` as g2o: VERTEX lines from ``(t, R)`` (default: its initial guess), then its edges.

    Values are written with ``repr``, and rotations as the file's own quaternions/yaws where
    they are unchanged, so read → write → read is exact to the last bit.
    """
    t = graph.initial_t if t is None else t
    R = graph.initial_R if R is None else R
    d = graph.dimension
    vtag, etag, triu = (VERTEX3, EDGE3, _TRIU6) if d == 3 else (VERTEX2, EDGE2, _TRIU3)
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    lines: list[str] = []
    if t is not None and R is not None:
        rot = _rotation_fields(d, R, graph.initial_rotation_source).reshape(graph.n, -1)  # quaternions | yaws
        lines += [f"{vtag} {ids[k]} {_fmt(t[k])} {_fmt(rot[k])}" for k in range(graph.n)]
    info = graph.information
    if info is None:
        size = 6 if d == 3 else 3  # information order: translation, then rotation
        info = np.broadcast_to(np.eye(size), (graph.m, size, size))
    flat = info[:, triu[0], triu[1]]
    rot = _rotation_fields(d, graph.R, graph.rotation_source).reshape(graph.m, -1)
    lines += [f"{etag} {ids[graph.i[k]]} {ids[graph.j[k]]} {_fmt(graph.t[k])} {_fmt(rot[k])} {_fmt(flat[k])}"
              for k in range(graph.m)]
    lines += [f"{FIX} {ids[v]}" for v in graph.fixed]
    write_atomically(path, "\n".join(lines) + "\n")
