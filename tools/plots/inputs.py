"""What ``swarmpose plot`` draws, read from the files it is given; bad input is a one-line
:class:`~swarmpose.errors.InputError` naming the file and the field or line.

* a run report — ``spawn``/``observe`` (``poses`` [{id, owner, t, R | q}] when present, else
  ``estimates``: consensus [{id, t, x}], gauss-newton [{id, poses, t, R}]; ``history`` [{t,
  log10_distance}]; ``events`` [{t, event, agent}]) or ``simulate`` (``estimates`` [{id, t, x}],
  ``history`` {iteration, log10_distance} or {rounds | steps, cost} with ``cost_centralized``);
* a g2o file (its VERTEX poses and its edges);
* a graph for the edges (g2o or scenario JSON) and a truth (scenario JSON with ``truth``; a TUM
  file, ``id tx ty tz qx qy qz qw`` a line, the first field the pose id as ``swarmpose solve
  --tum`` writes it; a KITTI file, 12 numbers a line, the 3×4 ``[R | t]`` of pose k on line k+1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.errors import GeometryError, InputError, parse_json, read_text
from swarmpose.geometry import rotation, so3
from swarmpose.problem.fields import Fields
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.formats.g2o import read_g2o

# The planes a 3-D team can be seen in: the two coordinates drawn.
PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


@dataclass(frozen=True)
class Poses:
    """Poses by id: ``ids (n,)``, ``t (n, d)``, ``R (n, d, d)``; ``owner (n,)`` the agent of each, if known."""

    ids: np.ndarray
    t: np.ndarray
    R: np.ndarray
    owner: np.ndarray | None = None

    @property
    def dimension(self) -> int:
        return int(self.t.shape[1])


@dataclass(frozen=True)
class Curve:
    """A convergence curve ``y`` (log10; NaN where the value was not positive) against ``x``, both as
    labelled, the verdict's ``final`` point, the tolerance ``tol`` on the same scale, and the team's
    joins and leaves ``(t, event, agent)``."""

    x: np.ndarray
    y: np.ndarray
    xlabel: str
    ylabel: str
    final: tuple[float, float] | None = None
    tol: float | None = None
    events: tuple[tuple[float, str, int], ...] = field(default=())


@dataclass(frozen=True)
class Picture:
    """One figure's content: the poses (``what`` they are), the edges between them (pose-id pairs), a
    curve, a title."""

    poses: Poses
    edges: np.ndarray | None
    curve: Curve | None
    title: str
    what: str = "estimate"  # what the poses are, for the legend


def read_json(path: str | Path, named: str) -> Any:
    """A JSON document the user named; NaN and Infinity are read as Python reads them."""
    return parse_json(read_text(path, named), str(path))


def _number(value: Any) -> float:
    """A JSON number (an integer beyond the floats: infinite), or NaN for null (a log10 of zero the
    observer wrote as NaN reads back as a float) and for what is not a number."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _id(f: Fields, entry: dict[str, Any], where: str) -> int:
    return f.integer(entry.get("id"), f"{where}.id", 0)


def _unified(f: Fields, entry: dict[str, Any], where: str, d: int) -> tuple[list[int], np.ndarray, np.ndarray, int]:
    """One pose of the report's ``poses``: {id, owner, t, R} (or q (x, y, z, w) instead of R)."""
    t = f.array(entry.get("t"), f"{where}.t", (d,))
    if "R" in entry:
        R = f.rotation(entry["R"], f"{where}.R", d)
    else:
        q = f.array(entry.get("q"), f"{where}.q", (4,))
        try:
            R = so3.from_quaternion(q)[:d, :d]
        except GeometryError as exc:
            raise f.fail(f"{where}.q", str(exc)) from None
    owner = entry.get("owner", entry.get("id"))
    return [_id(f, entry, where)], t[None], R[None], f.integer(owner, f"{where}.owner", 0)


def _estimate(f: Fields, entry: dict[str, Any], where: str, d: int) -> tuple[list[int], np.ndarray, np.ndarray, int]:
    """One agent's estimate: consensus {id, t, x} (one pose), gauss-newton {id, poses, t, R}."""
    agent = _id(f, entry, where)
    if "poses" not in entry:
        t = f.array(entry.get("t"), f"{where}.t", (d,))
        x = f.array(entry.get("x"), f"{where}.x", (rotation.rotation_dim(d),))
        return [agent], t[None], rotation.exp(x)[None], agent
    ids = [f.integer(p, f"{where}.poses[{k}]", 0) for k, p in enumerate(f.listing(entry, "poses", where=where))]
    t = f.array(entry.get("t"), f"{where}.t", (len(ids), d))
    R = np.stack([f.rotation(r, f"{where}.R[{k}]", d) for k, r in enumerate(f.listing(entry, "R", len(ids),
                                                                                          f"{where}.R"))]) \
        if ids else np.zeros((0, d, d))
    return ids, t, R, agent


def _dimension(f: Fields, key: str, first: dict[str, Any]) -> int:
    """2 or 3: the length of the first entry's ``t`` (of its first pose, for a gauss-newton estimate)."""
    t = first.get("t")
    t = t[0] if isinstance(t, list) and t and isinstance(t[0], list) else t
    if not isinstance(t, list) or len(t) not in (2, 3):
        raise f.fail(f"{key}[0].t", "expected 2 or 3 coordinates a pose")
    return len(t)


def report_poses(f: Fields, doc: dict[str, Any]) -> Poses:
    """Every pose of a run report, in id order (``poses`` preferred to ``estimates``)."""
    key = "poses" if "poses" in doc else "estimates"
    entries = f.listing(doc, key)
    if not entries:
        raise f.fail(key, "is empty: the report has no estimate to draw")
    d = _dimension(f, key, f.mapping(entries[0], f"{key}[0]"))
    parse = _unified if key == "poses" else _estimate
    ids: list[int] = []
    ts, Rs, owners = [], [], []
    for k, entry in enumerate(entries):
        got, t, R, owner = parse(f, f.mapping(entry, f"{key}[{k}]"), f"{key}[{k}]", d)
        ids += got
        ts.append(t)
        Rs.append(R)
        owners += [owner] * len(got)
    order = np.argsort(ids, kind="stable")
    sorted_ids = np.asarray(ids, dtype=np.int64)[order]
    twice = np.flatnonzero(np.diff(sorted_ids) == 0)
    if twice.size:
        raise f.fail(key, f"pose id {sorted_ids[twice[0]]} appears twice")
    return Poses(ids=sorted_ids, t=np.concatenate(ts)[order], R=np.concatenate(Rs)[order],
                 owner=np.asarray(owners, dtype=np.int64)[order])


def _events(f: Fields, doc: dict[str, Any]) -> tuple[tuple[float, str, int], ...]:
    events = []
    for k, e in enumerate(f.listing({"events": doc.get("events") or []}, "events")):
        e = f.mapping(e, f"events[{k}]")
        events.append((_number(e.get("t")), str(e.get("event")), f.integer(e.get("agent"), f"events[{k}].agent", 0)))
    return tuple(events)


def _log10(value: Any) -> float:
    v = _number(value)
    return math.log10(v) if v > 0 else math.nan


def _observed_curve(f: Fields, doc: dict[str, Any], ylabel: str) -> Curve:
    """An observer's history [{t, log10_distance}], its verdict and tolerance, joins and leaves."""
    history = [f.mapping(h, f"history[{k}]") for k, h in enumerate(f.listing(doc, "history"))]
    x = np.array([_number(h.get("t")) for h in history])
    y = np.array([_number(h.get("log10_distance")) for h in history])
    final = None
    verdict_s, distance = _number(doc.get("verdict_s")), _number(doc.get("distance_to_equilibrium"))
    if math.isfinite(verdict_s) and not math.isnan(distance):
        final = (verdict_s, _log10(distance))
    tol = _log10(doc.get("tol"))
    return Curve(x=x, y=y, xlabel="time since the observer started  [s]", ylabel=ylabel, final=final,
                 tol=tol if math.isfinite(tol) else None, events=_events(f, doc))


def _simulated_curve(f: Fields, doc: dict[str, Any], history: dict[str, Any], ylabel: str) -> Curve:
    """A simulation's history: {iteration, log10_distance} or {rounds | steps, cost} with ``cost_centralized``."""
    if "log10_distance" in history:
        distances = f.listing(history, "log10_distance", where="history.log10_distance")
        x = f.array(history.get("iteration"), "history.iteration", (len(distances),))
        y = np.array([_number(v) for v in distances])
        return Curve(x=x, y=y, xlabel="iteration", ylabel=ylabel)
    steps = "rounds" if "rounds" in history else "steps"
    cost = np.array([_number(v) for v in f.listing(history, "cost", where="history.cost")])
    x = f.array(history.get(steps), f"history.{steps}", (len(cost),))
    f_star = _number(doc.get("cost_centralized"))
    if not f_star > 0:
        raise f.fail("cost_centralized", "expected a positive number (the centralized cost the gap is relative to)")
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.where(cost > f_star, np.log10((cost - f_star) / f_star), np.nan)
    return Curve(x=x, y=y, xlabel=steps[:-1] if steps == "rounds" else "Gauss–Newton step", ylabel=ylabel)


def report_curve(f: Fields, doc: dict[str, Any]) -> Curve | None:
    """The convergence curve of a run report, or None without a history."""
    gauss_newton = doc.get("estimator") == "gauss-newton"
    ylabel = "log10 relative cost gap (f − f*)/f*" if gauss_newton else "log10 relative distance to equilibrium"
    history = doc.get("history")
    if history is None:
        return None
    if isinstance(history, dict):
        return _simulated_curve(f, doc, history, ylabel)
    return _observed_curve(f, doc, ylabel)


def report_picture(path: str, doc: dict[str, Any]) -> Picture:
    """The poses and convergence curve of a run report (no edges: a report does not list them)."""
    f = Fields(path)
    estimator = doc.get("estimator") or "consensus"
    verdict = doc.get("verdict") or ("converged" if doc.get("converged") else "not converged")
    poses = report_poses(f, doc)
    title = f"{Path(path).name}: {estimator} team, {len(poses.ids)} poses, {verdict}"
    return Picture(poses=poses, edges=None, curve=report_curve(f, doc), title=title)


def _undirected(ids: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Distinct undirected pairs of pose ids of the measurements ``i → j`` (indices into ``ids``)."""
    pairs = np.sort(np.stack([ids[i], ids[j]], axis=1), axis=1)
    return np.unique(pairs, axis=0) if len(pairs) else np.zeros((0, 2), dtype=np.int64)


def g2o_picture(path: str) -> Picture:
    """A g2o file's VERTEX poses and its edges."""
    graph = read_g2o(path)
    if graph.initial_t is None or graph.initial_R is None:
        raise InputError(path, None, "no VERTEX lines: no poses to draw")
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    poses = Poses(ids=np.asarray(ids, dtype=np.int64), t=graph.initial_t, R=graph.initial_R)
    title = f"{Path(path).name}: {graph.dimension}-D pose graph, {graph.n} poses, {graph.m} edges"
    return Picture(poses=poses, edges=_undirected(poses.ids, graph.i, graph.j), curve=None, title=title,
                   what="VERTEX poses")


def graph_edges(path: str) -> np.ndarray:
    """The undirected edges (pose-id pairs) of a g2o file or a scenario."""
    if Path(path).suffix.lower() == ".g2o":
        graph = read_g2o(path)
        ids = np.arange(graph.n) if graph.ids is None else graph.ids
        return _undirected(np.asarray(ids, dtype=np.int64), graph.i, graph.j)
    return np.asarray(load_scenario(path).edges, dtype=np.int64).reshape(-1, 2)
