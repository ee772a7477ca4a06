"""The gauss-newton estimator's choices and agent flags (imported by the agent process at start-up)."""

from __future__ import annotations

from dataclasses import dataclass

from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag

METHODS = ("block", "two-level")
INITS = ("chordal", "given")
# "none", or swarmpose.pgo.robust.GNC_TLS (not imported here: agent start-up). The consensus family
# declares --robust and --threshold too: the agent's parser lists one flag with both families' choices
# (swarmpose.runtime.flags.add_flags), and each family refuses the other's values.
ROBUST_LOSSES = ("none", "gnc-tls")


@dataclass(frozen=True)
class GaussNewtonOptions:
    """How a gauss-newton agent runs (the ``agent``/``spawn`` flags of this family)."""

    gn_init: str = flag("chordal", "--gn-init", "gauss-newton start: distributed chordal initialisation, or the "
                        "scenario's initial estimate", choices=INITS)
    gn_method: str = flag("block", "--gn-method", "gauss-newton: barrier-free block updates, or lock-step PS with "
                          "two-level CG (docs/distributed.md)", choices=METHODS)
    robust: str = flag("none", "--robust", "gauss-newton block method: gnc-tls, distributed GNC with the "
                       "truncated-least-squares loss; the observer's report lists the rejected measurements "
                       "(docs/distributed.md)", choices=ROBUST_LOSSES)
    threshold: float | None = flag(None, "--threshold", "--robust gnc-tls: the largest inlier residual c̄² (default: "
                                   "the χ² quantile, docs/robust.md)", metavar="C2", parse=positive)
    trust_odometry: bool = flag(False, "--trust-odometry", "--robust: odometry (consecutive pose ids) is never "
                                "rejected", switch=True)
