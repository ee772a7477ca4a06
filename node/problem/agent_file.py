"""What one agent is built from: a whole scenario and its id, or a per-agent file (``swarmpose-agent/1``).

``swarmpose scenario split`` writes one per-agent file per agent, so an agent on another
machine needs no global scenario file; ``swarmpose agent --config FILE`` runs from it with
either estimator.  Schema::

    {"format": "swarmpose-agent/1", "scenario": str, "id": int, "dimension": 3 | 2,
     # consensus section (one pose per agent: pose id = agent id)
     "neighbours": [int, ...],
     "measurements": [{"to": j, "t": [d floats], "R": [[d floats] * d]}, ...],   # its raw ones
     "initial": {"t": [d floats], "x": [r floats]},
     "known_R": [[d floats] * d] | null,    # its true rotation; only if the scenario has truth
     # gauss-newton section (robot trajectories: the poses the scenario's owner map gives it)
     "trajectory": {"poses": [own pose ids], "team": [every agent id],
                    "foreign": [[pose id, owner agent], ...],      # the other ends of its separators
                    "measurements": [{"from": i, "to": j, "t": [..], "R": [[..]], "kappa": w, "tau": w},
                                     ...],                         # every one incident to its poses
                    "initial": [{"t": [..], "x": [..]}, ...]},     # per own pose
     "parameters": {"seed": int, "noise": {...}, "generator": {...}}}          # provenance

A file has the consensus section when its scenario gives every agent one pose, and always the
gauss-newton section.  ``known_R`` is what ``--mode translation`` needs (the consensus paper's
case 1, rotations known); ``parameters`` records where the file came from and is not used to run.

``--config`` is repeatable and :func:`classify_configs` tells the two kinds of file apart by
content: a JSON document whose ``format`` is ``swarmpose-agent/1`` is a per-agent file,
anything else is a Zenoh JSON5 configuration.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from swarmpose.errors import InputError, NotJSONError, SwarmposeError, parse_json, read_text, shown
from swarmpose.files import write_atomically
from swarmpose.geometry import rotation
from swarmpose.problem.fields import Fields
from swarmpose.problem.local import LocalProblem, local_problem
from swarmpose.problem.scenario import FORMAT as SCENARIO_FORMAT
from swarmpose.problem.scenario import Scenario

if TYPE_CHECKING:
    from swarmpose.problem.local_graph import LocalGraph

FORMAT = "swarmpose-agent/1"


class AgentData(Protocol):
    """What an estimator family builds one agent's estimator from."""

    @property
    def agent(self) -> int:
        """The agent's id (read-only, so frozen dataclasses satisfy the protocol)."""

    def local_problem(self) -> LocalProblem:
        """The consensus view: the agent's own raw measurements and start (one pose per agent)."""

    def local_graph(self) -> LocalGraph:
        """The robot-trajectory view: the agent's poses and the measurements incident to them."""

    def team(self) -> list[int]:
        """Every agent id of the team."""


@dataclass(frozen=True)
class ScenarioAgent:
    """Agent ``agent`` of a whole scenario (it reads only its own part)."""

    scenario: Scenario
    agent: int

    def local_problem(self) -> LocalProblem:
        return local_problem(self.scenario, self.agent)

    def local_graph(self) -> LocalGraph:
        from swarmpose.problem.local_graph import local_graph

        return local_graph(self.scenario, self.agent)

    def team(self) -> list[int]:
        return self.scenario.agents()


@dataclass(frozen=True)
class Trajectory:
    """The gauss-newton section of a per-agent file: own poses, the owners of the foreign ends of
    its separators, its incident measurements (global pose ids) and its start."""

    dimension: int
    poses: np.ndarray
    team: list[int]
    foreign: np.ndarray
    foreign_owner: np.ndarray
    i: np.ndarray
    j: np.ndarray
    t: np.ndarray
    R: np.ndarray
    kappa: np.ndarray
    tau: np.ndarray
    initial_t: np.ndarray
    initial_x: np.ndarray

    def local_graph(self, agent: int) -> LocalGraph:
        """The agent's :class:`LocalGraph`, exactly as :func:`~swarmpose.problem.local_graph.local_graph`
        builds it from the whole scenario (same measurements in the same order).

        Its graph's vertices are only the poses the file knows (own and foreign, in id order), so the
        arrays have their size whatever the ids are."""
        from swarmpose.problem.graph import PoseGraph
        from swarmpose.problem.local_graph import build_local_graph

        ids = np.union1d(self.poses, self.foreign)
        n = ids.size
        own, foreign = np.searchsorted(ids, self.poses), np.searchsorted(ids, self.foreign)
        owner = np.full(n, -1, dtype=np.int64)
        owner[own] = agent
        owner[foreign] = self.foreign_owner
        d = self.dimension
        initial_t, initial_R = np.zeros((n, d)), np.broadcast_to(np.eye(d), (n, d, d)).copy()
        initial_t[own], initial_R[own] = self.initial_t, rotation.exp(self.initial_x)
        graph = PoseGraph(dimension=d, n=n, i=np.searchsorted(ids, self.i), j=np.searchsorted(ids, self.j), t=self.t,
                          R=self.R, kappa=self.kappa, tau=self.tau)
        return build_local_graph(graph, owner, agent, initial_t, initial_R, ids=ids)


@dataclass(frozen=True)
class AgentFile:
    """A per-agent file, read and validated: its consensus and gauss-newton sections (either may be absent)."""

    path: str
    agent: int
    name: str
    consensus: LocalProblem | None
    trajectory: Trajectory | None

    def local_problem(self) -> LocalProblem:
        if self.consensus is None:
            raise SwarmposeError(f"{self.path}: has no consensus section (its scenario gives agents several poses); "
                                 f"run it with --estimator gauss-newton")
        return self.consensus

    def local_graph(self) -> LocalGraph:
        if self.trajectory is None:
            raise SwarmposeError(f"{self.path}: has no gauss-newton section (\"trajectory\"); write it again with "
                                 f"`swarmpose scenario split`")
        try:
            return self.trajectory.local_graph(self.agent)
        except SwarmposeError as exc:  # e.g. poses joined to no other agent's: name the file that says so
            raise SwarmposeError(f"{self.path}: {exc}") from None

    def team(self) -> list[int]:
        if self.trajectory is None:
            raise SwarmposeError(f"{self.path}: has no gauss-newton section (\"trajectory\") naming the team")
        return list(self.trajectory.team)


def _one_pose_per_agent(scenario: Scenario) -> bool:
    return scenario.owner is None or bool(np.array_equal(scenario.owner, np.arange(scenario.n)))


def _consensus_section(problem: LocalProblem) -> dict[str, Any]:
    return {
        "neighbours": problem.neighbours.tolist(),
        "measurements": [{"to": int(j), "t": problem.t[k].tolist(), "R": problem.R[k].tolist()}
                         for k, j in enumerate(problem.to)],
        "initial": {"t": problem.initial_t.tolist(), "x": problem.initial_x.tolist()},
        "known_R": None if problem.known_R is None else problem.known_R.tolist(),
    }


def _trajectory_section(scenario: Scenario, agent: int) -> dict[str, Any]:
    from swarmpose.problem.local_graph import measurement_graph, owners

    graph, owner = measurement_graph(scenario), owners(scenario)
    mine = owner == agent
    incident = np.flatnonzero(mine[graph.i] | mine[graph.j])
    ends = np.concatenate([graph.i[incident], graph.j[incident]])
    foreign = np.unique(ends[~mine[ends]])
    poses = np.flatnonzero(mine)
    meas = [{"from": int(graph.i[k]), "to": int(graph.j[k]), "t": graph.t[k].tolist(), "R": graph.R[k].tolist(),
             "kappa": float(graph.kappa[k]), "tau": float(graph.tau[k])} for k in incident]
    return {"poses": poses.tolist(), "team": scenario.agents(),
            "foreign": [[int(p), int(owner[p])] for p in foreign], "measurements": meas,
            "initial": [{"t": scenario.initial_t[p].tolist(), "x": scenario.initial_x[p].tolist()} for p in poses]}


def agent_document(scenario: Scenario, agent: int) -> dict[str, Any]:
    """The ``swarmpose-agent/1`` document of agent ``agent`` of ``scenario``."""
    if agent not in set(scenario.agents()):
        raise SwarmposeError(f"{agent} is not an agent of scenario {scenario.name!r}")
    doc: dict[str, Any] = {"format": FORMAT, "scenario": scenario.name, "id": int(agent),
                           "dimension": scenario.dimension}
    if _one_pose_per_agent(scenario):
        doc.update(_consensus_section(local_problem(scenario, agent)))
    doc["trajectory"] = _trajectory_section(scenario, agent)
    doc["parameters"] = {"seed": int(scenario.seed), "noise": scenario.noise, "generator": scenario.parameters}
    return doc


def save_agent_file(scenario: Scenario, agent: int, path: str | Path) -> None:
    """Write agent ``agent``'s per-agent file (exact float reprs: loading gives its data back bit for bit)."""
    write_atomically(path, json.dumps(agent_document(scenario, agent), separators=(",", ":")) + "\n")


def _read_json(path: str) -> Any:
    """The parsed JSON of ``path``, or None if it is not JSON (then it is a Zenoh JSON5 file)."""
    try:
        return parse_json(read_text(path, "--config"), path)
    except NotJSONError:
        return None


def _consensus(f: Fields, doc: dict[str, Any], agent: int, d: int, name: str) -> LocalProblem:
    """The consensus section (its keys are at the top level of the document)."""
    rd = rotation.rotation_dim(d)
    neighbours = [f.integer(j, f"neighbours[{k}]", 0) for k, j in enumerate(f.listing(doc, "neighbours"))]
    if agent in neighbours or len(set(neighbours)) != len(neighbours):
        raise f.fail("neighbours", "must be distinct and must not contain the agent itself")
    raw = f.listing(doc, "measurements")
    to = np.zeros(len(raw), dtype=np.int64)
    t = np.zeros((len(raw), d))
    R = np.zeros((len(raw), d, d))
    for k, entry in enumerate(raw):
        where = f"measurements[{k}]"
        entry = f.mapping(entry, where)
        to[k] = f.integer(entry.get("to"), f"{where}.to", 0)
        if to[k] not in neighbours:
            raise f.fail(f"{where}.to", f"{to[k]} is not in neighbours")
        t[k] = f.array(entry.get("t"), f"{where}.t", (d,))
        R[k] = f.rotation(entry.get("R"), f"{where}.R", d)
    unmeasured = sorted(set(neighbours) - set(to.tolist()))
    if unmeasured:
        raise f.fail("measurements", f"no measurement of neighbours {unmeasured}")
    initial = doc.get("initial")
    if not isinstance(initial, dict):
        raise f.fail("initial", "expected an object {t, x}")
    known = doc.get("known_R")
    return LocalProblem(agent=agent, dimension=d, neighbours=np.array(sorted(neighbours), dtype=np.int64), to=to,
                        t=t, R=R, initial_t=f.array(initial.get("t"), "initial.t", (d,)),
                        initial_x=f.rotation_vector(initial.get("x"), "initial.x", rd),
                        known_R=None if known is None else f.rotation(known, "known_R", d), name=name)


def _trajectory_measurements(f: Fields, section: dict[str, Any], d: int,
                             known: set[int]) -> tuple[np.ndarray, ...]:
    raw = f.listing(section, "measurements", where="trajectory.measurements")
    m = len(raw)
    i, j = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    t, R, kappa, tau = np.zeros((m, d)), np.zeros((m, d, d)), np.ones(m), np.ones(m)
    for k, entry in enumerate(raw):
        where = f"trajectory.measurements[{k}]"
        entry = f.mapping(entry, where)
        i[k] = f.integer(entry.get("from"), f"{where}.from", 0)
        j[k] = f.integer(entry.get("to"), f"{where}.to", 0)
        if i[k] == j[k] or not {int(i[k]), int(j[k])} <= known:
            raise f.fail(where, f"measures {i[k]}->{j[k]}: each end must be an own or a foreign pose, and differ")
        t[k] = f.array(entry.get("t"), f"{where}.t", (d,))
        R[k] = f.rotation(entry.get("R"), f"{where}.R", d)
        kappa[k] = f.weight(entry.get("kappa"), f"{where}.kappa")
        tau[k] = f.weight(entry.get("tau"), f"{where}.tau")
    return i, j, t, R, kappa, tau


def _trajectory(f: Fields, value: Any, agent: int, d: int) -> Trajectory:
    """The gauss-newton section, validated (every measurement joins known poses; the team holds every owner)."""
    section = f.mapping(value, "trajectory")
    raw_poses = f.listing(section, "poses", where="trajectory.poses")
    poses = np.array([f.integer(p, f"trajectory.poses[{k}]", 0) for k, p in enumerate(raw_poses)], dtype=np.int64)
    raw_team = f.listing(section, "team", where="trajectory.team")
    team = [f.integer(a, f"trajectory.team[{k}]", 0) for k, a in enumerate(raw_team)]
    pairs = f.listing(section, "foreign", where="trajectory.foreign")
    for k, pair in enumerate(pairs):
        if not isinstance(pair, list) or len(pair) != 2:
            raise f.fail(f"trajectory.foreign[{k}]", "expected [pose id, owner agent]")
    foreign = np.array([f.integer(p[0], f"trajectory.foreign[{k}][0]", 0) for k, p in enumerate(pairs)], np.int64)
    foreign_owner = np.array([f.integer(p[1], f"trajectory.foreign[{k}][1]", 0) for k, p in enumerate(pairs)],
                             dtype=np.int64)
    if poses.size == 0 or len(set(poses.tolist())) != poses.size or np.any(np.diff(poses) < 0):
        raise f.fail("trajectory.poses", "expected distinct pose ids in increasing order, at least one")
    if set(poses.tolist()) & set(foreign.tolist()) or len(set(foreign.tolist())) != foreign.size:
        raise f.fail("trajectory.foreign", "foreign poses must be distinct and not own")
    if agent not in team or not set(foreign_owner.tolist()) <= set(team) - {agent}:
        raise f.fail("trajectory.team", "must hold this agent and every owner of a foreign pose (not this agent)")
    i, j, t, R, kappa, tau = _trajectory_measurements(f, section, d, set(poses.tolist()) | set(foreign.tolist()))
    rd = rotation.rotation_dim(d)
    initial = f.listing(section, "initial", poses.size, where="trajectory.initial")
    initial_t, initial_x = np.zeros((poses.size, d)), np.zeros((poses.size, rd))
    for k, entry in enumerate(initial):
        entry = f.mapping(entry, f"trajectory.initial[{k}]")
        initial_t[k] = f.array(entry.get("t"), f"trajectory.initial[{k}].t", (d,))
        initial_x[k] = f.rotation_vector(entry.get("x"), f"trajectory.initial[{k}].x", rd)
    return Trajectory(dimension=d, poses=poses, team=sorted(set(team)), foreign=foreign, foreign_owner=foreign_owner,
                      i=i, j=j, t=t, R=R, kappa=kappa, tau=tau, initial_t=initial_t, initial_x=initial_x)


def agent_file_from_dict(doc: Any, path: str) -> AgentFile:
    """Validate a parsed per-agent document; errors name the file and the field."""
    f = Fields(path)
    if not isinstance(doc, dict):
        raise f.fail("document", "expected a JSON object")
    if doc.get("format") != FORMAT:
        raise f.fail("format", f"expected {FORMAT!r}, got {shown(doc.get('format'))}")
    agent = f.integer(doc.get("id"), "id", 0)
    d = f.integer(doc.get("dimension"), "dimension", 2, 3)
    name = f.string(doc, "scenario")
    if not isinstance(doc.get("parameters", {}), dict):
        raise f.fail("parameters", "expected an object")
    consensus = _consensus(f, doc, agent, d, name) if "neighbours" in doc or "trajectory" not in doc else None
    trajectory = _trajectory(f, doc["trajectory"], agent, d) if "trajectory" in doc else None
    return AgentFile(path=path, agent=agent, name=name, consensus=consensus, trajectory=trajectory)


def load_agent_file(path: str | Path) -> AgentFile:
    """Read and validate a per-agent file."""
    path = str(path)
    doc = _read_json(path)
    if doc is None:
        raise InputError(path, None, "not valid JSON")
    return agent_file_from_dict(doc, path)


def classify_configs(paths: list[str]) -> tuple[AgentFile | None, str | None]:
    """Split ``--config`` files into (the per-agent file, the Zenoh configuration file).

    At most one of each: Zenoh has no way to merge two JSON5 files, and one process is one agent.
    """
    agent_file: AgentFile | None = None
    zenoh_path: str | None = None
    for path in paths:
        doc = _read_json(path)
        kind = doc.get("format") if isinstance(doc, dict) else None
        if kind == FORMAT:
            if agent_file is not None:
                raise SwarmposeError(f"--config {path}: a second per-agent file (first: {agent_file.path})")
            agent_file = agent_file_from_dict(doc, path)
        elif kind == SCENARIO_FORMAT:
            raise SwarmposeError(f"--config {path}: is a whole scenario; use --scenario {path} --id I, "
                                 f"or `swarmpose scenario split` it into per-agent files")
        else:
            if zenoh_path is not None:
                raise SwarmposeError(f"--config {path}: a second Zenoh configuration (first: {zenoh_path}); "
                                     f"merge them into one file")
            zenoh_path = path
    return agent_file, zenoh_path
