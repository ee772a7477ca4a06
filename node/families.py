"""The estimator families an agent can run, and what the rest of swarmpose needs from each.

A family is one folder (``swarmpose/consensus/``, ``swarmpose/gauss_newton/``) that owns its
maths, its messages, its agent-side estimator and the observer's judgement of a team; it
describes itself with an :class:`EstimatorFamily`, and :data:`FAMILIES` — the registration
lines — is everything outside the folder that knows it exists.  Each family's descriptor
imports only its options and message codecs; its estimator and judge are imported when first
used, so an agent process loads the code of its own family only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from swarmpose.problem.agent_file import AgentData
    from swarmpose.problem.graph import PoseGraph
    from swarmpose.problem.scenario import Scenario
    from swarmpose.runtime.estimator import Estimator
    from swarmpose.runtime.wire import Rejected

# Registration: family name → the module whose ``FAMILY`` describes it.
FAMILIES: dict[str, str] = {
    "consensus": "swarmpose.consensus",
    "gauss-newton": "swarmpose.gauss_newton",
}


class Judge(Protocol):
    """What the observer judges a team against, built from the ``meas`` replies it gathered."""

    kind: str
    agents: list[int]
    graph: PoseGraph
    # the pose id and owning agent of each row of poses(), and of each vertex of graph
    pose_ids: np.ndarray
    owner: np.ndarray
    consistent: bool
    # where the observer reads each agent's estimate: its published "state", or a query of "estimate"
    estimate_key: str

    def decode_estimate(self, payload: bytes, agent: int) -> Any | Rejected:
        """A state or estimate payload of ``agent``, validated."""

    def evaluate(self, estimates: Mapping[int, Any]) -> tuple[float, dict[int, float], float]:
        """(distance to the reference, each agent's share of it, residual) of the team's estimates."""

    def poses(self, estimates: Mapping[int, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Every pose of the team, ``t (n, d)`` and ``R (n, d, d)``, in pose-id order."""

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Ground truth ``(t, R)`` of every pose and the edges to compare, when known."""

    def norms(self, estimate: Any) -> tuple[float, float | None]:
        """‖t̂‖ and, where the state has one, ‖x̂‖ of one agent's estimate (dashboard columns)."""

    def mean_translation(self, estimates: Mapping[int, Any]) -> np.ndarray:
        """Mean of the team's translations (an inconsistent team's drift is read off it)."""

    def estimates_report(self, estimates: Mapping[int, Any]) -> list[dict[str, Any]]:
        """The report's ``estimates``: every agent's estimate, in the family's shape."""

    def reference_report(self, estimates: Mapping[int, Any]) -> list[dict[str, Any]] | None:
        """The report's ``equilibrium``: the reference point nearest the estimates (None if it has none)."""

    def extra_report(self, estimates: Mapping[int, Any]) -> dict[str, Any]:
        """Further report keys of the family (e.g. costs)."""

    def diagnosis(self, tol: float) -> str:
        """One line on what the team is judged against (the dashboard's footer, the report)."""

    @property
    def violation(self) -> dict[str, float] | None:
        """Minimal-consistency violation of the offsets in use (None where it has no meaning)."""

    @property
    def drift(self) -> dict[str, Any] | None:
        """Predicted drift of an inconsistent team (None when consistent)."""


@dataclass(frozen=True)
class EstimatorFamily:
    """One estimator family, as the agent process, the CLI and the observer see it.

    * ``options`` — a dataclass of the family's agent flags (:func:`swarmpose.runtime.flags.flag`);
    * ``default_rate_hz(options)`` — the update rate (Hz, or ``auto``) when ``--rate`` is not given;
    * ``make_estimator(data, options)`` — the estimator of one agent;
    * ``decode_measurements(payload, agent)`` — a ``meas`` reply, or a rejection;
    * ``measurement_type`` — the type that decoder returns (how a reply is told to be this family's);
    * ``make_judge(measurements, scenario)`` — the observer's reference for a team of this family.
    """

    name: str
    options: type[Any]
    default_rate_hz: Callable[[Any], float | str]
    make_estimator: Callable[[AgentData, Any], Estimator]
    decode_measurements: Callable[[bytes, int], Any]
    measurement_type: type
    make_judge: Callable[[Mapping[int, Any], Scenario | None], Judge]


def family(name: str) -> EstimatorFamily:
    """The registered family ``name``."""
    from swarmpose.errors import SwarmposeError

    if name not in FAMILIES:
        raise SwarmposeError(f"unknown estimator {name!r}; available: {', '.join(FAMILIES)}")
    found: EstimatorFamily = importlib.import_module(FAMILIES[name]).FAMILY
    return found


def every_family() -> list[EstimatorFamily]:
    """All registered families, in registration order."""
    return [family(name) for name in FAMILIES]


def decode_measurements(payload: bytes, agent: int) -> Any | Rejected:
    """A ``meas`` reply of any family: the first family whose decoder accepts it, else the first
    family's rejection (its reason is what the observer counts)."""
    first = None
    for fam in every_family():
        msg = fam.decode_measurements(payload, agent)
        if isinstance(msg, fam.measurement_type):
            return msg
        first = msg if first is None else first
    return first


def make_judge(measurements: Mapping[int, Any], scenario: Scenario | None = None) -> Judge:
    """The judge of the family every gathered ``meas`` reply belongs to."""
    from swarmpose.errors import SwarmposeError

    kinds = {type(m) for m in measurements.values()}
    for fam in every_family():
        if kinds == {fam.measurement_type}:
            return fam.make_judge(measurements, scenario)
    raise SwarmposeError("agents of different estimators answer in the same namespace")
