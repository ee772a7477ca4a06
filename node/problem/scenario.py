"""Scenario documents: one JSON file that fully describes a distributed experiment.

Schema ``swarmpose-scenario/1`` (README, "Scenario files")::

    {"format": "swarmpose-scenario/1", "name": str, "seed": int, "dimension": 3 | 2,
     "poses": n,
     "owner": [a_0, ..., a_{n-1}] | null,    # agent estimating each pose; null: pose k is agent k
     "edges": [[i, j], ...],                 # undirected, i < j, each pair once
     "measurements": [{"from": i, "to": j, "t": [..], "R": [[..]],
                       "kappa": w, "tau": w, "derived": bool}, ...],
     "truth":   [{"t": [..], "R": [[..]]}, ...] | null,
     "initial": [{"t": [..], "x": [..]}, ...],   # x: axis-angle (3-D) or [yaw] (2-D)
     "noise": {...}, "parameters": {...}}

Measurements are directed and raw (noisy): ``from``'s measurement of ``to``.  Every edge is
measured in both directions (at least once each); ``kappa``/``tau`` (default 1) are the
SE-Sync weights; ``derived: true`` marks a measurement that is the exact inverse of the
opposite one (made by ``scenario from-g2o`` where a file measures one direction only), so
cost functions can count each original measurement once.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.errors import InputError, SwarmposeError, parse_json, shown
from swarmpose.files import write_atomically
from swarmpose.geometry import rotation
from swarmpose.problem.fields import Fields
from swarmpose.problem.graph import PoseGraph, check_connected

FORMAT = "swarmpose-scenario/1"


@dataclass
class Scenario:
    """In-memory scenario; arrays are float64, ids are pose indices ``0..n-1``."""

    name: str
    seed: int
    dimension: int
    measurements: PoseGraph
    edges: np.ndarray
    initial_t: np.ndarray
    initial_x: np.ndarray
    owner: np.ndarray | None = None
    truth_t: np.ndarray | None = None
    truth_R: np.ndarray | None = None
    derived: np.ndarray | None = None
    noise: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of poses."""
        return self.measurements.n

    @property
    def rotation_dim(self) -> int:
        """Length of a rotation vector: 3 in 3-D, 1 (yaw) in 2-D."""
        return rotation.rotation_dim(self.dimension)

    def agent_of(self, pose: int) -> int:
        """The agent that estimates ``pose``."""
        return pose if self.owner is None else int(self.owner[pose])

    def agents(self) -> list[int]:
        """Sorted agent ids."""
        return list(range(self.n)) if self.owner is None else sorted(set(self.owner.tolist()))

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (plain lists, exact float reprs)."""
        g = self.measurements
        meas = []
        for k in range(g.m):
            entry: dict[str, Any] = {"from": int(g.i[k]), "to": int(g.j[k]), "t": g.t[k].tolist(), "R": g.R[k].tolist()}
            if g.kappa[k] != 1.0 or g.tau[k] != 1.0:
                entry["kappa"], entry["tau"] = float(g.kappa[k]), float(g.tau[k])
            if self.derived is not None and self.derived[k]:
                entry["derived"] = True
            meas.append(entry)
        truth = None
        if self.truth_t is not None and self.truth_R is not None:
            truth = [{"t": self.truth_t[k].tolist(), "R": self.truth_R[k].tolist()} for k in range(self.n)]
        return {
            "format": FORMAT,
            "name": self.name,
            "seed": int(self.seed),
            "dimension": self.dimension,
            "poses": self.n,
            "owner": None if self.owner is None else self.owner.tolist(),
            "edges": self.edges.tolist(),
            "measurements": meas,
            "truth": truth,
            "initial": [{"t": self.initial_t[k].tolist(), "x": self.initial_x[k].tolist()} for k in range(self.n)],
            "noise": self.noise,
            "parameters": self.parameters,
        }


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write ``scenario`` as JSON (compact, one measurement per line for diffs)."""
    doc = scenario.to_dict()
    write_atomically(path, json.dumps(doc, separators=(",", ":")) + "\n")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; errors name the file and the offending field."""
    path = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise InputError(path, None, f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(path, None, "not a text file") from None
    return scenario_from_dict(parse_json(text, path), path)


def _edges(f: Fields, doc: dict[str, Any], n: int) -> np.ndarray:
    """``edges``: undirected pairs ``i < j`` of pose ids, each pair once."""
    raw_edges = f.listing(doc, "edges")
    edges = np.zeros((len(raw_edges), 2), dtype=np.int64)
    for k, e in enumerate(raw_edges):
        if not isinstance(e, list) or len(e) != 2:
            raise f.fail(f"edges[{k}]", "expected [i, j]")
        a = f.integer(e[0], f"edges[{k}][0]", 0, n - 1)
        b = f.integer(e[1], f"edges[{k}][1]", 0, n - 1)
        if a >= b:
            raise f.fail(f"edges[{k}]", f"expected i < j, got [{a}, {b}]")
        edges[k] = (a, b)
    if len({(int(a), int(b)) for a, b in edges}) != len(edges):
        raise f.fail("edges", "lists a pair twice")
    return edges


def _measurements(f: Fields, doc: dict[str, Any], n: int, d: int,
                  edge_set: set[tuple[int, int]]) -> tuple[PoseGraph, np.ndarray]:
    """``measurements``: directed relative poses of edges, every edge measured both ways; and the
    ``derived`` flags."""
    raw_meas = f.listing(doc, "measurements")
    m = len(raw_meas)
    mi, mj = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    mt, mR = np.zeros((m, d)), np.zeros((m, d, d))
    weights = {"kappa": np.ones(m), "tau": np.ones(m)}
    derived = np.zeros(m, dtype=bool)
    for k, entry in enumerate(raw_meas):
        where = f"measurements[{k}]"
        if not isinstance(entry, dict):
            raise f.fail(where, "expected an object")
        a = f.integer(entry.get("from"), f"{where}.from", 0, n - 1)
        b = f.integer(entry.get("to"), f"{where}.to", 0, n - 1)
        if (min(a, b), max(a, b)) not in edge_set:
            raise f.fail(where, f"measures {a}->{b}, which is not an edge")
        mi[k], mj[k] = a, b
        mt[k] = f.array(entry.get("t"), f"{where}.t", (d,))
        mR[k] = f.rotation(entry.get("R"), f"{where}.R", d)
        for key, target in weights.items():
            if key in entry:
                target[k] = f.weight(entry[key], f"{where}.{key}")
        derived[k] = bool(entry.get("derived", False))
    measured = set(zip(mi.tolist(), mj.tolist(), strict=True))
    for a, b in edge_set:
        for u, v in ((a, b), (b, a)):
            if (u, v) not in measured:
                raise f.fail("measurements", f"edge [{a}, {b}] has no measurement from {u} to {v}")
    graph = PoseGraph(dimension=d, n=n, i=mi, j=mj, t=mt, R=mR, kappa=weights["kappa"], tau=weights["tau"])
    return graph, derived


def _initial(f: Fields, doc: dict[str, Any], n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """``initial``: every pose's start ``t`` and rotation vector ``x``."""
    rd = rotation.rotation_dim(d)
    entries = f.listing(doc, "initial", n)  # its length first: n may be anything
    it, ix = np.zeros((n, d)), np.zeros((n, rd))
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise f.fail(f"initial[{k}]", "expected an object")
        it[k] = f.array(entry.get("t"), f"initial[{k}].t", (d,))
        ix[k] = f.rotation_vector(entry.get("x"), f"initial[{k}].x", rd)
    return it, ix


def _truth(f: Fields, doc: dict[str, Any], n: int, d: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``truth``: every pose's true ``(t, R)``, or None."""
    if doc.get("truth") is None:
        return None, None
    entries = f.listing(doc, "truth", n)
    truth_t, truth_R = np.zeros((n, d)), np.zeros((n, d, d))
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise f.fail(f"truth[{k}]", "expected an object")
        truth_t[k] = f.array(entry.get("t"), f"truth[{k}].t", (d,))
        truth_R[k] = f.rotation(entry.get("R"), f"truth[{k}].R", d)
    return truth_t, truth_R


def scenario_from_dict(doc: Any, path: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario document and build a :class:`Scenario`."""
    f = Fields(path)
    if not isinstance(doc, dict):
        raise f.fail("document", "expected a JSON object")
    if doc.get("format") != FORMAT:
        raise f.fail("format", f"expected {FORMAT!r}, got {shown(doc.get('format'))}")
    d = f.integer(doc.get("dimension"), "dimension", 2, 3)
    n = f.integer(doc.get("poses"), "poses", 1)
    name = f.string(doc, "name")
    seed = f.integer(doc.get("seed", 0), "seed")
    edges = _edges(f, doc, n)
    graph, derived = _measurements(f, doc, n, d, {(int(a), int(b)) for a, b in edges})
    initial_t, initial_x = _initial(f, doc, n, d)
    truth_t, truth_R = _truth(f, doc, n, d)
    owner = None
    if doc.get("owner") is not None:
        raw_owner = f.listing(doc, "owner", n)
        owner = np.array([f.integer(a, f"owner[{k}]", 0) for k, a in enumerate(raw_owner)], dtype=np.int64)
    for key in ("noise", "parameters"):
        if not isinstance(doc.get(key, {}), dict):
            raise f.fail(key, "expected an object")
    try:
        check_connected(n, edges[:, 0], edges[:, 1])
    except SwarmposeError as exc:
        raise f.fail("edges", str(exc)) from None
    return Scenario(name=name, seed=seed, dimension=d, measurements=graph, edges=edges, initial_t=initial_t,
                    initial_x=initial_x, owner=owner, truth_t=truth_t, truth_R=truth_R,
                    derived=derived if derived.any() else None, noise=dict(doc.get("noise", {})),
                    parameters=dict(doc.get("parameters", {})))
