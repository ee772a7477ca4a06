"""The consensus estimator's choices and agent flags (imported by the agent process at start-up)."""

from __future__ import annotations

from dataclasses import dataclass

from swarmpose.runtime.arguments import positive
from swarmpose.runtime.flags import flag

MODES = ("translation", "rotation", "pose")
TRANSLATION_LAWS = ("21", "3a")
CONSISTENCY_OPTIONS = ("raw", "pairwise", "broken-edge")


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
