"""The HuMoR motion state: layout, finite-difference velocities, per-step canonicalisation and the
frames of a rollout's steps and of observed transitions (the one place states change frame).

A state ``x_t`` describes one person at one frame in a z-up frame whose floor is z = 0
(HuMoR's canonical frame; metres, seconds). Packed for the networks it is a 339-vector, in order:

==================  ====  ===========================================================
trans                  3  root translation (SMPL ``trans``)
trans_vel              3  d trans / dt
root_orient            9  root rotation matrix, row-major
root_orient_vel        3  angular velocity of the root, world frame (rad/s)
pose_body            189  21 body-joint rotation matrices (joints 1..21), row-major
joints                66  the 22 SMPL joints
joints_vel            66  their velocities
==================  ====  ===========================================================

Canonicalisation (HuMoR's "aligned frame" of a step) rotates about z so that the body's right
direction (minus the first column of the root rotation, projected on the floor) becomes +x, and
translates by ``-(trans_x, trans_y, 0)``. Joints are rotated about the root joint's floor
position instead, via the fixed offset ``trans2joint = (trans - root joint)_xy`` of the first
step; this keeps SMPL's relation "root joint = trans + J0(shape)" true in every frame. Velocities
are only rotated, body-joint rotations are unchanged.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from ..body.skeleton import NUM_BODY_JOINTS, NUM_JOINTS
from ..geometry import rotvec_to_rotmat

# (name, packed size) in packed order
STATE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("trans", 3),
    ("trans_vel", 3),
    ("root_orient", 9),
    ("root_orient_vel", 3),
    ("pose_body", 9 * NUM_BODY_JOINTS),
    ("joints", 3 * NUM_JOINTS),
    ("joints_vel", 3 * NUM_JOINTS),
)
STATE_DIM = sum(n for _, n in STATE_LAYOUT)  # 339
# trailing (event) shape of each field of a MotionState
_EVENT_SHAPES = {
    "trans": (3,),
    "trans_vel": (3,),
    "root_orient": (3, 3),
    "root_orient_vel": (3,),
    "pose_body": (NUM_BODY_JOINTS, 3, 3),
    "joints": (NUM_JOINTS, 3),
    "joints_vel": (NUM_JOINTS, 3),
}
INIT_STATE_DIM = 3 * NUM_JOINTS * 2 + 6  # 138: joints, joints_vel, trans_vel, root_orient_vel


class MotionState(NamedTuple):
    """One or more motion states with any leading batch shape ``...`` (e.g. (B,) or (B, T))."""

    trans: Tensor  # (..., 3)
    trans_vel: Tensor  # (..., 3)
    root_orient: Tensor  # (..., 3, 3)
    root_orient_vel: Tensor  # (..., 3)
    pose_body: Tensor  # (..., 21, 3, 3)
    joints: Tensor  # (..., 22, 3)
    joints_vel: Tensor  # (..., 22, 3)

    @property
    def batch_shape(self) -> torch.Size:
        return self.trans.shape[:-1]

    def map(self, fn) -> MotionState:
        """Apply ``fn(tensor, event_ndim)`` to every field (e.g. indexing the batch dims)."""
        return MotionState(*(fn(v, len(_EVENT_SHAPES[k])) for k, v in self._asdict().items()))

    def index(self, *idx) -> MotionState:
        """Index the batch dimensions, e.g. ``s.index(slice(None), 0)`` is frame 0 of (B, T)."""
        return self.map(lambda v, _: v[idx])


def pack_state(s: MotionState) -> Tensor:
    """MotionState (...) -> packed (..., 339) in HuMoR's order (matrices row-major)."""
    b = s.batch_shape
    return torch.cat([getattr(s, k).reshape(*b, n) for k, n in STATE_LAYOUT], dim=-1)


def unpack_state(x: Tensor) -> MotionState:
    """Packed (..., 339) -> MotionState (...)."""
    if x.shape[-1] != STATE_DIM:
        raise ValueError(f"a packed motion state has {STATE_DIM} values, got {x.shape[-1]}")
    parts = torch.split(x, [n for _, n in STATE_LAYOUT], dim=-1)
    b = x.shape[:-1]
    return MotionState(*(p.reshape(*b, *_EVENT_SHAPES[k]) for (k, _), p in zip(STATE_LAYOUT, parts)))


def cat_states(states: list[MotionState], dim: int) -> MotionState:
    """Concatenate states along batch dimension ``dim`` (>= 0), e.g. the first state before a rollout:
    ``cat_states([x0.index(slice(None), None), rollout.states], 1)``."""
    return MotionState(*(torch.cat([getattr(s, k) for s in states], dim=dim) for k in MotionState._fields))


# ---------------------------------------------------------------------------------------------
# finite differences


def linear_velocity(x: Tensor, fps: float, dim: int) -> Tensor:
    """Time derivative by finite differences along ``dim`` (HuMoR/SLAHMR's scheme).

    Forward difference at the first frame, central differences ``(x[t+1] - x[t-1]) / 2h`` inside,
    backward difference at the last frame, with ``h = 1 / fps``.

    Args:
        x (...xTx...): a sequence with at least 2 frames along ``dim``.
    Returns:
        a tensor of the shape of ``x``.
    """
    T = x.shape[dim]
    if T < 2:
        raise ValueError(f"velocities need at least 2 frames, got {T}")
    h = 1.0 / fps
    x = x.movedim(dim, 0)
    first = (x[1:2] - x[0:1]) / h
    last = (x[-1:] - x[-2:-1]) / h
    mid = (x[2:] - x[:-2]) / (2 * h)
    return torch.cat([first, mid, last], dim=0).movedim(0, dim)


def angular_velocity(R: Tensor, fps: float) -> Tensor:
    """Angular velocity (world frame, rad/s) of a rotation sequence ``R (...xTx3x3)``.

    ``W = (dR/dt) R^T`` with ``dR/dt`` from :func:`linear_velocity`; ``omega`` is the skew part of
    ``W`` read off as a vector (the two mirrored entries averaged). Returns (...xTx3).
    """
    W = linear_velocity(R, fps, dim=-3) @ R.transpose(-1, -2)
    return 0.5 * torch.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]], -1)


def build_states(
    trans: Tensor, root_orient: Tensor, pose_body: Tensor, joints: Tensor, fps: float = 30.0
) -> MotionState:
    """A state sequence from SMPL-convention parameters and joints, velocities by finite differences.

    Args:
        trans (...xTx3), root_orient (...xTx3 axis-angle or ...xTx3x3), pose_body (...xTx21x3
            axis-angle, ...xTx63 or ...xTx21x3x3), joints (...xTx22x3): one or more sequences in the
            frame the states should be in (normally the z-up prior frame).
        fps: frame rate of the sequence (the official prior works at 30).
    Returns:
        MotionState with batch shape (..., T).
    """
    lead = trans.shape[:-1]  # (..., T); the representation follows from the number of dims
    if root_orient.dim() == trans.dim():
        root_orient = rotvec_to_rotmat(root_orient)
    if pose_body.dim() == trans.dim():  # (..., T, 63)
        pose_body = pose_body.reshape(*lead, NUM_BODY_JOINTS, 3)
    if pose_body.dim() == trans.dim() + 1:
        pose_body = rotvec_to_rotmat(pose_body)
    shapes = {"root_orient": (root_orient, (3, 3)), "pose_body": (pose_body, (NUM_BODY_JOINTS, 3, 3)), "joints": (joints, (NUM_JOINTS, 3))}
    for name, (v, event) in shapes.items():
        if tuple(v.shape) != (*lead, *event):
            raise ValueError(f"{name}: expected shape {(*lead, *event)} (after conversion) for trans {tuple(trans.shape)}, got {tuple(v.shape)}")
    return MotionState(
        trans=trans,
        trans_vel=linear_velocity(trans, fps, dim=-2),
        root_orient=root_orient,
        root_orient_vel=angular_velocity(root_orient, fps),
        pose_body=pose_body,
        joints=joints,
        joints_vel=linear_velocity(joints, fps, dim=-3),
    )


def init_state_features(s: MotionState) -> Tensor:
    """The 138-d vector of the initial-state GMM: [joints 66, joints_vel 66, trans_vel 3, root_orient_vel 3]."""
    b = s.batch_shape
    return torch.cat([s.joints.reshape(*b, -1), s.joints_vel.reshape(*b, -1), s.trans_vel, s.root_orient_vel], -1)


# ---------------------------------------------------------------------------------------------
# canonicalisation


def world_to_aligned(root_orient: Tensor, trans: Tensor, exact: bool = False) -> tuple[Tensor, Tensor]:
    """The transform into a state's aligned frame: ``x' = R (x + t)``.

    ``R`` is the rotation about z taking the body's right direction ``b = -root_orient[..., :, 0]``
    (projected on the xy plane) to +x; ``t = (-trans_x, -trans_y, 0)``.

    By default the heading angle is computed with HuMoR's numerics (``compute_aligned_from_right``,
    eps = 1e-6), so that the official checkpoint sees exactly the inputs it was trained and
    published with: ``phi = acos(b_x / (|b_xy| + eps)) * b_y / (|b_y| + eps)``. Its consequences,
    kept on purpose: the aligned heading is off by ~1e-5 rad typically and by up to ~1.4e-3 rad
    (``sqrt(2 eps)``) for a body already within ~1e-3 rad of +x, and ``R`` is the identity when
    the right direction is vertical or exactly -x. (The frame stays a consistent change of
    coordinates, so rollouts do not drift; only the network input is that much off-canonical.)
    ``exact=True`` uses the normalised ``(b_x, b_y)`` directly: exact to rounding, for priors
    trained with it. Both are correct for every batch size (the official ``torch.cross`` without
    ``dim`` works along the batch axis when B == 3) and have finite gradients everywhere.

    Args:
        root_orient (...x3x3), trans (...x3).
    Returns:
        ``(R (...x3x3), t (...x3))``.
    """
    phi = aligned_heading(-root_orient[..., 0, 0], -root_orient[..., 1, 0], exact)
    t = torch.stack([-trans[..., 0], -trans[..., 1], torch.zeros_like(trans[..., 2])], -1)
    return rot_z(torch.cos(phi), torch.sin(phi)), t


def aligned_heading(right_x: Tensor, right_y: Tensor, exact: bool = False) -> Tensor:
    """Heading ``phi`` of a body-right direction (x, y): ``rot_z(cos phi, sin phi)`` maps it to +x.

    ``exact=False`` is HuMoR's formula (see :func:`world_to_aligned`); ``exact=True`` is
    ``atan2(y, x)``; both give 0 for a vertical right direction. (...) -> (...).
    """
    n = torch.sqrt((right_x * right_x + right_y * right_y).clamp_min(1e-30))
    if exact:
        ok = n > 1e-12  # atan2 has no gradient at the origin: feed it a safe point there
        return torch.where(ok, torch.atan2(torch.where(ok, right_y, 0.0), torch.where(ok, right_x, 1.0)), 0.0)
    eps = 1e-6
    return torch.acos((right_x / (n + eps)).clamp(-1.0, 1.0)) * (right_y / (right_y.abs() + eps))


def rot_z(c: Tensor, s: Tensor) -> Tensor:
    """``[[c, s, 0], [-s, c, 0], [0, 0, 1]]`` (a rotation about z by ``-atan2(s, c)``), (...x3x3)."""
    z, o = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([torch.stack([c, s, z], -1), torch.stack([-s, c, z], -1), torch.stack([z, z, o], -1)], -2)


def trans_to_joint(s: MotionState) -> Tensor:
    """HuMoR's ``trans2joint`` offset ``(trans_xy - root_joint_xy, 0)`` of a state, (...x3)."""
    d = s.trans[..., :2] - s.joints[..., 0, :2]
    return torch.cat([d, torch.zeros_like(d[..., :1])], -1)


def transform_state(s: MotionState, R: Tensor, t: Tensor, trans2joint: Tensor, inverse: bool = False) -> MotionState:
    """Express a state in another z-rotated, translated frame (HuMoR's world-to-local map).

    Forward (``inverse=False``), with ``x' = R (x + t)``:
    trans' = R (trans + t); joints' = R (joints + t + trans2joint) - trans2joint; rotations and
    velocities are left-multiplied by R; pose_body is unchanged. ``inverse=True`` applies the
    inverse map (``R^T`` and ``-t``) in the matching order.

    Args:
        s: MotionState (...); R (...x3x3), t (...x3), trans2joint (...x3), all broadcast against
            the state's batch shape.
    """
    o = trans2joint[..., None, :]
    if not inverse:
        jt = s.joints + (t + trans2joint)[..., None, :]
        vecs = torch.cat([(s.trans + t)[..., None, :], s.trans_vel[..., None, :], s.root_orient_vel[..., None, :], jt, s.joints_vel], -2)
        M = R
    else:
        vecs = torch.cat([s.trans[..., None, :], s.trans_vel[..., None, :], s.root_orient_vel[..., None, :], s.joints + o, s.joints_vel], -2)
        M = R.transpose(-1, -2)
    out = vecs @ M.transpose(-1, -2)  # rows: (M v)^T
    root = M @ s.root_orient
    J = NUM_JOINTS
    trans, trans_vel, rvel = out[..., 0, :], out[..., 1, :], out[..., 2, :]
    joints, joints_vel = out[..., 3 : 3 + J, :] - o, out[..., 3 + J :, :]
    if inverse:
        trans = trans - t
        joints = joints - t[..., None, :]
    return MotionState(trans, trans_vel, root, rvel, s.pose_body, joints, joints_vel)


def canonicalize(s: MotionState, trans2joint: Tensor | None = None, exact: bool = False) -> tuple[MotionState, Tensor, Tensor, Tensor]:
    """A state in its own aligned frame.

    Args:
        s: MotionState (...).
        trans2joint (...x3): the offset to use; default :func:`trans_to_joint` of ``s``.
        exact: heading numerics, see :func:`world_to_aligned`.
    Returns:
        ``(state', R, t, trans2joint)`` with ``state' = transform_state(s, R, t, trans2joint)``.
    """
    R, t = world_to_aligned(s.root_orient, s.trans, exact)
    if trans2joint is None:
        trans2joint = trans_to_joint(s)
    return transform_state(s, R, t, trans2joint), R, t, trans2joint


# ---------------------------------------------------------------------------------------------
# the same maps on packed (..., 339) states (the rollout's fast path: a few ops per step)


def _packed_tables() -> dict[str, Tensor]:
    start, o = {}, 0
    for k, n in STATE_LAYOUT:
        start[k] = o
        o += n
    ix, iy = [], []
    for k in ("trans", "trans_vel", "root_orient_vel"):
        ix.append(start[k])
        iy.append(start[k] + 1)
    for k in ("joints", "joints_vel"):
        for j in range(NUM_JOINTS):
            ix.append(start[k] + 3 * j)
            iy.append(start[k] + 3 * j + 1)
    for c in range(3):  # R' = A R mixes the first two rows of the root rotation (row-major)
        ix.append(start["root_orient"] + c)
        iy.append(start["root_orient"] + 3 + c)
    perm = torch.arange(STATE_DIM)
    sign = torch.zeros(STATE_DIM)
    mask = torch.zeros(STATE_DIM)
    perm[ix], perm[iy] = torch.tensor(iy), torch.tensor(ix)
    sign[ix], sign[iy] = 1.0, -1.0
    mask[ix] = mask[iy] = 1.0
    # translation offsets: t on trans and joints (x, y); trans2joint on joints (x, y)
    t_map = torch.zeros(2, STATE_DIM)
    j_map = torch.zeros(2, STATE_DIM)
    for a in range(2):
        t_map[a, start["trans"] + a] = 1.0
        t_map[a, start["joints"] + a : start["joints"] + 3 * NUM_JOINTS : 3] = 1.0
        j_map[a, start["joints"] + a : start["joints"] + 3 * NUM_JOINTS : 3] = 1.0
    return {"perm": perm, "sign": sign, "mask": mask, "t_map": t_map, "j_map": j_map, **{f"start_{k}": torch.tensor(v) for k, v in start.items()}}


PACKED = _packed_tables()


def packed_rotate_z(x: Tensor, c: Tensor, s: Tensor) -> Tensor:
    """Left-multiply every vector and the root rotation of packed states by ``rot_z(c, s)``.

    Args:
        x (...x339); c, s (...) broadcast against ``x[..., 0]``.
    Returns:
        (...x339): ``[[c, s], [-s, c]]`` applied to the (x, y) of trans, velocities, joints and the
        first two rows of the root rotation; everything else unchanged.
    """
    P = PACKED
    mask, sign = P["mask"].to(x), P["sign"].to(x)
    c, s = c[..., None], s[..., None]
    return x + (c - 1) * (x * mask) + s * (x[..., P["perm"]] * sign)


def packed_offset(t_xy: Tensor, trans2joint_xy: Tensor | None = None) -> Tensor:
    """A packed (...x339) translation: ``t_xy`` on trans and joints, plus ``trans2joint_xy`` on joints."""
    out = t_xy @ PACKED["t_map"].to(t_xy)
    if trans2joint_xy is not None:
        out = out + trans2joint_xy @ PACKED["j_map"].to(t_xy)
    return out


# ---- the frames of a rollout and of observed transitions ------------------------------------


def canonical_step(y: Tensor, t2j: Tensor, exact: bool) -> tuple[Tensor, Tensor]:
    """Re-express predicted packed states in their own aligned frames (one rollout step).

    Args:
        y (B, 339): states in the frame of their inputs; t2j (B, 2): HuMoR's ``trans2joint`` xy
            (``-root joint xy`` of the canonical first state); exact: heading numerics.
    Returns:
        ``(x (B, 339) canonical, phi (B,))``: ``phi`` is the heading of the new frame relative to
        the old one (:func:`~slahmr.priors.state.aligned_heading`).
    """
    r0 = int(PACKED["start_root_orient"])
    phi = aligned_heading(-y[:, r0], -y[:, r0 + 3], exact)
    off_j = packed_offset(torch.zeros_like(t2j), t2j)
    return packed_rotate_z(y + packed_offset(-y[:, :2], t2j), torch.cos(phi), torch.sin(phi)) - off_j, phi


def steps_to_output_frame(Y: Tensor, phis: list[Tensor], beta0: Tensor, w0: Tensor, t2j: Tensor) -> Tensor:
    """Map rollout outputs, step t in the frame F_{t-1} of its input, into the output frame.

    Args:
        Y (B, S, 339); phis: S-1 per-step headings (B,) from :func:`canonical_step`; beta0 (B,),
            w0 (B, 2): heading and trans xy of F_0 in the output frame; t2j (B, 2).
    Returns:
        (B, S, 339) in the output frame.
    """
    B = Y.shape[0]
    off_j = packed_offset(torch.zeros_like(t2j), t2j)
    # F_{t-1} relative to the output frame: heading beta_{t-1} (cumulative), origin -w_{t-1}
    beta = beta0[:, None] + torch.cumsum(torch.cat([Y.new_zeros(B, 1)] + [p[:, None] for p in phis], 1), 1)
    cb, sb = torch.cos(beta), torch.sin(beta)
    step_xy = torch.stack([cb * Y[..., 0] - sb * Y[..., 1], sb * Y[..., 0] + cb * Y[..., 1]], -1)
    w = w0[:, None] + torch.cumsum(step_xy, 1)  # output-frame trans xy of x_1 .. x_S
    w_prev = torch.cat([w0[:, None], w[:, :-1]], 1)
    # HuMoR's local-to-world map: G^T (y + trans2joint on joints) - trans2joint on joints - g, g = -w_prev
    return packed_rotate_z(Y + off_j[:, None], cb, -sb) + packed_offset(w_prev, -t2j[:, None].expand_as(w_prev))


def transition_pairs(states: MotionState, exact: bool = False) -> tuple[Tensor, Tensor]:
    """Every transition of observed sequences in the aligned frame of its first state (HuMoR's data).

    Each pair ``(x_t, x_{t+1})`` is expressed in the aligned frame of ``x_t``; ``trans2joint``
    comes from the first frame. This is what :meth:`HumorModel.infer` encodes and what the
    networks are trained on.

    Args:
        states: MotionState (B, T), T >= 2, z-up, floor at z = 0.
    Returns:
        ``(x_prev, x_next)`` packed, (B, T-1, 339) each.
    """
    first = states.index(slice(None), 0)
    R, t = world_to_aligned(states.root_orient[:, :-1], states.trans[:, :-1], exact)
    t2j = trans_to_joint(first)[:, None]
    prev = transform_state(states.index(slice(None), slice(None, -1)), R, t, t2j)
    nxt = transform_state(states.index(slice(None), slice(1, None)), R, t, t2j)
    return pack_state(prev), pack_state(nxt)
