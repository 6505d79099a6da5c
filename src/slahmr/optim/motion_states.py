"""Stage 3's variables and the HuMoR states they stand for, under the two objectives.

Shapes: ``B`` tracks, ``S`` the longest track interval (track time, :mod:`~slahmr.optim.track_time`),
``H <= S`` the current horizon, ``L`` the latent size, ``D`` the pose variable size.

* **Variables** (:class:`MotionVars`): per track the first-frame world ``trans``, ``root_orient``
  and pose variable, the first-frame velocities in the prior frame, the transition latents
  (B, S-1, L), the shape, the floor plane(s) (official 3-vectors) and ``log alpha``; with the
  default objective also the state of every later frame (prior frame).
* **The first state** (:meth:`MotionStates.first_state`): the floor and first-frame pose give each
  track's prior frame (:func:`~slahmr.optim.prior_frame.canonical_prior_frames`); the first state
  is built there, its joints from the body model.
* **States over a horizon** (:meth:`MotionStates.over_horizon`), by objective
  (``steps.fit.objective``, docs/optimisation.md):

  - ``default``: every frame's state is a variable initialised at stage 2's trajectory; HuMoR's
    decoder predicts each frame from the previous one, all transitions in one batched call, and
    the continuity term ties the predictions to the states (collocation). Positions are stored
    relative to the alpha-scaled camera centres (:meth:`MotionStates.scale_shift`) and each
    latent as an offset from the encoder's posterior mean of its two states (both changes of
    variables: the objective and its minima are the same).
  - ``official``: one HuMoR rollout per track from its first state for ``H - 1`` steps (the paper;
    sequential over the horizon), the latents the variables.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import torch
from torch import Tensor

from ..body.base import BodyModel
from ..geometry import rotmat_to_rotvec, rotvec_to_rotmat
from ..priors.humor import HumorModel
from ..priors.state import MotionState, build_states, cat_states, linear_velocity, transition_pairs
from .floor import floor_from_vector, floor_to_vector
from .prior_frame import canonical_prior_frames, params_to_frame
from .track_time import TrackSync

OBJECTIVES = ("default", "official")


@dataclass
class MotionVars:
    """The optimised quantities of stage 3 (see the module docstring). The field order is the
    order of the optimiser's flat vector."""

    trans: Tensor  # (B,3) first frame, world
    root_orient: Tensor  # (B,3) first frame, world, axis-angle
    pose_z: Tensor  # (B,D) first frame, pose-prior variable
    trans_vel: Tensor  # (B,3) first frame, prior frame
    root_orient_vel: Tensor  # (B,3)
    joints_vel: Tensor  # (B,22,3)
    latents: Tensor  # (B,S-1,L) (default objective: offsets from the posterior means)
    shape: Tensor  # (B,Sh)
    floors: Tensor  # (F,3) official floor vectors
    log_alpha: Tensor  # ()
    # default objective: the states of frames 1..S-1, prior frame (None with the official objective)
    frame_trans: Tensor | None = None  # (B,S-1,3)
    frame_root_orient: Tensor | None = None  # (B,S-1,3) axis-angle
    frame_pose_z: Tensor | None = None  # (B,S-1,D)
    frame_trans_vel: Tensor | None = None  # (B,S-1,3)
    frame_root_orient_vel: Tensor | None = None  # (B,S-1,3)
    frame_joints_vel: Tensor | None = None  # (B,S-1,22,3)
    frame_joints: Tensor | None = None  # (B,S-1,22,3) the state's (regressed) joints

    def names(self) -> list[str]:
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]

    def tensors(self) -> list[Tensor]:
        return [getattr(self, k) for k in self.names()]

    def detached(self) -> MotionVars:
        return MotionVars(**{k: getattr(self, k).detach().clone() for k in self.names()})

    def leaves(self, opt_scale: bool, fixed: tuple[str, ...] = ()) -> tuple[MotionVars, list[Tensor]]:
        """Fresh contiguous leaves and the list of those to optimise (``log_alpha`` if ``opt_scale``;
        never the names in ``fixed``, which keep their initial values).

        Raises ValueError for a name in ``fixed`` that is not a variable.
        """
        v = MotionVars(**{k: getattr(self, k).detach().clone().contiguous() for k in self.names()})
        bad = sorted(set(fixed) - set(v.names()))
        if bad:
            raise ValueError(f"fixed: unknown variable {bad} (variables: {v.names()})")
        params = []
        for k in v.names():
            if (k != "log_alpha" or opt_scale) and k not in fixed:
                getattr(v, k).requires_grad_()
                params.append(getattr(v, k))
        return v, params


class FirstState(NamedTuple):
    """Each track's first state and prior frame (:meth:`MotionStates.first_state`)."""

    x0: MotionState  # (B,) prior frame, canonical
    R_w2p: Tensor  # (B,3,3)
    t_w2p: Tensor  # (B,3)
    J0: Tensor  # (B,3) rest pelvis of each shape
    pose0: Tensor  # (B,21,3) axis-angle


class HorizonStates(NamedTuple):
    """The states of steps ``0..H-1`` and what the prior says about their transitions."""

    states: MotionState  # (B,H) prior frame
    pose_body: Tensor  # (B,H,21,3) axis-angle
    contact_logits: Tensor  # (B,H-1,9) of frames 1..H-1
    prior_mean: Tensor  # (B,H-1,L) p(z | x_{s-1}) of transitions 0..H-2
    prior_var: Tensor
    latents: Tensor  # (B,H-1,L) the transitions' latents
    decoded: MotionState | None = None  # (B,H-1) default objective: frame s decoded from frame s-1's state
    decoded_target: MotionState | None = None  # (B,H-1): the state variables of frames 1..H-1
    decoded_mask: Tensor | None = None  # (B,H-1): frame s inside the track


class MotionStates:
    """The map from :class:`MotionVars` to HuMoR states of one chunk's tracks (module docstring).

    Args:
        sync: the tracks' intervals; body: body model; pose_prior: ``decode`` / ``encode``;
        motion: the HuMoR model (frozen); floor_index (B,) long: each track's floor.
        cam_R (BxSx3x3), cam_t (BxSx3): the cameras at each track step (anchored scale).
        fps: frame rate the prior works at (velocities). objective: ``default`` or ``official``.
    """

    def __init__(
        self, sync: TrackSync, body: BodyModel, pose_prior: Any, motion: HumorModel, floor_index: Tensor,
        cam_R: Tensor, cam_t: Tensor, fps: float, objective: str,
    ):
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        self.sync, self.body, self.pose_prior, self.motion = sync, body, pose_prior, motion
        self.floor_index, self.fps, self.objective = floor_index.long(), float(fps), objective
        # camera centres -R^T t (SfM units, world) at each track step and their velocity (per second)
        centre = -torch.einsum("bsji,bsj->bsi", cam_R, cam_t)
        self.cam_centre, self.cam_centre_vel = centre, linear_velocity(centre, self.fps, dim=-2)
        self.log_alpha_ref: Tensor | None = None  # set by init_vars: the scale at which shifts vanish
        self.ground: tuple[Tensor, Tensor, Tensor] | None = None  # set_ground: (n (3,), d () SfM units, on_ground (F,))

    def set_ground(self, n: Tensor, d: Tensor, on_ground: Tensor) -> None:
        """Tie the floors ``on_ground`` (F,) bool to the scene's ground ``n · X = d`` (SfM units):
        their plane is ``n · X = alpha d`` at every evaluation, not their variables
        (:meth:`floor_vectors`)."""
        self.ground = (n, d, on_ground.bool())

    def floor_vectors(self, v: MotionVars) -> Tensor:
        """(F,3) the official floor vectors in effect: the variables, those tied to the ground
        (:meth:`set_ground`) replaced by ``alpha`` times the ground."""
        if self.ground is None:
            return v.floors
        n, d, on = self.ground
        g = floor_to_vector(n, v.log_alpha.exp() * d).to(v.floors.dtype)
        return torch.where(on[:, None], g.expand_as(v.floors), v.floors)

    @property
    def per_frame(self) -> bool:
        """Every frame's state is a variable (the default objective): the variables represent a
        per-frame trajectory exactly, so stage 2's trajectory has a stage-3 loss."""
        return self.objective == "default"

    def floors_of_tracks(self, floors: Tensor) -> tuple[Tensor, Tensor]:
        """(F,3) official floor vectors -> each track's (normal (B,3), offset (B,))."""
        n, d = floor_from_vector(floors)
        return n[self.floor_index], d[self.floor_index]

    # -------------------------------------------------------------- from a per-frame trajectory
    def trajectory_states(
        self, trans: Tensor, root_orient: Tensor, pose_body: Tensor, shape: Tensor, floors: Tensor
    ) -> tuple[MotionState, Tensor, Tensor]:
        """A world trajectory (chunk time) as HuMoR states in each track's prior frame (track time).

        Each track's interval is taken from its first frame (padded by repeating the last), put in
        the prior frame its first frame and ``floors`` give, and given finite-difference velocities
        at :attr:`fps`.

        Args:
            trans, root_orient (BxTx3), pose_body (BxTx21x3), shape (BxSh), floors (Fx3).
        Returns:
            ``(states (B,S), trans (BxSx3), root rotations (BxSx3x3))``, the last two the world
            trajectory in track time.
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
        return states, tr, ro

    def init_vars(
        self, trans: Tensor, root_orient: Tensor, pose_z: Tensor, pose_body: Tensor, shape: Tensor, log_alpha: Tensor, floors: Tensor
    ) -> MotionVars:
        """Stage-3 variables from a per-frame trajectory (stage 2's result, chunk time).

        The trajectory's states (:meth:`trajectory_states`) give the first state's velocities and,
        passed through HuMoR's encoder, the latents: the posterior means of its transitions (default
        objective: offsets from them, 0). With the default objective every later frame's state is
        the trajectory's. Sets :attr:`log_alpha_ref` (the anchored scale's reference).

        Args:
            trans, root_orient (BxTx3), pose_z (BxTxD), pose_body (BxTx21x3), shape (BxSh),
            log_alpha (), floors (Fx3): world-frame per-frame parameters.
        """
        sync = self.sync
        states, tr, ro = self.trajectory_states(trans, root_orient, pose_body, shape, floors)
        with torch.no_grad():
            if self.per_frame:  # the posterior mean is added in over_horizon: the variable starts at 0
                latents = states.trans.new_zeros(states.trans.shape[0], sync.S - 1, self.motion.latent_size)
            else:
                latents = self.motion.infer(states).post_mean
            x0 = states.index(slice(None), 0)
        later = {}
        if self.per_frame:
            k = torch.arange(1, sync.S)
            at = states.index(slice(None), k)
            later = {
                "frame_trans": at.trans.clone(),
                "frame_root_orient": rotmat_to_rotvec(at.root_orient),
                "frame_pose_z": sync.gather(pose_z)[:, k].clone(),
                "frame_trans_vel": at.trans_vel.clone(),
                "frame_root_orient_vel": at.root_orient_vel.clone(),
                "frame_joints_vel": at.joints_vel.clone(),
                "frame_joints": at.joints.clone(),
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
            **later,
        )

    # -------------------------------------------------------------- variables -> states
    def scale_shift(self, v: MotionVars) -> tuple[Tensor, Tensor] | None:
        """World position and velocity shifts ``(a c_s, a dc_s/dt)`` (BxSx3 each), with
        ``a = alpha - alpha_ref`` and ``c_s`` the camera centre at track step ``s``; None with the
        official objective (no anchor).

        A point seen at camera coordinates ``x_c`` is at ``R^T x_c + alpha c`` in the world, so
        with positions stored as ``x - (alpha - alpha_ref) c`` a change of ``alpha`` moves every
        person along with the cameras: the 2D term does not change, and the scale is decided by
        what the motion prior says about the resulting world motion. Without it a scale change
        must be made by moving every frame's variables together, a direction L-BFGS finds slowly.
        """
        if not self.per_frame or self.log_alpha_ref is None:
            return None
        a = v.log_alpha.exp() - self.log_alpha_ref.exp()
        return a * self.cam_centre, a * self.cam_centre_vel

    def first_state(self, v: MotionVars) -> FirstState:
        """The canonical first state of every track and its prior frame."""
        n, d = self.floors_of_tracks(self.floor_vectors(v))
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
        return FirstState(x0, R_w2p, t_w2p, J0, pose0)

    def frame_shift(self, v: MotionVars, R_w2p: Tensor, H: int) -> tuple[Tensor, Tensor] | None:
        """Prior-frame position and velocity shifts (Bx(H-1)x3) of the states of frames 1..H-1
        under :meth:`scale_shift`: a world shift ``d_s`` moves a point by ``R_w2p (d_s - d_0)`` plus
        the first frame's height change (the prior frame follows the first state along the floor)."""
        shift = self.scale_shift(v)
        if shift is None or H < 2:
            return None
        k = torch.arange(1, H)
        d0 = torch.einsum("bij,bj->bi", R_w2p, shift[0][:, 0])
        dk = torch.einsum("bij,bkj->bki", R_w2p, shift[0][:, k])
        d0_xy = torch.cat([d0[:, :2], torch.zeros_like(d0[:, 2:])], -1)
        return dk - d0_xy[:, None], torch.einsum("bij,bkj->bki", R_w2p, shift[1][:, k])

    def frame_states(self, v: MotionVars, H: int, R_w2p: Tensor) -> tuple[MotionState, Tensor]:
        """The states of frames 1..H-1 (default objective; prior frame) and their poses (axis-angle).

        A full HuMoR state, like the rollout's own: its joints are a variable too (the
        joint-consistency term ties them to the body model, as at every frame). ``R_w2p`` (Bx3x3):
        the tracks' prior frames (:meth:`first_state`), for the anchored scale."""
        sl = slice(0, H - 1)
        pose = self.pose_prior.decode(v.frame_pose_z[:, sl])
        trans, trans_vel, joints, joints_vel = v.frame_trans[:, sl], v.frame_trans_vel[:, sl], v.frame_joints[:, sl], v.frame_joints_vel[:, sl]
        shift = self.frame_shift(v, R_w2p, H)
        if shift is not None:
            dp, dv = shift
            trans, joints = trans + dp, joints + dp[:, :, None]
            trans_vel, joints_vel = trans_vel + dv, joints_vel + dv[:, :, None]
        st = MotionState(
            trans, trans_vel, rotvec_to_rotmat(v.frame_root_orient[:, sl]), v.frame_root_orient_vel[:, sl],
            rotvec_to_rotmat(pose), joints, joints_vel,
        )
        return st, pose

    def over_horizon(self, v: MotionVars, first: FirstState, H: int) -> HorizonStates:
        """The states of steps ``0..H-1`` (``2 <= H <= S``) under the objective (module docstring)."""
        return self._collocation(v, first, H) if self.per_frame else self._rollout(v, first, H)

    def _rollout(self, v: MotionVars, first: FirstState, H: int) -> HorizonStates:
        """Official objective: one rollout per track from its first state with the first ``H - 1`` latents."""
        x0, z = first.x0, v.latents[:, : H - 1]
        r = self.motion.roll_out(x0, z)
        st = cat_states([x0.index(slice(None), None), r.states], 1)
        pose = torch.cat([first.pose0[:, None], rotmat_to_rotvec(r.states.pose_body)], 1)
        return HorizonStates(st, pose, r.contact_logits, r.prior_mean, r.prior_var, z)

    def _collocation(self, v: MotionVars, first: FirstState, H: int) -> HorizonStates:
        """Default objective: the state variables of every frame; each transition ``s -> s+1``
        decoded from state ``s`` in one batched one-step rollout (every step uses the track's HuMoR
        trans-to-joint offset), its latent the encoder's posterior mean of states ``s, s+1`` plus
        the variable. The last state is decoded too, with a zero latent, and not used (the batch,
        and so the floating-point results, stay those the default was measured with)."""
        x0 = first.x0
        B, Lz = x0.trans.shape[0], v.latents.shape[-1]
        later, later_pose = self.frame_states(v, H, first.R_w2p)
        states = cat_states([x0.index(slice(None), None), later], 1)  # (B,H)
        z = v.latents[:, :H]
        xp, xn = transition_pairs(states, self.motion.exact_heading)  # transition s -> s+1: states s and s+1
        z = z[:, : H - 1] + self.motion.posterior(xp, xn)[0]
        z = torch.cat([z, z.new_zeros(B, 1, Lz)], 1)
        flat = states.map(lambda x, e: x.reshape(B * H, *x.shape[2:]))
        t2j = (-x0.joints[:, 0, :2])[:, None].expand(B, H, 2).reshape(B * H, 2)  # one offset per track, as one rollout
        r = self.motion.roll_out(flat, z.reshape(B * H, 1, Lz), canonicalize_input=True, trans2joint=t2j)
        pose = torch.cat([first.pose0[:, None], later_pose], 1)
        logits = r.contact_logits.reshape(B, H, -1)[:, : H - 1]
        pm = r.prior_mean.reshape(B, H, Lz)[:, : H - 1]
        pv = r.prior_var.reshape(B, H, Lz)[:, : H - 1]
        decoded = r.states.map(lambda x, e: x.reshape(B, H, *x.shape[2:])[:, : H - 1])
        target = states.map(lambda x, e: x[:, 1:])
        return HorizonStates(states, pose, logits, pm, pv, z[:, : H - 1], decoded, target, self.sync.valid[:, 1:H])
