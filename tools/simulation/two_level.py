"""In-process execution of the ``two-level`` method (:mod:`swarmpose.gauss_newton.two_level.agent`).

Synchronous hops: in each hop every agent reads the messages its neighbours sent in the previous
hop, advances as far as it can, and sends a message if it has something new (only that) — one
hop is one message latency.  An agent idle for ``HEARTBEAT_HOPS`` hops sends in full what its
neighbours may still lack, as the runtime's heartbeat does.  Message loss (``drop`` ∈ [0, 1)) is a
message that does not arrive: the heartbeat repairs it, so loss only costs hops.  Bytes: the
encoded size of every message sent (what the runtime's receivers count), once per neighbour agent.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from swarmpose.gauss_newton.two_level.agent import TwoLevelAgent
from swarmpose.gauss_newton.two_level.messages import encode_stage_state
from swarmpose.gauss_newton.two_level.pcg import SolverOptions
from swarmpose.gauss_newton.two_level.stages import StageMessage, StageRunner
from swarmpose.pgo.cost import sesync_cost
from swarmpose.tools.simulation.consensus import ProgressFn
from swarmpose.tools.simulation.gauss_newton import Team

MAX_HOPS = 2_000_000
# An agent with nothing new re-sends in full what its neighbours may lack after this many hops
# (the runtime's heartbeat: 1 s, some 30 message latencies of a busy team).
HEARTBEAT_HOPS = 30


def message_bytes(msg: StageMessage) -> int:
    """The size of a message on the wire (:func:`~swarmpose.gauss_newton.two_level.messages.encode_stage_state`)."""
    return len(encode_stage_state(msg.id, 0, 0, 0.0, msg.stage, msg.current, msg.previous))


@dataclass
class TwoLevelRun:
    """Final team state and cost, hops, CG iterations (in all, and per solve: rotations,
    positions, then each Gauss–Newton step), Gauss–Newton steps, bytes sent per agent (team
    order), messages, wall time, the team's cost at the Gauss–Newton start and after each step,
    and whether every agent finished its program."""

    t: np.ndarray
    R: np.ndarray
    cost: float
    hops: int
    cg_iterations: int
    outer: int
    bytes_sent: np.ndarray
    messages: int
    seconds: float
    costs: list[float]
    finished: bool
    solves: list[int]


def run_stages(runners: list[StageRunner], drop: float = 0.0, seed: int = 0, max_hops: int = MAX_HOPS,
               progress: ProgressFn | None = None) -> tuple[int, np.ndarray, int]:
    """Hop every runner to the end of its program: ``(hops, bytes sent per runner, messages)``."""
    rng = np.random.default_rng(seed)
    sent = np.zeros(len(runners))
    outbox: dict[int, StageMessage | None] = {r.local.agent: r.message() for r in runners}
    idle = [0] * len(runners)
    messages = hops = 0
    while hops < max_hops and not all(r.done for r in runners):
        hops += 1
        for r in runners:
            for b in r.local.neighbours:
                msg = outbox[b]
                if msg is not None and (drop == 0.0 or rng.random() >= drop):
                    r.receive(msg)
        changed = [r.advance() for r in runners]
        if progress is not None:
            progress(f"hop {hops}: stage {min(r.stage for r in runners)}")
        for row, r in enumerate(runners):
            idle[row] = 0 if changed[row] else idle[row] + 1
            heartbeat = idle[row] > 0 and idle[row] % HEARTBEAT_HOPS == 0
            msg = r.message() if changed[row] else r.message(full=True) if heartbeat else None
            outbox[r.local.agent] = msg
            if msg is not None:
                sent[row] += message_bytes(msg) * len(r.local.neighbours)
                messages += len(r.local.neighbours)
    return hops, sent, messages


def simulate_two_level(team: Team, init: str = "chordal", coarse_first: int | None = None,
                       drop: float = 0.0, seed: int = 0, max_hops: int = MAX_HOPS,
                       progress: ProgressFn | None = None, options: SolverOptions | None = None) -> TwoLevelRun:
    """Run every agent of ``team`` to the end of its program (or ``max_hops``)."""
    started = time.perf_counter()
    ids = [local.agent for local in team.locals]
    agents = [TwoLevelAgent(local, ids, init, coarse_first, options) for local in team.locals]
    hops, sent, messages = run_stages([a.runner for a in agents], drop, seed, max_hops, progress)
    d = team.graph.dimension
    t, R = np.zeros((team.graph.n, d)), np.zeros((team.graph.n, d, d))
    for agent in agents:
        t[agent.local.poses], R[agent.local.poses] = agent.estimate()
    first = agents[0]
    return TwoLevelRun(t=t, R=R, cost=sesync_cost(team.graph, t, R).total, hops=hops,
                       cg_iterations=first.cg_iterations, solves=first.solves, outer=first.outer, bytes_sent=sent,
                       messages=messages, seconds=time.perf_counter() - started, costs=first.costs,
                       finished=all(agent.done for agent in agents))
