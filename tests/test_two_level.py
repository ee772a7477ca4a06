"""The two-level method of the gauss-newton estimator: two-level CG over lock-step stages solves
the team's linear systems like a direct solver, the team reaches the centralized RS+PS cost
(parking-garage included, where the block method stalls), the stage protocol survives lost and
hostile messages, and its messages round-trip through the wire format."""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.gauss_newton.two_level.coarse import coarse_space
from swarmpose.gauss_newton.two_level.messages import decode_stage_state, encode_stage_state
from swarmpose.gauss_newton.two_level.pcg import BlockSolver, SolverOptions, pcg
from swarmpose.gauss_newton.two_level.stages import (
    DONE,
    EXCHANGE,
    GATHER,
    Exchange,
    Exchanged,
    Gather,
    Gathered,
    Program,
    StageMessage,
    StagePayload,
    StageRunner,
    check_topology,
    relay_plan,
)
from swarmpose.gauss_newton.two_level.system import Layout, SystemBuilder
from swarmpose.pgo.cost import ISOTROPIC
from swarmpose.pgo.linearise import BlockSystem, linearise
from swarmpose.pgo.pipeline import solve
from swarmpose.problem.local_graph import LocalGraph
from swarmpose.runtime.wire import REASONS, Rejected
from swarmpose.tools.formats.g2o import read_g2o
from swarmpose.tools.simulation.two_level import run_stages, simulate_two_level
from tests.test_gauss_newton_team import trajectory_team

GAP = 1e-6


def test_two_level_cg_solves_the_team_system_like_a_direct_solver() -> None:
    """The Gauss–Newton system of the whole graph (pose 0 held) at a perturbed point, solved by the
    agents' coarse space + PCG from their rows only, equals scipy's sparse direct solve."""
    team, _ = trajectory_team(seed=5, n=60, agents=3)
    g = team.graph
    t_all, R_all = np.zeros((g.n, 3)), np.zeros((g.n, 3, 3))
    for local in team.locals:
        t_all[local.poses], R_all[local.poses] = local.initial_t, local.initial_R
    lin = linearise(g, t_all, R_all, ISOTROPIC)
    free = np.ones(g.n, dtype=bool)
    free[0] = False
    H, grad = BlockSystem(g.n, g.i, g.j, free, 6).assemble(lin)
    expected = spla.spsolve(sp.csc_matrix(H), -grad).reshape(-1, 6)

    ids = [local.agent for local in team.locals]

    def program(local: LocalGraph) -> Program[np.ndarray]:
        layout = Layout(local, ~local.anchored, 6)
        ext_t = np.concatenate([t_all[local.poses], t_all[local.foreign]])
        ext_R = np.concatenate([R_all[local.poses], R_all[local.foreign]])
        local_lin = linearise(local.graph, ext_t, ext_R, ISOTROPIC)
        builder = SystemBuilder(layout)
        system = builder.system(local_lin.jacobian, local_lin.weight)
        rhs = -builder.gradient(local_lin.jacobian, local_lin.weight, local_lin.residual)
        block = BlockSolver()
        block.factorise(system.own)
        coarse = yield from coarse_space(layout, system, ids, first=4, most=8)
        x, _ = yield from pcg(layout, system, block, coarse, rhs, relative=1e-20)
        return x

    runners = [StageRunner(local, ids, Layout(local, ~local.anchored, 6).separator_ids, program(local))
               for local in team.locals]
    run_stages(runners)
    got = np.zeros((g.n, 6))
    for local, runner in zip(team.locals, runners, strict=True):
        assert isinstance(runner.result, np.ndarray)  # what program() returns
        got[local.poses[~local.anchored]] = runner.result.reshape(-1, 6)
    assert np.allclose(got[1:], expected, rtol=0, atol=1e-8 * np.abs(expected).max())


def test_a_four_agent_split_reaches_the_centralized_cost_and_the_cost_never_rises() -> None:
    team, f_star = trajectory_team()
    run = simulate_two_level(team)
    assert run.finished
    assert abs(run.cost - f_star) <= GAP * f_star
    assert len(run.costs) >= 2 and all(b <= a for a, b in pairwise(run.costs))  # PS's acceptance rule


def test_lost_messages_cost_hops_but_not_a_single_bit_of_the_result() -> None:
    """The stages are lock-step: 30 % of the messages lost changes when, never what, is computed."""
    team, _ = trajectory_team(seed=12, n=48, agents=3)
    clean = simulate_two_level(team)
    lossy = simulate_two_level(team, drop=0.3, seed=4)
    assert lossy.hops > clean.hops
    assert np.array_equal(clean.t, lossy.t) and np.array_equal(clean.R, lossy.R)


def test_parking_garage_reaches_the_optimum_with_a_fraction_of_the_first_method_s_iterations_and_bytes(
        dataset: Callable[[str], Path]) -> None:
    """Where block updates stall (docs/distributed.md: gaps of 6e-2–5.6e-1 after 1000 rounds),
    garage in 4 agents, the same team three ways: deflated CG on a coarse space per system with
    float32 vectors (the default), the same in float64, and the first form of the method (additive
    two-level preconditioner, coarse space of the first linearisation, float64).  All reach the
    RS+PS optimum; float32 moves the final cost by less than 1e-9 of it; the default needs at most
    40 % of the first form's CG iterations, half its hops and 40 % of its bytes."""
    from swarmpose.tools.scenarios.generators import from_g2o
    from swarmpose.tools.simulation.gauss_newton import build_team

    team = build_team(from_g2o(dataset("parking-garage.g2o"), agents=4))
    f_star = solve(read_g2o(dataset("parking-garage.g2o")), "rs+ps").sesync.total
    new = simulate_two_level(team)
    double = simulate_two_level(team, options=SolverOptions(precision="double"))
    first = simulate_two_level(team, options=SolverOptions("additive", "double"))
    for run in (new, double, first):
        assert run.finished and abs(run.cost - f_star) <= GAP * f_star
    assert abs(new.cost - double.cost) <= 1e-9 * f_star
    assert new.bytes_sent.sum() < 0.8 * double.bytes_sent.sum()
    assert new.cg_iterations <= 0.4 * first.cg_iterations and new.hops <= 0.5 * first.hops
    assert new.bytes_sent.sum() <= 0.4 * first.bytes_sent.sum()


def test_float32_exchanges_leave_the_optimum_and_the_iterations_as_they_are() -> None:
    """CG's vectors and the coarse modes rounded to float32 by their sender (which computes with
    the rounded values): the same CG iteration counts, the same final cost to 1e-10, fewer bytes."""
    team, f_star = trajectory_team(seed=12, n=48, agents=3)
    single = simulate_two_level(team)
    double = simulate_two_level(team, options=SolverOptions(precision="double"))
    assert abs(single.cost - f_star) <= GAP * f_star and abs(single.cost - double.cost) <= 1e-10 * f_star
    assert single.solves == double.solves and single.bytes_sent.sum() < double.bytes_sent.sum()


def _connected_graph(n: int, parents: list[int], extra: list[tuple[int, int]]) -> dict[int, list[int]]:
    """A random spanning tree (a parent below every v > 0) plus extra edges."""
    edges = {(min(a, b), max(a, b)) for a, b in extra if a != b and a < n and b < n}
    edges |= {(parents[v] % v, v) for v in range(1, n)}
    graph: dict[int, list[int]] = {v: [] for v in range(n)}
    for a, b in edges:
        graph[a].append(b)
        graph[b].append(a)
    return {v: sorted(nbrs) for v, nbrs in graph.items()}


def _distances(graph: dict[int, list[int]], origin: int) -> dict[int, int]:
    """Hops from ``origin`` to every agent (breadth-first)."""
    out, frontier = {origin: 0}, [origin]
    while frontier:
        following = []
        for a in frontier:
            for b in graph[a]:
                if b not in out:
                    out[b] = out[a] + 1
                    following.append(b)
        frontier = following
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 14), st.lists(st.integers(0, 10**6), min_size=14, max_size=14),
       st.lists(st.tuples(st.integers(0, 13), st.integers(0, 13)), max_size=30))
def test_the_relay_plan_delivers_every_contribution_in_as_few_hops_as_flooding(
        n: int, parents: list[int], extra: list[tuple[int, int]]) -> None:
    """Synchronous hops with only the plan's relays sending (once, the hop after they learn it):
    every agent holds every contribution after exactly its distance to the origin; relays only
    serve neighbours; in a complete graph nobody relays another agent's contribution."""
    graph = _connected_graph(n, parents, extra)
    team = list(range(n))
    plan = relay_plan(team, check_topology(team, [np.array(graph[a], dtype=float) for a in team]))
    for origin in team:
        assert all(set(served) <= set(graph[relay]) for relay, served in plan[origin].items())
        learnt = {origin: 0}
        for hop in range(1, n + 1):
            for a in [a for a, at in learnt.items() if a in plan[origin] and at == hop - 1]:
                for b in graph[a]:
                    learnt.setdefault(b, hop)
        assert learnt == _distances(graph, origin)
    complete = {a: [b for b in team if b != a] for a in team}
    assert all(set(relay_plan(team, complete)[o]) == {o} for o in team)


def test_the_relay_plan_sends_fewer_bytes_than_flooding_in_as_many_hops_to_the_same_bits(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The same team with every agent relaying every contribution (no plan): the same estimates to
    the bit and the same hops — the plan only leaves out repeats — and more bytes."""
    import swarmpose.gauss_newton.two_level.agent as agent_module

    team, _ = trajectory_team(seed=11, n=80, agents=6)
    planned = simulate_two_level(team)
    monkeypatch.setattr(agent_module, "relay_plan", lambda team, graph: None)
    flooded = simulate_two_level(team)
    assert np.array_equal(planned.t, flooded.t) and np.array_equal(planned.R, flooded.R)
    assert planned.hops == flooded.hops and planned.bytes_sent.sum() < flooded.bytes_sent.sum()


def test_a_topology_that_does_not_fit_is_refused() -> None:
    team = [0, 1, 2]
    with pytest.raises(ValueError, match="outside the team"):
        check_topology(team, [np.array([1.0, 7.0]), np.array([0.0]), np.array([0.0])])
    with pytest.raises(ValueError, match="not symmetric"):
        check_topology(team, [np.array([1.0]), np.array([2.0]), np.array([1.0])])
    with pytest.raises(ValueError, match="not connected"):
        check_topology(team, [np.array([1.0]), np.array([0.0]), np.array([])])


def test_the_stage_runner_ignores_messages_that_do_not_fit() -> None:
    team, _ = trajectory_team(seed=5, n=40, agents=4)
    local = team.locals[1]
    layout = Layout(local, ~local.anchored, 1)

    def exchange_once() -> Program[Exchanged]:
        received: Exchanged = yield Exchange(np.ones((layout.separator_ids.size, 2)))
        return received

    runner = StageRunner(local, [loc.agent for loc in team.locals], layout.separator_ids, exchange_once())
    runner.receive(StageMessage(local.neighbours[0], 0, StagePayload(GATHER, known={0: np.ones(1)}), None))
    runner.receive(StageMessage(999, 0, StagePayload(DONE), None))  # not a neighbour
    assert not runner.advance() and runner.stage == 0 and runner.ignored == 2
    for b in local.neighbours:  # the real answers complete the stage
        other = team.locals[b]
        ids = Layout(other, ~other.anchored, 1).separator_ids
        runner.receive(StageMessage(b, 0, StagePayload(EXCHANGE, ids=ids, rows=np.full((ids.size, 2), float(b))), None))
    assert runner.advance() and runner.done
    assert isinstance(runner.result, dict)  # what exchange_once() returns
    for b, (slots, rows) in runner.result.items():
        assert np.all(rows == b) and slots.size == local.receives[b].size


def _exchange_payload(ids: list[int], w: int, seed: int, single: bool) -> StagePayload:
    rows = np.random.default_rng(seed).normal(size=(len(set(ids)), w))
    return StagePayload(EXCHANGE, ids=np.array(sorted(set(ids)), dtype=np.int64),
                        rows=rows.astype(np.float32).astype(np.float64) if single else rows, single=single)


_payload = st.one_of(
    st.builds(_exchange_payload, st.lists(st.integers(0, 10**6), max_size=20), st.integers(0, 12),
              st.integers(0, 1000), st.booleans()),
    st.builds(lambda known: StagePayload(GATHER, known={a: np.array(v) for a, v in known.items()}),
              st.dictionaries(st.integers(0, 200), st.lists(st.floats(allow_nan=False, allow_infinity=False,
                                                                       width=64), max_size=8), max_size=10)),
    st.just(StagePayload(DONE)),
)


@settings(max_examples=80, deadline=None)
@given(_payload, st.one_of(st.none(), _payload), st.integers(0, 10**6), st.integers(0, 2**31 - 1))
def test_stage_messages_round_trip(current: StagePayload, previous: StagePayload | None, stage: int,
                                   inc: int) -> None:
    msg = decode_stage_state(encode_stage_state(7, inc, 3, 12.5, stage, current, previous), 7)
    assert not isinstance(msg, Rejected) and (msg.stage, msg.inc, msg.k) == (stage, inc, 3)
    for sent, got in ((current, msg.current), (previous, msg.previous)):
        if sent is None:
            assert got is None
            continue
        assert got is not None
        assert got.kind == sent.kind
        # exchange payloads carry ids and rows, gather payloads their contributions (built so above)
        if sent.kind == EXCHANGE:
            assert sent.ids is not None and sent.rows is not None and got.ids is not None and got.rows is not None
            assert np.array_equal(got.ids, sent.ids) and np.array_equal(got.rows, sent.rows)
            assert got.single == sent.single
        if sent.kind == GATHER:
            assert sent.known is not None and got.known is not None
            assert got.known.keys() == sent.known.keys()
            assert all(np.array_equal(got.known[a], sent.known[a]) for a in sent.known)


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=400))
def test_hostile_stage_payloads_are_rejected_not_raised(payload: bytes) -> None:
    assert isinstance(decode_stage_state(payload, 1), (Rejected, StageMessage))


def test_malformed_stage_messages_name_their_fault() -> None:
    good = StagePayload(EXCHANGE, ids=np.array([1, 2]), rows=np.ones((2, 3)))
    assert decode_stage_state(encode_stage_state(2, 1, 1, 0.0, 1, good, None), 3) == Rejected("id_mismatch")
    bad_rows = StagePayload(EXCHANGE, ids=np.array([1, 2]), rows=np.full((2, 3), np.nan))
    assert decode_stage_state(encode_stage_state(2, 1, 1, 0.0, 1, bad_rows, None), 2) == Rejected("nonfinite")
    import msgpack
    short = msgpack.packb({"v": 1, "id": 2, "inc": 1, "k": 1, "stamp": 0.0, "stage": 1,
                           "cur": {"kind": "exchange", "ids": [1, 2], "width": 3, "rows": np.ones(5).tobytes()},
                           "prev": None})
    assert decode_stage_state(short, 2) == Rejected("shape")
    as_list = msgpack.packb({"v": 1, "id": 2, "inc": 1, "k": 1, "stamp": 0.0, "stage": 1,
                             "cur": {"kind": "exchange", "ids": [1, 2], "width": 3, "rows": [1.0] * 6}, "prev": None})
    assert decode_stage_state(as_list, 2) == Rejected("type")
    rows = {"kind": "exchange", "ids": [1, 2], "width": 3}
    for dtype, data, reason in (("f4", np.ones(6).tobytes(), "shape"), ("f2", np.ones(6).tobytes(), "type"),
                                ("f4", np.full(6, np.inf, dtype="<f4").tobytes(), "nonfinite")):
        bad = msgpack.packb({"v": 1, "id": 2, "inc": 1, "k": 1, "stamp": 0.0, "stage": 1,
                             "cur": {**rows, "dtype": dtype, "rows": data}, "prev": None})
        assert decode_stage_state(bad, 2) == Rejected(reason)
    f4 = decode_stage_state(msgpack.packb({"v": 1, "id": 2, "inc": 1, "k": 1, "stamp": 0.0, "stage": 1, "prev": None,
                                           "cur": {**rows, "dtype": "f4",
                                                   "rows": np.arange(6, dtype="<f4").tobytes()}}), 2)
    assert not isinstance(f4, Rejected) and f4.current.rows is not None and f4.current.single
    assert np.array_equal(f4.current.rows, np.arange(6.0).reshape(2, 3))
    odd = msgpack.packb({"v": 1, "id": 2, "inc": 1, "k": 1, "stamp": 0.0, "stage": -1,
                         "cur": {"kind": "done"}, "prev": None})
    assert decode_stage_state(odd, 2) == Rejected("type")


def test_sparse_and_dense_coarse_modes_span_the_same_soft_subspace(monkeypatch: pytest.MonkeyPatch) -> None:
    """Large blocks get their modes from shift-invert Lanczos; they are the dense solver's lowest
    modes of (N_A, H_AA) — the six rigid motions (a multiple eigenvalue) included: same Rayleigh
    quotients, H_AA-orthonormal."""
    import swarmpose.gauss_newton.two_level.coarse as two_level

    team, _ = trajectory_team(seed=3, n=120, agents=2)
    local = team.locals[1]
    layout = Layout(local, ~local.anchored, 6)
    t_all = np.concatenate([local.initial_t, np.zeros((local.q, 3))])
    R_all = np.concatenate([local.initial_R, np.broadcast_to(np.eye(3), (local.q, 3, 3))])
    lin = linearise(local.graph, t_all, R_all, ISOTROPIC)
    system = SystemBuilder(layout).system(lin.jacobian, lin.weight)
    dense = two_level._lowest_modes(system, 12)[1]
    monkeypatch.setattr(two_level, "DENSE_MODES_LIMIT", 0)
    sparse = two_level._lowest_modes(system, 12)[1]
    D, N = system.own.toarray(), system.internal.toarray()
    for Z in (dense, sparse):
        assert np.allclose(Z.T @ D @ Z, np.eye(12), atol=1e-8)
    quotients = [np.sort(np.diag(Z.T @ N @ Z)) for Z in (dense, sparse)]
    assert np.allclose(quotients[0], quotients[1], atol=1e-7)


def test_mutated_stage_messages_are_rejected_with_a_reason_or_decode_sane() -> None:
    """20 000 truncations, bit flips and insertions of valid stage messages: the decoder never
    raises; every rejection has a known reason; whatever it accepts is finite and well shaped."""
    rng = np.random.default_rng(0)
    exchange = StagePayload(EXCHANGE, ids=np.array([2, 5, 9]), rows=rng.normal(size=(3, 6)))
    gather = StagePayload(GATHER, known={0: rng.normal(size=4), 3: rng.normal(size=4)})
    valid = [encode_stage_state(3, 11, k, 1.7e9, k, cur, prev)
             for k, (cur, prev) in enumerate([(exchange, None), (gather, exchange), (StagePayload(DONE), gather)])]
    reasons, accepted = set(), 0
    for _ in range(20000):
        b = bytearray(valid[rng.integers(len(valid))])
        kind = rng.integers(3)
        if kind == 0:
            b = b[: int(rng.integers(len(b)))]
        elif kind == 1:
            for _ in range(int(rng.integers(1, 4))):
                b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
        else:
            pos = int(rng.integers(len(b)))
            b[pos:pos] = rng.bytes(int(rng.integers(1, 12)))
        msg = decode_stage_state(bytes(b), 3)
        if isinstance(msg, Rejected):
            assert msg.reason in REASONS
            reasons.add(msg.reason)
            continue
        accepted += 1
        for payload in (msg.current, msg.previous):
            if payload is not None and payload.kind == EXCHANGE:
                assert payload.rows is not None and payload.ids is not None
                assert payload.rows.shape[0] == payload.ids.size and np.all(np.isfinite(payload.rows))
            if payload is not None and payload.kind == GATHER:
                assert payload.known is not None
                assert all(np.all(np.isfinite(v)) for v in payload.known.values())
    assert {"msgpack", "type", "shape"} <= reasons and accepted > 0


def test_contributions_of_the_wrong_length_are_ignored_and_a_broken_program_stops_cleanly() -> None:
    team, _ = trajectory_team(seed=5, n=40, agents=4)
    local = team.locals[1]
    ids = [loc.agent for loc in team.locals]
    layout = Layout(local, ~local.anchored, 1)

    def program() -> Program[Gathered]:
        parts: Gathered = yield Gather(np.ones(2), size=lambda a: 2)
        if parts[0][0] < 0:  # numbers that fit every check but break the maths
            raise ValueError("negative")
        return parts

    def everyone(values: np.ndarray) -> StagePayload:
        return StagePayload(GATHER, known=dict.fromkeys(ids, values))

    b = local.neighbours[0]
    runner = StageRunner(local, ids, layout.separator_ids, program())
    runner.receive(StageMessage(b, 0, everyone(np.ones(3)), None))
    assert not runner.advance() and runner.ignored == len(ids) - 1 and not runner.done
    runner.receive(StageMessage(b, 0, everyone(-np.ones(2)), None))
    runner.advance()
    assert runner.done and runner.failure is not None and "negative" in runner.failure and runner.result is None


def test_the_estimator_repeats_a_piece_only_in_full_states_until_every_neighbour_was_heard_then_rarely() -> None:
    """A state repeats what some neighbour may lack (here the agent's own contribution to the first
    gather: no neighbour has been heard) until one has gone out after the runtime's first step (it
    steps once every neighbour has been heard); after that only every FULL_HEARTBEATS-th heartbeat
    in a row does, the others carry nothing new."""
    from swarmpose.gauss_newton.two_level.estimator import FULL_HEARTBEATS, TwoLevelEstimator

    team, _ = trajectory_team(seed=5, n=40, agents=4)
    est = TwoLevelEstimator(team.locals[1], [loc.agent for loc in team.locals])

    def carries_own(k: int) -> bool:
        msg = decode_stage_state(est.state_payload(1, k, 0.0), 1)
        assert not isinstance(msg, Rejected) and msg.current.known is not None
        return 1 in msg.current.known

    assert carries_own(0) and carries_own(0)  # before any step: every state in full
    est.step({})
    assert carries_own(1)  # the first after the first step
    beats = [carries_own(1) for _ in range(3 * FULL_HEARTBEATS)]
    # the three states before were heartbeats too (nothing progressed): the 5th in a row is beats[1]
    assert beats == [(n + 4) % FULL_HEARTBEATS == 0 for n in range(3 * FULL_HEARTBEATS)]
