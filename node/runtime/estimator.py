"""The interface between the agent's transport loop and a distributed estimator.

The agent process (:mod:`swarmpose.runtime.agent`) owns the network: it runs the start-up round,
keeps the latest state of every neighbour (validated, replays dropped) and publishes.  An
estimator owns the maths and its message format, so another estimator plugs in without
touching the transport (:mod:`swarmpose.families`).  Every state message type has ``inc``, ``k`` and ``stamp``
(incarnation, iteration, sender's clock), which the transport's replay rule uses.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

from swarmpose.runtime.wire import Rejected


def stale_step_scale(staleness: float, fresh_steps: float) -> float:
    """Step scale in (0, 1] for neighbour values ``staleness`` of the agent's steps old: 1 up to
    ``fresh_steps``, then ``fresh_steps / staleness``.

    With values τ seconds old an agent stepping every Δ seconds applies about τ/Δ steps to the same
    stale information, and a delayed iteration stays stable while its step size times that count
    stays bounded; so beyond ``fresh_steps`` the step shrinks in proportion (what it achieves per
    second then depends on τ only, not on how often the agent steps).
    """
    return 1.0 if staleness <= fresh_steps else fresh_steps / staleness


class Estimator(Protocol):
    """A distributed estimator run by one agent."""

    agent: int
    neighbours: list[int]
    handshake: bool  # whether start() needs the neighbours' ``meas`` replies
    # whether the estimator runs in lock-step stages (two-level): every stage waits for the
    # neighbours' messages, so the transport must not drop them under load (Zenoh's default)
    lockstep: bool
    # called with every state the transport accepts, in arrival order on Zenoh's thread (a stage
    # runner must see each piece, also one the next message replaces before a step), or None
    on_accept: Callable[[int, Any], None] | None

    def decode_state(self, payload: bytes, key_id: int) -> Any | Rejected:
        """Validate a neighbour's (or, when resuming, its own) state payload."""

    def decode_measurements(self, payload: bytes, key_id: int) -> Any | Rejected:
        """Validate a neighbour's ``meas`` reply (the start-up round, when ``handshake``)."""

    def state_payload(self, inc: int, k: int, stamp: float) -> bytes:
        """The state message to publish now."""

    def meas_payload(self) -> bytes:
        """What the ``meas`` queryable serves: the agent's raw measurements and settings."""

    def estimate_payload(self) -> bytes | None:
        """What the ``estimate`` queryable serves (all own poses), or None when the state has them."""

    def start(self, neighbour_measurements: Mapping[int, Any]) -> None:
        """Prepare the update law (with the neighbours' measurements when ``handshake``)."""

    def resume(self, own_state: Any) -> None:
        """Take up a previously published state of this agent (a restart, before start())."""

    def step(self, latest: Mapping[int, Any], staleness: float = 0.0) -> bool | None:
        """One asynchronous update with the latest state received from every neighbour.

        ``staleness`` is the age of the oldest of those values in this agent's own step intervals
        (:func:`swarmpose.runtime.agent.staleness`); a family whose law needs it shrinks its step by
        :func:`stale_step_scale`.  False means the update produced nothing new to send (the
        transport then only re-sends its last message at the heartbeat); None or True, publish now.
        """

    def residual(self) -> float:
        """Size of the last update (zero at an equilibrium)."""
