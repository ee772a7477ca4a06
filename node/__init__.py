"""swarmpose: a team of agent processes agreeing on every agent's pose over Eclipse Zenoh.

The public API, for programs that embed swarmpose (README, "Python API")::

    import swarmpose

    graph = swarmpose.read_g2o("garage.g2o")                       # pose graphs
    solution = swarmpose.solve(graph, method="rs+ps")              # centralized RS + PS
    robust = swarmpose.solve_robust(graph, swarmpose.RobustOptions("gnc-tls"))   # + GNC outlier rejection
    scenario = swarmpose.paper_ring(5, seed=1)                     # seeded scenarios
    result = swarmpose.simulate(scenario)                          # in-process team
    result = swarmpose.spawn("ring.json", swarmpose.SpawnOptions(timeout_s=60))   # processes
    agent = swarmpose.make_agent(swarmpose.ScenarioAgent(scenario, 0), connect=["tcp/127.0.0.1:7447"])

Names are imported when first used, so ``import swarmpose`` costs nothing an agent process
does not need.  The layout of the package: :mod:`swarmpose.geometry`, :mod:`swarmpose.problem`,
:mod:`swarmpose.pgo`, the estimator families :mod:`swarmpose.consensus` and
:mod:`swarmpose.gauss_newton` (:mod:`swarmpose.families`), :mod:`swarmpose.runtime` (the agent
process), :mod:`swarmpose.router`, and the operator programs in :mod:`swarmpose.tools`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# Public name → the module that defines it.
_API = {
    "SwarmposeError": "swarmpose.errors",
    "InputError": "swarmpose.errors",
    "PoseGraph": "swarmpose.problem.graph",
    "read_g2o": "swarmpose.tools.formats.g2o",
    "write_g2o": "swarmpose.tools.formats.g2o",
    "write_tum": "swarmpose.tools.formats.trajectory",
    "read_trajectory": "swarmpose.tools.formats.trajectory",
    "TeamBag": "swarmpose.tools.formats.bag",
    "BagRecorder": "swarmpose.tools.formats.bag",
    "TeamFiles": "swarmpose.tools.exports",
    "export_team": "swarmpose.tools.exports",
    "absolute_pose_error": "swarmpose.tools.evaluation.truth",
    "truth_for_poses": "swarmpose.tools.evaluation.truth",
    "Scenario": "swarmpose.problem.scenario",
    "load_scenario": "swarmpose.problem.scenario",
    "save_scenario": "swarmpose.problem.scenario",
    "paper_ring": "swarmpose.tools.scenarios.generators",
    "grid": "swarmpose.tools.scenarios.generators",
    "random_geometric": "swarmpose.tools.scenarios.generators",
    "from_g2o": "swarmpose.tools.scenarios.generators",
    "solve": "swarmpose.pgo.pipeline",
    "Solution": "swarmpose.pgo.pipeline",
    "solve_robust": "swarmpose.pgo.robust",
    "RobustOptions": "swarmpose.pgo.robust",
    "RobustSolution": "swarmpose.pgo.robust",
    "simulate": "swarmpose.tools.simulation",
    "SimulateOptions": "swarmpose.tools.simulation",
    "AsyncOptions": "swarmpose.tools.simulation.events",
    "spawn": "swarmpose.tools.launch.spawn",
    "SpawnOptions": "swarmpose.tools.launch.spawn",
    "demo": "swarmpose.tools.launch.demo",
    "observe": "swarmpose.tools.observe.watch",
    "ObserveOptions": "swarmpose.tools.observe.observer",
    "TeamResult": "swarmpose.tools.verdicts",
    "free_port": "swarmpose.tools.launch.processes",
    "Agent": "swarmpose.runtime.agent",
    "RuntimeOptions": "swarmpose.runtime.agent",
    "AgentSettings": "swarmpose.runtime.settings",
    "FaultSettings": "swarmpose.runtime.settings",
    "make_agent": "swarmpose.runtime.settings",
    "ScenarioAgent": "swarmpose.problem.agent_file",
    "load_agent_file": "swarmpose.problem.agent_file",
    "ConsensusOptions": "swarmpose.consensus.options",
    "GaussNewtonOptions": "swarmpose.gauss_newton.options",
}

__all__ = [
    "__version__",
    "SwarmposeError",
    "InputError",
    "PoseGraph",
    "read_g2o",
    "write_g2o",
    "write_tum",
    "read_trajectory",
    "TeamBag",
    "BagRecorder",
    "TeamFiles",
    "export_team",
    "absolute_pose_error",
    "truth_for_poses",
    "Scenario",
    "load_scenario",
    "save_scenario",
    "paper_ring",
    "grid",
    "random_geometric",
    "from_g2o",
    "solve",
    "Solution",
    "solve_robust",
    "RobustOptions",
    "RobustSolution",
    "simulate",
    "SimulateOptions",
    "AsyncOptions",
    "spawn",
    "SpawnOptions",
    "demo",
    "observe",
    "ObserveOptions",
    "TeamResult",
    "free_port",
    "Agent",
    "RuntimeOptions",
    "AgentSettings",
    "FaultSettings",
    "make_agent",
    "ScenarioAgent",
    "load_agent_file",
    "ConsensusOptions",
    "GaussNewtonOptions",
]

if TYPE_CHECKING:
    from swarmpose.consensus.options import ConsensusOptions
    from swarmpose.errors import InputError, SwarmposeError
    from swarmpose.gauss_newton.options import GaussNewtonOptions
    from swarmpose.pgo.pipeline import Solution, solve
    from swarmpose.pgo.robust import RobustOptions, RobustSolution, solve_robust
    from swarmpose.problem.agent_file import ScenarioAgent, load_agent_file
    from swarmpose.problem.graph import PoseGraph
    from swarmpose.problem.scenario import Scenario, load_scenario, save_scenario
    from swarmpose.runtime.agent import Agent, RuntimeOptions
    from swarmpose.runtime.settings import AgentSettings, FaultSettings, make_agent
    from swarmpose.tools.evaluation.truth import absolute_pose_error, truth_for_poses
    from swarmpose.tools.exports import TeamFiles, export_team
    from swarmpose.tools.formats.bag import BagRecorder, TeamBag
    from swarmpose.tools.formats.g2o import read_g2o, write_g2o
    from swarmpose.tools.formats.trajectory import read_trajectory, write_tum
    from swarmpose.tools.launch.demo import demo
    from swarmpose.tools.launch.processes import free_port
    from swarmpose.tools.launch.spawn import SpawnOptions, spawn
    from swarmpose.tools.observe.observer import ObserveOptions
    from swarmpose.tools.observe.watch import observe
    from swarmpose.tools.scenarios.generators import from_g2o, grid, paper_ring, random_geometric
    from swarmpose.tools.simulation import SimulateOptions, simulate
    from swarmpose.tools.simulation.events import AsyncOptions
    from swarmpose.tools.verdicts import TeamResult


def __getattr__(name: str) -> Any:
    """Import a public name on first use (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'swarmpose' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
