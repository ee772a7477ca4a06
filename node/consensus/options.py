"""The consensus estimator's choices and agent flags (imported by the agent process at start-up)."""

from __future__ import annotations

from dataclasses import dataclass

from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag

MODES = ("translation", "rotation", "pose")
TRANSLATION_LAWS = ("21", "3a")
CONSISTENCY_OPTIONS = ("raw", "pairwise", "broken-edge")
# none: every edge is used; pairwise: edges failing the pairwise-disagreement test are dropped (robust.py)
ROBUST_RULES = ("none", "pairwise")
ROBUST_HELP = ("none: every edge; pairwise: drop the edges whose two directions disagree beyond the noise "
               "model (χ² of the (19)/(20) disagreement, docs/robust-consensus.md)")
THRESHOLD_HELP = "--robust pairwise: the largest χ² statistic of a kept edge (default: the 0.9999 quantile, d + r dof)"
NOISE_T_HELP = "--robust pairwise: translation noise σ per axis, m (default: the scenario's noise.t_std_m)"
NOISE_R_HELP = "--robust pairwise: rotation noise σ per axis, degrees (default: the scenario's noise.r_std_deg)"


@dataclass(frozen=True)
class ConsensusOptions:
    """How a consensus agent runs the paper's law (the ``agent``/``spawn`` flags of this family)."""

    mode: str = flag("pose", "--mode", "translation: rotations known (paper case 1); rotation: law (3b); "
                     "pose: (3b)+(21)", choices=MODES)
    translation_law: str = flag("21", "--translation-law", "21: the pairwise-consistent law (21); 3a: law (3a) "
                                "with the offsets (20)", choices=TRANSLATION_LAWS)
    consistency: str = flag("pairwise", "--consistency", "raw: measurements as measured; pairwise: (19)/(20); "
                            "broken-edge: pairwise, then agent 0's measurement of its first neighbour +2.5%%",
                            choices=CONSISTENCY_OPTIONS)
    step_size: float | None = flag(None, "--step-size", "Euler step ε (default: the safe rule 1/(2·d_max))",
                                   metavar="EPS", parse=positive)
    robust: str = flag("none", "--robust", ROBUST_HELP, choices=ROBUST_RULES)
    threshold: float | None = flag(None, "--threshold", THRESHOLD_HELP, metavar="C2", parse=positive)
    noise_t: float | None = flag(None, "--noise-t", NOISE_T_HELP, metavar="SIGMA", parse=positive)
    noise_r: float | None = flag(None, "--noise-r", NOISE_R_HELP, metavar="DEG", parse=positive)
