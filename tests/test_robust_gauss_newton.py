"""Distributed GNC-TLS in the gauss-newton block method (``--robust gnc-tls``, issue 17 item 3).

Truths: the centralized GNC-TLS (:func:`swarmpose.pgo.robust.solve_robust`) on the same measurements
for the rejected set; the seeded outlier listing of ``scenario corrupt`` (every outlier must be
rejected); the plain block method driven for the same rounds for the zero-outlier case; and each
agent's own copies of the separator measurements for the symmetry of the weights.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from swarmpose.gauss_newton.block.agent import BlockAgent, BlockOptions
from swarmpose.gauss_newton.messages import PoseState
from swarmpose.gauss_newton.robust.agent import RobustBlockAgent, TeamRobust
from swarmpose.gauss_newton.robust.ledger import ranks
from swarmpose.pgo.robust import MAX_DESCENT, RobustOptions, solve_robust
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import measurement_graph
from swarmpose.problem.scenario import Scenario, save_scenario
from swarmpose.runtime import wire
from swarmpose.tools.formats.g2o import write_g2o
from swarmpose.tools.scenarios.corrupt import corrupt_scenario
from swarmpose.tools.scenarios.generators import from_g2o
from swarmpose.tools.scenarios.lattice import lattice
from swarmpose.tools.simulation.gauss_newton import build_team, simulate
from swarmpose.tools.simulation.reports import gauss_newton_report

RunCli = Callable[..., tuple[int, str, str]]

OMEGA = 1.8  # the Gauss–Seidel schedule's relaxation (reports.SCHEDULE_RELAXATION)


def lattice_scenario(tmp_path: Path, agents: int, fraction: float) -> tuple[Scenario, list[dict]]:
    """A 10 × 10 planar lattice split into ``agents`` strips, with ``fraction`` of its loop closures
    replaced by random relative poses (seed 1)."""
    graph, _, _ = lattice(100, 2, seed=3)
    path = tmp_path / "lattice.g2o"
    write_g2o(path, graph)
    scenario = from_g2o(path, agents)
    return corrupt_scenario(scenario, fraction, 1) if fraction else (scenario, [])


def pairs(graph: PoseGraph, rows: np.ndarray) -> list[tuple[int, int]]:
    return [(int(graph.i[k]), int(graph.j[k])) for k in rows]


@pytest.mark.parametrize("agents", [4, 8])
def test_rejected_set_is_the_centralized_one_and_weights_are_symmetric(tmp_path: Path, agents: int) -> None:
    scenario, outliers = lattice_scenario(tmp_path, agents, 0.1)
    graph = measurement_graph(scenario)
    central = solve_robust(graph, RobustOptions())
    doc = gauss_newton_report(scenario, robust=RobustOptions())
    assert doc["converged"] and doc["robust"]["done"]
    got = [(r["from"], r["to"]) for r in doc["rejected"]]
    assert all(r["weight"] == 0.0 for r in doc["rejected"])
    # the planted outliers (the listing indexes the scenario's measurements): the centralized solve, with
    # its maximum-consensus re-admission, rejects exactly them, and so does the team with its own
    # re-admission ladder (without it, two inliers more: docs/distributed.md, "Robust (GNC)")
    planted = {(int(scenario.measurements.i[o["edge"]]), int(scenario.measurements.j[o["edge"]])) for o in outliers}
    assert set(pairs(graph, central.rejected)) == planted
    assert sorted(got) == sorted(planted) and doc["robust"]["same_rejected_as_centralized"]
    w = np.array(doc["weights"])
    assert w.shape == (graph.m,) and set(np.unique(w)) <= {0.0, 1.0} and int((w == 0.0).sum()) == len(got)


def test_both_agents_of_every_separator_hold_the_same_weight(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    run = simulate(build_team(scenario), options=BlockOptions(relaxation=OMEGA), robust=TeamRobust(RobustOptions(), 4))
    assert run.converged and run.robust_agents is not None
    copies: dict[tuple[int, int, int], list[float]] = defaultdict(list)
    for agent in run.robust_agents:
        for key, w in zip(ranks(agent.ledger.gi, agent.ledger.gj), agent.w.tolist(), strict=True):
            copies[key].append(w)
    shared = [ws for ws in copies.values() if len(ws) == 2]
    assert len(shared) > 10 and any(ws[0] == 0.0 for ws in shared)  # separators, some of them rejected
    assert all(ws[0] == ws[1] for ws in shared)
    assert all(len(ws) in (1, 2) for ws in copies.values())


def test_a_readmission_rung_keeps_a_set_that_passes_and_restores_one_that_does_not(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    run = simulate(build_team(scenario), options=BlockOptions(relaxation=OMEGA), robust=TeamRobust(RobustOptions(), 4))
    assert run.converged and run.robust_agents is not None
    agent = run.robust_agents[0]
    kept = agent.w.copy()
    inlier = int(np.flatnonzero(agent.ledger.mine & (kept == 1.0))[0])  # it fits the team's estimate (r² ≤ c̄²)
    assert agent._residuals()[inlier] <= agent.c2
    for team_passes in (True, False):
        agent.w = kept.copy()
        agent.w[inlier] = 0.0  # as if rejected: the first rung brings it back
        agent.done, agent.rung = False, 0
        agent._trial()
        assert agent.w[inlier] == 1.0 and agent.value == 0.0
        agent._readmission(0.0)  # something came back somewhere in the team: check it
        assert agent.checking and agent.value == 1.0  # every measurement it decides passes
        agent._readmission(1.0 if team_passes else 0.0)
        if team_passes:  # kept; the next rung tries again from this set
            assert agent.rung == 1 and not agent.done and agent.w[inlier] == 1.0
        else:  # another agent's member failed: the set before the rung, and done
            assert agent.done and agent.w[inlier] == 0.0


def test_the_binary_descent_ends_after_the_centralized_number_of_solves(tmp_path: Path) -> None:
    """A set that keeps changing (a 2-cycle of the descent) is left after MAX_DESCENT solves, counted
    from the descent's start, as :func:`swarmpose.pgo.robust.solve_robust` leaves it."""
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    run = simulate(build_team(scenario), options=BlockOptions(relaxation=OMEGA), robust=TeamRobust(RobustOptions(), 4))
    assert run.converged and run.robust_agents is not None
    agent = run.robust_agents[0]
    for solves, leaves in ((MAX_DESCENT - 1, False), (MAX_DESCENT, True)):
        agent.done, agent.rung, agent.descent, agent.value = False, None, True, 0.0  # the set changed
        agent._descent_from = agent.updates - solves
        agent._advance()
        assert (agent.rung == 0) is leaves and agent.descent


def test_every_measurement_has_exactly_one_decider(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 8, 0.0)
    team = build_team(scenario)
    decided: dict[tuple[int, int, int], int] = defaultdict(int)
    for local in team.locals:
        agent = RobustBlockAgent(local, BlockOptions(), TeamRobust(RobustOptions(), 8))
        mine = np.flatnonzero(agent.ledger.mine)
        for key in ranks(agent.ledger.gi[mine], agent.ledger.gj[mine]):
            decided[key] += 1
            # the decider owns the end with the smaller pose id
            assert int(team.owner[min(key[0], key[1])]) == local.agent
    assert sorted(decided) == sorted(ranks(team.graph.i, team.graph.j)) and set(decided.values()) == {1}


def _drive(agents: list, rounds: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Seidel rounds in id order, each agent's messages delivered at once; the team's poses."""
    index = {a.agent: r for r, a in enumerate(agents)}
    for a in agents:
        for b in a.local.neighbours:
            agents[index[b]].receive(a.message(b))
    for _ in range(rounds):
        for a in agents:
            a.step()
            for b in a.local.neighbours:
                agents[index[b]].receive(a.message(b))
    t = np.concatenate([a.estimate()[0] for a in agents])
    R = np.concatenate([a.estimate()[1] for a in agents])
    return t, R


def _drive_at_random(agents: list[RobustBlockAgent], rounds: int, seed: int,
                     drop: float) -> tuple[np.ndarray, np.ndarray]:
    """The same team with no schedule: a random agent that may take its next round takes it; messages
    wait, arrive in random order and are lost with probability ``drop``; when nothing moves, every
    agent sends its latest state again (the runtime's heartbeat).  Until every agent took ``rounds``."""
    rng = np.random.default_rng(seed)
    index = {a.agent: r for r, a in enumerate(agents)}
    pending: list[tuple[int, PoseState]] = []

    def send(a: RobustBlockAgent) -> None:
        pending.extend((index[b], a.message(b)) for b in a.local.neighbours)

    for a in agents:
        send(a)
    while any(a.round < rounds for a in agents):
        order = rng.permutation(len(pending))
        cut = int(rng.integers(0, len(pending) + 1))
        for n in order[:cut]:
            r, msg = pending[n]
            if rng.random() >= drop:
                agents[r].receive(msg)
        pending = [pending[n] for n in order[cut:]]
        ready = [a for a in agents if a.round < rounds and a.may_step()]
        if ready:
            a = ready[int(rng.integers(len(ready)))]
            a.step()
            send(a)
        elif not pending:
            for a in agents:
                send(a)
    t = np.concatenate([a.estimate()[0] for a in agents])
    R = np.concatenate([a.estimate()[1] for a in agents])
    return t, R


@pytest.mark.parametrize("seed", [1, 2])
def test_the_rounds_make_the_run_independent_of_timing(tmp_path: Path, seed: int) -> None:
    """Any interleaving, late, reordered and lost messages: the same estimates and weights to the bit as
    the simulator's Gauss–Seidel run, round for round (what makes a run over processes the simulator's)."""
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    team = build_team(scenario)
    options, robust = BlockOptions(relaxation=OMEGA), TeamRobust(RobustOptions(), 4)
    run = simulate(team, options=options, robust=robust)
    assert run.converged and run.robust_agents is not None and all(a.done for a in run.robust_agents)
    shuffled = [RobustBlockAgent(local, options, robust) for local in team.locals]
    t, R = _drive_at_random(shuffled, run.rounds, seed, drop=0.3)
    assert np.array_equal(t, run.t) and np.array_equal(R, run.R)
    for a, b in zip(shuffled, run.robust_agents, strict=True):
        assert np.array_equal(a.w, b.w) and (a.stage, a.updates, a.mu, a.rung) == (b.stage, b.updates, b.mu, b.rung)


def test_zero_outliers_give_the_plain_run_exactly(tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.0)
    team = build_team(scenario)
    options = BlockOptions(relaxation=OMEGA)
    run = simulate(team, options=options, robust=TeamRobust(RobustOptions(), 4))
    assert run.converged and run.robust_agents is not None
    assert all(a.done and a.updates == 0 and np.all(a.w == 1.0) for a in run.robust_agents)
    # the team's largest residual, flooded, is below c̄²: what the centralized GNC sees too
    assert solve_robust(team.graph).rejected.size == 0
    robust = [RobustBlockAgent(local, options, TeamRobust(RobustOptions(), 4)) for local in team.locals]
    plain = [BlockAgent(local, options) for local in team.locals]
    t_r, R_r = _drive(robust, run.rounds)
    t_p, R_p = _drive(plain, run.rounds)
    assert np.array_equal(t_r, t_p) and np.array_equal(R_r, R_p)
    assert np.array_equal(t_r, run.t) and np.array_equal(R_r, run.R)


def test_cli_reports_rejected_and_refuses_stray_flags(run_cli: RunCli, tmp_path: Path) -> None:
    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    path, report = tmp_path / "s.json", tmp_path / "r.json"
    save_scenario(scenario, path)
    code, out, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--robust", "gnc-tls", "--json", report,
                             "--quiet")
    assert code == 0, err
    doc = json.loads(report.read_text())
    central = solve_robust(measurement_graph(scenario))
    team = {(r["from"], r["to"]) for r in doc["rejected"]}
    assert set(pairs(measurement_graph(scenario), central.rejected)) <= team
    assert [(r["from"], r["to"]) for r in doc["rejected_centralized"]] == pairs(measurement_graph(scenario),
                                                                                central.rejected)
    assert doc["robust"]["weights_symmetric"]
    code, _, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--trust-odometry", "--quiet")
    assert code != 0 and "--robust" in err and "Traceback" not in err
    code, _, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--gn-method", "two-level", "--robust",
                           "gnc-tls", "--quiet")
    assert code != 0 and "block method" in err and "Traceback" not in err
    code, _, err = run_cli("simulate", path, "--estimator", "gauss-newton", "--gn-schedule", "jacobi", "--robust",
                           "gnc-tls", "--quiet")
    assert code != 0 and "Gauss–Seidel rounds" in err and "Traceback" not in err


def test_agent_flags_build_the_robust_estimator_or_are_refused(tmp_path: Path) -> None:
    from swarmpose.errors import SwarmposeError
    from swarmpose.gauss_newton import make_estimator
    from swarmpose.gauss_newton.block.estimator import BlockEstimator
    from swarmpose.gauss_newton.messages import decode_pose_state
    from swarmpose.gauss_newton.options import GaussNewtonOptions
    from swarmpose.gauss_newton.robust.estimator import RobustBlockEstimator
    from swarmpose.problem.agent_file import ScenarioAgent

    scenario, _ = lattice_scenario(tmp_path, 4, 0.1)
    data = ScenarioAgent(scenario, 1)
    robust = make_estimator(data, GaussNewtonOptions(robust="gnc-tls", threshold=9.0))
    assert isinstance(robust, RobustBlockEstimator) and robust.lockstep
    assert robust.gn.diameter == 3 and robust.gn.c2 == 9.0 and robust.gn.inner.options.relaxation == OMEGA
    state = decode_pose_state(robust.state_payload(0, 0, 0.0), 1, 2)
    estimate = decode_pose_state(robust.estimate_payload(), 1, 2)
    assert not isinstance(state, wire.Rejected) and state.robust is not None and state.robust.stage == 0
    assert not isinstance(estimate, wire.Rejected) and estimate.robust is not None
    assert estimate.robust.wi.size == int(robust.gn.ledger.mine.sum())
    plain = make_estimator(data, GaussNewtonOptions())
    assert isinstance(plain, BlockEstimator) and not plain.lockstep
    plain_state = decode_pose_state(plain.state_payload(0, 0, 0.0), 1, 2)
    assert not isinstance(plain_state, wire.Rejected) and plain_state.robust is None
    with pytest.raises(SwarmposeError, match="--robust"):
        make_estimator(data, GaussNewtonOptions(trust_odometry=True))
    with pytest.raises(SwarmposeError, match="block method"):
        make_estimator(data, GaussNewtonOptions(robust="gnc-tls", gn_method="two-level"))
    with pytest.raises(SwarmposeError, match="--robust"):  # a stray flag, whichever the method
        make_estimator(data, GaussNewtonOptions(threshold=9.0, gn_method="two-level"))
