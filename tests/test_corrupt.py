"""``swarmpose scenario corrupt``: seeded, reproducible outliers whose side file is the diff of the files."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.geometry import rotation
from swarmpose.problem.scenario import load_scenario
from swarmpose.tools.formats.g2o import read_g2o
from swarmpose.tools.scenarios.corrupt import corrupt, extent, is_odometry, random_translations
from tests.conftest import SHIPPED_DIR
from tests.test_pgo_cost import random_graph

INTEL = SHIPPED_DIR / "intel.g2o"

RunCli = Callable[..., tuple[int, str, str]]


def edge_lines(path: Path) -> list[tuple[float, ...]]:
    """The EDGE lines of a g2o file, in file order, as numbers (the writer's text of a number may
    differ from the file's, its value does not)."""
    return [tuple(float(x) for x in line.split()[1:]) for line in path.read_text().splitlines()
            if line.startswith("EDGE")]


def corrupt_file(run_cli: RunCli, src: Path, out: Path, *flags: str) -> dict:
    code, _, err = run_cli("scenario", "corrupt", src, "--out", out, *flags)
    assert code == 0, err
    return json.loads(out.with_suffix(".outliers.json").read_text())


def test_replaced_outliers_are_exactly_the_changed_edge_lines(run_cli: RunCli, tmp_path: Path) -> None:
    out = tmp_path / "intel-10.g2o"
    side = corrupt_file(run_cli, INTEL, out, "--outliers", "0.1", "--seed", "3")
    before, after = edge_lines(INTEL), edge_lines(out)
    assert len(before) == len(after) == side["edges"] == 2512
    changed = [k for k, (a, b) in enumerate(zip(before, after, strict=True)) if a != b]
    assert [o["edge"] for o in side["outliers"]] == changed
    graph = read_g2o(INTEL)
    loops = int((~is_odometry(graph)).sum())
    assert len(changed) == round(0.1 * loops) == 78
    for o in side["outliers"]:
        fields = after[o["edge"]]
        assert fields[:2] == (o["from"], o["to"]) and o["change"] == "replaced"
        assert abs(o["from"] - o["to"]) != 1
        assert fields[5:] == before[o["edge"]][5:]  # the information stays


def test_added_outliers_follow_the_files_edges(run_cli: RunCli, tmp_path: Path) -> None:
    out = tmp_path / "intel-add.g2o"
    side = corrupt_file(run_cli, INTEL, out, "--outliers", "0.05", "--seed", "1", "--add")
    before, after = edge_lines(INTEL), edge_lines(out)
    assert after[: len(before)] == before
    added = list(range(len(before), len(after)))
    assert [o["edge"] for o in side["outliers"]] == added and len(added) == round(0.05 * 785)
    for o in side["outliers"]:
        assert after[o["edge"]][:2] == (o["from"], o["to"]) and o["change"] == "added"
        assert abs(o["from"] - o["to"]) > 1
    assert read_g2o(out).m == len(after)


def test_the_seed_reproduces_the_file(run_cli: RunCli, tmp_path: Path) -> None:
    a, b, c = (tmp_path / f"{name}.g2o" for name in "abc")
    corrupt_file(run_cli, INTEL, a, "--outliers", "0.2", "--seed", "7")
    corrupt_file(run_cli, INTEL, b, "--outliers", "0.2", "--seed", "7")
    corrupt_file(run_cli, INTEL, c, "--outliers", "0.2", "--seed", "8")
    assert a.read_bytes() == b.read_bytes() and a.read_bytes() != c.read_bytes()
    assert a.with_suffix(".outliers.json").read_bytes() == b.with_suffix(".outliers.json").read_bytes()


def test_zero_outliers_rewrites_the_same_edges(run_cli: RunCli, tmp_path: Path) -> None:
    out = tmp_path / "same.g2o"
    side = corrupt_file(run_cli, INTEL, out, "--outliers", "0")
    assert side["outliers"] == [] and edge_lines(out) == edge_lines(INTEL)


def test_a_scenario_keeps_every_edge_measured_both_ways(run_cli: RunCli, scenario_file: Callable[..., Path],
                                                       tmp_path: Path) -> None:
    src = scenario_file("grid", width=4, height=4, seed=2)
    for flags in ((), ("--add",)):
        out = tmp_path / f"grid{len(flags)}.json"
        side = corrupt_file(run_cli, src, out, "--outliers", "0.5", "--seed", "2", *flags)
        scenario = load_scenario(out)  # the schema's checks: each edge measured both ways
        g = scenario.measurements
        assert side["outliers"] and side["edges"] == g.m
        derived = np.zeros(g.m, dtype=bool) if scenario.derived is None else scenario.derived
        assert derived.sum() == (len(side["outliers"]) // 2 if flags else 0)
        for k in np.flatnonzero(derived):  # derived ones are still exact inverses
            back = np.flatnonzero((g.i == g.j[k]) & (g.j == g.i[k]) & ~derived)
            assert any(np.allclose(g.R[k], g.R[b].T, atol=1e-12) for b in back)


@pytest.mark.parametrize(("flags", "message"), [
    (("--outliers", "1.5"), "expected a number in [0, 1], got 1.5"),
    (("--outliers", "-0.1"), "expected a number in [0, 1]"),
    (("--outliers", "nan"), "expected a number in [0, 1]"),
    (("--seed", "1"), "--outliers"),
])
def test_bad_flags_are_one_line_usage_errors(run_cli: RunCli, tmp_path: Path, flags: tuple[str, ...],
                                             message: str) -> None:
    code, _, err = run_cli("scenario", "corrupt", INTEL, "--out", tmp_path / "x.g2o", *flags)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_a_missing_file_is_a_one_line_error(run_cli: RunCli, tmp_path: Path) -> None:
    code, _, err = run_cli("scenario", "corrupt", tmp_path / "none.g2o", "--outliers", "0.1",
                           "--out", tmp_path / "x.g2o")
    assert code == 1 and "none.g2o" in err and len(err.strip().splitlines()) == 1


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.sampled_from([2, 3]), fraction=st.floats(0.0, 1.0))
def test_outliers_are_proper_rotations_within_the_extent(seed: int, d: int, fraction: float) -> None:
    graph = random_graph(np.random.default_rng(seed), n=12, loops=10, d=d)[0]
    result = corrupt(graph, fraction, seed)
    k = np.array([o["edge"] for o in result.outliers], dtype=np.int64)
    R = result.graph.R[k]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(d), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.all(np.abs(result.graph.t[k]) <= extent(graph))
    untouched = np.setdiff1d(np.arange(graph.m), k)
    assert np.array_equal(result.graph.t[untouched], graph.t[untouched])


@pytest.mark.parametrize("d", [2, 3])
def test_random_rotations_and_translations_are_uniform(d: int) -> None:
    """Haar measure: E[R] = 0 and E[tr(R)²] = 1 in 3-D (tr = 1 + 2cos θ, angle density (1 − cos θ)/π),
    2 in 2-D (tr = 2cos θ, θ uniform); translations uniform in [−e, e]: mean 0, variance e²/3."""
    rng = np.random.default_rng(0)
    R = rotation.random(rng, d, 200_000)
    assert np.abs(R.mean(axis=0)).max() < 0.01
    traces = np.trace(R, axis1=1, axis2=2)
    assert abs(np.mean(traces**2) - (1.0 if d == 3 else 2.0)) < 0.02
    span = np.arange(1.0, d + 1.0)
    t = random_translations(rng, span, 200_000)
    np.testing.assert_allclose(t.mean(axis=0), 0.0, atol=0.01 * span.max())
    np.testing.assert_allclose(t.var(axis=0), span**2 / 3.0, rtol=0.01)
