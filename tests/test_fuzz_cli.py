"""Fuzzed files given to the real commands, as subprocesses: exit code 1 and one line on standard error
naming the file — no traceback, no warning, no Rust source path.

The files are mutations of valid ones of the kinds tests/test_fuzz_readers.py generates, each of which
made a command fail with a traceback (or, for the Zenoh configuration, a segmentation fault) before
the readers were mended; the test names the reader bug each one is the example of.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from swarmpose.problem.agent_file import agent_document
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.scenarios import generators
from tests.conftest import swarmpose_command

pytestmark = pytest.mark.processes

REPO = Path(__file__).resolve().parents[1]


def _g2o(tmp: Path, name: str, mutate: Callable[[list[str]], list[str]]) -> Path:
    ring = generators.paper_ring(4, seed=1)
    write_g2o(tmp / name, ring.measurements, ring.truth_t, ring.truth_R)
    path = tmp / name
    path.write_text("\n".join(mutate(path.read_text().splitlines())) + "\n")
    return path


def _json(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def _replace_first(lines: list[str], prefix: str, field: int, value: str) -> list[str]:
    k = next(k for k, line in enumerate(lines) if line.startswith(prefix))
    tokens = lines[k].split()
    tokens[field] = value
    return [*lines[:k], " ".join(tokens), *lines[k + 1:]]


def _cases(tmp: Path, ring: Path) -> list[tuple[str, list[str], Path]]:
    """(what it exercises, argv, the file named in the message)."""
    doc = json.loads(ring.read_text())
    scenario = load_scenario(ring)
    agent = agent_document(scenario, 1)
    agent["trajectory"]["poses"] = [2**63]  # an id beyond int64
    fix = _g2o(tmp, "fix.g2o", lambda lines: [*lines, "FIX ²"])
    quaternion = _g2o(tmp, "quaternion.g2o", lambda lines: _replace_first(lines, "VERTEX", 5, "1e308"))
    coordinate = _g2o(tmp, "coordinate.g2o", lambda lines: _replace_first(lines, "VERTEX", 4, "1e308"))
    vertex = _g2o(tmp, "vertex.g2o", lambda lines: _replace_first(lines, "VERTEX", 1, "1e308"))
    information = _g2o(tmp, "information.g2o", lambda lines: _replace_first(lines, "EDGE", 9, "1.7e308"))
    huge_poses = _json(tmp, "poses.json", json.dumps({**doc, "poses": 2**40}))
    digits = _json(tmp, "digits.json", ring.read_text().replace('"seed":1', '"seed":' + "9" * 5000))
    nested = _json(tmp, "nested.json", "[" * 100_000 + "]" * 100_000)
    twice = _json(tmp, "twice.json", ring.read_text().replace('{"format"', '{"poses":4,"format"'))
    inventory = _json(tmp, "inventory.toml", (REPO / "deploy" / "inventory.example.toml").read_text()
                      .replace("[[hosts]]", "[[hosts]]\nlinks = [[]]", 1))
    faults = _json(tmp, "faults.json", '[{"at": 1e999, "action": "kill", "agent": 0}]')
    agent_file = _json(tmp, "agent-1.json", json.dumps(agent))
    deep = _json(tmp, "deep.json5", "{mode: " + "[" * 100_000 + "]" * 100_000 + "}")
    report = _json(tmp, "report.json", json.dumps({"poses": [{"id": 0, "owner": 0, "t": [0, 0, 0],
                                                              "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}],
                                                   "history": [{"t": 0.5, "log10_distance": -1.0}],
                                                   "events": True}))
    out = tmp / "out"
    return [
        ("FIX id str.isdigit() but not int()", ["info", str(fix)], fix),
        ("quaternion norm overflow", ["solve", str(quaternion), "--quiet"], quaternion),
        ("a coordinate whose square overflows (NaN cost)", ["solve", str(coordinate), "--quiet"], coordinate),
        ("vertex id beyond int64 (invalid cast)", ["scenario", "from-g2o", str(vertex), "--out", str(out) + ".json"],
         vertex),
        ("information overflow", ["info", str(information)], information),
        ("poses 2**40 allocated before the initial list was checked", ["info", str(huge_poses)], huge_poses),
        ("5000-digit integer (ValueError of json)", ["info", str(digits)], digits),
        ("nesting deeper than the recursion limit", ["info", str(nested)], nested),
        ("a key twice", ["scenario", "split", str(twice), "--out-dir", str(out)], twice),
        ("links = [[]] (unhashable)", ["deploy", "plan", str(inventory), "--scenario", str(ring), "--out-dir",
                                       str(out)], inventory),
        ("at = 1e999 (infinite)", ["spawn", str(ring), "--faults", str(faults)], faults),
        ("pose id 2**63 (int64 overflow)", ["agent", "--config", str(agent_file), "--connect", "tcp/127.0.0.1:1"],
         agent_file),
        ("JSON5 nested 100 000 deep (zenoh's parser overflows its stack)", ["router", "--config", str(deep)], deep),
        ("events: true (iterated)", ["plot", str(report), "--out", str(tmp / "r.png")], report),
    ]


def test_fuzzed_files_give_one_line_errors(tmp_path, ring):
    failures = []
    for what, argv, named in _cases(tmp_path, ring):
        proc = subprocess.run(swarmpose_command() + argv, capture_output=True, text=True, timeout=120)
        lines = proc.stderr.splitlines()
        ok = (proc.returncode == 1 and len(lines) == 1 and lines[0].startswith(f"swarmpose {argv[0]}: error: ")
              and str(named) in lines[0] and "Traceback" not in proc.stderr and ".rs:" not in proc.stderr)
        if not ok:
            failures.append((what, proc.returncode, proc.stderr[-600:]))
    assert not failures, failures
