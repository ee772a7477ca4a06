"""The gauss-newton estimator's choices and agent flags (imported by the agent process at start-up)."""

from __future__ import annotations

from dataclasses import dataclass

from swarmpose.runtime.flags import flag

METHODS = ("block", "two-level")
INITS = ("chordal", "given")


@dataclass(frozen=True)
class GaussNewtonOptions:
    """How a gauss-newton agent runs (the ``agent``/``spawn`` flags of this family)."""

    gn_init: str = flag("chordal", "--gn-init", "gauss-newton start: distributed chordal initialisation, or the "
                        "scenario's initial estimate", choices=INITS)
    gn_method: str = flag("block", "--gn-method", "gauss-newton: barrier-free block updates, or lock-step PS with "
                          "two-level CG (docs/distributed.md)", choices=METHODS)
