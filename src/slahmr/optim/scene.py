"""A chunk's observations and the world initialisation of its people (paper §3.1; reference §1.6, §2.2).

Shapes: ``B`` tracks, ``T`` frames of the chunk, ``S`` shape size of the body backend.

* The world frame is the chunk's first camera (OpenCV axes: x right, y down, z forward), in SfM
  units; the cameras map it to each frame as ``x_c = R_t x_w + alpha t_t``.
* A track's *interval* is first..last detected frame inside the chunk; ``vis`` is ternary
  (-1 outside the interval, 0 occluded inside it, 1 detected) and the track mask is ``vis >= 0``.
* The tracker's parameters are SMPL's (its pelvis at ``cam_trans + J0_smpl(betas)``, its rotations
  posing SMPL's rest skeleton) in the tracker's own camera (focal ``tracker_focal``, the principal
  point at the image centre): :func:`tracker_params` moves the pelvis into the chunk's cameras
  (:func:`from_tracker_camera`: same pixel, depth scaled by the focal ratio) and puts the parameters
  onto the backend (:meth:`slahmr.body.base.BodyModel.from_smpl`); that is the "PHALP+" baseline.
* World initialisation (the official main-branch fix): ``R_w = R_c2w R_cam`` and
  ``trans_w = R_c2w pelvis_cam + t_c2w - J0`` with ``J0`` the shape's rest pelvis, at alpha = 1.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from .. import InputError, artifacts
from ..body.base import BodyModel
from ..geometry import invert_rigid, rotmat_to_rotvec, rotvec_to_rotmat

log = logging.getLogger(__name__)


@dataclass
class Chunk:
    """Observations of one chunk, as tensors (float dtype of the fit)."""

    track_ids: list[str]
    frame_index: np.ndarray  # (T,) into frames.h5
    vis: Tensor  # (B,T) int8 ternary
    keypoints: Tensor  # (B,T,17,3) x, y, conf (0 = ignored)
    cam_R: Tensor  # (T,3,3) world-to-camera
    cam_t: Tensor  # (T,3) SfM units (or metres)
    intrins: Tensor  # (T,4)
    opt_scale: bool  # whether alpha may be optimised
    cam_root_orient: Tensor  # (B,T,3) tracker init, camera frame
    cam_pose_body: Tensor  # (B,T,21,3)
    cam_trans: Tensor  # (B,T,3) camera frame, metres
    fps: float
    width: int
    height: int
    camera_method: str = ""
    dropped: dict[str, str] = field(default_factory=dict)  # track id -> reason
    cam_betas: Tensor | None = None  # (B,T,10) the tracker's SMPL betas (None: SMPL's mean shape)
    tracker_focal: float | None = None  # px, the focal the tracker's cam_trans assume (None: the chunk's intrinsics)

    @property
    def mask(self) -> Tensor:
        """(B,T) bool: inside the track's interval."""
        return self.vis >= 0

    @property
    def B(self) -> int:
        return len(self.track_ids)

    @property
    def T(self) -> int:
        return len(self.frame_index)


def _intervals(detected: np.ndarray) -> np.ndarray:
    """Ternary visibility from a (B,T) detection mask."""
    B, T = detected.shape
    vis = np.full((B, T), -1, np.int8)
    for b in range(B):
        idx = np.flatnonzero(detected[b])
        if idx.size:
            vis[b, idx[0] : idx[-1] + 1] = 0
            vis[b, detected[b]] = 1
    return vis


def load_chunk(
    frames_h5: str | Path,
    tracks_h5: str | Path,
    keypoints_h5: str | Path,
    cameras_h5: str | Path,
    min_track_frames: int = 20,
    max_tracks: int = 12,
    dtype: torch.dtype = torch.float32,
    allow_empty: bool = False,
) -> Chunk:
    """Slice the per-sequence tracks and keypoints to the chunk of ``cameras_h5``.

    Tracks need more than ``min_track_frames`` detected frames inside the chunk (the official
    ``MIN_TRACK_LEN`` rule); at most ``max_tracks`` are kept, longest first. A chunk where none
    does is an error, or with ``allow_empty`` (a window of a long video, docs/long_videos.md) a
    chunk of B = 0 tracks: its cameras alone.
    """
    frames = artifacts.read(frames_h5, "frames")
    tracks = artifacts.read(tracks_h5, "tracks")
    kps = artifacts.read(keypoints_h5, "keypoints")
    cams = artifacts.read(cameras_h5, "cameras")
    if list(tracks["track_ids"]) != list(kps["track_ids"]):
        raise InputError(f"{keypoints_h5}: track ids {list(kps['track_ids'])} differ from {tracks_h5}: {list(tracks['track_ids'])}")
    N = frames.dims["N"]
    if tracks.dims["T"] != N or kps.dims["T"] != N:
        raise InputError(f"{tracks_h5} / {keypoints_h5}: {tracks.dims['T']} / {kps.dims['T']} frames, frames.h5 has {N}")
    fi = cams["frame_index"]
    if fi.min() < 0 or fi.max() >= N:
        raise InputError(f"{cameras_h5}: frame_index outside 0..{N - 1}")
    detected = tracks["vis"][:, fi] == 1
    counts = detected.sum(1)
    order = np.argsort(-counts, kind="stable")
    keep, dropped = [], {}
    for b in order:
        tid = str(tracks["track_ids"][b])
        if counts[b] <= min_track_frames:
            dropped[tid] = f"{int(counts[b])} detected frames in the chunk (needs > {min_track_frames})"
        elif len(keep) >= max_tracks:
            dropped[tid] = f"more than {max_tracks} tracks; kept the longest"
        else:
            keep.append(b)
    if not keep and not allow_empty:
        raise InputError(
            f"{tracks_h5}: no track has more than {min_track_frames} detected frames in chunk "
            f"{int(fi[0])}-{int(fi[-1]) + 1} ({len(dropped)} tracks dropped)"
        )
    keep = sorted(keep)  # keep the tracker's order
    vis = _intervals(detected[keep])

    def t(x):
        return torch.as_tensor(np.asarray(x), dtype=dtype)

    kp = kps["keypoints"][keep][:, fi].copy()
    kp[vis < 0] = 0.0  # no observations outside the interval
    return Chunk(
        track_ids=[str(tracks["track_ids"][b]) for b in keep],
        frame_index=np.asarray(fi),
        vis=torch.as_tensor(vis),
        keypoints=t(kp),
        cam_R=t(cams["R_w2c"]),
        cam_t=t(cams["t_w2c"]),
        intrins=t(cams["intrins"]),
        opt_scale=bool(cams.attrs["opt_scale"]),
        cam_root_orient=t(tracks["root_orient"][keep][:, fi]),
        cam_pose_body=t(tracks["pose_body"][keep][:, fi]),
        cam_trans=t(tracks["cam_trans"][keep][:, fi]),
        fps=float(frames.attrs["fps"]),
        width=int(frames.attrs["width"]),
        height=int(frames.attrs["height"]),
        camera_method=str(cams.attrs["method"]),
        dropped=dropped,
        cam_betas=t(tracks["betas"][keep][:, fi]),
        tracker_focal=float(tracks.attrs["focal"]),
    )


def hold_outside(x: Tensor, mask: Tensor) -> Tensor:
    """Fill frames outside each track's interval with its first/last in-interval value. (B,T,...)."""
    out = x.clone()
    for b in range(x.shape[0]):
        idx = torch.nonzero(mask[b]).flatten()
        if idx.numel() == 0:
            continue
        out[b, : idx[0]] = x[b, idx[0]]
        out[b, idx[-1] + 1 :] = x[b, idx[-1]]
    return out


def from_tracker_camera(chunk: Chunk, p: Tensor) -> Tensor:
    """Points of the tracker's camera (focal ``chunk.tracker_focal``, principal point at the image
    centre, as PHALP's crop camera) -> the chunk's cameras: each keeps its pixel, and its depth
    scales by ``f / f_tracker`` (``f`` the mean of ``fx``, ``fy``; a body's size in pixels fixes
    ``depth / focal``). The identity when ``tracker_focal`` is None.

    Args:
        p (BxTx3): camera-frame points, metres.
    Returns:
        (BxTx3).
    """
    if chunk.tracker_focal is None:
        return p
    fd = chunk.tracker_focal
    fx, fy, cx, cy = chunk.intrins.to(p.dtype).unbind(-1)  # (T,)
    u = fd * p[..., 0] / p[..., 2] + 0.5 * chunk.width
    v = fd * p[..., 1] / p[..., 2] + 0.5 * chunk.height
    z = p[..., 2] * (0.5 * (fx + fy) / fd)
    return torch.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], -1)


def tracker_params(chunk: Chunk, body: BodyModel) -> tuple[Tensor, Tensor, Tensor]:
    """The tracker's camera-frame parameters as the backend's, held constant outside each track's interval.

    The tracker's pelvis is ``cam_trans + J0_smpl`` (``J0_smpl``: :meth:`BodyModel.smpl_pelvis` of
    its betas) in the tracker's camera (:func:`from_tracker_camera` moves it into the chunk's), and
    its rotations pose SMPL's rest skeleton; :meth:`BodyModel.from_smpl` converts both.

    Returns:
        ``(root_orient (BxTx3), pose_body (BxTx21x3), pelvis (BxTx3))`` of the backend, camera frame,
        metres (its ``trans`` is ``pelvis - J0(shape)``).
    """
    m = chunk.mask
    betas = chunk.cam_betas if chunk.cam_betas is not None else chunk.cam_trans.new_zeros(chunk.B, chunk.T, 10)
    pelvis = from_tracker_camera(chunk, hold_outside(chunk.cam_trans, m) + body.smpl_pelvis(hold_outside(betas, m)))
    return body.from_smpl(hold_outside(chunk.cam_root_orient, m), hold_outside(chunk.cam_pose_body, m), pelvis)


def world_init(chunk: Chunk, root_cam: Tensor, pelvis_cam: Tensor, J0: Tensor) -> tuple[Tensor, Tensor]:
    """Root orientation and translation of every track in the world frame at alpha = 1.

    Args:
        root_cam, pelvis_cam (BxTx3): the backend's camera-frame root orientation and pelvis
            (:func:`tracker_params`); J0 (Bx3): rest pelvis position of each person's shape.
    Returns:
        ``(root_orient (BxTx3), trans (BxTx3))``, held constant outside each track's interval.
    """
    R_c2w, t_c2w = invert_rigid(chunk.cam_R, chunk.cam_t)  # (T,3,3), (T,3)
    R_root = R_c2w[None] @ rotvec_to_rotmat(root_cam)
    trans = torch.einsum("tij,btj->bti", R_c2w, pelvis_cam) + t_c2w[None] - J0[:, None, :]
    root = rotmat_to_rotvec(R_root)
    return hold_outside(root, chunk.mask), hold_outside(trans, chunk.mask)
