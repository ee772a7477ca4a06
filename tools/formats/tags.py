"""The lines of a pose-graph file: the g2o and TORO tags swarmpose reads, their fields, and the
tags of elements that are not part of a pose graph (landmarks, priors, sensor parameters).

Field orders are those of g2o (``types_slam3d``/``types_slam2d``) and of TORO (Grisetti et al.,
as GTSAM's ``gtsam/slam/dataset.cpp`` and HOG-Man read them):

* ``VERTEX_SE3:QUAT id x y z qx qy qz qw``; ``EDGE_SE3:QUAT i j x y z qx qy qz qw`` + the 21
  upper-triangular information entries, row-major, order ``[x y z qx qy qz]``;
* ``VERTEX_SE2 id x y θ``; ``EDGE_SE2 i j dx dy dθ I11 I12 I13 I22 I23 I33``;
* ``VERTEX3 id x y z roll pitch yaw``; ``EDGE3 i j x y z roll pitch yaw`` + 21 upper-triangular
  entries, row-major, order ``[x y z roll pitch yaw]``; the rotation is ``R_z(yaw)·R_y(pitch)·R_x(roll)``;
* ``VERTEX2 id x y θ``; ``EDGE2 i j dx dy dθ I11 I12 I22 I33 I13 I23`` (TORO's order:
  ``inf_ff inf_fs inf_ss inf_rr inf_fr inf_sr``).

An edge ``i j`` measures pose ``j`` in the frame of pose ``i`` in both families.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G2O, TORO = "g2o", "TORO"
FIX = "FIX"


def _upper(size: int) -> tuple[str, ...]:
    """``I11 I12 …`` names of a size×size upper triangle, row-major."""
    rows, cols = np.triu_indices(size)
    return tuple(f"I{r + 1}{c + 1}" for r, c in zip(rows, cols, strict=True))


@dataclass(frozen=True)
class Tag:
    """One supported line type: its family (g2o or TORO), whether it is an edge, its dimension and
    the names of its fields after the tag (numbered from 1 in error messages)."""

    name: str
    family: str
    edge: bool
    dimension: int
    fields: tuple[str, ...]


_POSE3 = ("x", "y", "z")
_POSE2 = ("x", "y", "theta")
_EDGE2 = ("dx", "dy", "dtheta")
TAGS = {
    tag.name: tag
    for tag in (
        Tag("VERTEX_SE3:QUAT", G2O, False, 3, ("id", *_POSE3, "qx", "qy", "qz", "qw")),
        Tag("EDGE_SE3:QUAT", G2O, True, 3, ("i", "j", *_POSE3, "qx", "qy", "qz", "qw", *_upper(6))),
        Tag("VERTEX_SE2", G2O, False, 2, ("id", *_POSE2)),
        Tag("EDGE_SE2", G2O, True, 2, ("i", "j", *_EDGE2, *_upper(3))),
        Tag("VERTEX3", TORO, False, 3, ("id", *_POSE3, "roll", "pitch", "yaw")),
        Tag("EDGE3", TORO, True, 3, ("i", "j", *_POSE3, "roll", "pitch", "yaw", *_upper(6))),
        Tag("VERTEX2", TORO, False, 2, ("id", *_POSE2)),
        Tag("EDGE2", TORO, True, 2, ("i", "j", *_EDGE2, "I11", "I12", "I22", "I33", "I13", "I23")),
    )
}
SUPPORTED = ", ".join([*TAGS, FIX])


def pose_tags(dimension: int, family: str) -> tuple[Tag, Tag]:
    """The vertex and the edge tag of one dimension and family."""
    vertex, edge = (tag for tag in TAGS.values() if tag.dimension == dimension and tag.family == family)
    return vertex, edge


# Tags of g2o (slam2d, slam3d), TORO and GTSAM's load2D whose elements are not poses or pose–pose
# measurements: reading names what they are instead of calling them unknown.
_OTHER_KINDS = {
    "a landmark vertex": ("VERTEX_XY", "VERTEX_TRACKXYZ"),
    "a landmark measurement": (
        "EDGE_SE2_XY", "EDGE_SE2_POINT_XY", "EDGE_BEARING_SE2_XY", "EDGE_SE2_XY_CALIB", "EDGE_SE2_POINTXY_OFFSET",
        "EDGE_SE2_TWOPOINTSXY", "EDGE_SE2_LOTSOFXY", "EDGE_POINTXY", "EDGE_SE3_TRACKXYZ", "EDGE_SE3_LOTSOF_XYZ",
        "EDGE_POINTXYZ", "EDGE_PROJECT_DISPARITY", "EDGE_PROJECT_DEPTH", "BR", "LANDMARK",
    ),
    "a prior on one vertex": (
        "EDGE_PRIOR_SE2", "EDGE_PRIOR_SE2_XY", "EDGE_PRIOR_XY", "EDGE_SE3_PRIOR", "EDGE_SE3_XYZ_PRIOR",
        "EDGE_POINTXYZ_PRIOR",
    ),
    "a sensor parameter": (
        "PARAMS_SE2OFFSET", "PARAMS_SE3OFFSET", "PARAMS_CAMERACALIB", "PARAMS_STEREOCAMERACALIB",
        "CACHE_SE2_OFFSET", "CACHE_SE3_OFFSET", "CACHE_CAMERA",
    ),
    "a pose measurement through sensor offsets": ("EDGE_SE2_OFFSET", "EDGE_SE3_OFFSET"),
    "TORO's vertex-merging constraint": ("EQUIV",),
}
OTHER_ELEMENTS = {tag: kind for kind, tags in _OTHER_KINDS.items() for tag in tags}
