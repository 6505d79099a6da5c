"""The stage-3 scene: the motion-prior parameterisation of every track and its loss terms.

Paper §3.3, reference §2.4 and §2.6. Shapes: ``B`` tracks, ``T`` chunk frames, ``S`` the longest
track interval, ``H <= S`` the current rollout horizon, ``L`` the latent size, ``D`` the pose
variable size.

* **Tracks in their own time.** Track ``b`` is stored relative to its first frame ``start_b``
  (:class:`TrackSync`): step ``s`` is chunk frame ``start_b + s``; tracks shorter than ``S`` are
  padded by repeating their last frame. Observations (keypoints, cameras) are gathered into this
  time once, so a loss over the valid steps ``s < min(H, length_b)`` is exactly the official loss
  over the rollouts scattered into the video timeline with the track mask; results are scattered
  back with :meth:`TrackSync.scatter`.
* **Variables** (:class:`MotionVars`): per track the first-frame world ``trans``, ``root_orient``
  and pose variable, the first-frame velocities in the prior frame (``trans_vel``,
  ``root_orient_vel``, ``joints_vel``), the transition latents (B, S-1, L), the shape, the floor
  plane(s) (official 3-vectors) and ``log alpha``.
* **One evaluation** (:meth:`MotionScene.predict`): the floor and first-frame pose give each track's
  prior frame (:func:`~slahmr.optim.floor.canonical_prior_frames`: z up from the floor, the first
  state canonical); the first state is built there (joints from the body model); HuMoR rolls it
  out for ``H - 1`` steps; the body model is run once, in the prior frame, on the rolled-out
  parameters (joint consistency and contact terms need it there), and its joints and keypoints
  are mapped rigidly to the world for the 2D term (the official code runs the body model twice).
* **Three changes of variables** (pipeline defaults; docs/optimisation.md): one frame per
  segment with every start kept at stage 2's state (``segment_frames=1``,
  ``segment_init="trajectory"``: the decoder then acts through the continuity term, all steps in
  parallel); positions stored relative to the alpha-scaled camera centres (``anchor_scale``);
  latents stored as offsets from the encoder's posterior means (``amortise_latents``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import torch
from torch import Tensor

from ..body.base import BodyModel
from ..body.skeleton import CONTACT_JOINTS, NUM_JOINTS, SMPL_PARENTS
from ..geometry import rotmat_to_rotvec, rotvec_to_rotmat
from ..priors.humor import HumorModel, motion_prior_nll, transition_pairs
from ..priors.state import MotionState, build_states, cat_states, init_state_features, linear_velocity
from . import losses
from .floor import canonical_prior_frames, floor_from_vector, params_from_frame, params_to_frame, points_from_frame
from .scene import Chunk

log = logging.getLogger(__name__)

# (9, 22) expands HuMoR's 9 contact probabilities to the 22 joints (zeros elsewhere)
_CONTACT_EXPAND = torch.zeros(len(CONTACT_JOINTS), NUM_JOINTS)
_CONTACT_EXPAND[range(len(CONTACT_JOINTS)), list(CONTACT_JOINTS)] = 1.0

TERMS = (
    "joints2d",
    "pose_prior",
    "shape_prior",
    "motion_prior",
    "init_motion_prior",
    "joint_consistency",
    "bone_length",
    "contact_vel",
    "contact_height",
    "continuity",
)


# ---------------------------------------------------------------------------------------------
# tracks relative to their first appearance


@dataclass
class TrackSync:
    """Each track's interval inside the chunk and the maps between chunk time and track time.

    Attributes:
        start (B,), length (B,): first frame and number of frames of each track's interval.
        index (BxS): chunk frame of each track step (clamped to the track's last frame: padding
            repeats it).
        valid (BxS): the step is inside the track's interval.
        T: chunk frames.
    """

    start: Tensor
    length: Tensor
    index: Tensor
    valid: Tensor
    T: int

    @classmethod
    def from_mask(cls, mask: Tensor) -> "TrackSync":
        """From the (B,T) interval mask; each track's interval must be one non-empty run."""
        B, T = mask.shape
        start, length = [], []
        for b in range(B):
            idx = torch.nonzero(mask[b]).flatten()
            if idx.numel() == 0:
                raise ValueError(f"track {b} has no frames in the chunk")
            if int(idx[-1] - idx[0]) + 1 != idx.numel():
                raise ValueError(f"track {b}: its interval mask is not contiguous")
            start.append(int(idx[0]))
            length.append(idx.numel())
        start_t, length_t = torch.tensor(start), torch.tensor(length)
        S = int(length_t.max())
        s = torch.arange(S)
        index = torch.minimum(start_t[:, None] + s, (start_t + length_t - 1)[:, None])
        return cls(start_t, length_t, index, s[None] < length_t[:, None], T)

    @property
    def S(self) -> int:
        return self.index.shape[1]

    @property
    def B(self) -> int:
        return self.index.shape[0]

    def gather(self, x: Tensor) -> Tensor:
        """Per-track chunk data (BxTx...) -> track time (BxSx...)."""
        idx = self.index.reshape(self.B, self.S, *([1] * (x.dim() - 2))).expand(self.B, self.S, *x.shape[2:])
        return torch.gather(x, 1, idx)

    def gather_frames(self, x: Tensor) -> Tensor:
        """Per-frame chunk data shared by all tracks (Tx...) -> (BxSx...) (e.g. cameras)."""
        return x[self.index]

    def horizon_mask(self, H: int) -> Tensor:
        """(BxH) bool: the steps ``s < H`` inside each track's interval."""
        return self.valid[:, :H]

    def scatter(self, y: Tensor, H: int | None = None, fill: float = 0.0) -> tuple[Tensor, Tensor]:
        """Track-time values (BxH'x..., H' >= H) -> chunk time (BxTx...) and the (BxT) track mask.

        Steps ``s < min(H, length_b)`` land on frames ``start_b + s``; the other frames get ``fill``.
        """
        H = self.S if H is None else H
        m = self.horizon_mask(H)
        out = y.new_full((self.B, self.T, *y.shape[2:]), fill)
        mask = torch.zeros(self.B, self.T, dtype=torch.bool)
        b, s = torch.nonzero(m, as_tuple=True)
        out[b, self.index[b, s]] = y[b, s]
        mask[b, self.index[b, s]] = True
        return out, mask


# ---------------------------------------------------------------------------------------------
# variables


@dataclass
class MotionVars:
    """The optimised quantities of stage 3 (see the module docstring)."""

    trans: Tensor  # (B,3) first frame, world
    root_orient: Tensor  # (B,3) first frame, world, axis-angle
    pose_z: Tensor  # (B,D) first frame, pose-prior variable
    trans_vel: Tensor  # (B,3) first frame, prior frame
    root_orient_vel: Tensor  # (B,3)
    joints_vel: Tensor  # (B,22,3)
    latents: Tensor  # (B,S-1,L)
    shape: Tensor  # (B,Sh)
    floors: Tensor  # (F,3) official floor vectors
    log_alpha: Tensor  # ()
    # starts of rollout segments 1..K-1 (segmented formulation; K-1 = 0 otherwise), prior frame
    seg_trans: Tensor | None = None  # (B,K-1,3)
    seg_root_orient: Tensor | None = None  # (B,K-1,3) axis-angle
    seg_pose_z: Tensor | None = None  # (B,K-1,D)
    seg_trans_vel: Tensor | None = None  # (B,K-1,3)
    seg_root_orient_vel: Tensor | None = None  # (B,K-1,3)
    seg_joints_vel: Tensor | None = None  # (B,K-1,22,3)
    seg_joints: Tensor | None = None  # (B,K-1,22,3) the state's (regressed) joints

    def names(self) -> list[str]:
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]

    def tensors(self) -> list[Tensor]:
        return [getattr(self, k) for k in self.names()]

    def detached(self) -> "MotionVars":
        return MotionVars(**{k: getattr(self, k).detach().clone() for k in self.names()})

    @property
    def segments(self) -> int:
        """Number of rollout segments K (1: one rollout per track from its first frame)."""
        return 1 if self.seg_trans is None else 1 + self.seg_trans.shape[1]

    def leaves(self, opt_scale: bool) -> tuple["MotionVars", list[Tensor]]:
        """Fresh contiguous leaves and the list of those to optimise (``log_alpha`` if ``opt_scale``)."""
        v = MotionVars(**{k: getattr(self, k).detach().clone().contiguous() for k in self.names()})
        params = []
        for k in v.names():
            if k != "log_alpha" or opt_scale:
                getattr(v, k).requires_grad_()
                params.append(getattr(v, k))
        return v, params


# ---------------------------------------------------------------------------------------------
# the scene


@dataclass
class Prediction:
    """One evaluation over the horizon H, in track time."""

    H: int
    mask: Tensor  # (B,H) valid steps
    root_R_w: Tensor  # (B,H,3,3) world
    trans_w: Tensor  # (B,H,3)
    pose_body: Tensor  # (B,H,21,3) axis-angle
    joints_w: Tensor  # (B,H,22,3) body-model joints, world
    keypoints_w: Tensor  # (B,H,17,3)
    joints_p: Tensor  # (B,H,22,3) body-model joints, prior frame
    joints_reg: Tensor  # (B,H,22,3) HuMoR-regressed joints, prior frame
    contacts: Tensor  # (B,H,9) probabilities (step 0 repeats step 1)
    prior_mean: Tensor  # (B,H-1,L)
    prior_var: Tensor
    latents: Tensor  # (B,H-1,L) the transitions' latents (the variables, or amortised: see MotionScene)
    x0: MotionState  # (B,) first state, prior frame (canonical)
    R_w2p: Tensor  # (B,3,3)
    t_w2p: Tensor  # (B,3)
    seg_pred: MotionState | None = None  # (B,K-1): segment k-1's prediction of segment k's start
    seg_start: MotionState | None = None  # (B,K-1): the start states (variables)
    seg_mask: Tensor | None = None  # (B,K-1): segment k starts inside the track and the horizon


def represents_trajectory(segment_frames: int, segment_init: str) -> bool:
    """Whether :class:`MotionScene` with these settings starts from the given trajectory exactly
    (one frame per segment, starts kept at it): where ``amortise_latents`` applies and stage 2's
    trajectory has a stage-3 loss."""
    return segment_frames == 1 and segment_init == "trajectory"


class MotionScene:
    """Constants of one chunk's stage 3: observations in track time, models, floor assignment.

    Args:
        chunk: the observations.
        body: body model; pose_prior: the pose prior (decode / pose_energy).
        motion: the HuMoR model (frozen); init_gmm: the initial-state GMM (``neg_log_prob``).
        floor_index (B,) long: each track's floor.
        fps: frame rate the prior works at (velocities, 30 for HuMoR).
        sigma: Geman-McClure scale of the 2D term (px).
        segment_frames: 0 (the official formulation: one rollout per track) or the length ``L``
            of the rollout segments of the segmented formulation (:meth:`predict`).
        segment_init: ``"rollout"``: a segment start is set to the previous segment's prediction
            when the horizon reaches it (the trajectory there is the official rollout continued);
            ``"trajectory"``: the starts keep the stage-2 states :meth:`init_vars` gave them.
        anchor_scale: parameterise positions relative to the scaled camera centre (see
            :meth:`scale_shift`), so that a change of ``alpha`` alone leaves every person where the
            cameras see them. A change of variables: the objective and its minima are the same.
        amortise_latents: (one frame per segment only) the latent of each transition is the
            encoder's posterior mean of its two states plus the variable (:meth:`_roll`), so the
            latents follow when the states move. A change of variables too.
    """

    def __init__(
        self,
        chunk: Chunk,
        body: BodyModel,
        pose_prior: Any,
        motion: HumorModel,
        init_gmm: Any,
        floor_index: Tensor,
        fps: float = 30.0,
        sigma: float = 100.0,
        segment_frames: int = 0,
        segment_init: str = "rollout",
        anchor_scale: bool = False,
        amortise_latents: bool = False,
    ):
        if segment_init not in ("rollout", "trajectory"):
            raise ValueError(f"segment_init must be 'rollout' or 'trajectory', got {segment_init!r}")
        self.chunk, self.body, self.pose_prior, self.motion, self.init_gmm = chunk, body, pose_prior, motion, init_gmm
        self.sync = TrackSync.from_mask(chunk.mask)
        if self.sync.S < 2:
            raise ValueError("stage 3 needs tracks of at least 2 frames")
        self.floor_index = floor_index.long()
        self.fps, self.sigma = float(fps), float(sigma)
        self.segment_frames = int(segment_frames) if segment_frames and segment_frames < self.sync.S else 0
        sync = self.sync
        kp = sync.gather(chunk.keypoints).clone()
        kp[~sync.valid] = 0.0
        self.keypoints = kp  # (B,S,17,3)
        self.cam_R = sync.gather_frames(chunk.cam_R)  # (B,S,3,3)
        self.cam_t = sync.gather_frames(chunk.cam_t)
        self.intrins = sync.gather_frames(chunk.intrins)
        self.contact_expand = _CONTACT_EXPAND.to(chunk.keypoints.dtype)
        self.segment_init, self.anchor_scale = segment_init, bool(anchor_scale)
        if amortise_latents and not self.represents_trajectory:
            raise ValueError("amortise_latents needs one frame per segment started from the trajectory (segment_frames 1, segment_init trajectory)")
        self.amortise_latents = bool(amortise_latents)
        # camera centres -R^T t (SfM units, world) at each track step and their velocity (per second)
        centre = -torch.einsum("bsji,bsj->bsi", self.cam_R, self.cam_t)
        self.cam_centre, self.cam_centre_vel = centre, linear_velocity(centre, self.fps, dim=-2)
        self.log_alpha_ref: Tensor | None = None  # set by init_vars: the scale at which shifts vanish

    @property
    def S(self) -> int:
        return self.sync.S

    @property
    def represents_trajectory(self) -> bool:
        """The variables :meth:`init_vars` makes reproduce the given per-frame trajectory exactly
        (one frame per segment, starts kept at it), so losses there are losses of that trajectory."""
        return represents_trajectory(self.segment_frames, self.segment_init)

    @property
    def K(self) -> int:
        """Rollout segments over the whole track length."""
        return math.ceil(self.S / self.segment_frames) if self.segment_frames else 1

    # -------------------------------------------------------------- frames and the first state
    def floors_of_tracks(self, floors: Tensor) -> tuple[Tensor, Tensor]:
        """(F,3) official floor vectors -> each track's (normal (B,3), offset (B,))."""
        n, d = floor_from_vector(floors)
        return n[self.floor_index], d[self.floor_index]

    def scale_shift(self, v: MotionVars) -> tuple[Tensor, Tensor] | None:
        """World position and velocity shifts ``(a c_s, a dc_s/dt)`` (BxSx3 each), with
        ``a = alpha - alpha_ref`` and ``c_s`` the camera centre at track step ``s``; None when the
        scale is not anchored.

        A point seen at camera coordinates ``x_c`` is at ``R^T x_c + alpha c`` in the world, so
        with positions stored as ``x - (alpha - alpha_ref) c`` a change of ``alpha`` moves every
        person along with the cameras: the 2D term does not change, and the scale is decided by
        what the motion prior says about the resulting world motion. Without it a scale change
        must be made by moving every frame's variables together, a direction L-BFGS finds slowly.
        """
        if not self.anchor_scale or self.log_alpha_ref is None:
            return None
        a = v.log_alpha.exp() - self.log_alpha_ref.exp()
        return a * self.cam_centre, a * self.cam_centre_vel

    def first_state(self, v: MotionVars) -> tuple[MotionState, Tensor, Tensor, Tensor, Tensor]:
        """The canonical first state of every track.

        Returns:
            ``(x0 (B,), R_w2p (B,3,3), t_w2p (B,3), J0 (B,3), pose0 (B,21,3))``.
        """
        n, d = self.floors_of_tracks(v.floors)
        J0 = self.body.rest_joints(v.shape)[:, 0]
        R0 = rotvec_to_rotmat(v.root_orient)
        shift = self.scale_shift(v)
        trans0, trans_vel0, joints_vel0 = v.trans, v.trans_vel, v.joints_vel
        if shift is not None:
            trans0 = trans0 + shift[0][:, 0]
        R_w2p, t_w2p = canonical_prior_frames(R0, trans0, J0, n, d)
        if shift is not None:  # velocities are prior-frame variables: rotate the world shift in
            dv = torch.einsum("bij,bj->bi", R_w2p, shift[1][:, 0])
            trans_vel0, joints_vel0 = trans_vel0 + dv, joints_vel0 + dv[:, None]
        root_p, trans_p = params_to_frame(R_w2p, t_w2p, R0, trans0, J0)
        pose0 = self.pose_prior.decode(v.pose_z)
        joints0 = self.body.joints(rotmat_to_rotvec(root_p), pose0, trans_p, v.shape)
        x0 = MotionState(trans_p, trans_vel0, root_p, v.root_orient_vel, rotvec_to_rotmat(pose0), joints0, joints_vel0)
        return x0, R_w2p, t_w2p, J0, pose0

    def segment_shift(self, v: MotionVars, R_w2p: Tensor, K: int) -> tuple[Tensor, Tensor] | None:
        """Prior-frame position and velocity shifts (Bx(K-1)x3) of segment starts 1..K-1 under
        :meth:`scale_shift`: a world shift ``d_s`` moves a point by ``R_w2p (d_s - d_0)`` plus the
        first frame's height change (the prior frame follows the first state along the floor)."""
        shift = self.scale_shift(v)
        if shift is None or K < 2:
            return None
        k = torch.arange(1, K) * self.segment_frames
        d0 = torch.einsum("bij,bj->bi", R_w2p, shift[0][:, 0])
        dk = torch.einsum("bij,bkj->bki", R_w2p, shift[0][:, k])
        d0_xy = torch.cat([d0[:, :2], torch.zeros_like(d0[:, 2:])], -1)
        return dk - d0_xy[:, None], torch.einsum("bij,bkj->bki", R_w2p, shift[1][:, k])

    # -------------------------------------------------------------- one evaluation
    def segment_starts(self, v: MotionVars, K: int, R_w2p: Tensor) -> tuple[MotionState, Tensor]:
        """The start states of segments 1..K-1 (prior frame) and their poses (axis-angle).

        A start is a full HuMoR state, like the rollout's own states: its joints are a variable
        too (the joint-consistency term ties them to the body model, as at every frame).
        ``R_w2p`` (Bx3x3): the tracks' prior frames (:meth:`first_state`), for the anchored scale."""
        sl = slice(0, K - 1)
        pose = self.pose_prior.decode(v.seg_pose_z[:, sl])
        trans, trans_vel, joints, joints_vel = v.seg_trans[:, sl], v.seg_trans_vel[:, sl], v.seg_joints[:, sl], v.seg_joints_vel[:, sl]
        shift = self.segment_shift(v, R_w2p, K)
        if shift is not None:
            dp, dv = shift
            trans, joints = trans + dp, joints + dp[:, :, None]
            trans_vel, joints_vel = trans_vel + dv, joints_vel + dv[:, :, None]
        st = MotionState(
            trans, trans_vel, rotvec_to_rotmat(v.seg_root_orient[:, sl]), v.seg_root_orient_vel[:, sl],
            rotvec_to_rotmat(pose), joints, joints_vel,
        )
        return st, pose

    def activate_segments(self, v: MotionVars, H_old: int, H_new: int) -> bool:
        """Start the segments that the horizon reaches now where the previous segment's rollout ends.

        Segment ``k`` starts at frame ``kL``; when the horizon grows past it (``H_old <= kL < H_new``)
        its start variables are set, in place and in order of ``k``, to segment ``k - 1``'s
        prediction of that frame, so the trajectory at the new frames is exactly the official
        rollout continued (every segment uses the track's HuMoR trans-to-joint offset) and the
        continuity term is zero there. With ``segment_init = "trajectory"`` nothing changes (the
        starts keep their initial states).
        Returns True if any variable changed.
        """
        L = self.segment_frames
        ks = [k for k in range(1, self.K) if H_old <= k * L < H_new]
        if not ks or self.segment_init == "trajectory":
            return False
        with torch.no_grad():
            x0, R_w2p, *_ = self.first_state(v)
            shift = self.segment_shift(v, R_w2p, self.K)  # the variables are the states minus it
            dp, dv = (torch.zeros_like(v.seg_trans),) * 2 if shift is None else shift
            for k in ks:
                prev = x0 if k == 1 else self.segment_starts(v, k, R_w2p)[0].index(slice(None), k - 2)
                z = v.latents[:, (k - 1) * L : k * L]
                t2j = -x0.joints[:, 0, :2]  # the track's rollout offset (x0 is canonical)
                end = self.motion.roll_out(prev, z, canonicalize_input=True, trans2joint=t2j).states.index(slice(None), -1)
                pose = rotmat_to_rotvec(end.pose_body)
                v.seg_trans[:, k - 1] = end.trans - dp[:, k - 1]
                v.seg_root_orient[:, k - 1] = rotmat_to_rotvec(end.root_orient)
                v.seg_pose_z[:, k - 1] = self.pose_prior.encode(pose)
                v.seg_trans_vel[:, k - 1] = end.trans_vel - dv[:, k - 1]
                v.seg_root_orient_vel[:, k - 1] = end.root_orient_vel
                v.seg_joints_vel[:, k - 1] = end.joints_vel - dv[:, k - 1, None]
                v.seg_joints[:, k - 1] = end.joints - dp[:, k - 1, None]
        return True

    def _roll(self, v: MotionVars, x0: MotionState, pose0: Tensor, H: int, R_w2p: Tensor):
        """States (B,H) in the prior frame, axis-angle poses (B,H,21,3), contact logits of frames
        1..H-1, the prior of transitions 0..H-2, and (segmented) the continuity data."""
        L = self.segment_frames
        K = math.ceil(H / L) if L else 1
        if K == 1:
            r = self.motion.roll_out(x0, v.latents[:, : H - 1])
            st = cat_states([x0.index(slice(None), None), r.states], 1)
            pose = torch.cat([pose0[:, None], rotmat_to_rotvec(r.states.pose_body)], 1)
            return st, pose, r.contact_logits, r.prior_mean, r.prior_var, None, v.latents[:, : H - 1]
        B, Lz = x0.trans.shape[0], v.latents.shape[-1]
        starts, seg_pose = self.segment_starts(v, K, R_w2p)
        starts = cat_states([x0.index(slice(None), None), starts], 1)  # (B,K)
        z = v.latents[:, : K * L]
        if self.amortise_latents:  # L = 1: transition k -> k+1 is between starts k and k+1
            xp, xn = transition_pairs(starts, self.motion.exact_heading)
            z = z[:, : K - 1] + self.motion.posterior(xp, xn)[0]
        if z.shape[1] < K * L:  # the last segment runs past the last transition: padded, masked out
            z = torch.cat([z, z.new_zeros(B, K * L - z.shape[1], Lz)], 1)
        flat = starts.map(lambda x, e: x.reshape(B * K, *x.shape[2:]))
        t2j = (-x0.joints[:, 0, :2])[:, None].expand(B, K, 2).reshape(B * K, 2)  # one offset per track, as one rollout
        r = self.motion.roll_out(flat, z.reshape(B * K, L, Lz), canonicalize_input=True, trans2joint=t2j)
        outs = r.states.map(lambda x, e: x.reshape(B, K, L, *x.shape[2:]))
        # frame kL: start k; frames kL+1 .. kL+L-1: segment k's own outputs
        own = outs.map(lambda x, e: x[:, :, : L - 1])
        st = MotionState(
            *(torch.cat([a[:, :, None], b], 2).reshape(B, K * L, *a.shape[2:])[:, :H] for a, b in zip(starts, own))
        )
        pose_seg = torch.cat([pose0[:, None], seg_pose], 1)  # (B,K,21,3)
        pose = torch.cat([pose_seg[:, :, None], rotmat_to_rotvec(own.pose_body)], 2).reshape(B, K * L, -1, 3)[:, :H]
        logits = r.contact_logits.reshape(B, K * L, -1)[:, : H - 1]
        pm = r.prior_mean.reshape(B, K * L, Lz)[:, : H - 1]
        pv = r.prior_var.reshape(B, K * L, Lz)[:, : H - 1]
        k_start = torch.arange(1, K) * L
        seg_mask = self.sync.valid[:, k_start] & (k_start < H)[None]
        seg = (outs.map(lambda x, e: x[:, : K - 1, L - 1]), starts.map(lambda x, e: x[:, 1:]), seg_mask)
        return st, pose, logits, pm, pv, seg, z[:, : H - 1]

    def predict(self, v: MotionVars, H: int) -> Prediction:
        """Roll out every track for ``H`` frames (``2 <= H <= S``) and evaluate the body model.

        Official formulation (``segment_frames = 0``): one rollout per track from its first state.
        Segmented formulation: the horizon is cut into segments of ``L`` frames whose start states
        are variables too (segment 0 starts at the first state); all segments roll out in one
        batched call (``L`` sequential steps instead of ``H``), and the continuity term
        (:meth:`terms`) ties each segment's prediction of the next start to that start.
        """
        if not 2 <= H <= self.S:
            raise ValueError(f"horizon {H} outside 2..{self.S}")
        x0, R_w2p, t_w2p, J0, pose0 = self.first_state(v)
        st, pose_aa, logits, pm, pv, seg, z = self._roll(v, x0, pose0, H, R_w2p)
        root_aa = rotmat_to_rotvec(st.root_orient)
        joints_p, kp_p = self.body.joints_keypoints(root_aa, pose_aa, st.trans, v.shape[:, None])
        root_w, trans_w = params_from_frame(R_w2p, t_w2p, st.root_orient, st.trans, J0)
        c = torch.sigmoid(logits)
        return Prediction(
            H=H,
            mask=self.sync.horizon_mask(H),
            root_R_w=root_w,
            trans_w=trans_w,
            pose_body=pose_aa,
            joints_w=points_from_frame(R_w2p, t_w2p, joints_p),
            keypoints_w=points_from_frame(R_w2p, t_w2p, kp_p),
            joints_p=joints_p,
            joints_reg=st.joints,
            contacts=torch.cat([c[:, :1], c], 1),
            prior_mean=pm,
            prior_var=pv,
            latents=z,
            x0=x0,
            R_w2p=R_w2p,
            t_w2p=t_w2p,
            seg_pred=None if seg is None else seg[0],
            seg_start=None if seg is None else seg[1],
            seg_mask=None if seg is None else seg[2],
        )

    def terms(self, v: MotionVars, p: Prediction, contact_threshold: float = 0.08) -> dict[str, Tensor]:
        """The unweighted stage-3 terms (sums, reference §2.4) of a prediction.

        ``init_motion_prior`` already carries the official scale ``max(1, S / H)`` (it does not
        grow with the horizon like the other terms). ``continuity`` (segmented formulation only;
        0 otherwise) is :func:`~slahmr.optim.losses.state_defect` at the segment starts.
        """
        H, m = p.H, p.mask
        alpha = v.log_alpha.exp()
        c22 = p.contacts @ self.contact_expand  # (B,H,22)
        init = self.init_gmm.neg_log_prob(init_state_features(p.x0)).sum().to(alpha.dtype)
        return {
            "joints2d": losses.reprojection(
                p.keypoints_w, self.keypoints[:, :H], self.cam_R[:, :H], self.cam_t[:, :H], self.intrins[:, :H], alpha, self.sigma, m
            ),
            "pose_prior": losses.masked_sum(self.pose_prior.pose_energy(p.pose_body), m),
            "shape_prior": losses.shape_prior(self.body.shape_prior(v.shape), self.chunk.T),
            # transition s -> s+1 counts when frame s+1 is valid
            "motion_prior": losses.masked_sum(motion_prior_nll(p.latents, p.prior_mean, p.prior_var), m[:, 1:]),
            "init_motion_prior": init * max(1.0, self.S / H),
            "joint_consistency": losses.joint_consistency(p.joints_p, p.joints_reg, m),
            "bone_length": losses.bone_length(p.joints_reg, SMPL_PARENTS, m),
            "contact_vel": losses.contact_velocity(p.joints_p, c22, m),
            "contact_height": losses.contact_height(p.joints_p[..., 2], c22, m, contact_threshold),
            "continuity": (
                losses.state_defect(p.seg_pred, p.seg_start, p.seg_mask, self.fps) if p.seg_pred is not None else alpha.new_zeros(())
            ),
        }

    # -------------------------------------------------------------- initialisation from stage 2
    def init_vars(
        self, trans: Tensor, root_orient: Tensor, pose_z: Tensor, pose_body: Tensor, shape: Tensor, log_alpha: Tensor, floors: Tensor
    ) -> MotionVars:
        """Stage-3 variables from a per-frame trajectory (stage 2's result, chunk time).

        Each track's segment is taken relative to its first frame (padded by repeating the last),
        expressed in its prior frame (from ``floors``), given finite-difference velocities at
        :attr:`fps`, and passed through HuMoR's encoder: the latents are the posterior means of
        its transitions (amortised: offsets from them, 0), the velocities those of its first frame. Segment starts (segmented
        formulation) take the trajectory's state at their frame; :meth:`activate_segments`
        replaces them by the rollout when the horizon reaches them.

        Args:
            trans, root_orient (BxTx3), pose_z (BxTxD), pose_body (BxTx21x3), shape (BxSh),
            log_alpha (), floors (Fx3): world-frame per-frame parameters.
        """
        sync = self.sync
        with torch.no_grad():
            tr, ro, pb = sync.gather(trans), rotvec_to_rotmat(sync.gather(root_orient)), sync.gather(pose_body)
            n, d = self.floors_of_tracks(floors)
            J0 = self.body.rest_joints(shape)[:, 0]
            R_w2p, t_w2p = canonical_prior_frames(ro[:, 0], tr[:, 0], J0, n, d)
            root_p, trans_p = params_to_frame(R_w2p, t_w2p, ro, tr, J0)
            joints_p = self.body.joints(rotmat_to_rotvec(root_p), pb, trans_p, shape[:, None])
            states = build_states(trans_p, root_p, pb, joints_p, self.fps)
            if self.amortise_latents:  # the posterior mean is added in _roll: the variable starts at 0
                latents = trans_p.new_zeros(trans_p.shape[0], self.S - 1, self.motion.latent_size)
            else:
                latents = self.motion.infer(states).post_mean
            x0 = states.index(slice(None), 0)
        seg = {}
        if self.segment_frames:
            k = torch.arange(1, self.K) * self.segment_frames
            at = states.index(slice(None), k)
            seg = {
                "seg_trans": at.trans.clone(),
                "seg_root_orient": rotmat_to_rotvec(at.root_orient),
                "seg_pose_z": sync.gather(pose_z)[:, k].clone(),
                "seg_trans_vel": at.trans_vel.clone(),
                "seg_root_orient_vel": at.root_orient_vel.clone(),
                "seg_joints_vel": at.joints_vel.clone(),
                "seg_joints": at.joints.clone(),
            }
        self.log_alpha_ref = log_alpha.detach().clone()
        return MotionVars(
            trans=tr[:, 0].clone(),
            root_orient=rotmat_to_rotvec(ro[:, 0]),
            pose_z=sync.gather(pose_z)[:, 0].clone(),
            trans_vel=x0.trans_vel.clone(),
            root_orient_vel=x0.root_orient_vel.clone(),
            joints_vel=x0.joints_vel.clone(),
            latents=latents.clone(),
            shape=shape.clone(),
            floors=floors.clone(),
            log_alpha=log_alpha.detach().clone(),
            **seg,
        )


def weighted(terms: Mapping[str, Tensor], weights: Mapping[str, float]) -> dict[str, float]:
    """``{name: w * value}`` as floats (for logs)."""
    return {k: float(weights.get(k, 0.0)) * float(v) for k, v in terms.items()}


def is_finite_prediction(p: Prediction) -> bool:
    return bool(all(torch.isfinite(x).all() for x in (p.trans_w, p.root_R_w, p.pose_body, p.joints_w)))


