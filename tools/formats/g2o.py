"""Reading and writing pose-graph files: g2o (SE(3), SE(2)) and TORO (3-D, 2-D).

Supported lines (their fields: :mod:`.tags`): g2o's ``VERTEX_SE3:QUAT``, ``EDGE_SE3:QUAT``,
``VERTEX_SE2``, ``EDGE_SE2``; TORO's ``VERTEX3``, ``EDGE3``, ``VERTEX2``, ``EDGE2``; ``FIX id ...``,
``#`` comments and blank lines.  A file is g2o or TORO, not both: the two families write their
information in different orders, so a file mixing them (typically half converted) is refused
rather than guessed at.  Landmarks, priors and sensor parameters are named as what they are:
swarmpose reads pose graphs only.  Every malformed line raises :class:`InputError` ``FILE:LINE: what``.

Both families give the same :class:`PoseGraph`: information in g2o's order (TORO's permuted and,
in 3-D, scaled from Euler angles; :mod:`.information`), and the SE-Sync weights
``τ = 3 / tr(I_tt⁻¹)``, ``κ = 3 / (2·tr(I_RR⁻¹))`` (3-D), ``τ = 2 / tr(I_tt⁻¹)``, ``κ = I_θθ``
(2-D) of ``../shared/datasets/README.md``, so the cost is
``Σ κ‖R_j − R_i R̃_ij‖²_F + τ‖t_j − t_i − R_i t̃_ij‖²``.  Reading checks what that cost needs — τ
and κ positive and finite — and not that the whole information matrix is positive definite,
which only the full-information objective needs (:func:`swarmpose.pgo.pipeline.solve` checks it,
naming the edge's line from :attr:`PoseGraph.lines`).  The writer writes g2o.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmpose.errors import InputError
from swarmpose.files import write_atomically
from swarmpose.geometry import so2, so3
from swarmpose.problem.graph import PoseGraph, isotropic_information
from swarmpose.tools.formats import information
from swarmpose.tools.formats.tags import FIX, G2O, OTHER_ELEMENTS, SUPPORTED, TAGS, TORO, Tag, pose_tags
from swarmpose.tools.formats.text import data_lines, read_text

# Appended to the weight errors of TORO's EDGE2, whose entries other tools also write in g2o's order.
# No pose graph has a coordinate or an information entry near this; a number beyond it would overflow
# the squares and products of the costs and normal equations (inf − inf: NaN costs, numpy warnings).
MAX_MAGNITUDE = 1e150
_EDGE2_NOTE = " (EDGE2 information is read in TORO's order I11 I12 I22 I33 I13 I23)"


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
    for bad, what in ((~np.isfinite(values), "is not finite"),
                      (np.abs(values) > MAX_MAGNITUDE, f"is beyond ±{MAX_MAGNITUDE:g} (its square overflows a float)")):
        if bad.any():
            first = int(np.flatnonzero(bad.any(axis=1))[0])
            col = int(np.flatnonzero(bad[first])[0])
            raise InputError(path, linenos[first], f"{tag} field {_field(tag, col)} {what}: {rows[first][col]!r}")
    return values


def _field(tag: str, index: int) -> str:
    """``'4 (y)'`` for the 0-based ``index`` of a field after the tag."""
    return f"{index + 1} ({TAGS[tag].fields[index]})"


def _integer_ids(path: str, linenos: list[int], values: np.ndarray, tag: str, what: str) -> np.ndarray:
    with np.errstate(invalid="ignore"):  # beyond int64 the cast is garbage, and differs from the value
        ids = values.astype(np.int64)
    bad = (ids != values) | (values < 0)
    if bad.any():
        bad = bad.reshape(len(values), -1)
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        value = float(values.reshape(len(values), -1)[k][bad[k]][0])
        raise InputError(path, linenos[k], f"{tag} {what} must be a non-negative integer, got {value:g}")
    return ids


@dataclass
class _Tagged:
    """The lines of one tag: their numbers and their fields after the tag."""

    linenos: list[int] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)


def _tag(path: str, lineno: int, tag: str, count: int) -> Tag:
    """The supported tag of a line with ``count`` fields after it, or the line's one-line error."""
    if tag in OTHER_ELEMENTS:
        raise InputError(path, lineno, f"{tag} is {OTHER_ELEMENTS[tag]}, not a pose-graph element: "
                                       f"swarmpose reads pose graphs only ({SUPPORTED})")
    if tag not in TAGS:
        raise InputError(path, lineno, f"unknown tag {tag!r} (supported: {SUPPORTED})")
    expected = len(TAGS[tag].fields)
    if count != expected:
        raise InputError(path, lineno, f"{tag} has {count} fields, expected {expected}")
    return TAGS[tag]


def _check_same_kind(path: str, lineno: int, tag: Tag, first: tuple[int, Tag]) -> None:
    """Every VERTEX/EDGE line of a file has the dimension and the family of its first one."""
    first_line, first_tag = first
    if tag.dimension != first_tag.dimension:
        raise InputError(path, lineno, f"{tag.name} mixes {tag.dimension}-D with {first_tag.dimension}-D lines")
    if tag.family != first_tag.family:
        raise InputError(path, lineno, f"{tag.name} is a {tag.family} tag but line {first_line} is {first_tag.family} "
                                       f"({first_tag.name}): a file is either g2o or TORO, their information "
                                       f"orders differ")


def _scan(path: str, text: str) -> tuple[dict[str, _Tagged], list[tuple[int, list[str]]], Tag]:
    """Every line grouped by tag (field counts, dimension and family checked), the FIX lines, and
    the tag of the first VERTEX/EDGE line (whose dimension and family the file has)."""
    groups = {tag: _Tagged() for tag in TAGS}
    fixed: list[tuple[int, list[str]]] = []
    first: tuple[int, Tag] | None = None
    for lineno, tokens in data_lines(text):
        if tokens[0] == FIX:
            if len(tokens) < 2:
                raise InputError(path, lineno, "FIX needs at least one vertex id")
            fixed.append((lineno, tokens[1:]))
            continue
        tag = _tag(path, lineno, tokens[0], len(tokens) - 1)
        if first is None:
            first = (lineno, tag)
        else:
            _check_same_kind(path, lineno, tag, first)
        groups[tag.name].linenos.append(lineno)
        groups[tag.name].rows.append(tokens[1:])
    if first is None:
        raise InputError(path, None, "no VERTEX or EDGE lines")
    return groups, fixed, first[1]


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
    """Rotations of g2o quaternions; one that cannot be normalised names its line."""
    problem = so3.quaternion_problem(quaternions)
    if problem is not None:
        k, what = problem
        raise InputError(path, linenos[k], f"{tag} quaternion {what}")
    return so3.from_quaternion(quaternions)


@dataclass(frozen=True)
class _Edges:
    """The measurements of the edge lines, information in g2o's order, and the rotations as written."""

    t: np.ndarray
    R: np.ndarray
    information: np.ndarray
    rotation_source: np.ndarray | None


def _edges(path: str, edges: _Tagged, values: np.ndarray, tag: Tag) -> _Edges:
    """:class:`_Edges` of one tag's lines (fields after the tag: ``i j`` then the pose, then the information)."""
    if tag.name == "EDGE_SE3:QUAT":
        R = _rotations(path, edges.linenos, values[:, 5:9], tag.name)
        return _Edges(values[:, 2:5], R, information.from_upper(values[:, 9:30], 6), values[:, 5:9].copy())
    if tag.name == "EDGE3":
        R = so3.from_roll_pitch_yaw(values[:, 5:8])
        with np.errstate(over="ignore"):  # checked below
            info = information.from_toro3(values[:, 8:29])
        overflow = ~np.isfinite(info).reshape(len(info), -1).all(axis=1)
        if overflow.any():
            k = int(np.flatnonzero(overflow)[0])
            raise InputError(path, edges.linenos[k], "EDGE3 rotation information is too large to scale from Euler "
                                                     "angles (×2, ×4) to g2o's quaternion order")
        return _Edges(values[:, 2:5], R, info, None)
    flat = values[:, 5:11]  # EDGE_SE2 or EDGE2
    info = information.from_toro2(flat) if tag.family == TORO else information.from_upper(flat, 3)
    return _Edges(values[:, 2:4], so2.exp(values[:, 4]), info, values[:, 4].copy())


def _initial_poses(path: str, vertices: _Tagged, values: np.ndarray, vertex_ids: np.ndarray,
                   tag: Tag) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The VERTEX guess in id order: ``t``, ``R`` and the rotations as written (g2o quaternions, yaws)."""
    order = np.argsort(vertex_ids)
    vs = values[order]
    if tag.name == "VERTEX_SE3:QUAT":
        linenos = [vertices.linenos[k] for k in order]
        return vs[:, 1:4], _rotations(path, linenos, vs[:, 4:8], tag.name), vs[:, 4:8].copy()
    if tag.name == "VERTEX3":
        return vs[:, 1:4], so3.from_roll_pitch_yaw(vs[:, 4:7]), None
    return vs[:, 1:3], so2.exp(vs[:, 3]), vs[:, 3].copy()


def _fixed(path: str, fixed_lines: list[tuple[int, list[str]]], index: dict[int, int]) -> tuple[int, ...]:
    """Pose indices of the FIX lines' vertex ids."""
    fixed: list[int] = []
    for lineno, tokens in fixed_lines:
        for token in tokens:
            if not (token.isascii() and token.isdigit()):  # str.isdigit() also holds for '²', which int() refuses
                raise InputError(path, lineno, f"FIX vertex id is not a non-negative integer: {token!r}")
            vertex = int(token) if len(token) <= 20 else -1  # longer: no int64 id, and int() may refuse it
            if vertex not in index:
                shown = token if len(token) <= 20 else f"{token[:20]}... ({len(token)} digits)"
                raise InputError(path, lineno, f"FIX refers to unknown vertex {shown}")
            fixed.append(index[vertex])
    return tuple(sorted(set(fixed)))


def read_g2o(path: str | Path) -> PoseGraph:
    """Read a g2o or TORO file into a :class:`PoseGraph` (poses renumbered ``0..n-1`` in id order,
    ``lines`` the edges' line numbers)."""
    path = str(path)
    groups, fixed_lines, first = _scan(path, read_text(path))
    vtag, etag = pose_tags(first.dimension, first.family)
    vertices, edges = groups[vtag.name], groups[etag.name]
    if not edges.rows:
        raise InputError(path, None, f"no {etag.name} lines")
    edge_values = _parse_block(path, edges.linenos, edges.rows, etag.name)
    ends = _edge_ends(path, edges, edge_values, etag.name)
    vertex_values = vertex_ids = None
    if vertices.rows:
        vertex_values = _parse_block(path, vertices.linenos, vertices.rows, vtag.name)
        vertex_ids = _vertex_ids(path, vertices, vertex_values, vtag.name, etag.name, edges, ends)
        ids = np.sort(vertex_ids)
    else:
        ids = np.unique(ends)
    measured = _edges(path, edges, edge_values, etag)
    note = _EDGE2_NOTE if etag.name == "EDGE2" else ""
    kappa, tau = information.sesync_weights(path, edges.linenos, measured.information, etag.dimension, etag.name, note)
    initial_t = initial_R = initial_source = None
    if vertex_values is not None and vertex_ids is not None:
        initial_t, initial_R, initial_source = _initial_poses(path, vertices, vertex_values, vertex_ids, vtag)
    index = {int(v): k for k, v in enumerate(ids)}
    return PoseGraph(
        dimension=etag.dimension, n=len(ids), i=np.searchsorted(ids, ends[:, 0]), j=np.searchsorted(ids, ends[:, 1]),
        t=np.ascontiguousarray(measured.t), R=measured.R, kappa=kappa, tau=tau, information=measured.information,
        initial_t=initial_t, initial_R=initial_R, fixed=_fixed(path, fixed_lines, index),
        ids=None if np.array_equal(ids, np.arange(len(ids))) else ids, rotation_source=measured.rotation_source,
        initial_rotation_source=initial_source, lines=np.array(edges.linenos, dtype=np.int64),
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
    """Write ``graph`` as g2o: VERTEX lines from ``(t, R)`` (default: its initial guess), then its edges
    (a graph read from TORO is written as g2o, its information in g2o's order).

    A graph without information matrices (a scenario's or a team's measurements) gets the
    isotropic ones of its weights κ, τ (:func:`~swarmpose.problem.graph.isotropic_information`),
    so the file reads back with the same weights.

    Values are written with ``repr``, and rotations as the file's own quaternions/yaws where
    they are unchanged, so read → write → read is exact to the last bit.
    """
    t = graph.initial_t if t is None else t
    R = graph.initial_R if R is None else R
    d = graph.dimension
    vtag, etag = (tag.name for tag in pose_tags(d, G2O))
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    lines: list[str] = []
    if t is not None and R is not None:
        rot = _rotation_fields(d, R, graph.initial_rotation_source).reshape(graph.n, -1)  # quaternions | yaws
        lines += [f"{vtag} {ids[k]} {_fmt(t[k])} {_fmt(rot[k])}" for k in range(graph.n)]
    info = graph.information
    if info is None:  # the information that reads back as the graph's own weights
        info = isotropic_information(d, graph.kappa, graph.tau)
    flat = information.to_upper(info)
    rot = _rotation_fields(d, graph.R, graph.rotation_source).reshape(graph.m, -1)
    lines += [f"{etag} {ids[graph.i[k]]} {ids[graph.j[k]]} {_fmt(graph.t[k])} {_fmt(rot[k])} {_fmt(flat[k])}"
              for k in range(graph.m)]
    lines += [f"{FIX} {ids[v]}" for v in graph.fixed]
    write_atomically(path, "\n".join(lines) + "\n")
