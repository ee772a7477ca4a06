"""In-process simulator of the ``gauss-newton`` estimator (:mod:`swarmpose.gauss_newton.block.agent`): the per-agent
classes, exchanging their state messages, under three schedules.

* ``gauss-seidel``: agents update one at a time in id order, each sending right away, so every
  update sees its neighbours' current values: by the block-coordinate-descent identity of
  :mod:`swarmpose.gauss_newton.block.step`, the global cost never increases in the Gauss–Newton phase.  (The same
  iterates come from letting all agents of one colour of a colouring of the agent graph update
  at once: they share no measurement.)
* ``jacobi``: every agent updates from the same old state (the messages of the previous round),
  then all send.  Each block's step is accepted with the others held, but neighbours move
  together: with ω = 1 a mode in which two neighbours pull opposite ways (eigenvalue 2 of
  D⁻¹H) keeps its size for ever, and beyond the quadratic regime the cost can rise; ω = ½ is the
  remedy (``docs/distributed.md``).
* ``async``: an event simulation in continuous time like the consensus simulator's
  (:class:`swarmpose.tools.simulation.events.AsyncOptions`: agent rates, jitter, message drops and delays): random
  order, and with delays or drops, stale values.  An agent that wakes up and may not step
  (:meth:`swarmpose.gauss_newton.block.agent.BlockAgent.may_step`: the ordered mode's precedence rule) sends
  its last state again, as the runtime's heartbeat does.

A round is one update of every agent (one time unit in ``async``); after each round the observer
evaluates f of the team's state on the non-derived measurements.  Every update sends one message
to each neighbour agent with the poses it needs (12 float64 a pose in 3-D); the start-up
messages (version 0) are counted too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.block.agent import AgentStep, BlockAgent, BlockOptions
from swarmpose.gauss_newton.messages import PoseState
from swarmpose.gauss_newton.phases import GAUSS_NEWTON, PHASES
from swarmpose.gauss_newton.robust.agent import RobustBlockAgent, TeamRobust
from swarmpose.geometry import rotation
from swarmpose.pgo.cost import sesync_cost
from swarmpose.problem.graph import PoseGraph
from swarmpose.problem.local_graph import LocalGraph, build_local_graph, measurement_graph, owners
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.simulation.consensus import ProgressFn
from swarmpose.tools.simulation.events import DELIVER, AsyncOptions, AsyncSchedule

SCHEDULES = ("gauss-seidel", "jacobi", "async")
# Relative gap to the centralized optimum that counts as converged.
GAP_TOLERANCE = 1e-6
MAX_ROUNDS = 2000
# A round "raises the cost" only beyond this relative amount: the summation of f over m
# measurements is itself only that accurate.
ROUNDING = 1e-12


class TeamAgent(Protocol):
    """What the simulator drives: a :class:`BlockAgent` or a
    :class:`~swarmpose.gauss_newton.robust.agent.RobustBlockAgent`."""

    local: LocalGraph

    @property
    def agent(self) -> int: ...

    @property
    def phase(self) -> str: ...

    def receive(self, msg: PoseState) -> bool: ...

    def message(self, for_agent: int | None = None) -> PoseState: ...

    def may_step(self) -> bool: ...

    def step(self, scale: float = 1.0) -> AgentStep: ...

    def estimate(self) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Team:
    """The agents' local graphs and, for the observer only, the global measurements."""

    graph: PoseGraph
    owner: np.ndarray
    locals: list[LocalGraph]


def team_from_graph(graph: PoseGraph, owner: np.ndarray, initial_t: np.ndarray, initial_R: np.ndarray) -> Team:
    """Every agent's :func:`swarmpose.problem.local_graph.build_local_graph` of non-derived measurements."""
    owner = np.asarray(owner, dtype=np.int64)
    return Team(graph, owner, [build_local_graph(graph, owner, a, initial_t, initial_R) for a in np.unique(owner)])


def build_team(scenario: Scenario) -> Team:
    """:func:`team_from_graph` of a scenario (its owner map, initial estimate, non-derived measurements)."""
    return team_from_graph(measurement_graph(scenario), owners(scenario), scenario.initial_t,
                           rotation.exp(scenario.initial_x))


@dataclass
class GNRun:
    """Outcome: final team state, rounds run, whether the stopping rule was met, the cost after each
    round (index 0: the start), bytes sent by each agent (sorted ids), the first round at which
    every agent had reached each phase, rounds of the Gauss–Newton phase in which the cost rose,
    wall time, and (robust runs) the agents, whose weights the report reads."""

    schedule: str
    t: np.ndarray
    R: np.ndarray
    rounds: int
    converged: bool
    costs: list[float]
    bytes_sent: np.ndarray
    messages: int
    phase_from: dict[str, int]
    increases: int
    updates: int
    seconds: float
    gaps: list[float] = field(default_factory=list)
    robust_agents: list[RobustBlockAgent] | None = None

    @property
    def cost(self) -> float:
        return self.costs[-1]


class _Observer:
    """Team state, cost per round and the stopping rule (gap to a target, or every agent settled)."""

    def __init__(self, team: Team, agents: list[TeamAgent], target: float | None, gap: float,
                 progress: ProgressFn | None = None) -> None:
        self.team, self.agents, self.target, self.gap = team, agents, target, gap
        self.progress = progress
        d = team.graph.dimension
        self.t = np.zeros((team.graph.n, d))
        self.R = np.zeros((team.graph.n, d, d))
        self.costs: list[float] = []
        self.gaps: list[float] = []
        self.phase_from: dict[str, int] = {}
        self.increases = 0

    def observe(self, k: int, settled: bool) -> bool:
        """Record round k; True when the run should stop (converged)."""
        for agent in self.agents:
            self.t[agent.local.poses], self.R[agent.local.poses] = agent.estimate()
        cost = sesync_cost(self.team.graph, self.t, self.R).total
        lowest = min(PHASES.index(a.phase) for a in self.agents)
        for phase in PHASES[: lowest + 1]:
            self.phase_from.setdefault(phase, k)
        in_gn = PHASES[lowest] == GAUSS_NEWTON
        if in_gn and self.phase_from[GAUSS_NEWTON] < k and cost > self.costs[-1] * (1.0 + ROUNDING):
            self.increases += 1
        self.costs.append(cost)
        if self.progress is not None:
            self.progress(f"round {k}: {PHASES[lowest]}, cost {cost:.10g}")
        if self.target is not None:
            self.gaps.append((cost - self.target) / self.target)
            return in_gn and self.gaps[-1] <= self.gap
        return in_gn and settled


def _outbox(agent: TeamAgent, sent: np.ndarray, row: int) -> list[tuple[int, PoseState]]:
    """The agent's message for each neighbour agent, counted in ``sent[row]``."""
    out = [(b, agent.message(b)) for b in agent.local.neighbours]
    sent[row] += sum(msg.nbytes for _, msg in out)
    return out


def _check_run(schedule: str, max_rounds: int, robust: bool) -> None:
    """Refuse an unknown schedule, no rounds, or Jacobi rounds for a robust team (its agents take
    Gauss–Seidel rounds: :mod:`swarmpose.gauss_newton.robust.agent`, "Rounds")."""
    if schedule not in SCHEDULES:
        raise SwarmposeError(f"unknown schedule {schedule!r}; expected one of {', '.join(SCHEDULES)}")
    if max_rounds < 1:
        raise SwarmposeError(f"max rounds must be ≥ 1, got {max_rounds}")
    if robust and schedule == "jacobi":
        raise SwarmposeError("--robust gnc-tls runs in Gauss–Seidel rounds: --gn-schedule gauss-seidel or async")


def simulate(team: Team, schedule: str = "gauss-seidel", options: BlockOptions = BlockOptions(),
             max_rounds: int = MAX_ROUNDS, target: float | None = None, gap: float = GAP_TOLERANCE,
             async_options: AsyncOptions = AsyncOptions(), progress: ProgressFn | None = None,
             robust: TeamRobust | None = None) -> GNRun:
    """Run the team until the relative gap to ``target`` (the centralized optimum) is ≤ ``gap``, or —
    without a target — until every agent is in Gauss–Newton and settled in the same round, or for
    ``max_rounds`` rounds.  ``options`` are every agent's
    (:class:`swarmpose.gauss_newton.block.agent.BlockOptions`: ω, order); with ``robust`` the agents
    are :class:`~swarmpose.gauss_newton.robust.agent.RobustBlockAgent` (settled: the team's GNC is done)."""
    _check_run(schedule, max_rounds, robust is not None)
    async_options.check()
    start = time.perf_counter()
    agents: list[TeamAgent] = ([BlockAgent(local, options) for local in team.locals] if robust is None
                               else [RobustBlockAgent(local, options, robust) for local in team.locals])
    index = {a.agent: r for r, a in enumerate(agents)}
    sent = np.zeros(len(agents), dtype=np.int64)

    def exchange(batch: list[tuple[int, PoseState]]) -> int:
        for b, msg in batch:
            agents[index[b]].receive(msg)
        return len(batch)

    messages = exchange([m for r, a in enumerate(agents) for m in _outbox(a, sent, r)])
    obs = _Observer(team, agents, target, gap, progress)
    converged = obs.observe(0, False)
    if schedule == "async":
        k, updates, converged, more = _run_async(agents, index, obs, sent, max_rounds, async_options, converged)
        messages += more
    else:
        k, updates = 0, 0
        while not converged and k < max_rounds:
            k += 1
            settled = True
            for r, agent in enumerate(agents):
                settled &= agent.step().settled
                updates += 1
                if schedule == "gauss-seidel":
                    messages += exchange(_outbox(agent, sent, r))
            if schedule == "jacobi":
                messages += exchange([m for r, a in enumerate(agents) for m in _outbox(a, sent, r)])
            converged = obs.observe(k, settled)
    return GNRun(schedule=schedule, t=obs.t.copy(), R=obs.R.copy(), rounds=k, converged=converged, costs=obs.costs,
                 bytes_sent=sent, messages=messages, phase_from=obs.phase_from, increases=obs.increases,
                 updates=updates, seconds=time.perf_counter() - start, gaps=obs.gaps,
                 robust_agents=[a for a in agents if isinstance(a, RobustBlockAgent)] if robust else None)


def _run_async(agents: list[TeamAgent], index: dict[int, int], obs: _Observer, sent: np.ndarray,
               max_rounds: int, options: AsyncOptions, converged: bool) -> tuple[int, int, bool, int]:
    """The ``async`` schedule (:mod:`.events`); returns (rounds, updates, converged, messages sent)."""
    schedule = AsyncSchedule(options, len(agents))
    last_settled = np.zeros(len(agents), dtype=bool)
    k, updates, messages = 0, 0, 0
    while not converged and k < max_rounds:
        now, kind, who, payload = schedule.pop()
        while now > k + 1 and not converged and k < max_rounds:
            k += 1
            converged = obs.observe(k, bool(last_settled.all()))
        if converged or k >= max_rounds:
            break
        if kind == DELIVER:
            agents[who].receive(payload)
            continue
        agent = agents[who]
        if agent.may_step():
            last_settled[who] = agent.step().settled
            updates += 1
        for b, msg in _outbox(agent, sent, who):  # a new state, or the last one again (a heartbeat)
            messages += 1
            if schedule.send(now, index[b], msg):
                agents[index[b]].receive(msg)
        schedule.wake_again(now, who)
    return k, updates, converged, messages
