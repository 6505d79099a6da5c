"""The stage-3 problem: one chunk's observations in track time, the states of the variables, the
body model, and the terms (paper §3.3, reference §2.4 and §2.6).

Shapes: ``B`` tracks, ``T`` chunk frames, ``S`` the longest track interval, ``H <= S`` the
current horizon, ``L`` the latent size.

* **Tracks in their own time** (:class:`~slahmr.optim.track_time.TrackSync`): observations
  (keypoints, cameras) are gathered into track time once.
* **Variables and states** (:mod:`~slahmr.optim.motion_states`): what the variables stand for
  under the two objectives (``steps.fit.objective``: ``default``, every frame's state a variable
  tied to the decoder by the continuity term; ``official``, one HuMoR rollout per track).
* **One evaluation** (:meth:`MotionScene.predict`): the first state and prior frame of every
  track, its states over the horizon, then the body model once, in the prior frame (joint
  consistency and contact terms need it there), its joints and keypoints mapped rigidly to the
  world for the 2D term (the official code runs the body model twice).
* **The terms** (:meth:`MotionScene.terms`): sums, as the official code.

What minimises them is elsewhere (:mod:`~slahmr.optim.motion_solver`): the problem only says
what a set of variables costs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from torch import Tensor

from ..body.base import BodyModel
from ..body.skeleton import CONTACT_JOINTS, NUM_JOINTS, SMPL_PARENTS
from ..geometry import rotmat_to_rotvec
from ..priors.humor import HumorModel, motion_prior_nll
from ..priors.state import MotionState, init_state_features
from . import losses
from .motion_states import MotionStates, MotionVars
from .prior_frame import params_from_frame, points_from_frame
from .scene import Chunk
from .track_time import TrackSync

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

# the terms with a residual form (MotionScene.residuals)
GN_TERMS = ("joints2d", "motion_prior", "init_motion_prior", "joint_consistency", "bone_length", "contact_vel", "contact_height", "continuity")


class GNConstants(NamedTuple):
    """What the Gauss-Newton model holds fixed at its point (:meth:`MotionScene.gn_constants`)."""

    joints2d: Tensor  # (B,S,17,2) IRLS factors of the 2D term
    init_resp: Tensor  # (B,K) the initial-state GMM's responsibilities
    pose: tuple[Tensor, Tensor, Tensor] | None = None  # a GMM pose prior's EM model per frame: (var0 (B,S,D), L (B,S,D,D), L^-1 g0 (B,S,D))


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
    latents: Tensor  # (B,H-1,L) the transitions' latents (default objective: posterior means plus the variables)
    x0: MotionState  # (B,) first state, prior frame (canonical)
    R_w2p: Tensor  # (B,3,3)
    t_w2p: Tensor  # (B,3)
    decoded: MotionState | None = None  # (B,H-1) default objective: frame s decoded from frame s-1's state
    decoded_target: MotionState | None = None  # (B,H-1): the state variables of frames 1..H-1
    decoded_mask: Tensor | None = None  # (B,H-1): those inside the track


class MotionScene:
    """Stage 3's problem on one chunk: observations in track time, models, floor assignment.

    Args:
        chunk: the observations.
        body: body model; pose_prior: the pose prior (decode / pose_energy).
        motion: the HuMoR model (frozen); init_gmm: the initial-state GMM (``neg_log_prob``).
        floor_index (B,) long: each track's floor.
        objective: ``default`` or ``official`` (:mod:`~slahmr.optim.motion_states`).
        fps: frame rate the prior works at (velocities, 30 for HuMoR).
        sigma: Geman-McClure scale of the 2D term (px).
        contact_threshold: metres a contacting joint may be from the floor for free.
    """

    def __init__(
        self,
        chunk: Chunk,
        body: BodyModel,
        pose_prior: Any,
        motion: HumorModel,
        init_gmm: Any,
        floor_index: Tensor,
        *,
        objective: str,
        fps: float = 30.0,
        sigma: float = 100.0,
        contact_threshold: float = 0.08,
    ):
        self.chunk, self.body, self.pose_prior, self.motion, self.init_gmm = chunk, body, pose_prior, motion, init_gmm
        self.sync = sync = TrackSync.from_mask(chunk.mask)
        if sync.S < 2:
            raise ValueError("stage 3 needs tracks of at least 2 frames")
        self.sigma, self.contact_threshold = float(sigma), float(contact_threshold)
        kp = sync.gather(chunk.keypoints).clone()
        kp[~sync.valid] = 0.0
        self.keypoints = kp  # (B,S,17,3)
        self.cam_R = sync.gather_frames(chunk.cam_R)  # (B,S,3,3)
        self.cam_t = sync.gather_frames(chunk.cam_t)
        self.intrins = sync.gather_frames(chunk.intrins)
        self.contact_expand = _CONTACT_EXPAND.to(chunk.keypoints.dtype)
        self.states = MotionStates(sync, body, pose_prior, motion, floor_index, self.cam_R, self.cam_t, fps, objective)

    @property
    def S(self) -> int:
        return self.sync.S

    @property
    def fps(self) -> float:
        return self.states.fps

    @property
    def objective(self) -> str:
        return self.states.objective

    @property
    def represents_trajectory(self) -> bool:
        """The variables :meth:`init_vars` makes reproduce the given per-frame trajectory exactly
        (the default objective), so losses there are losses of that trajectory."""
        return self.states.per_frame

    def init_vars(
        self, trans: Tensor, root_orient: Tensor, pose_z: Tensor, pose_body: Tensor, shape: Tensor, log_alpha: Tensor, floors: Tensor
    ) -> MotionVars:
        """Stage-3 variables from a per-frame world trajectory (:meth:`MotionStates.init_vars`)."""
        return self.states.init_vars(trans, root_orient, pose_z, pose_body, shape, log_alpha, floors)

    # -------------------------------------------------------------- one evaluation
    def predict(self, v: MotionVars, H: int) -> Prediction:
        """The states of every track over ``H`` frames (``2 <= H <= S``) and the body model on them."""
        if not 2 <= H <= self.S:
            raise ValueError(f"horizon {H} outside 2..{self.S}")
        first = self.states.first_state(v)
        R_w2p, t_w2p = first.R_w2p, first.t_w2p
        hs = self.states.over_horizon(v, first, H)
        st, pose_aa = hs.states, hs.pose_body
        root_aa = rotmat_to_rotvec(st.root_orient)
        joints_p, kp_p = self.body.joints_keypoints(root_aa, pose_aa, st.trans, v.shape[:, None])
        root_w, trans_w = params_from_frame(R_w2p, t_w2p, st.root_orient, st.trans, first.J0)
        c = torch.sigmoid(hs.contact_logits)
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
            prior_mean=hs.prior_mean,
            prior_var=hs.prior_var,
            latents=hs.latents,
            x0=first.x0,
            R_w2p=R_w2p,
            t_w2p=t_w2p,
            decoded=hs.decoded,
            decoded_target=hs.decoded_target,
            decoded_mask=hs.decoded_mask,
        )

    def terms(self, v: MotionVars, p: Prediction) -> dict[str, Tensor]:
        """The unweighted stage-3 terms (sums, reference §2.4) of a prediction.

        ``init_motion_prior`` already carries the official scale ``max(1, S / H)`` (it does not
        grow with the horizon like the other terms). ``continuity`` (default objective; 0 with the
        official one) is :func:`~slahmr.optim.losses.state_defect` between the decoded and the
        variable states.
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
            "contact_height": losses.contact_height(p.joints_p[..., 2], c22, m, self.contact_threshold),
            "continuity": (
                losses.state_defect(p.decoded, p.decoded_target, p.decoded_mask, self.fps) if p.decoded is not None else alpha.new_zeros(())
            ),
        }

    def evaluate(self, v: MotionVars, H: int) -> dict[str, Tensor]:
        """The terms at ``v`` over the horizon ``H``: what a solver minimises."""
        return self.terms(v, self.predict(v, H))

    # -------------------------------------------------------------- residual form (Gauss-Newton)
    def gn_constants(self, v: MotionVars, p: Prediction, weights: Mapping[str, float] | None = None) -> GNConstants:
        """The constants of the Gauss-Newton model at ``p`` (:class:`GNConstants`): the 2D term's
        IRLS factors ``conf sqrt(2 gmof'(e^2))`` on the masked frames, so that ``joints2d ~ const +
        0.5 |factor * e|^2`` near ``p`` with the same gradient
        (:func:`~slahmr.optim.losses.gmof_weight`), and the initial-state GMM's responsibilities
        (its EM bound ``-log p(x) <= const + sum_k gamma_k 0.5 |y_k|^2``, equal with the same
        gradient at ``p``); with ``weights``, a GMM pose prior's EM model (:meth:`_pose_model`)."""
        H = p.H
        with torch.no_grad():
            e = self._pixel_error(v, p)
            conf = self.keypoints[:, :H, :, 2] * p.mask[..., None].to(e.dtype)
            factors = conf[..., None] * (2.0 * losses.gmof_weight(e, self.sigma)).sqrt()
            resp = torch.softmax(self.init_gmm.component_log_prob(init_state_features(p.x0)), -1).to(e.dtype)
            pose = self._pose_model(p, float(weights.get("pose_prior", 0.0))) if weights is not None else None
        return GNConstants(factors, resp, pose)

    def _pose_model(self, p: Prediction, w: float) -> tuple[Tensor, Tensor, Tensor] | None:
        """A GMM pose prior (``energy = -2 log p(var) + const`` over whitened variables, the prior's
        ``white`` mixture) as its EM bound at ``p``'s poses: ``w E ~ const + w sum_k gamma_k |y_k|^2``,
        Hessian ``H = 2 w sum_k gamma_k U_k U_k^T = L L^T`` and gradient ``g0``, written as the
        residual ``L^-1 g0 + L^T (var - var0)`` (same gradient and Hessian; :meth:`residuals`).
        None for another prior or a zero weight."""
        gmm = getattr(self.pose_prior, "white", None)
        if not w or gmm is None:
            return None
        var0 = self.pose_prior.encode(p.pose_body)  # (B,S,D)
        dt = torch.float64
        y = gmm.whitened(var0, dt)  # (B,S,K,D)
        gamma = torch.softmax(gmm.component_log_prob(var0, dt), -1)  # (B,S,K)
        U = gmm.prec_chol.to(dt)  # (K,D,D)
        H = 2.0 * w * torch.einsum("bsk,kij,klj->bsil", gamma, U, U)
        g0 = 2.0 * w * torch.einsum("bsk,bskj,kij->bsi", gamma, y, U)
        L = torch.linalg.cholesky(H + 1e-9 * torch.eye(H.shape[-1], dtype=dt))
        c0 = torch.linalg.solve_triangular(L, g0[..., None], upper=False)[..., 0]
        return var0.detach(), L.to(var0.dtype), c0.to(var0.dtype)

    def _pixel_error(self, v: MotionVars, p: Prediction) -> Tensor:
        H = p.H
        uv = losses.project_world(p.keypoints_w, self.cam_R[:, :H], self.cam_t[:, :H], self.intrins[:, :H], v.log_alpha.exp())
        return uv - self.keypoints[:, :H, :, :2]

    def residuals(self, v: MotionVars, weights: Mapping[str, float], const: GNConstants) -> tuple[Tensor, Tensor]:
        """The default objective's terms as residuals over the full horizon, ``w_k term_k ~ 0.5
        |r_k|^2`` (equal for the sums of squares, the Gauss-Newton model at ``const``'s point,
        :meth:`gn_constants`, for the others): ``(slots (B,S,m), first (B,m0))``, slot ``t``
        holding the residuals of frame ``t`` and of the transition ``t-1 -> t`` (so a slot depends
        on the states of frames ``t-1`` and ``t`` and on the global variables only), ``first``
        those of each track's first state alone.

        The terms (:data:`GN_TERMS`, those of non-zero weight): ``joints2d`` with the IRLS factors,
        ``motion_prior``'s quadratic part ``(z - mean) / sigma`` (its ``log sigma`` part is not a
        square: in the evaluated objective only), the residuals of ``joint_consistency``,
        ``bone_length``, ``contact_vel`` (``sqrt(c)`` times the displacement) and ``continuity``
        (:func:`~slahmr.optim.losses.state_differences`), ``contact_height`` as ``sqrt(2 w f)`` of
        each contact joint's penalty ``f`` from frame 1 on (a rank-one model of a kinked term), and
        in ``first`` the initial-state GMM's whitened residuals times ``sqrt(gamma_k)``; a GMM
        ``pose_prior`` through its EM model (``const.pose``, :meth:`_pose_model`). Another pose
        prior and ``shape_prior`` have no residuals (a solver sees them through the exact gradient).
        """
        if not self.states.per_frame:
            raise ValueError("the residual form needs the default objective (every frame's state a variable)")
        p = self.predict(v, self.S)
        B, S, m = p.mask.shape[0], self.S, p.mask
        pair = (m[:, 1:] & m[:, :-1]).to(p.trans_w.dtype)  # (B,S-1) transition t-1 -> t, slot t
        out: list[Tensor] = []

        def add(name: str, r: Tensor, transition: bool) -> None:
            w = float(weights.get(name, 0.0))
            if w:
                r = (w**0.5) * r.reshape(B, r.shape[1], -1)
                out.append(torch.cat([r.new_zeros(B, 1, r.shape[-1]), r], 1) if transition else r)

        add("joints2d", const.joints2d * self._pixel_error(v, p), False)
        add("motion_prior", (p.latents - p.prior_mean) / p.prior_var.sqrt() * m[:, 1:, None].to(pair.dtype), True)
        if const.pose is not None:  # slot t: frame t's pose (already weighted)
            var0, L, c0 = const.pose
            dv = self.pose_prior.encode(p.pose_body) - var0
            out.append((c0 + (L.mT @ dv[..., None])[..., 0]) * m[..., None].to(pair.dtype))
        add("joint_consistency", (p.joints_p - p.joints_reg) * m[..., None, None].to(pair.dtype), False)
        add("bone_length", losses.bone_length_change(p.joints_reg, SMPL_PARENTS) * pair[..., None], True)
        c22 = p.contacts @ self.contact_expand
        root_c = c22[:, 1:].clamp_min(1e-12).sqrt() * pair[..., None]
        add("contact_vel", root_c[..., None] * (p.joints_p[:, 1:] - p.joints_p[:, :-1]), True)
        # contact height (not a square): sqrt(2 w f) per contact joint, rank one per joint and frame;
        # from frame 1 (frame 0's contacts are those of the transition 0 -> 1: not in slot 0)
        pen = losses.contact_height_penalty(p.joints_p[..., 2], c22, self.contact_threshold)[:, 1:, list(CONTACT_JOINTS)] * pair[..., None]
        w_h = float(weights.get("contact_height", 0.0))
        if w_h:
            out.append(torch.cat([pen.new_zeros(B, 1, pen.shape[-1]), (2.0 * w_h * pen + 1e-12).sqrt()], 1))
        dm = p.decoded_mask.to(pair.dtype)
        diffs = [(scale**0.5) * d.reshape(B, S - 1, -1) for scale, d in losses.state_differences(p.decoded, p.decoded_target, self.fps)]
        add("continuity", torch.cat(diffs, -1) * dm[..., None], True)
        w0 = float(weights.get("init_motion_prior", 0.0))  # (its max(1, S / H) is 1 over the full horizon)
        y = self.init_gmm.whitened(init_state_features(p.x0), pair.dtype)  # (B,K,D)
        first = ((w0 * const.init_resp)[..., None].sqrt() * y).reshape(B, -1) if w0 else pair.new_zeros(B, 0)
        return (torch.cat(out, -1) if out else pair.new_zeros(B, S, 0)), first


def weighted(terms: Mapping[str, Tensor], weights: Mapping[str, float]) -> dict[str, float]:
    """``{name: w * value}`` as floats (for logs)."""
    return {k: float(weights.get(k, 0.0)) * float(v) for k, v in terms.items()}


def is_finite_prediction(p: Prediction) -> bool:
    return bool(all(torch.isfinite(x).all() for x in (p.trans_w, p.root_R_w, p.pose_body, p.joints_w)))
