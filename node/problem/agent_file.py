"""Per-agent files (``swarmpose-agent/1``): everything one agent knows, and nothing else.

``swarmpose scenario split`` writes one per agent, so an agent on another machine needs no
global scenario file; ``swarmpose agent --config FILE`` runs from it.  Schema::

    {"format": "swarmpose-agent/1", "scenario": str, "id": int, "dimension": 3 | 2,
     "neighbours": [int, ...],
     "measurements": [{"to": j, "t": [d floats], "R": [[d floats] * d]}, ...],   # its raw ones
     "initial": {"t": [d floats], "x": [r floats]},
     "known_R": [[d floats] * d] | null,    # its true rotation; only if the scenario has truth
     "parameters": {"seed": int, "noise": {...}, "generator": {...}}}          # provenance

``known_R`` is what ``--mode translation`` needs (the consensus paper's case 1, rotations
known); ``parameters`` records where the file came from and is not used to run.

``--config`` is repeatable and :func:`classify_configs` tells the two kinds of file apart by
content: a JSON document whose ``format`` is ``swarmpose-agent/1`` is a per-agent file,
anything else is a Zenoh JSON5 configuration.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.problem.local import LocalProblem
from swarmpose.problem.scenario import FORMAT as SCENARIO_FORMAT
from swarmpose.problem.scenario import Scenario, _Fields

FORMAT = "swarmpose-agent/1"


def agent_document(problem: LocalProblem, scenario: Scenario) -> dict[str, Any]:
    """The ``swarmpose-agent/1`` document of ``problem``, taken from ``scenario``."""
    return {
        "format": FORMAT,
        "scenario": problem.name,
        "id": problem.agent,
        "dimension": problem.dimension,
        "neighbours": problem.neighbours.tolist(),
        "measurements": [{"to": int(j), "t": problem.t[k].tolist(), "R": problem.R[k].tolist()}
                         for k, j in enumerate(problem.to)],
        "initial": {"t": problem.initial_t.tolist(), "x": problem.initial_x.tolist()},
        "known_R": None if problem.known_R is None else problem.known_R.tolist(),
        "parameters": {"seed": int(scenario.seed), "noise": scenario.noise, "generator": scenario.parameters},
    }


def save_agent_config(problem: LocalProblem, scenario: Scenario, path: str | Path) -> None:
    """Write ``problem`` as a per-agent file (exact float reprs, so loading gives it back bit for bit)."""
    Path(path).write_text(json.dumps(agent_document(problem, scenario), separators=(",", ":")) + "\n")


def _read_json(path: str) -> Any:
    """The parsed JSON of ``path``, or None if it is not JSON (then it is a Zenoh JSON5 file)."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise SwarmposeError(f"--config {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SwarmposeError(f"--config {path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return None


def agent_config_from_dict(doc: Any, path: str) -> LocalProblem:
    """Validate a parsed per-agent document; errors name the file and the field."""
    f = _Fields(path)
    if not isinstance(doc, dict):
        raise f.fail("document", "expected a JSON object")
    if doc.get("format") != FORMAT:
        raise f.fail("format", f"expected {FORMAT!r}, got {doc.get('format')!r}")
    agent = f.integer(doc.get("id"), "id", 0)
    d = f.integer(doc.get("dimension"), "dimension", 2, 3)
    rd = 3 if d == 3 else 1
    name = doc.get("scenario", "")
    if not isinstance(name, str):
        raise f.fail("scenario", "expected a string")
    neighbours = [f.integer(j, f"neighbours[{k}]", 0) for k, j in enumerate(f.listing(doc, "neighbours"))]
    if agent in neighbours or len(set(neighbours)) != len(neighbours):
        raise f.fail("neighbours", "must be distinct and must not contain the agent itself")
    raw = f.listing(doc, "measurements")
    to = np.zeros(len(raw), dtype=np.int64)
    t = np.zeros((len(raw), d))
    R = np.zeros((len(raw), d, d))
    for k, entry in enumerate(raw):
        where = f"measurements[{k}]"
        if not isinstance(entry, dict):
            raise f.fail(where, "expected an object")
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
    if not isinstance(doc.get("parameters", {}), dict):
        raise f.fail("parameters", "expected an object")
    return LocalProblem(
        agent=agent,
        dimension=d,
        neighbours=np.array(sorted(neighbours), dtype=np.int64),
        to=to,
        t=t,
        R=R,
        initial_t=f.array(initial.get("t"), "initial.t", (d,)),
        initial_x=f.array(initial.get("x"), "initial.x", (rd,)),
        known_R=None if known is None else f.rotation(known, "known_R", d),
        name=name,
    )


def load_agent_config(path: str | Path) -> LocalProblem:
    """Read a per-agent file into the agent's :class:`LocalProblem`."""
    path = str(path)
    doc = _read_json(path)
    if doc is None:
        raise InputError(path, None, "not valid JSON")
    return agent_config_from_dict(doc, path)


def classify_configs(paths: list[str]) -> tuple[LocalProblem | None, str | None]:
    """Split ``--config`` files into (the per-agent problem, the Zenoh configuration file).

    At most one of each: Zenoh has no way to merge two JSON5 files, and one process is one agent.
    """
    problem: LocalProblem | None = None
    agent_path: str | None = None
    zenoh_path: str | None = None
    for path in paths:
        doc = _read_json(path)
        kind = doc.get("format") if isinstance(doc, dict) else None
        if kind == FORMAT:
            if agent_path is not None:
                raise SwarmposeError(f"--config {path}: a second per-agent file (first: {agent_path})")
            problem, agent_path = agent_config_from_dict(doc, path), path
        elif kind == SCENARIO_FORMAT:
            raise SwarmposeError(f"--config {path}: is a whole scenario; use --scenario {path} --id I, "
                                 f"or `swarmpose scenario split` it into per-agent files")
        else:
            if zenoh_path is not None:
                raise SwarmposeError(f"--config {path}: a second Zenoh configuration (first: {zenoh_path}); "
                                     f"merge them into one file")
            zenoh_path = path
    return problem, zenoh_path
