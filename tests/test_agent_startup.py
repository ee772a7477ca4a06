"""A consensus agent's start-up imports only what it uses: no scipy.  The scipy-free code it runs
instead (so3 exp/log, graph components) against scipy, the peer library it replaces there."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph
from scipy.spatial.transform import Rotation

from swarmpose.geometry import so3
from swarmpose.problem.graph import adjacency, components
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.scenarios.generators import random_geometric

BUILD_AGENT = """
import sys
from swarmpose.consensus.messages import decode_measurements
from swarmpose.problem.agent_file import ScenarioAgent
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime.settings import AgentSettings, make_agent

scenario = load_scenario(sys.argv[1])
agent = make_agent(ScenarioAgent(scenario, 0), AgentSettings(), connect=["tcp/127.0.0.1:1"])
peers = {j: make_agent(ScenarioAgent(scenario, j), AgentSettings(), connect=["tcp/127.0.0.1:1"])
         for j in agent.neighbours}
agent.estimator.start({j: decode_measurements(p.estimator.meas_payload(), j) for j, p in peers.items()})
agent.estimator.step({j: agent.estimator.decode_state(p.estimator.state_payload(1, 0, 1.0), j)
                      for j, p in peers.items()})
print(sorted(m for m in sys.modules if m == "scipy" or m.startswith("scipy.")))
"""


def test_building_and_stepping_a_consensus_agent_loads_no_scipy(tmp_path: Path) -> None:
    path = tmp_path / "rg8.json"
    save_scenario(random_geometric(8, seed=2), path)
    out = subprocess.run([sys.executable, "-c", BUILD_AGENT, str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_agent_entry_point_loads_no_scipy() -> None:
    code = "import sys, swarmpose.runtime.main; print('scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr


angles = st.one_of(st.floats(0.0, 1e-6), st.floats(0.5e-4, 2e-4), st.floats(0.0, np.pi),
                   st.floats(np.pi - 1e-6, np.pi), st.floats(np.pi, 6.0))
axes = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3)


@settings(max_examples=300, deadline=None)
@given(axis=axes, angle=angles)
def test_exp_and_log_match_scipy(axis: list[float], angle: float) -> None:
    x = np.asarray(axis) / np.linalg.norm(axis) * angle
    R = so3.exp(x)
    np.testing.assert_allclose(R, Rotation.from_rotvec(x).as_matrix(), rtol=0, atol=1e-15 * max(1.0, angle))
    want = Rotation.from_matrix(R).as_rotvec()
    got = so3.log(R)
    if np.linalg.norm(want) > np.pi - 1e-6:  # at θ = π, x and −x are the same rotation
        got = got if np.linalg.norm(got - want) < np.linalg.norm(got + want) else -got
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_log_matches_scipy_on_uniform_rotations_in_batches() -> None:
    R = Rotation.random(5000, random_state=np.random.default_rng(3)).as_matrix().reshape(50, 100, 3, 3)
    want = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(50, 100, 3)
    np.testing.assert_allclose(so3.log(R), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(so3.log(R[0, 0]), want[0, 0], rtol=0, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 40), edges=st.lists(st.tuples(st.integers(0, 39), st.integers(0, 39)), max_size=60))
def test_components_match_scipy(n: int, edges: list[tuple[int, int]]) -> None:
    pairs = np.array([(a % n, b % n) for a, b in edges], dtype=np.int64).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    count, labels = csgraph.connected_components(adjacency(n, i, j), directed=False)
    want = sorted((np.flatnonzero(labels == c).tolist() for c in range(count)), key=lambda g: (-len(g), g[0]))
    assert components(n, i, j) == want


def test_the_zygote_loads_no_scipy_and_starts_with_one_thread() -> None:
    code = ("import os, sys; os.environ['OPENBLAS_NUM_THREADS'] = '1'; import swarmpose.runtime.zygote as z; "
            "print('scipy' in sys.modules, z.task_count())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["False", "1"], out.stderr


def test_a_preloaded_scenario_is_used_until_its_file_changes(tmp_path: Path) -> None:
    from swarmpose.runtime import main

    path = tmp_path / "rg6.json"
    save_scenario(random_geometric(6, seed=1), path)
    main.preload_scenario(str(path))
    first = main._scenario(str(path))
    assert main._scenario(str(path)) is first
    save_scenario(random_geometric(7, seed=1), path)
    assert main._scenario(str(path)).n == 7
    main.preload_scenario(str(tmp_path / "missing.json"))  # an unreadable file is left to the agent to report
    assert str(tmp_path / "missing.json") not in main._PRELOADED
