"""``swarmpose bench agent``: the CPU one consensus agent spends per iteration (docs/consensus.md, "Hot path").

Two measurements, one JSON document:

* ``in_process`` — one agent in this process against a fake neighbour set (``--degree``
  neighbours, each with a fresh state message every iteration): per iteration, the receive
  (decode + :meth:`~swarmpose.runtime.neighbours.NeighbourTable.offer` of every neighbour's
  message), the table snapshot, the step and the encoding of the agent's own state, in thread
  CPU µs; and the same iteration on the path the agent ran before the hot-path work — the value
  check on numpy arrays in the decoder and the vectorised
  :func:`swarmpose.consensus.law.velocities` in the step — measured in the same run, with the
  ratios old/new and the largest difference between the two paths' results;
* ``team`` — a real team (``--team`` agents, random-geometric, router and one process per
  agent) in steady state: over ``--window`` seconds, the agents' CPU (from /proc, by thread)
  per iteration and per delivered state message, and the router's per delivered message.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np

from swarmpose.consensus import law, messages
from swarmpose.consensus.estimator import ConsensusEstimator
from swarmpose.consensus.messages import MeasurementSet, State, encode_state
from swarmpose.errors import SwarmposeError
from swarmpose.geometry import rotation
from swarmpose.problem.local import LocalProblem
from swarmpose.problem.scenario import save_scenario
from swarmpose.runtime import wire, zconfig
from swarmpose.runtime.flags import flag
from swarmpose.runtime.neighbours import NeighbourTable
from swarmpose.runtime.pacing import AUTO, rate_flag
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.bench.measures import cpu_seconds, thread_cpu_seconds
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.scenarios import generators

ALL_RUNNING_TIMEOUT_S = 180.0
ROUTER_START_TIMEOUT_S = 15.0


@dataclass(frozen=True)
class AgentBench:
    """``bench agent``: the in-process agent's degree, dimension and iterations; the real team's size,
    rate, measuring window, scenario seed and lease."""

    degree: int = flag(10, "--degree", "neighbours of the in-process agent")
    dimension: int = flag(3, "--dimension", "2 or 3", metavar="D")
    iterations: int = flag(2000, "--iterations", "iterations timed in process")
    team: int = flag(20, "--team", "agents of the real team measured from /proc (0: no team)")
    rate: float | str = flag(AUTO, "--rate", "the team's rate in Hz, or auto (each agent up to 100 Hz, slower "
                             "while the states it receives queue)", metavar="HZ|auto", parse=rate_flag)
    window: float = flag(10.0, "--window", "seconds of the team's steady state measured", metavar="S")
    seed: int = flag(1, "--seed", "seed of the fake neighbours and of the team's scenario")
    lease_ms: int = flag(5000, "--lease-ms", "Zenoh link lease of the team's router and agents")


def fake_agent(degree: int, dimension: int, seed: int) -> ConsensusEstimator:
    """Agent 0 of a star of ``degree`` neighbours, started as an agent process starts it (its
    measurements, then each neighbour's measurement of it)."""
    if degree < 1 or dimension not in (2, 3):
        raise SwarmposeError(f"--degree must be ≥ 1 and --dimension 2 or 3, got {degree} and {dimension}")
    rng = np.random.default_rng(seed)
    r = rotation.rotation_dim(dimension)
    nbrs = np.arange(1, degree + 1)
    R = rotation.exp(rng.normal(0.0, 0.5, (degree, r)))
    t = rng.normal(0.0, 2.0, (degree, dimension))
    problem = LocalProblem(agent=0, dimension=dimension, neighbours=nbrs, to=nbrs.copy(), t=t, R=R,
                           initial_t=rng.normal(0.0, 1.0, dimension), initial_x=rng.normal(0.0, 0.5, r), known_R=None)
    est = ConsensusEstimator(problem)
    back = np.einsum("kba,kb->ka", R, t)  # t_ji = −R_ijᵀ t_ij, noiseless
    est.start({int(j): MeasurementSet(id=int(j), dimension=dimension, estimator="consensus", mode="pose", law="21",
                                      consistency="pairwise", to=np.array([0]), t=-back[k : k + 1],
                                      R=np.swapaxes(R[k : k + 1], 1, 2)) for k, j in enumerate(nbrs)})
    return est


def neighbour_payloads(est: ConsensusEstimator, iterations: int, seed: int) -> dict[int, list[bytes]]:
    """A fresh state message from every neighbour for every iteration (k increasing, so none is a replay)."""
    rng = np.random.default_rng(seed + 1)
    d, r = est.problem.dimension, rotation.rotation_dim(est.problem.dimension)
    out = {}
    for j in est.neighbours:
        t0, x0 = rng.normal(0.0, 2.0, d), rng.normal(0.0, 0.5, r)
        out[j] = [encode_state(j, 7, k, t0 + 1e-3 * k, x0 * (1.0 - 1e-4 * k), 1.0e9 + k) for k in range(iterations)]
    return out


def legacy_floats(value: Any, length: int) -> np.ndarray | wire.Rejected:
    """The decoder's value check as it was before the hot-path work (numpy on every message)."""
    if not isinstance(value, list):
        return wire.Rejected("type")
    if len(value) != length:
        return wire.Rejected("shape")
    if not all(isinstance(v, (float, int)) and not isinstance(v, bool) for v in value):
        return wire.Rejected("type")
    arr = np.array(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        return wire.Rejected("nonfinite")
    return arr


@contextmanager
def legacy_decoder() -> Iterator[None]:
    """Decode state messages with the old value check while inside the block."""
    saved = messages.floats
    messages.floats = legacy_floats
    try:
        yield
    finally:
        messages.floats = saved


def reference_step(est: ConsensusEstimator, latest: dict[int, State], scale: float = 1.0) -> tuple[np.ndarray, float]:
    """The estimator's step as it was (neighbour rows stacked, the vectorised law), without taking it:
    the new ``(t, x)`` concatenated and the residual."""
    assert est.local is not None and est.eps is not None
    nbrs = est.local.neighbours.tolist()
    t_nb = np.stack([latest[j].t for j in nbrs])
    x_nb = np.stack([latest[j].x for j in nbrs])
    with np.errstate(all="ignore"):
        t_dot, x_dot = law.velocities(est.local, est.t, est.x, t_nb, x_nb, est.mode, est.law)
        t_new, x_new = est.t + scale * est.eps * t_dot, est.x + scale * est.eps * x_dot
    residual = float(np.sqrt(np.sum(t_dot**2) + np.sum(x_dot**2)))
    if not (np.all(np.isfinite(t_new)) and np.all(np.isfinite(x_new))):
        t_new, x_new = est.t, est.x
    return np.concatenate([t_new, x_new]), residual


def _cpu_us(run: Callable[[int], object], iterations: int) -> float:
    """Thread CPU µs per call of ``run(k)`` for k in 0..iterations−1."""
    start = time.thread_time()
    for k in range(iterations):
        run(k)
    return (time.thread_time() - start) / iterations * 1e6


def in_process(options: AgentBench) -> dict[str, Any]:
    """Per-iteration CPU of receive/snapshot/step/encode, on the current path and the old one."""
    n = options.iterations
    est = fake_agent(options.degree, options.dimension, options.seed)
    payloads = neighbour_payloads(est, n, options.seed)
    nbrs = est.neighbours

    def receiver() -> Callable[[int], object]:
        table = NeighbourTable(nbrs, est.decode_state)
        return lambda k: [table.offer(j, payloads[j][k]) for j in nbrs]

    table = NeighbourTable(nbrs, est.decode_state)
    for j in nbrs:
        table.offer(j, payloads[j][0])
    _, latest = table.snapshot()
    expected, _ = reference_step(est, latest)
    est.step(latest)
    difference = float(np.max(np.abs(np.concatenate([est.t, est.x]) - expected)))

    def step(k: int) -> None:
        est.step(latest)  # the estimate moves, the work per iteration does not

    new = {"receive": _cpu_us(receiver(), n), "snapshot": _cpu_us(lambda k: table.snapshot(), n),
           "step": _cpu_us(step, n), "encode": _cpu_us(lambda k: est.state_payload(5, k, 1.0e9 + k), n)}
    with legacy_decoder():
        old_receive = _cpu_us(receiver(), n)
    old = {**new, "receive": old_receive, "step": _cpu_us(lambda k: reference_step(est, latest), n)}
    new["iteration"], old["iteration"] = sum(new.values()), sum(old.values())
    return {"degree": options.degree, "dimension": options.dimension, "iterations": n,
            "cpu_us_per_iteration": new, "old_cpu_us_per_iteration": old,
            "ratio_old_to_new": {k: old[k] / new[k] for k in new},
            "receive_us_per_message": new["receive"] / options.degree,
            "max_abs_difference_fast_vs_reference": difference}


def _statuses(session: Any, prefix: str) -> dict[int, dict[str, Any]]:
    """Every agent's ``status`` reply, by id."""
    out = {}
    for reply in session.get(f"{prefix}/agent/*/status", timeout=2.0):
        if reply.ok is None:
            continue
        agent = int(str(reply.ok.key_expr).split("/")[-2])
        msg = wire.decode_status(reply.ok.payload.to_bytes(), agent)
        if not isinstance(msg, wire.Rejected):
            out[agent] = msg
    return out


def _sample(group: ProcessGroup, session: Any, prefix: str) -> dict[str, Any]:
    status = _statuses(session, prefix)
    cpu = {name: thread_cpu_seconds(c.popen.pid) for name, c in group.children.items() if c.popen.poll() is None}
    return {"status": status, "cpu": cpu, "router": cpu_seconds(group.children["router"].popen.pid)}


def _wait_running(group: ProcessGroup, session: Any, prefix: str, agents: int) -> None:
    deadline = time.monotonic() + ALL_RUNNING_TIMEOUT_S
    while time.monotonic() < deadline:
        crashed = group.crashed()
        if crashed:
            raise SwarmposeError(f"{crashed[0].name} exited with code {crashed[0].popen.returncode}: "
                                 f"{crashed[0].tail(3)}")
        status = _statuses(session, prefix)
        if sum(1 for s in status.values() if s.get("phase") == "running") == agents:
            return
        time.sleep(0.5)
    raise SwarmposeError(f"bench agent: the {agents}-agent team was not running after {ALL_RUNNING_TIMEOUT_S:g} s")


def _team_deltas(first: dict[str, Any], last: dict[str, Any], degrees: np.ndarray,
                 window_s: float) -> dict[str, Any]:
    """CPU per iteration and per delivered message between two samples of a running team."""
    agents = sorted(set(first["status"]) & set(last["status"]))
    iterations = {a: last["status"][a]["k"] - first["status"][a]["k"] for a in agents}
    received = {a: last["status"][a]["counters"]["received"] - first["status"][a]["counters"]["received"]
                for a in agents}
    by_thread: dict[str, float] = {}
    cpu = {}
    for a in agents:
        before, after = first["cpu"][f"agent-{a}"], last["cpu"][f"agent-{a}"]
        for name, seconds in after.items():
            by_thread[name] = by_thread.get(name, 0.0) + seconds - before.get(name, 0.0)
        cpu[a] = sum(after.values()) - sum(before.values())
    total_cpu, total_k, total_rx = sum(cpu.values()), max(sum(iterations.values()), 1), max(sum(received.values()), 1)
    near10 = [a for a in agents if 9 <= degrees[a] <= 11]
    return {
        "agents": len(agents), "window_s": window_s, "mean_degree": float(np.mean(degrees[agents])),
        "iterations_per_s": sum(iterations.values()) / window_s, "messages_per_s": sum(received.values()) / window_s,
        "cpu_ms_per_iteration": 1e3 * total_cpu / total_k,
        "cpu_us_per_delivered_message": 1e6 * total_cpu / total_rx,
        "router_cpu_us_per_delivered_message": 1e6 * (last["router"] - first["router"]) / total_rx,
        "cpu_us_per_iteration_by_thread": {k: 1e6 * v / total_k for k, v in sorted(by_thread.items())},
        "degree_9_to_11_cpu_ms_per_iteration": (1e3 * sum(cpu[a] for a in near10)
                                                / max(sum(iterations[a] for a in near10), 1)) if near10 else None,
        "agent_cpu_fraction_of_a_core": total_cpu / window_s / len(agents),
    }


def team(options: AgentBench, workdir: Path) -> dict[str, Any]:
    """A real team in steady state, measured over ``options.window`` seconds."""
    scenario = generators.random_geometric(options.team, seed=options.seed)
    path = workdir / f"rg{options.team}.json"
    save_scenario(scenario, path)
    degrees = np.bincount(np.asarray(scenario.edges).ravel(), minlength=scenario.n)
    namespace, rate = f"benchagent{options.team}", options.rate
    prefix = zconfig.namespace_prefix(namespace)
    settings = AgentSettings(rate=rate, lease_ms=options.lease_ms)
    with ProcessGroup(str(workdir / "logs")) as group:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        router = group.start("router", ["router", "--listen", endpoint, "--lease-ms", str(options.lease_ms)])
        group.wait_for_line(router, "listening on", ROUTER_START_TIMEOUT_S)
        group.start_many([(f"agent-{a}", ["agent", "--id", str(a), "--scenario", str(path), "--connect", endpoint,
                                           "--namespace", namespace, *settings.argv()]) for a in scenario.agents()])
        conf = zconfig.client_config([endpoint], lease_ms=options.lease_ms)
        with zconfig.open_session(conf, "bench agent") as session:
            _wait_running(group, session, prefix, options.team)
            first = _sample(group, session, prefix)
            started = time.monotonic()
            time.sleep(options.window)
            last = _sample(group, session, prefix)
            window_s = time.monotonic() - started
    return {"rate_hz": rate, "edges": int(len(scenario.edges)), **_team_deltas(first, last, degrees, window_s)}


def bench_agent(options: AgentBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """The in-process figures, then (``options.team`` > 0) the real team's."""
    doc: dict[str, Any] = {"benchmark": "agent", "load_before": _loadavg(), "in_process": in_process(options)}
    if progress is not None:
        progress(doc["in_process"])
    if options.team > 0:
        with TemporaryDirectory(prefix="swarmpose-bench-agent-") as tmp:
            doc["team"] = team(options, Path(tmp))
        if progress is not None:
            progress(doc["team"])
    doc["load_after"] = _loadavg()
    return doc


def _loadavg() -> list[float]:
    """The 1, 5 and 15 minute load averages (the machine is shared: every figure comes with its load)."""
    return [float(v) for v in Path("/proc/loadavg").read_text().split()[:3]]
