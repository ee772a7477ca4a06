"""The gauss-newton estimator's choices and agent flags (imported by the agent process at start-up)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from swarmpose.errors import SwarmposeError
from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag

if TYPE_CHECKING:
    from swarmpose.pgo.robust import RobustOptions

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


def robust_options(loss: str, threshold: float | None, trust_odometry: bool, method: str) -> RobustOptions | None:
    """The robust outer loop asked for (``--robust gnc-tls``, for ``simulate`` and the agents alike), or
    None; ``--threshold``/``--trust-odometry`` without it, another family's loss, or the two-level
    method are refused with one line."""
    if loss == "none":
        if threshold is not None or trust_odometry:
            raise SwarmposeError("--threshold and --trust-odometry go with --robust gnc-tls")
        return None
    if loss not in ROBUST_LOSSES:
        raise SwarmposeError(f"--robust {loss} is the consensus estimator's; gauss-newton takes gnc-tls")
    if method != "block":
        raise SwarmposeError(f"--robust {loss} runs with the block method (--gn-method block)")
    from swarmpose.pgo.robust import RobustOptions

    return RobustOptions(loss=loss, threshold=threshold, trust_odometry=trust_odometry)
