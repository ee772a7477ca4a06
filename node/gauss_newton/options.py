"""The gauss-newton estimator's choices and agent flags (imported by the agent process at start-up)."""

from __future__ import annotations

from dataclasses import dataclass

from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag

METHODS = ("block", "two-level")
INITS = ("chordal", "given")
ROBUST_LOSSES = ("gnc-tls",)  # swarmpose.pgo.robust.GNC_TLS (not imported here: agent start-up)


@dataclass(frozen=True)
class GaussNewtonOptions:
    """How a gauss-newton agent runs (the ``agent``/``spawn`` flags of this family)."""

    gn_init: str = flag("chordal", "--gn-init", "gauss-newton start: distributed chordal initialisation, or the "
                        "scenario's initial estimate", choices=INITS)
    gn_method: str = flag("block", "--gn-method", "gauss-newton: barrier-free block updates, or lock-step PS with "
                          "two-level CG (docs/distributed.md)", choices=METHODS)
    robust: str | None = flag(None, "--robust", "gauss-newton block method: distributed GNC with the "
                              "truncated-least-squares loss; the observer's report lists the rejected measurements "
                              "(docs/distributed.md)", choices=ROBUST_LOSSES)
    threshold: float | None = flag(None, "--threshold", "--robust: the largest inlier residual c̄² (default: the χ² "
                                   "quantile, docs/robust.md)", metavar="C2", parse=positive)
    trust_odometry: bool = flag(False, "--trust-odometry", "--robust: odometry (consecutive pose ids) is never "
                                "rejected", switch=True)
