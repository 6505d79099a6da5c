"""Joint and keypoint tables shared by every body model, importer and metric.

* ``SMPL_JOINTS``: the 22 SMPL body joints in SMPL order, with ``SMPL_PARENTS``.
* ``COCO17``: the COCO body keypoints, the project's 2D layout everywhere inside the package.
* ``OPENPOSE25``: the OpenPose BODY_25 layout, used only at the import/export boundary (the
  official SLAHMR files); ``COCO17_TO_OPENPOSE25[i]`` is the OpenPose slot of COCO keypoint ``i``.
* ``EVAL14_FROM_SMPL22``: the 14 evaluation joints (ankles, knees, hips, wrists, elbows,
  shoulders, neck, head) taken from the 22 SMPL joints, in the order of the H36M-14 protocol
  (SPIN's J14: R ankle, R knee, R hip, L hip, L knee, L ankle, R wrist, R elbow, R shoulder,
  L shoulder, L elbow, L wrist, neck/thorax, head).
"""

from __future__ import annotations

SMPL_JOINTS: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
SMPL_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
NUM_JOINTS = 22
NUM_BODY_JOINTS = 21  # the rotations of pose_body: joints 1..21

COCO17: tuple[str, ...] = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
# left/right swap of COCO-17 (for flips and sanity checks)
COCO17_FLIP: tuple[int, ...] = (0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15)

OPENPOSE25: tuple[str, ...] = (
    "nose",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "mid_hip",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_eye",
    "left_eye",
    "right_ear",
    "left_ear",
    "left_big_toe",
    "left_small_toe",
    "left_heel",
    "right_big_toe",
    "right_small_toe",
    "right_heel",
)
# COCO index -> OpenPose-25 slot (the official ViTPose -> OpenPose mapping)
COCO17_TO_OPENPOSE25: tuple[int, ...] = (0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11)

EVAL14_NAMES: tuple[str, ...] = (
    "right_ankle",
    "right_knee",
    "right_hip",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_wrist",
    "right_elbow",
    "right_shoulder",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "neck",
    "head",
)
EVAL14_FROM_SMPL22: tuple[int, ...] = tuple(SMPL_JOINTS.index(n) for n in EVAL14_NAMES)

# HuMoR's 9 contact joints, as indices into the 22 SMPL joints
CONTACT_JOINTS: tuple[int, ...] = (0, 4, 5, 7, 8, 10, 11, 20, 21)
