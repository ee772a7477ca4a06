"""In-process simulation of a team, judged like a real one: :func:`simulate` and its options.

* :mod:`.consensus` — the consensus law, synchronous or as an asynchronous event simulation;
* :mod:`.gauss_newton` — the block method of the gauss-newton estimator, per schedule;
* :mod:`.two_level` — the two-level method, hop by hop;
* :mod:`.reports` — the JSON report of each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from swarmpose.consensus.options import (
    CONSISTENCY_OPTIONS,
    MODES,
    NOISE_R_HELP,
    NOISE_T_HELP,
    ROBUST_HELP,
    ROBUST_RULES,
    TRANSLATION_LAWS,
)
from swarmpose.consensus.problem import build_problem
from swarmpose.consensus.robust import robust_test
from swarmpose.errors import SwarmposeError
from swarmpose.gauss_newton.options import INITS, METHODS, robust_options
from swarmpose.pgo.robust import GNC_TLS, RobustOptions
from swarmpose.problem.local_graph import measurement_graph
from swarmpose.problem.scenario import Scenario
from swarmpose.runtime.arguments import positive, positive_int
from swarmpose.runtime.flags import flag
from swarmpose.tools.simulation.consensus import SCHEDULES, ProgressFn, run_async, run_sync
from swarmpose.tools.simulation.events import AsyncOptions
from swarmpose.tools.simulation.gauss_newton import SCHEDULES as GN_SCHEDULES
from swarmpose.tools.simulation.reports import consensus_report, gauss_newton_report, two_level_report
from swarmpose.tools.verdicts import EXIT_CONVERGED, EXIT_INCONSISTENT, EXIT_TIMEOUT, TeamResult

GN = "gauss-newton estimator (robot-trajectory agents, docs/distributed.md)"


@dataclass(frozen=True)
class SimulateOptions:
    """What :func:`simulate` runs: the estimator, its settings, the schedule and when to stop."""

    estimator: str = flag("consensus", "--estimator", "consensus (the paper's law) or gauss-newton",
                          choices=("consensus", "gauss-newton"), group=GN)
    mode: str = flag("pose", "--mode", "translation: rotations known, law (4); rotation: (3b); pose: (3b) with "
                     "the translation law", choices=MODES)
    consistency: str = flag("pairwise", "--consistency", "raw: measurements as measured; pairwise: (19)/(20); "
                            "broken-edge: pairwise, then agent 0's measurement of its first neighbour +2.5%%",
                            choices=CONSISTENCY_OPTIONS)
    translation_law: str | None = flag(None, "--translation-law", "21: pairwise-consistent law (21) (default); "
                                       "3a: law (3a) with (20) (default under --consistency raw, with the raw "
                                       "measurements)", choices=TRANSLATION_LAWS)
    schedule: str = flag("sync", "--schedule", "sync: every agent steps from the same state; async: the event "
                         "simulation of the asynchronous flags", choices=SCHEDULES)
    steps: int = flag(10000, "--steps", "maximum iterations (sync: steps; async: time units, ~one update per "
                      "agent each; gauss-newton: rounds)", metavar="N", parse=positive_int)
    tol: float = flag(1e-9, "--tol", "relative distance to the equilibrium that counts as converged", parse=positive)
    step_size: float | None = flag(None, "--step-size", "Euler step ε (default 1/(2·d_max))", metavar="EPS",
                                   parse=positive)
    gn_schedule: str = flag("gauss-seidel", "--gn-schedule", "order of the block updates (asynchronous: random "
                            "order, stale values)", choices=GN_SCHEDULES, group=GN)
    gn_init: str = flag("chordal", "--gn-init", "distributed chordal start, or the scenario's initial estimate",
                        choices=INITS, group=GN)
    gn_method: str = flag("block", "--gn-method", "block updates (--gn-schedule applies) or two-level: lock-step "
                          "PS with two-level CG (--drop applies)", choices=METHODS, group=GN)
    gap: float = flag(1e-6, "--gap", "converged when the relative cost gap is below GAP", group=GN, parse=positive)
    robust: str = flag("none", "--robust", f"consensus: {ROBUST_HELP}; gauss-newton (block method): gnc-tls, "
                       "distributed GNC with the truncated-least-squares loss (docs/distributed.md); the report "
                       "gains 'rejected'", choices=(*ROBUST_RULES, GNC_TLS))
    threshold: float | None = flag(None, "--threshold", "with --robust: the largest χ² value of a kept measurement "
                                   "(default: a χ² quantile of its noise model: docs/robust-consensus.md, "
                                   "docs/robust.md)", metavar="C2", parse=positive)
    noise_t: float | None = flag(None, "--noise-t", NOISE_T_HELP, metavar="SIGMA", parse=positive)
    noise_r: float | None = flag(None, "--noise-r", NOISE_R_HELP, metavar="DEG", parse=positive)
    trust_odometry: bool = flag(False, "--trust-odometry", "--robust gnc-tls: odometry (consecutive pose ids) is "
                                "never rejected", switch=True, group=GN)
    asynchronous: AsyncOptions = field(default_factory=AsyncOptions)


def simulate(scenario: Scenario, options: SimulateOptions = SimulateOptions(), source: str = "<scenario>",
             progress: ProgressFn | None = None) -> TeamResult:
    """Run ``scenario``'s team in-process with ``options`` and judge it (``source`` names it in the report).

    Exit codes: 0 converged; 2 inconsistent measurements or diverged; 3 not converged within
    ``steps`` (consistent, just slow).  ``progress(text)`` is told how the run goes, now and then."""
    if options.estimator == "gauss-newton":
        return _simulate_gauss_newton(scenario, options, progress)
    if options.trust_odometry:
        raise SwarmposeError("--trust-odometry goes with --estimator gauss-newton --robust gnc-tls")
    robust = robust_test(options.robust, scenario.noise, scenario.dimension, options.threshold, options.noise_t,
                         options.noise_r)
    problem = build_problem(scenario, options.mode, options.consistency, options.translation_law, robust)
    if options.schedule == "sync":
        run = run_sync(problem, options.step_size, options.steps, options.tol, progress=progress)
    else:
        run = run_async(problem, options.step_size, options.steps, options.tol, options.asynchronous,
                        progress=progress)
    report = consensus_report(problem, run, source, options.steps, scenario.measurements)
    if robust is not None:
        report["rejected"] = [{"from": a, "to": b, "rule": "pairwise"} for a, b in problem.rejected]
    if run.converged:
        code = EXIT_CONVERGED
    elif run.diverged or not run.final.consistent:
        code = EXIT_INCONSISTENT
    else:
        code = EXIT_TIMEOUT
    return TeamResult(code, report, scenario.measurements)


def _robust_options(options: SimulateOptions) -> RobustOptions | None:
    """The robust run asked for, or None; its flags alone, or with the two-level method, are refused."""
    if options.noise_t is not None or options.noise_r is not None:
        raise SwarmposeError("--noise-t and --noise-r go with the consensus estimator's --robust pairwise")
    return robust_options(options.robust, options.threshold, options.trust_odometry, options.gn_method)


def _simulate_gauss_newton(scenario: Scenario, options: SimulateOptions, progress: ProgressFn | None) -> TeamResult:
    a = options.asynchronous
    robust = _robust_options(options)
    if options.gn_method == "two-level":
        report = two_level_report(scenario, init=options.gn_init, gap=options.gap, drop=a.drop, seed=a.seed,
                                  progress=progress)
    else:
        report = gauss_newton_report(scenario, schedule=options.gn_schedule, init=options.gn_init,
                                     max_rounds=options.steps, gap=options.gap, async_options=a, progress=progress,
                                     robust=robust)
    return TeamResult(EXIT_CONVERGED if report["converged"] else EXIT_TIMEOUT, report, measurement_graph(scenario))
