"""Test-only body models: SMPL-like 22-joint skeletons, no mesh, exact and fast (and a pose prior).

Two models, for two kinds of test (their numbers are fixed by the tests that use them):

* :class:`ToyBody` (the optimisation and evaluation tests): forward kinematics only; COCO
  keypoints are joints plus face points fixed to the head. Shape (2,): overall scale and leg length.
* :class:`LinearSkeletonModel` (the motion-capture tests):
  Rest joints are an SMPL-like T-pose (metres, model frame: y up, facing +z, left = +x) whose bone
  lengths depend linearly on a 4-dim shape vector (overall size, leg length, arm length, shoulder
  width). Joints are forward kinematics of the rest joints, exactly as the protocol states; the
  "vertices" are the joints plus four sole points under each foot (rigid with the ankle), so floor
  estimation can be tested against a known sole height.
* :class:`IdentityPosePrior`: the pose variable is the axis-angle itself.

Random SMPL / SMPL-H model *files* (for the real backend and ``smplx``) are in ``smpl_files.py``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from slahmr.body.base import BodyModel, BodyOutput, as_pose21
from slahmr.body.kinematics import forward_kinematics
from slahmr.body.skeleton import SMPL_PARENTS
from slahmr.geometry import rotvec_to_rotmat

REST = [
    (0.0, -0.23, 0.03), (0.06, -0.32, 0.02), (-0.06, -0.32, 0.02), (0.0, -0.12, 0.02), (0.1, -0.70, 0.01),
    (-0.1, -0.70, 0.01), (0.0, 0.02, 0.03), (0.09, -1.10, -0.03), (-0.09, -1.10, -0.03), (0.0, 0.08, 0.03),
    (0.12, -1.16, 0.09), (-0.12, -1.16, 0.09), (0.0, 0.29, 0.0), (0.08, 0.2, 0.0), (-0.08, 0.2, 0.0),
    (0.0, 0.38, 0.05), (0.18, 0.23, -0.01), (-0.18, 0.23, -0.01), (0.44, 0.21, -0.03), (-0.44, 0.21, -0.03),
    (0.70, 0.22, -0.03), (-0.70, 0.22, -0.03),
]
LEG = (1, 2, 4, 5, 7, 8, 10, 11)
# COCO-17: (joint, offset in the joint's frame)
FACE = [(15, (0.0, 0.05, 0.10)), (15, (0.03, 0.08, 0.08)), (15, (-0.03, 0.08, 0.08)), (15, (0.07, 0.05, 0.0)), (15, (-0.07, 0.05, 0.0))]
BODY_KP = (16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8)


class ToyBody(BodyModel):
    name = "toy"
    num_shape = 2

    def __init__(self, dtype=torch.float32):
        super().__init__()
        self.register_buffer("rest", torch.tensor(REST, dtype=dtype))
        leg = torch.zeros(22, 3, dtype=dtype)
        leg[list(LEG)] = self.rest[list(LEG)] - self.rest[0]
        leg[:, 0] = 0  # legs lengthen vertically
        self.register_buffer("leg_dir", leg * torch.tensor([0.0, 1.0, 0.0], dtype=dtype))
        self.register_buffer("face_off", torch.tensor([o for _, o in FACE], dtype=dtype))

    def mean_shape(self):
        return torch.zeros(2, dtype=self.rest.dtype)

    def shape_prior(self, shape):
        return (shape**2).sum(-1)

    def smpl_pelvis(self, betas):
        """The toy stands in for SMPL: a tracker's pelvis is ``cam_trans`` + its own mean rest pelvis."""
        return self.rest_joints(self.mean_shape())[0].to(betas.dtype).expand(*betas.shape[:-1], 3)

    def rest_joints(self, shape):
        s = shape[..., 0:1, None]
        leg = shape[..., 1:2, None]
        return (self.rest + 0.1 * leg * self.leg_dir) * (1 + 0.1 * s)

    def forward(self, root_orient, pose_body, trans, shape, *, keypoints=True, vertices=False):
        pose = as_pose21(pose_body)
        rot = rotvec_to_rotmat(torch.cat([root_orient[..., None, :], pose], dim=-2))
        rest = self.rest_joints(shape)
        G, J = forward_kinematics(rot, rest, SMPL_PARENTS)
        J = J + trans[..., None, :]
        kp = None
        if keypoints:
            head_R, head_p = G[..., 15, :, :], J[..., 15, :]
            face = head_p[..., None, :] + torch.einsum("...ij,kj->...ki", head_R, self.face_off)
            kp = torch.cat([face, J[..., list(BODY_KP), :]], dim=-2)
        return BodyOutput(joints=J, keypoints=kp)

    @property
    def faces(self):
        return torch.zeros(0, 3, dtype=torch.long)


class IdentityPosePrior:
    """Pose variable = axis-angle itself; energy = sum(pose^2) / sigma^2."""

    def __init__(self, sigma: float = 1.0):
        self.sigma = sigma

    def encode(self, pose_body):
        return pose_body.reshape(*pose_body.shape[:-2], 63)

    def decode(self, z):
        return z.reshape(*z.shape[:-1], 21, 3)

    def energy(self, z):
        return (z**2).sum(-1) / self.sigma**2

    def pose_energy(self, pose_body):
        return self.energy(self.encode(pose_body))


# ---- LinearSkeletonModel ----------------------------------------------------------------------
# approximately the SMPL neutral T-pose joints (metres)
LINEAR_REST = [
    [0.000, 0.000, 0.000],  # pelvis
    [0.070, -0.090, -0.005],  # left_hip
    [-0.070, -0.090, -0.005],  # right_hip
    [0.000, 0.110, -0.025],  # spine1
    [0.105, -0.470, 0.005],  # left_knee
    [-0.105, -0.470, 0.005],  # right_knee
    [0.005, 0.245, -0.025],  # spine2
    [0.090, -0.875, -0.035],  # left_ankle
    [-0.090, -0.875, -0.035],  # right_ankle
    [0.005, 0.300, 0.000],  # spine3
    [0.120, -0.935, 0.085],  # left_foot
    [-0.120, -0.935, 0.085],  # right_foot
    [-0.010, 0.510, -0.035],  # neck
    [0.075, 0.410, -0.035],  # left_collar
    [-0.080, 0.410, -0.030],  # right_collar
    [0.010, 0.600, 0.015],  # head
    [0.165, 0.460, -0.045],  # left_shoulder
    [-0.150, 0.465, -0.050],  # right_shoulder
    [0.415, 0.450, -0.070],  # left_elbow
    [-0.400, 0.455, -0.065],  # right_elbow
    [0.650, 0.455, -0.070],  # left_wrist
    [-0.645, 0.460, -0.065],  # right_wrist
]
LEGS = (1, 2, 4, 5, 7, 8, 10, 11)
ARMS = (16, 17, 18, 19, 20, 21)
SHOULDER_SIDE = (13, 14, 16, 17, 18, 19, 20, 21)
SOLE_HEIGHT = 0.02  # the sole points sit this far below the lowest foot joint in the rest pose


class LinearSkeletonModel(BodyModel):
    """SMPL-like skeleton with bone lengths linear in ``shape`` (S = 4); see the module docstring."""

    name = "test-linear"
    num_shape = 4

    def __init__(self, dtype=torch.float64):
        super().__init__()
        J = torch.tensor(LINEAR_REST, dtype=dtype)
        par = torch.tensor([max(p, 0) for p in SMPL_PARENTS])
        bones = J - J[par]
        dirs = torch.zeros(self.num_shape, 22, 3, dtype=dtype)
        dirs[0] = 0.1 * bones  # +10 % overall per unit
        legs, arms = list(LEGS), list(ARMS)
        dirs[1, legs] = 0.1 * bones[legs] * torch.tensor([0.0, 1.0, 0.0], dtype=dtype)  # leg length (vertical)
        dirs[2, arms[2:]] = 0.1 * bones[arms[2:]]  # upper arm and forearm length
        side = list(SHOULDER_SIDE[:4])
        dirs[3, side] = 0.1 * bones[side] * torch.tensor([1.0, 0.0, 0.0], dtype=dtype)  # shoulder width
        self.register_buffer("bones", bones)
        self.register_buffer("bone_dirs", dirs)
        # sole points: rigid with the ankles, in the rest pose under heel and toe
        lo = float(J[[7, 8, 10, 11], 1].min()) - SOLE_HEIGHT
        soles = []
        for ankle in (7, 8):
            for z in (-0.07, 0.12):
                for dx in (-0.03, 0.03):
                    soles.append([float(J[ankle, 0]) + dx, lo, z])
        self.sole_joint = [7] * 4 + [8] * 4
        self.register_buffer("sole_local", torch.tensor(soles, dtype=dtype) - J[self.sole_joint])

    def mean_shape(self) -> Tensor:
        return torch.zeros(self.num_shape, dtype=self.bones.dtype)

    def shape_prior(self, shape: Tensor) -> Tensor:
        return (shape**2).sum(-1)

    def rest_joints(self, shape: Tensor) -> Tensor:
        bones = self.bones + torch.einsum("...s,sjc->...jc", shape.to(self.bones.dtype), self.bone_dirs)
        out = [bones[..., 0, :]]
        for j in range(1, 22):
            out.append(out[SMPL_PARENTS[j]] + bones[..., j, :])
        return torch.stack(out, dim=-2)

    def forward(self, root_orient, pose_body, trans, shape, *, keypoints=True, vertices=False) -> BodyOutput:
        R = rotvec_to_rotmat(torch.cat([root_orient[..., None, :], as_pose21(pose_body)], dim=-2))
        rest = self.rest_joints(shape)
        if rest.dim() > 2:
            rest = rest.expand(*R.shape[:-3], 22, 3)
        G, P = forward_kinematics(R, rest, SMPL_PARENTS)
        joints = P + trans[..., None, :]
        verts = None
        if vertices:
            # sole points are rigid with their ankle: p = P_a + G_a s_local
            sole = P[..., self.sole_joint, :] + torch.einsum("...kij,kj->...ki", G[..., self.sole_joint, :, :], self.sole_local)
            verts = torch.cat([joints, sole + trans[..., None, :]], dim=-2)
        return BodyOutput(joints=joints, keypoints=None, vertices=verts)

    @property
    def faces(self) -> Tensor:
        return torch.zeros((0, 3), dtype=torch.long)
