"""The consensus agents' law with delayed neighbour values, in process: the estimator an agent runs
and the runtime's staleness measure, driven by a seeded event simulation of asynchronous steps and
delayed deliveries (simulated time, so the machine's load plays no part).

The paper ring of seed 1 has large rotations, where the rotation law's interaction matrix turns and
amplifies its update: with every part of the step kept at full size up to two step intervals of
staleness, 50 ± 10 ms delays at 50 Hz took 9–22 simulated seconds to reach 1e-6 (and a run over
processes on a busy machine once sat near 5e-3 for a minute); with the rotation shrunk beyond one
interval, 2.5–2.7 s (docs/runtime.md, "Loss and delay").
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest

from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.messages import State, decode_state
from swarmpose.consensus.problem import build_problem, evaluate
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.agent import staleness
from swarmpose.runtime.neighbours import is_newer
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import accepted
from tests.team_helpers import started_consensus_team

T0 = 1.8e9  # the senders' stamps are wall-clock seconds


def time_to_converge(scenario: Scenario, delay_s: float, jitter_s: float, interval_s: float, seed: int,
                     horizon_s: float = 30.0, tol: float = 1e-6) -> float | None:
    """Simulated seconds until the team is within ``tol`` of the Theorem 3 set, or None by ``horizon_s``.

    Every agent steps about every ``interval_s`` (±30 %) with the newest value it has received from
    each neighbour, as the agent loop does, and publishes; a message arrives ``delay_s ± jitter_s``
    after it was sent, so deliveries are reordered and an older one is ignored."""
    problem = build_problem(scenario, mode="pose")
    agents = started_consensus_team(scenario)
    rng = np.random.default_rng(seed)
    held: list[dict[int, State]] = [{} for _ in agents]
    order = itertools.count()  # ties in time are taken in the order they were queued
    published = [itertools.count() for _ in agents]
    events: list[tuple[float, int, int, int, State | None]] = []

    def publish(agent: ConsensusEstimator, now: float) -> None:
        k = next(published[agent.agent])  # as the agent loop, its iteration as the version
        state = accepted(decode_state(agent.state_payload(1, k, T0 + now), agent.agent, 3))
        for j in agent.neighbours:
            heapq.heappush(events, (now + delay_s + rng.uniform(-jitter_s, jitter_s), next(order), j, agent.agent,
                                    state))

    for agent in agents:
        publish(agent, 0.0)
        heapq.heappush(events, (rng.uniform(0.0, interval_s), next(order), agent.agent, -1, None))
    next_check = 0.0
    while events:
        now, _, to, sender, state = heapq.heappop(events)
        if now > horizon_s:
            return None
        if state is not None:
            if sender not in held[to] or is_newer(state, held[to][sender]):  # the agents' replay rule
                held[to][sender] = state
            continue
        agent = agents[to]
        if held[to].keys() == set(agent.neighbours):
            agent.step(held[to], staleness(held[to], interval_s, T0 + now))
            publish(agent, now)
        heapq.heappush(events, (now + interval_s * rng.uniform(0.7, 1.3), next(order), to, -1, None))
        if now >= next_check:
            next_check = now + 0.05
            t = np.array([a.t for a in agents])
            x = np.array([a.x for a in agents])
            if evaluate(problem, t, x, False).distance < tol:
                return now
    return None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_paper_ring_converges_promptly_with_50_ms_delays(seed):
    took = time_to_converge(generators.paper_ring(5, seed=1), 0.05, 0.01, 0.02, seed)
    assert took is not None and took < 5.0, took


@pytest.mark.parametrize("seed", [0, 1])
def test_fresh_values_are_not_damped(seed):
    """With sub-millisecond deliveries the ring converges as fast as undelayed asynchronous steps do."""
    took = time_to_converge(generators.paper_ring(5, seed=1), 0.0005, 0.0002, 0.01, seed)
    assert took is not None and took < 1.0, took
