"""A test-only body model: an SMPL-like 22-joint skeleton, no mesh, exact and fast.

Implements the BodyModel protocol with forward kinematics only; COCO keypoints are joints plus
face points fixed to the head. Shape (2,): overall scale and leg length.
"""

from __future__ import annotations

import torch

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
