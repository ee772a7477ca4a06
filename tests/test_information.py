"""Information matrices that are not positive definite but give positive SE-Sync weights, as 5021 of
the 16869 edges of SE-Sync's ``cubicle`` (τ ≈ 30, κ ≈ 7.5): they read, the isotropic objective
solves them to GTSAM's cost, and the full-information objective refuses them on one line naming the
file and the line of the first such edge.  Also the weights' closed forms and their checks."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.pgo.cost import FULL, sesync_cost
from swarmpose.pgo.pipeline import check_full_information, solve
from swarmpose.problem.graph import PoseGraph
from swarmpose.tools.formats.g2o import read_g2o, write_g2o
from swarmpose.tools.formats.information import sesync_weights
from tests.test_pgo_cost import random_graph


def cubicle_like(d: int) -> np.ndarray:
    """An indefinite information matrix with τ = 30, κ = 7.5 (I_tt = 30·I, I_RR = 15·I in 3-D,
    I_θθ = 7.5 in 2-D) and cross blocks too large for positive definiteness."""
    if d == 3:
        return np.block([[30.0 * np.eye(3), 25.0 * np.eye(3)], [25.0 * np.eye(3), 15.0 * np.eye(3)]])
    return np.array([[30.0, 0.0, 20.0], [0.0, 30.0, 0.0], [20.0, 0.0, 7.5]])


def cubicle_graph(d: int, tmp_path: Path) -> tuple[Path, PoseGraph, np.ndarray]:
    """A random graph where every third edge has :func:`cubicle_like` information, written as g2o;
    returns the file, the graph read back and which edges are indefinite."""
    graph, _, _ = random_graph(np.random.default_rng(7 + d), n=40, loops=60, d=d, rot_std=0.05, trans_std=0.1)
    assert graph.information is not None
    information = graph.information.copy()
    indefinite = np.arange(graph.m) % 3 == 1
    information[indefinite] = cubicle_like(d)
    path = tmp_path / f"cubicle-like-{d}d.g2o"
    write_g2o(path, PoseGraph(d, graph.n, graph.i, graph.j, graph.t, graph.R, graph.kappa, graph.tau,
                              information=information, initial_t=graph.initial_t, initial_R=graph.initial_R))
    return path, read_g2o(path), indefinite


@pytest.mark.parametrize("d", [2, 3])
def test_indefinite_information_with_positive_weights_reads(tmp_path: Path, d: int) -> None:
    path, graph, indefinite = cubicle_graph(d, tmp_path)
    assert graph.information is not None
    assert np.all(np.linalg.eigvalsh(graph.information[indefinite])[:, 0] < 0)
    assert np.allclose(graph.tau[indefinite], 30.0, rtol=1e-15, atol=0)
    assert np.allclose(graph.kappa[indefinite], 7.5, rtol=1e-15, atol=0)
    assert graph.lines is not None
    assert graph.lines.tolist() == list(range(graph.n + 1, graph.n + graph.m + 1))  # VERTEX lines, then edges


@pytest.mark.parametrize("d", [2, 3])
def test_isotropic_solve_reaches_gtsams_cost(tmp_path: Path, d: int) -> None:
    """GTSAM with isotropic noise models of precision 4κ (rotation), 2τ (translation) from the file's
    weights — how SE-Sync and GTSAM read cubicle — as in ``swarmpose bench solve``."""
    pytest.importorskip("gtsam")
    from swarmpose.tools.bench.solve import gtsam_problem, gtsam_solve

    _, graph, _ = cubicle_graph(d, tmp_path)
    solution = solve(graph)
    t, R, _ = gtsam_solve(graph, gtsam_problem(graph))
    gtsam_cost = sesync_cost(graph, t, R).total
    assert solution.converged
    assert solution.cost.total <= gtsam_cost * (1 + 1e-6)
    assert solution.cost.total == pytest.approx(gtsam_cost, rel=1e-4)


@pytest.mark.parametrize("d", [2, 3])
def test_full_information_refuses_them_naming_the_first_line(tmp_path: Path, d: int) -> None:
    path, graph, indefinite = cubicle_graph(d, tmp_path)
    assert graph.lines is not None
    first = int(graph.lines[np.flatnonzero(indefinite)[0]])
    smallest = float(np.linalg.eigvalsh(cubicle_like(d))[0])
    with pytest.raises(SwarmposeError) as info:
        solve(graph, information=FULL, source=str(path))
    assert str(info.value) == (
        f"{path}:{first}: edge information matrix is not positive definite (smallest eigenvalue {smallest:.3g}) "
        "and the full-information objective (--information full) needs positive-definite ones; use the default "
        "--information isotropic (the SE-Sync weights τ, κ)")


def test_full_information_cli_error_is_one_line(tmp_path: Path, run_cli: Callable[..., tuple[int, str, str]]) -> None:
    path, graph, indefinite = cubicle_graph(3, tmp_path)
    assert graph.lines is not None
    code, out, err = run_cli("solve", path, "--information", "full")
    assert code == 1 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"swarmpose solve: error: {path}:{graph.lines[np.flatnonzero(indefinite)[0]]}: edge ")
    assert "--information isotropic" in err
    code, out, err = run_cli("solve", path)
    assert code == 0, err


def test_full_information_without_lines_or_matrices() -> None:
    graph, _, _ = random_graph(np.random.default_rng(2), n=6, loops=2)
    assert graph.information is not None
    check_full_information(graph)  # positive definite: nothing to say
    information = graph.information.copy()
    information[4] = cubicle_like(3)
    bad = PoseGraph(3, graph.n, graph.i, graph.j, graph.t, graph.R, graph.kappa, graph.tau, information=information)
    with pytest.raises(SwarmposeError, match=r"^input: measurement 4 information matrix is not positive definite"):
        check_full_information(bad)
    bare = PoseGraph(3, graph.n, graph.i, graph.j, graph.t, graph.R, graph.kappa, graph.tau)
    with pytest.raises(SwarmposeError, match=r"^g\.g2o: the full-information objective .* this graph has none; use"):
        solve(bare, information=FULL, source="g.g2o")


# The weights -------------------------------------------------------------------------------------
def _weights(info: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    return sesync_weights("w.g2o", list(range(1, len(info) + 1)), info, d, "EDGE")


def test_weights_are_the_closed_forms_on_indefinite_blocks() -> None:
    """τ = 3/tr(I_tt⁻¹) = 3/Σ 1/λ also when I_tt itself is indefinite (eigenvalues 1, 2, −10)."""
    Q = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    info = np.zeros((1, 6, 6))
    info[0, :3, :3] = Q @ np.diag([1.0, 2.0, -10.0]) @ Q.T
    info[0, 3:, 3:] = np.diag([4.0, 4.0, 4.0])
    kappa, tau = _weights(info, 3)
    assert tau[0] == pytest.approx(3.0 / (1.0 + 0.5 - 0.1), rel=1e-13)
    assert kappa[0] == pytest.approx(3.0 / (2.0 * 0.75), rel=1e-14)


def test_nearly_singular_blocks_still_give_weights() -> None:
    info = np.zeros((1, 3, 3))
    info[0, :2, :2] = np.diag([1.0, 1e-12])
    info[0, 2, 2] = 2.0
    kappa, tau = _weights(info, 2)
    assert tau[0] == pytest.approx(2.0 / (1.0 + 1e12), rel=1e-12) and kappa[0] == 2.0


@pytest.mark.parametrize(("block", "message"), [
    (np.diag([1.0, 1.0, 0.0]), "translation information block I_tt is singular: no SE-Sync weight τ = 3/tr(I_tt⁻¹)"),
    (np.zeros((3, 3)), "translation information block I_tt is singular: no SE-Sync weight τ = 3/tr(I_tt⁻¹)"),
    (np.diag([1.0, 1.0, -0.5]), "translation information gives no positive finite SE-Sync weight τ = 3/tr(I_tt⁻¹) "
                                "(tr(I_tt⁻¹) = 0)"),
    (np.diag([1.0, 1.0, -0.25]), "translation information gives no positive finite SE-Sync weight τ = 3/tr(I_tt⁻¹) "
                                 "(tr(I_tt⁻¹) = -2)"),
], ids=["singular", "zero", "infinite τ", "negative τ"])
def test_weight_errors_name_the_first_bad_line(block: np.ndarray, message: str) -> None:
    bad = np.eye(6)
    bad[:3, :3] = block
    info = np.stack([np.eye(6), np.eye(6), bad, bad])
    with pytest.raises(InputError) as error:
        _weights(info, 3)
    assert str(error.value) == f"w.g2o:3: EDGE {message}"
