"""Geometry: rotations, rigid/similarity transforms, pinhole cameras, alignment, interpolation.

Small pure functions on torch tensors with any number of leading batch dimensions (``...``).
Conventions, stated once:

* rotation matrices act on column vectors, ``x' = R x``;
* quaternions are **XYZW** (scipy's and roma's order), unit norm;
* axis-angle ("rotvec") is the rotation axis times the angle in radians;
* 6D rotations are the first two **columns** of the matrix (Zhou et al. 2019), as ``(..., 6)`` =
  ``[R[:, 0], R[:, 1]]``;
* cameras are world-to-camera ``x_c = R x_w + t`` in OpenCV axes (x right, y down, z forward);
  intrinsics are ``(..., 4) = [fx, fy, cx, cy]`` in pixels.

Conversions delegate to `roma` (a dependency of `anny`) where it is exact and gradient-safe at
zero and near pi; the rest is implemented here.
"""

from .alignment import apply_similarity, umeyama
from .camera import (
    camera_centers,
    compose_rigid,
    default_intrinsics,
    invert_rigid,
    project,
    transform_points,
)
from .interpolation import fill_gaps_linear, fill_gaps_rotations, slerp_rotmats
from .rotations import (
    angle_between,
    quat_to_rotmat,
    quat_to_rotvec,
    rot6d_to_rotmat,
    rotmat_to_quat,
    rotmat_to_rot6d,
    rotmat_to_rotvec,
    rotation_between,
    rotvec_to_quat,
    rotvec_to_rotmat,
    skew,
)

__all__ = [
    "angle_between",
    "apply_similarity",
    "camera_centers",
    "compose_rigid",
    "default_intrinsics",
    "fill_gaps_linear",
    "fill_gaps_rotations",
    "invert_rigid",
    "project",
    "quat_to_rotmat",
    "quat_to_rotvec",
    "rot6d_to_rotmat",
    "rotmat_to_quat",
    "rotmat_to_rot6d",
    "rotmat_to_rotvec",
    "rotation_between",
    "rotvec_to_quat",
    "rotvec_to_rotmat",
    "skew",
    "slerp_rotmats",
    "transform_points",
    "umeyama",
]
