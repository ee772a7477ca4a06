"""Every file reader, fuzzed: generated and mutated files (tests/fuzz_inputs.py) give either a value or
a one-line swarmpose error naming the file — never a traceback.

One test per reader family, each with ``SWARMPOSE_FUZZ_EXAMPLES`` examples (a few hundred in the
fast suite; ``SWARMPOSE_FUZZ_EXAMPLES=100000`` for the full run, docs/reliability.md), each
printing its rejections counted by reason (``-s``), like the wire fuzz.  The counts also assert
that the mutations reach the readers' checks (some inputs accepted, several reasons seen).
"""

from __future__ import annotations

import json
import warnings
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given

from swarmpose.errors import SwarmposeError
from swarmpose.problem.agent_file import agent_document, classify_configs, load_agent_file
from swarmpose.problem.scenario import load_scenario, save_scenario
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import Roles, Security, load_roles, read_password, team_policy
from swarmpose.tools.deployment.inventory import load_inventory
from swarmpose.tools.evaluation.truth import truth_for_poses
from swarmpose.tools.formats import trajectory
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.formats.tags import OTHER_ELEMENTS, TAGS
from swarmpose.tools.launch.fault_schedule import ACTIONS, load_schedule
from swarmpose.tools.scenarios import generators
from tests import fuzz_inputs as fz
from tests.test_toro import random_toro, toro_lines

REPO = Path(__file__).resolve().parents[1]


def fuzz(name: str, read: Callable[[str], Any], inputs: Any, path: Path, capsys: pytest.CaptureFixture[str],
         reasons_at_least: int = 3) -> Counter[str]:
    """Run ``read`` on ``SWARMPOSE_FUZZ_EXAMPLES`` files drawn from ``inputs``, print and return the counts."""
    counts: Counter[str] = Counter()

    @fz.FUZZ_SETTINGS
    @given(data=inputs)
    def run(data: bytes) -> None:
        counts[fz.outcome(read, path, data)] += 1

    run()
    with capsys.disabled():
        print("\n" + fz.report(name, counts))
    assert sum(counts.values()) >= fz.EXAMPLES
    assert counts["accepted"] > 0 and len(counts) > reasons_at_least, counts
    return counts


def _truth(scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    """A generated scenario's true poses (the generators always give them)."""
    assert scenario.truth_t is not None and scenario.truth_R is not None
    return scenario.truth_t, scenario.truth_R


# -- pose graphs ----------------------------------------------------------------------------------------------

def _g2o_bases(tmp: Path) -> list[bytes]:
    out = []
    for scenario in (generators.paper_ring(5, seed=1), generators.grid(3, 2, dimension=2, seed=2)):
        path = tmp / "base.g2o"
        write_g2o(path, scenario.measurements, scenario.truth_t, scenario.truth_R)
        text = path.read_text()
        out += [text.encode(), ("# a comment\n" + text + f"FIX 0\n\n{text.splitlines()[-1]}  # trailing\n").encode()]
    rng = np.random.default_rng(3)
    out += [("\n".join(toro_lines(random_toro(rng, d, 5, 2))) + "\n").encode() for d in (2, 3)]
    return out


def test_g2o_and_toro_reader(tmp_path, capsys):
    tokens = fz.hostile_tokens(*TAGS, *list(OTHER_ELEMENTS)[:5], "FIX", "VERTEX_SE3", "EDGE_SE3:QUAT#")
    fuzz("g2o/TORO", read_g2o, fz.mutated_text(_g2o_bases(tmp_path), tokens), tmp_path / "input.g2o", capsys)


# -- trajectories ---------------------------------------------------------------------------------------------

def _trajectory_bases(tmp: Path) -> list[bytes]:
    t, R = _truth(generators.paper_ring(4, seed=5))
    path = tmp / "base.txt"
    out = []
    for write in (lambda: trajectory.write_tum(path, np.arange(4), t, R),
                  lambda: trajectory.write_tum(path, np.linspace(0.5, 2.0, 4), t, R),
                  lambda: trajectory.write_kitti(path, t, R)):
        write()
        out.append(path.read_bytes())
    return out


def _read_trajectories(path: str) -> None:
    """Every trajectory reader on the file — each format's, plot's ``--truth`` (their rejections
    checked), then TUM or KITTI by the count of numbers, whose outcome is counted."""
    def truth(p: str | Path) -> object:  # plot --truth / solve --truth: matched to poses 0…2 of a 3-D estimate
        return truth_for_poses(p, np.arange(3), 3)

    for read in (trajectory.read_tum, trajectory.read_kitti, truth):
        try:
            read(path)
        except SwarmposeError as exc:
            fz.check_message(exc, path)
    trajectory.read_trajectory(path)


def test_trajectory_readers(tmp_path, capsys):
    fuzz("TUM/KITTI", _read_trajectories, fz.mutated_text(_trajectory_bases(tmp_path), fz.hostile_tokens("#")),
         tmp_path / "input.txt", capsys)


# -- scenarios and per-agent files ------------------------------------------------------------------------------

def _scenario_bases(tmp: Path) -> list[str]:
    path = tmp / "base.g2o"
    ring = generators.paper_ring(4, seed=1)
    write_g2o(path, ring.measurements, ring.truth_t, ring.truth_R)
    scenarios = [ring, generators.grid(2, 2, dimension=2, seed=2), generators.from_g2o(path, agents=2)]
    out = []
    for scenario in scenarios:
        save_scenario(scenario, tmp / "base.json")
        out.append((tmp / "base.json").read_text())
    return out


JSON_WORDS = ("format", "swarmpose-scenario/1", "swarmpose-agent/1", "measurements", "poses", "owner", "truth")


def test_scenario_reader(tmp_path, capsys):
    fuzz("scenario", load_scenario, fz.mutated_json(_scenario_bases(tmp_path), fz.hostile_tokens(*JSON_WORDS)),
         tmp_path / "input.json", capsys)


def _agent_bases(tmp: Path) -> list[str]:
    docs = []
    for text in _scenario_bases(tmp):
        scenario = load_scenario_text(tmp, text)
        docs += [json.dumps(agent_document(scenario, a)) for a in scenario.agents()[:2]]
    return docs


def load_scenario_text(tmp: Path, text: str) -> Any:
    (tmp / "base.json").write_text(text)
    return load_scenario(tmp / "base.json")


def _read_agent_file(path: str) -> None:
    """What ``swarmpose agent --config FILE`` does with a per-agent file: classify, load, build its views."""
    classify_configs([path])
    agent = load_agent_file(path)
    if agent.consensus is not None:
        agent.local_problem()
    if agent.trajectory is not None:
        agent.local_graph()
        agent.team()


def test_a_rotation_vector_whose_angle_overflows_is_one_line_for_both_file_kinds(tmp_path: Path) -> None:
    """The 10⁵ fuzz's find: ``initial.x`` of 4.6e299 is finite, but its norm overflows and ``exp`` took
    the sine of infinity (numpy warnings, a NaN rotation); both readers refuse it, naming the field."""
    bases = [json.loads(text) for text in _scenario_bases(tmp_path)]
    scenario = next(doc for doc in bases if len(doc["initial"][0]["x"]) == 3)
    scenario["initial"][0]["x"][0] = -4.582259030406959e299
    agent = next(json.loads(text) for text in _agent_bases(tmp_path) if "trajectory" in json.loads(text))
    agent["trajectory"]["initial"][0]["x"][0] = -4.582259030406959e299
    for doc, read, field in ((scenario, load_scenario, "initial[0].x"),
                             (agent, _read_agent_file, "trajectory.initial[0].x")):
        path = tmp_path / "overflow.json"
        path.write_text(json.dumps(doc))
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a numpy warning fails the test
            with pytest.raises(SwarmposeError) as caught:
                read(str(path))
        assert str(caught.value) == f"{path}: {field}: is a rotation vector whose angle overflows a float"


def test_agent_file_reader(tmp_path, capsys):
    fuzz("per-agent file", _read_agent_file, fz.mutated_json(_agent_bases(tmp_path), fz.hostile_tokens(*JSON_WORDS)),
         tmp_path / "input.json", capsys)


# -- deployment inventories -------------------------------------------------------------------------------------

INVENTORY_WORDS = ('"alpha"', '"beta"', "[[hosts]]", "[security]", "[agent]", "[observer]", "name", "agents",
                   "links", "address", "listen", "port", "=", "[0, 1]", '["alpha"]', "{a = 1}", "[[]]", '"0.0.0.0"',
                   "1979-05-27", '"""', "'''", "nan", "inf", "+inf", "0o17", "0x" + "f" * 4000, "[" * 5000, "true")


def test_inventory_reader(tmp_path, capsys):
    example = (REPO / "deploy" / "inventory.example.toml").read_bytes()
    plain = b'namespace = "lab"\n[[hosts]]\nname = "a"\naddress = "127.0.0.1"\nagents = [0, 1, 2]\n' \
            b'[[hosts]]\nname = "b"\naddress = "b.lab"\nagents = [3]\nlinks = ["a"]\n[agent]\nrate = 50\n'
    fuzz("inventory", lambda p: load_inventory(p, list(range(12)) if b"alpha" in Path(p).read_bytes() else
                                                list(range(4))),
         fz.mutated_text([example, plain], fz.hostile_tokens(*INVENTORY_WORDS)), tmp_path / "input.toml", capsys)


# -- fault schedules --------------------------------------------------------------------------------------------

def test_fault_schedule_reader(tmp_path, capsys):
    events = [{"at": 0.5, "action": "kill", "agent": 2}, {"at": 2.0, "action": "restart", "agent": 2},
              {"at": 4.0, "action": "stop", "agent": 1}, {"at": 7.0, "action": "cont", "agent": 1},
              {"at": 8, "action": "kill-router"}, {"at": 9.5, "action": "restart-router"}]
    bases = [json.dumps(events), json.dumps({"faults": events[:3]}), "[]"]
    fuzz("fault schedule", lambda p: load_schedule(p, [0, 1, 2, 3, 4]),
         fz.mutated_json(bases, fz.hostile_tokens(*ACTIONS, "faults", "at", "agent")), tmp_path / "input.json", capsys)


# -- Zenoh configurations, ACL roles, passwords -----------------------------------------------------------------

def _zenoh_bases(tmp: Path) -> tuple[list[bytes], list[str]]:
    for name in ("ca.pem", "cert.pem", "key.pem", "users.txt"):
        (tmp / name).write_text("x\n")
    text = [(REPO / "deploy" / name).read_bytes() for name in ("client.json5", "observer.json5", "router.json5",
                                                               "router-site-b.json5")]
    roles = Roles(namespace="lab", agents={"agent-0": 0, "agent-1": 1}, observers=["observer"], routers=["r-b"])
    tls = {"root_ca_certificate": str(tmp / "ca.pem"), "listen_certificate": str(tmp / "cert.pem"),
           "listen_private_key": str(tmp / "key.pem"), "enable_mtls": True}
    docs = [{"mode": "client", "connect": {"endpoints": ["tcp/127.0.0.1:7447"]},
             "scouting": {"multicast": {"enabled": False}}},
            {"mode": "router", "listen": {"endpoints": ["tls/127.0.0.1:7447"]},
             "transport": {"link": {"tls": tls}, "auth": {"usrpwd": {"dictionary_file": str(tmp / "users.txt")}}},
             "access_control": team_policy(roles)}]
    return text, [json.dumps(doc) for doc in docs]


def _read_zenoh_config(path: str) -> None:
    """What ``--config FILE.json5`` goes through in an agent (a client) and in a router."""
    zconfig.client_config(["tcp/127.0.0.1:7447"], path)
    zconfig.router_config([], None, path)


def test_zenoh_config_reader(tmp_path, capsys):
    text, docs = _zenoh_bases(tmp_path)
    words = fz.hostile_tokens("mode", "client", "router", "peer", "endpoints", "tcp/127.0.0.1:7447", "tls/x",
                              '"tcp/999.1.1.1:7447"', '"garbage"', "enabled", "access_control", "//", "/*", "*/")
    inputs = fz.mutated_text(text, words) | fz.mutated_json(docs, words)
    fuzz("Zenoh JSON5 --config", _read_zenoh_config, inputs, tmp_path / "input.json5", capsys)


def _read_roles(tmp: Path) -> Callable[[str], None]:
    """What ``swarmpose router --acl FILE`` does with a roles file: read it, write its policy into the
    router's configuration (with the mutual TLS and user dictionary the policy needs)."""
    for name in ("ca.pem", "cert.pem", "key.pem", "users.txt"):
        (tmp / name).write_text("x\n")
    files = {"tls_ca": str(tmp / "ca.pem"), "tls_cert": str(tmp / "cert.pem"), "tls_key": str(tmp / "key.pem"),
             "users_file": str(tmp / "users.txt")}

    def read(path: str) -> None:
        security = Security(mtls=True, roles=load_roles(path), **files)
        zconfig.router_config(["tls/127.0.0.1:7447"], security=security)

    return read


def test_acl_roles_reader(tmp_path, capsys):
    doc = {"format": "swarmpose-acl/1", "namespace": "field", "agents": {"agent-0": 0, "agent-1": 1, "agent-2": 2},
           "observers": ["observer"], "routers": ["router-beta", "router-gamma"]}
    bases = [json.dumps(doc), json.dumps({"format": "swarmpose-acl/1"})]
    tokens = fz.hostile_tokens("agents", "observers", "routers")
    fuzz("ACL roles", _read_roles(tmp_path), fz.mutated_json(bases, tokens), tmp_path / "roles.json", capsys)


def test_password_file_reader(tmp_path, capsys):
    bases = [b"s3cret\n", b"correct horse battery staple", "pässwörd\nsecond line\n".encode()]
    fuzz("password file", read_password, fz.mutated_text(bases, fz.hostile_tokens()), tmp_path / "password",
         capsys, reasons_at_least=1)


# -- run reports for swarmpose plot -----------------------------------------------------------------------------

def _report_bases() -> list[str]:
    from swarmpose.tools.formats.poses import pose_entries
    from swarmpose.tools.simulation import SimulateOptions, simulate

    ring = generators.paper_ring(4, seed=1)
    simulated = simulate(ring, SimulateOptions(tol=1e-3, steps=200)).report
    ids = np.arange(4)
    t, R = _truth(ring)
    observed = {"verdict": "converged", "converged": True, "verdict_s": 2.5, "distance_to_equilibrium": 1e-7,
                "tol": 1e-6, "poses": pose_entries(ids, ids, t, R),
                "history": [{"t": 0.5 * k, "log10_distance": -k} for k in range(6)],
                "events": [{"t": 0.1, "event": "join", "agent": a} for a in range(4)] + [
                    {"t": 1.0, "event": "leave", "agent": 2}]}
    gauss_newton = {"estimator": "gauss-newton", "cost_centralized": 1.5,
                    "estimates": [{"id": 0, "poses": [0, 1], "t": t[:2].tolist(), "R": R[:2].tolist()},
                                  {"id": 1, "poses": [2, 3], "t": t[2:].tolist(), "R": R[2:].tolist()}],
                    "history": {"rounds": [0, 1, 2], "cost": [3.0, 2.0, 1.5000001]}}
    return [json.dumps(simulated), json.dumps(observed), json.dumps(gauss_newton)]


def test_plot_report_reader(tmp_path, capsys):
    from swarmpose.tools.commands.plot import _picture

    fuzz("plot report", _picture, fz.mutated_json(_report_bases(), fz.hostile_tokens("poses", "estimates", "history")),
         tmp_path / "report.json", capsys)
