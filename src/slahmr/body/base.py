"""The body-model interface every backend implements (``anny`` by default, ``smplh`` exact).

Parameters per person and frame follow the SMPL convention, whatever the backend:

* ``root_orient`` (..., 3): axis-angle of the root (pelvis);
* ``pose_body`` (..., 21, 3) (or (..., 63)): axis-angle of joints 1..21 relative to their parents,
  in SMPL joint order (see :mod:`slahmr.body.skeleton`);
* ``trans`` (..., 3): root translation, metres;
* ``shape`` (..., S): per-person shape, backend-specific (SMPL-H: 16 betas; anny: phenotype).
  ``shape`` broadcasts against the leading dimensions (e.g. (B, 1, S) against (B, T, 3)).

Outputs are in the **SMPL model frame**: with zero root orientation the body stands along +y,
faces +z, and its left is +x; the zero pose is SMPL's T-pose. As in SMPL, the root rotation acts
about the shape-dependent rest position of the pelvis ``J0(shape)`` and ``trans`` is added
afterwards, so the pelvis sits at ``J0(shape) + trans``.

These rotations pose the *backend's* rest skeleton. A tracker's parameters (PHALP, 4D-Humans) pose
*SMPL's* rest skeleton and place SMPL's pelvis; :meth:`BodyModel.from_smpl` converts them into the
backend's and :meth:`BodyModel.to_smpl` back (:mod:`slahmr.body.convention`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch
from torch import Tensor

from ..geometry import rotmat_to_rotvec, rotvec_to_rotmat
from .convention import SMPL_J0, realign_local
from .skeleton import COCO17_TO_OPENPOSE25, NUM_BODY_JOINTS, SMPL_JOINTS, SMPL_PARENTS


@dataclass
class BodyOutput:
    joints: Tensor  # (..., 22, 3) SMPL body joints
    keypoints: Tensor | None = None  # (..., 17, 3) COCO-17, where a detector reports them
    vertices: Tensor | None = None  # (..., V, 3), only on request


class BodyModel(torch.nn.Module, ABC):
    """A body model behind one interface. Subclasses register their data as buffers."""

    name: str = "base"
    num_shape: int
    joint_names = SMPL_JOINTS
    parents = SMPL_PARENTS

    @abstractmethod
    def mean_shape(self) -> Tensor:
        """The backend's mean/neutral shape vector, (S,)."""

    @abstractmethod
    def shape_prior(self, shape: Tensor) -> Tensor:
        """Negative log shape prior up to a constant (SMPL: ``sum(beta**2)``), (...)."""

    @abstractmethod
    def rest_joints(self, shape: Tensor) -> Tensor:
        """Joints in the zero pose with zero translation, (..., 22, 3); ``[..., 0, :]`` is J0."""

    @abstractmethod
    def forward(
        self,
        root_orient: Tensor,
        pose_body: Tensor,
        trans: Tensor,
        shape: Tensor,
        *,
        keypoints: bool = True,
        vertices: bool = False,
    ) -> BodyOutput:
        """Full evaluation. ``keypoints``/``vertices`` select the optional outputs."""

    def joints(self, root_orient: Tensor, pose_body: Tensor, trans: Tensor, shape: Tensor) -> Tensor:
        """The 22 joints without skinning (the fast path), (..., 22, 3)."""
        return self.forward(root_orient, pose_body, trans, shape, keypoints=False).joints

    def joints_keypoints(self, root_orient: Tensor, pose_body: Tensor, trans: Tensor, shape: Tensor) -> tuple[Tensor, Tensor]:
        """The 22 joints and the COCO-17 keypoints together, ``((..., 22, 3), (..., 17, 3))``
        (backends override this with one pass of their fast path)."""
        out = self.forward(root_orient, pose_body, trans, shape, keypoints=True)
        return out.joints, out.keypoints

    def keypoints(
        self, root_orient: Tensor, pose_body: Tensor, trans: Tensor, shape: Tensor, layout: str = "coco17"
    ) -> Tensor:
        """Detector-style keypoints, (..., 17, 3) for ``coco17`` or (..., 25, 3) for ``openpose25``."""
        kp = self.forward(root_orient, pose_body, trans, shape, keypoints=True).keypoints
        return keypoint_layout(kp, layout)

    @property
    @abstractmethod
    def faces(self) -> Tensor:
        """Triangle indices (F, 3), long."""

    # ------------------------------------------------------------------ a tracker's SMPL convention

    def smpl_pelvis(self, betas: Tensor) -> Tensor:
        """The rest pelvis ``J0`` (...x3) of the SMPL body a tracker's ``betas`` (...x10) describe:
        the tracker's pelvis is ``J0 + cam_trans``. Here SMPL's neutral mean :data:`SMPL_J0` for
        any betas (this backend is not SMPL); SMPL-family backends evaluate their own model."""
        return betas.new_tensor(SMPL_J0).expand(*betas.shape[:-1], 3)

    def smpl_alignment(self) -> tuple[Tensor | None, Tensor | None]:
        """``(Q (22x3x3), delta (3,))`` of the transfer from SMPL's rest skeleton (None: identity /
        zero, the SMPL family): ``Q`` from :func:`slahmr.body.convention.rest_alignment` (this
        backend's rest onto SMPL's), ``delta`` the root-frame offset of this backend's pelvis from
        SMPL's (:meth:`from_smpl`)."""
        return None, None

    def from_smpl(self, root_orient: Tensor, pose_body: Tensor, pelvis: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """A tracker's SMPL-convention pose and pelvis -> this backend's, batch shapes broadcast.

        Every bone takes the direction the SMPL pose gives SMPL's bone (global rotations
        ``G_j Q_j``, :meth:`smpl_alignment`), and this backend's pelvis goes to SMPL's plus
        ``G_0 delta`` (``G_0`` SMPL's root rotation). Points, not translations: a tracker's pelvis
        is ``J0_smpl + transl`` (:meth:`smpl_pelvis`), this backend's ``trans = pelvis - J0(shape)``.

        Args:
            root_orient (...x3), pose_body (...x21x3): SMPL's ``global_orient`` and ``body_pose``;
                pelvis (...x3): SMPL's pelvis.
        Returns:
            ``(root_orient (...x3), pose_body (...x21x3), pelvis (...x3))`` of this backend.
        """
        Q, delta = self.smpl_alignment()
        if delta is not None:
            pelvis = pelvis + rotvec_to_rotmat(root_orient) @ delta.to(pelvis.dtype)
        root, pose = root_orient, as_pose21(pose_body)
        if Q is not None:
            root, pose = _split(rotmat_to_rotvec(realign_local(local_rotmats(root, pose), Q.to(pelvis.dtype))))
        return root, pose, pelvis

    def to_smpl(self, root_orient: Tensor, pose_body: Tensor, pelvis: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The inverse of :meth:`from_smpl`: this backend's pose and pelvis -> SMPL's
        ``(global_orient, body_pose, pelvis)``, what a tracker would report."""
        Q, delta = self.smpl_alignment()
        root, pose = root_orient, as_pose21(pose_body)
        if Q is not None:
            root, pose = _split(rotmat_to_rotvec(realign_local(local_rotmats(root, pose), Q.to(pelvis.dtype).transpose(-1, -2))))
        if delta is not None:
            pelvis = pelvis - rotvec_to_rotmat(root) @ delta.to(pelvis.dtype)
        return root, pose, pelvis


def _split(rotvecs: Tensor) -> tuple[Tensor, Tensor]:
    """(...x22x3) axis-angles -> (root (...x3), pose_body (...x21x3))."""
    return rotvecs[..., 0, :], rotvecs[..., 1:, :]


def keypoint_layout(kp: Tensor, layout: str = "coco17") -> Tensor:
    """COCO-17 keypoints (...x17xD) in ``layout``: ``coco17`` (as they are) or ``openpose25``.

    OpenPose-25 slots without a COCO keypoint (neck, mid-hip, feet) are zero, as in the official
    SLAHMR keypoint files.
    """
    if layout == "coco17":
        return kp
    if layout == "openpose25":
        out = kp.new_zeros(kp.shape[:-2] + (25, kp.shape[-1]))
        out[..., list(COCO17_TO_OPENPOSE25), :] = kp
        return out
    raise ValueError(f"unknown keypoint layout {layout!r}; expected 'coco17' or 'openpose25'")


def local_rotmats(root_orient: Tensor, pose_body: Tensor) -> Tensor:
    """SMPL-convention parameters to the 22 local rotations, batch shapes broadcast.

    Args:
        root_orient (...x3): root axis-angle.
        pose_body (...x21x3 or ...x63): body axis-angle, joints 1..21.
    Returns:
        (...x22x3x3) rotation matrices, the root first.
    """
    pose = as_pose21(pose_body)
    batch = torch.broadcast_shapes(root_orient.shape[:-1], pose.shape[:-2])
    aa = torch.cat([root_orient.expand(*batch, 3)[..., None, :], pose.expand(*batch, NUM_BODY_JOINTS, 3)], dim=-2)
    return rotvec_to_rotmat(aa)


def as_pose21(pose_body: Tensor) -> Tensor:
    """(..., 63) or (..., 21, 3) -> (..., 21, 3)."""
    if pose_body.shape[-1] == 3 and pose_body.shape[-2] == NUM_BODY_JOINTS:
        return pose_body
    if pose_body.shape[-1] == 3 * NUM_BODY_JOINTS:
        return pose_body.reshape(*pose_body.shape[:-1], NUM_BODY_JOINTS, 3)
    raise ValueError(f"pose_body must be (..., 21, 3) or (..., 63), got {tuple(pose_body.shape)}")
