"""Scenario generators, from-g2o conversion, save/load round trips and validation errors."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from scipy.spatial.distance import pdist, squareform

from swarmpose.errors import DisconnectedGraphError, InputError, SwarmposeError
from swarmpose.geometry import pose, so2, so3
from swarmpose.problem.graph import components
from swarmpose.problem.scenario import FORMAT, Scenario, load_scenario, save_scenario, scenario_from_dict
from swarmpose.tools.scenarios import generators
from swarmpose.tools.scenarios.generators import from_g2o, grid, paper_ring, random_geometric

EYE21 = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1"
INFO_B = "4 0 0 0 0 0 4 0 0 0 0 4 0 0 0 9 0 0 9 0 9"


def canonical(scenario: Scenario) -> str:
    return json.dumps(scenario.to_dict(), sort_keys=True)


def assert_same_scenario(a: Scenario, b: Scenario) -> None:
    assert a.to_dict() == b.to_dict()
    ga, gb = a.measurements, b.measurements
    for name in ("i", "j", "t", "R", "kappa", "tau"):
        assert np.array_equal(getattr(ga, name), getattr(gb, name)), name
    for name in ("edges", "initial_t", "initial_x", "owner", "truth_t", "truth_R", "derived"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None and y is None) or np.array_equal(x, y), name


# Generators ------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [
    lambda seed: paper_ring(5, seed=seed),
    lambda seed: grid(3, 4, seed=seed),
    lambda seed: random_geometric(30, seed=seed),
    lambda seed: paper_ring(6, seed=seed, dimension=2),
], ids=["paper-ring", "grid", "random-geometric", "paper-ring-2d"])
def test_generators_are_reproducible_by_seed(make):
    assert canonical(make(7)) == canonical(make(7))
    assert canonical(make(7)) != canonical(make(8))


def test_paper_ring_has_the_papers_structure():
    s = paper_ring(seed=1)
    g = s.measurements
    assert (s.n, s.dimension, s.owner) == (5, 3, None)
    assert s.agents() == [0, 1, 2, 3, 4]
    assert s.edges.tolist() == [[0, 1], [0, 4], [1, 2], [2, 3], [3, 4]]
    # every edge measured exactly once in each direction
    directed = sorted(zip(g.i.tolist(), g.j.tolist(), strict=True))
    expected = sorted([(a, b) for a, b in s.edges.tolist()] + [(b, a) for a, b in s.edges.tolist()])
    assert directed == expected and g.m == 10
    # truth: agents evenly on a circle in the plane z = 0, orientations in SO(3)
    assert s.truth_t is not None and s.truth_R is not None
    radius = np.linalg.norm(s.truth_t[:, :2], axis=1)
    assert np.allclose(radius, generators.RING_RADIUS) and np.array_equal(s.truth_t[:, 2], np.zeros(5))
    phi = np.unwrap(np.arctan2(s.truth_t[:, 1], s.truth_t[:, 0]))
    assert np.allclose(np.diff(phi), 2 * math.pi / 5)
    assert np.all(so3.rotation_error(s.truth_R) < 1e-14)
    # §VI initialisation: t ~ U[−1, 1]³, ‖x‖ ≤ π
    assert np.all(np.abs(s.initial_t) <= 1) and np.all(np.linalg.norm(s.initial_x, axis=1) <= math.pi)
    assert s.noise["t_std_m"] == pytest.approx(math.sqrt(0.1)) and s.noise["r_std_deg"] == pytest.approx(math.sqrt(10))
    # the two directions are measured independently: not pairwise consistent
    k01, k10 = directed.index((0, 1)), directed.index((1, 0))
    order = np.lexsort((g.j, g.i))
    a, b = order[k01], order[k10]
    inv_t, inv_R = pose.inverse(g.t[b], g.R[b])
    assert np.linalg.norm(g.t[a] - inv_t) > 1e-6 and np.abs(g.R[a] - inv_R).max() > 1e-6


def test_paper_ring_rejects_fewer_than_three_agents():
    with pytest.raises(SwarmposeError, match="at least 3 agents"):
        paper_ring(2)


def measurement_residuals(s: Scenario) -> tuple[np.ndarray, np.ndarray]:
    g = s.measurements
    assert s.truth_t is not None and s.truth_R is not None  # generated scenarios have their truth
    rel_t, rel_R = pose.relative(s.truth_t[g.i], s.truth_R[g.i], s.truth_t[g.j], s.truth_R[g.j])
    err_t = g.t - rel_t
    err_R = np.swapaxes(rel_R, -1, -2) @ g.R
    err_x = so3.log(err_R) if s.dimension == 3 else so2.log(err_R)[:, None]
    return err_t, err_x


@pytest.mark.parametrize(
    "noise_t, noise_r_deg", [(generators.PAPER_NOISE_T, generators.PAPER_NOISE_R_DEG), (0.02, 1.5)]
)
def test_ring_measurement_noise_is_consistent_with_the_parameters(noise_t, noise_r_deg):
    s = paper_ring(400, seed=3, noise_t=noise_t, noise_r_deg=noise_r_deg)
    err_t, err_x = measurement_residuals(s)
    N = err_t.size  # 800 measurements × 3 axes
    # sample variance: relative standard deviation √(2/N) ≈ 2.9%; 5σ bounds, fixed seed
    assert abs(err_t.var() / noise_t**2 - 1) < 5 * math.sqrt(2 / N)
    assert abs(np.degrees(err_x).var() / noise_r_deg**2 - 1) < 5 * math.sqrt(2 / N)
    assert abs(err_t.mean()) < 5 * noise_t / math.sqrt(N)
    # each direction independently: the noise of i→j and j→i is uncorrelated
    g = s.measurements
    index = {(a, b): k for k, (a, b) in enumerate(zip(g.i.tolist(), g.j.tolist(), strict=True))}
    fwd = [index[(a, b)] for a, b in s.edges.tolist()]
    bwd = [index[(b, a)] for a, b in s.edges.tolist()]
    corr = np.corrcoef(err_x[fwd].ravel(), err_x[bwd].ravel())[0, 1]
    assert abs(corr) < 5 / math.sqrt(len(fwd) * 3)


def test_two_d_paper_ring():
    s = paper_ring(8, seed=2, dimension=2, noise_r_deg=2.0)
    assert s.dimension == 2 and s.rotation_dim == 1
    assert s.measurements.R.shape == (16, 2, 2) and s.initial_x.shape == (8, 1)
    err_t, err_x = measurement_residuals(s)
    assert np.abs(np.degrees(err_x)).max() < 5 * 2.0


@pytest.mark.parametrize("seed", range(4))
def test_random_geometric_is_connected_and_joins_exactly_the_close_pairs(seed):
    s = random_geometric(40, seed=seed)
    assert len(components(s.n, s.edges[:, 0], s.edges[:, 1])) == 1
    radius = s.parameters["radius_m"]
    D = squareform(pdist(s.truth_t))
    close = {(a, b) for a in range(s.n) for b in range(a + 1, s.n) if D[a, b] <= radius}
    assert {tuple(e) for e in s.edges.tolist()} == close
    assert np.all(s.edges[:, 0] < s.edges[:, 1])
    assert s.measurements.m == 2 * len(s.edges)


def test_random_geometric_regenerates_until_connected():
    # With this seed and radius the first draws of positions are disconnected (replayed below
    # from the same generator); the generator must keep drawing until the graph is connected.
    n, radius, box, seed = 10, 1.6, 3.0, 0
    rng = np.random.default_rng(seed)
    first = rng.uniform(0.0, box, (n, 3))
    close = [(a, b) for a in range(n) for b in range(a + 1, n) if np.linalg.norm(first[a] - first[b]) <= radius]
    assert len(components(n, np.array([a for a, _ in close]), np.array([b for _, b in close]))) > 1
    s = random_geometric(n, seed=seed, radius=radius, box=box)
    assert s.truth_t is not None
    assert not np.array_equal(s.truth_t, first)
    assert len(components(s.n, s.edges[:, 0], s.edges[:, 1])) == 1


@pytest.mark.parametrize("width, height", [(3, 4), (5, 1), (6, 6), (2, 7)])
def test_grid_has_the_right_edges(width, height):
    s = grid(width, height, seed=0)
    assert s.n == width * height
    assert len(s.edges) == width * (height - 1) + height * (width - 1)
    assert s.measurements.m == 2 * len(s.edges)
    assert s.truth_t is not None
    lengths = np.linalg.norm(s.truth_t[s.edges[:, 1]] - s.truth_t[s.edges[:, 0]], axis=1)
    assert np.allclose(lengths, 1.0)  # 4-neighbour: only unit-distance lattice pairs
    assert len({tuple(e) for e in s.edges.tolist()}) == len(s.edges)


# from-g2o -----------------------------------------------------------------------------------------
ONE_WAY = [
    "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1",
    "VERTEX_SE3:QUAT 1 1 0 0 0 0 0.1 1",
    "VERTEX_SE3:QUAT 2 2 0 0 0 0.2 0 1",
    "VERTEX_SE3:QUAT 3 3 1 0 0.3 0 0 1",
    "VERTEX_SE3:QUAT 4 4 1 1 0 0 0 1",
    "VERTEX_SE3:QUAT 5 5 2 1 0.1 0.1 0.1 1",
    f"EDGE_SE3:QUAT 0 1 1 0 0 0 0 0.1 1 {EYE21}",
    f"EDGE_SE3:QUAT 1 2 1 0.1 0 0.05 0 0 1 {INFO_B}",
    f"EDGE_SE3:QUAT 2 1 -1 0 0.1 -0.05 0 0 1 {EYE21}",  # 1–2 measured both ways
    f"EDGE_SE3:QUAT 2 3 1 1 0 0.3 0 0 1 {EYE21}",
    f"EDGE_SE3:QUAT 3 4 1 0 1 0 0 0 1 {INFO_B}",
    f"EDGE_SE3:QUAT 3 4 1.1 0 1 0 0 0.01 1 {EYE21}",  # repeated one-way pair
    f"EDGE_SE3:QUAT 4 5 1 1 1 0.1 0.1 0.1 1 {EYE21}",
    f"EDGE_SE3:QUAT 5 0 -5 -2 -1 0 0 0 1 {EYE21}",
]


def test_from_g2o_one_agent_per_vertex_with_exact_inverse_reverse_measurements(g2o_file):
    path = g2o_file(ONE_WAY, name="oneway.g2o")
    s = from_g2o(path)
    g = s.measurements
    assert s.owner is None and s.agents() == list(range(6)) and s.truth_t is None
    assert s.edges.tolist() == [[0, 1], [0, 5], [1, 2], [2, 3], [3, 4], [4, 5]]
    original = 8
    assert g.m == original + 6  # every one-way measurement gets an inverse; 1↔2 already has both
    assert s.derived is not None
    assert s.derived.tolist() == [False] * original + [True] * 6
    for k in np.flatnonzero(s.derived):
        matches = [o for o in range(original) if (g.i[o], g.j[o]) == (g.j[k], g.i[k])]
        assert matches
        inv_t, inv_R = pose.inverse(g.t[matches], g.R[matches])
        exact = [np.array_equal(inv_t[n], g.t[k]) and np.array_equal(inv_R[n], g.R[k]) for n in range(len(matches))]
        assert any(exact)  # the exact inverse, bit for bit
        assert g.kappa[k] == g.kappa[matches[exact.index(True)]] and g.tau[k] == g.tau[matches[exact.index(True)]]
    assert g.kappa[1] == pytest.approx(4.5) and g.tau[1] == pytest.approx(4.0)  # SE-Sync weights carried over
    # initial estimate = the VERTEX guess as (t, axis-angle)
    assert np.array_equal(s.initial_t[3], [3.0, 1.0, 0.0])
    q = np.array([0.3, 0, 0, 1.0])
    assert np.allclose(so3.exp(s.initial_x[3]), so3.from_quaternion(q), atol=1e-15)
    # every direction of every edge is measured, so the document validates
    scenario_from_dict(s.to_dict())


@pytest.mark.parametrize("agents", [1, 2, 4, 6])
def test_from_g2o_with_agents_records_contiguous_owner_blocks(g2o_file, agents):
    s = from_g2o(g2o_file(ONE_WAY, name="oneway.g2o"), agents=agents)
    assert s.owner is not None
    owner = s.owner.tolist()
    assert len(owner) == 6 and sorted(set(owner)) == list(range(agents))
    assert owner == sorted(owner)  # contiguous blocks in pose order
    sizes = np.bincount(owner)
    assert sizes.max() - sizes.min() <= 1
    assert s.agents() == list(range(agents)) and s.agent_of(5) == agents - 1
    assert s.name == f"oneway-{agents}agents"


def test_from_g2o_errors(g2o_file):
    path = g2o_file(ONE_WAY, name="oneway.g2o")
    with pytest.raises(SwarmposeError, match=r"--agents must be in \[1, 6\], got 7"):
        from_g2o(path, agents=7)
    split = g2o_file(ONE_WAY[:6] + [ONE_WAY[6], ONE_WAY[10]], name="split.g2o")
    with pytest.raises(DisconnectedGraphError, match=r"split\.g2o: measurement graph is disconnected: 4 components"):
        from_g2o(split)


@pytest.mark.datasets
def test_from_g2o_on_a_dataset_round_trips(dataset, tmp_path):
    s = from_g2o(dataset("intel.g2o"), agents=4)
    assert (s.n, s.dimension, len(s.edges), s.measurements.m) == (1728, 2, 2512, 5024)
    assert s.derived is not None
    assert int(s.derived.sum()) == 2512
    out = tmp_path / "intel.json"
    save_scenario(s, out)
    assert_same_scenario(s, load_scenario(out))


# Save / load ------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [
    lambda p: paper_ring(5, seed=11),
    lambda p: grid(3, 3, seed=2, dimension=2, spread_deg=30.0),
    lambda p: random_geometric(25, seed=5, noise_t=0.05, noise_r_deg=0.5),
    lambda p: from_g2o(p, agents=3),
], ids=["paper-ring", "grid-2d", "random-geometric", "from-g2o"])
def test_save_load_round_trip_is_exact(g2o_file, tmp_path, make):
    s = make(g2o_file(ONE_WAY, name="oneway.g2o"))
    out = tmp_path / "s.json"
    save_scenario(s, out)
    back = load_scenario(out)
    assert_same_scenario(s, back)
    again = tmp_path / "again.json"
    save_scenario(back, again)
    assert again.read_bytes() == out.read_bytes()


def test_saved_document_has_the_schema_keys(scenario_file):
    doc = json.loads(scenario_file("paper-ring", seed=0).read_text())
    assert doc["format"] == FORMAT == "swarmpose-scenario/1"
    for key in ("name", "seed", "dimension", "poses", "owner", "edges", "measurements", "truth", "initial", "noise"):
        assert key in doc
    m = doc["measurements"][0]
    assert set(m) >= {"from", "to", "t", "R"} and len(m["R"]) == 3 and len(m["t"]) == 3
    assert set(doc["initial"][0]) == {"t", "x"} and set(doc["truth"][0]) == {"t", "R"}


# Validation ------------------------------------------------------------------------------------
def ring_doc():
    return paper_ring(5, seed=0).to_dict()


def remove_edge(doc, a, b):
    doc["edges"] = [e for e in doc["edges"] if e != [a, b]]
    doc["measurements"] = [m for m in doc["measurements"] if {m["from"], m["to"]} != {a, b}]


def edit(fn):
    doc = ring_doc()
    fn(doc)
    return doc


def set_measurement(k, key, value):
    return lambda d: d["measurements"][k].__setitem__(key, value)


INVALID = {
    "bad format string": (lambda d: d.__setitem__("format", "swarmpose-scenario/2"),
                          "format", "expected 'swarmpose-scenario/1', got 'swarmpose-scenario/2'"),
    "missing format": (lambda d: d.pop("format"), "format", "expected 'swarmpose-scenario/1', got None"),
    "dimension": (lambda d: d.__setitem__("dimension", 4), "dimension", "4 is out of range [2, 3]"),
    "poses not an integer": (lambda d: d.__setitem__("poses", "5"), "poses", "expected an integer, got str"),
    "poses zero": (lambda d: d.__setitem__("poses", 0), "poses", "0 is out of range (must be ≥ 1)"),
    "name": (lambda d: d.__setitem__("name", 3), "name", "expected a string"),
    "edge i >= j": (lambda d: d["edges"].__setitem__(0, [1, 0]), "edges[0]", "expected i < j, got [1, 0]"),
    "edge i == j": (lambda d: d["edges"].__setitem__(0, [2, 2]), "edges[0]", "expected i < j, got [2, 2]"),
    "edge vertex out of range": (lambda d: d["edges"].__setitem__(1, [0, 9]), "edges[1][1]",
                                 "9 is out of range [0, 4]"),
    "edge not a pair": (lambda d: d["edges"].__setitem__(2, [1, 2, 3]), "edges[2]", "expected [i, j]"),
    "edge twice": (lambda d: d["edges"].append([0, 1]), "edges", "lists a pair twice"),
    "edges not a list": (lambda d: d.__setitem__("edges", {"0": 1}), "edges", "expected a list, got dict"),
    "measurement on a non-edge": (lambda d: d["measurements"][0].__setitem__("to", 2),
                                  "measurements[0]", "measures 0->2, which is not an edge"),
    "missing direction": (lambda d: d["measurements"].pop(1),
                          "measurements", "edge [0, 4] has no measurement from 0 to 4"),
    "t wrong shape": (set_measurement(3, "t", [1.0, 2.0]), "measurements[3].t", "has shape (2,), expected (3,)"),
    "R wrong shape": (set_measurement(3, "R", [[1.0, 0.0], [0.0, 1.0]]), "measurements[3].R",
                      "has shape (2, 2), expected (3, 3)"),
    "R ragged": (set_measurement(3, "R", [[1.0, 0.0, 0.0], [0.0, 1.0]]), "measurements[3].R",
                 "expected numbers of shape (3, 3)"),
    "t NaN": (set_measurement(2, "t", [float("nan"), 0.0, 0.0]), "measurements[2].t", "has a NaN or infinite entry"),
    "t missing": (lambda d: d["measurements"][2].pop("t"), "measurements[2].t", "has shape (), expected (3,)"),
    "R not a rotation": (set_measurement(4, "R", [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]),
                         "measurements[4].R", "matrix is not a rotation (orthonormality/det error 2)"),
    "R scaled": (set_measurement(4, "R", [[1.1, 0, 0], [0, 1.1, 0], [0, 0, 1.1]]),
                 "measurements[4].R", "matrix is not a rotation (orthonormality/det error 0.331)"),
    "kappa not positive": (set_measurement(0, "kappa", -1.0), "measurements[0].kappa", "must be positive"),
    "from not an integer": (set_measurement(0, "from", 0.5), "measurements[0].from", "expected an integer, got float"),
    "initial length": (lambda d: d["initial"].pop(), "initial", "has 4 entries, expected 5"),
    "initial x shape": (lambda d: d["initial"][0].__setitem__("x", [0.0, 0.0]), "initial[0].x",
                        "has shape (2,), expected (3,)"),
    "initial t inf": (lambda d: d["initial"][1].__setitem__("t", [0.0, float("inf"), 0.0]), "initial[1].t",
                      "has a NaN or infinite entry"),
    "truth R not a rotation": (lambda d: d["truth"][1].__setitem__("R", [[0.0, 1, 0], [1, 0, 0], [0, 0, 1]]),
                               "truth[1].R", "matrix is not a rotation (orthonormality/det error 2)"),
    "truth length": (lambda d: d["truth"].pop(), "truth", "has 4 entries, expected 5"),
    "owner length": (lambda d: d.__setitem__("owner", [0, 0, 1]), "owner", "has 3 entries, expected 5"),
    "owner negative": (lambda d: d.__setitem__("owner", [0, 0, -1, 1, 1]), "owner[2]",
                       "-1 is out of range (must be ≥ 0)"),
    "noise not an object": (lambda d: d.__setitem__("noise", [1]), "noise", "expected an object"),
    "disconnected edges": (lambda d: (remove_edge(d, 2, 3), remove_edge(d, 3, 4)), "edges",
                           "measurement graph is disconnected: 2 components ({0, 1, 2, 4}; {3})"),
}


@pytest.mark.parametrize("case", list(INVALID), ids=list(INVALID))
def test_validation_errors_name_the_field(tmp_path, case):
    change, field, what = INVALID[case]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(edit(change)))
    with pytest.raises(InputError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: {field}: {what}"


def test_the_unmodified_document_is_valid(tmp_path):
    path = tmp_path / "good.json"
    doc = ring_doc()
    path.write_text(json.dumps(doc))
    assert load_scenario(path).to_dict() == doc
    # truth and owner may be null, noise/parameters may be absent
    lean = copy.deepcopy(doc)
    lean["truth"] = None
    lean.pop("noise")
    lean.pop("parameters")
    s = scenario_from_dict(lean)
    assert s.truth_t is None and s.noise == {}


@pytest.mark.parametrize("content, message", [
    ("{not json", ":1: not valid JSON: Expecting property name enclosed in double quotes"),
    ("[1, 2]", ": document: expected a JSON object"),
])
def test_unparsable_documents(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}{message}"


def test_binary_and_missing_scenario_files(tmp_path):
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(InputError, match=r"binary\.json: not a text file$"):
        load_scenario(path)
    with pytest.raises(InputError, match=r"nothere\.json: cannot read: No such file or directory$"):
        load_scenario(tmp_path / "nothere.json")


@pytest.mark.parametrize("case", ["bad format string", "R not a rotation", "missing direction", "disconnected edges"])
def test_cli_rejects_invalid_scenarios_with_one_line(tmp_path, run_cli, case):
    change, field, what = INVALID[case]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(edit(change)))
    code, out, err = run_cli("info", path)
    assert code == 1 and out == ""
    assert err == f"swarmpose info: error: {path}: {field}: {what}\n"


def test_cli_subprocess_rejects_an_invalid_scenario(tmp_path, run_process):
    path = tmp_path / "bad.json"
    path.write_bytes(b"\xff\xfe{}")
    proc = run_process("info", path)
    assert proc.returncode != 0 and proc.stdout == ""
    assert proc.stderr.splitlines() == [f"swarmpose info: error: {path}: not a text file"]
