"""Long videos: the windows of a sequence joined into one world, one scale and one floor.

A sequence longer than ``windows.size`` frames runs as overlapping window chunks
(:func:`slahmr.datasets.base.window_chunks`), each fitted in its own world (its first camera, its
own SfM scale α). :func:`stitch_windows` joins their last-stage results:

1. **Align**: window k's world is mapped into window k-1's (already in the sequence's world) by the
   similarity ``x = s R x_k + t`` (:func:`slahmr.geometry.umeyama`) that best matches, on the
   frames the two share, either the detected joints of the tracks both fitted (``align="joints"``,
   thousands of points spread in 3D) or the cameras (``align="cameras"``, the default: the
   rotation from the shared frames' camera orientations, scale and translation from their
   centres; the scale from the joints when the camera barely moves). Both fits are measured and
   recorded. The **anchor**'s world (its first camera, metric) is the sequence's: the first
   window with people. A window **without people** (its fit found no track long enough and wrote
   its cameras alone at α = 1, in its SfM units; flag ``no_people``) has no scale of its own:
   the cameras cue gives it the whole scale of its neighbour through the shared frames (the
   joints cue has no shared joints with it and takes the cameras too). Windows before the anchor
   are mapped through the inverted similarities. The ground the cameras step may find gives no
   scale without people (α from the ground needs stance feet), so it is not used for this.
2. **Map**: positions (pelvis, camera centres) go through the similarity, rotations (root
   orientation, cameras) are turned by ``R``; bodies keep their size (joints turn about the
   pelvis), their shape is that of the first window that fitted the track.
3. **Blend**: where windows overlap, each frame's values are a weighted mean of the windows'
   (weights rising linearly from a window's inner edge: a linear cross-fade for two windows),
   rotations by slerp (:func:`slerp_mean`).

The floor is the anchor's; each window's floor, mapped, is compared with it
(``floor_offset_m``, ``floor_angle_deg``). Pure numpy (the floor vectors through
:mod:`slahmr.optim.floor`); the step (:mod:`slahmr.stitch.step`) reads and writes the artifacts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry import camera_centers, project_so3, umeyama

ALIGN = ("cameras", "joints")


@dataclass(frozen=True)
class Window:
    """One window's last-stage result (the datasets of a stage artifact; numpy arrays).

    ``frame_index (T,)`` into frames.h5; ``track_ids`` (B); ``vis (B,T)``; ``root_orient (B,T,3)``,
    ``trans (B,T,3)``, ``pose_body (B,T,21,3)``, ``shape (B,S)``, ``stature (B,)``, ``joints
    (B,T,22,3)`` in the window's metric world; ``cam_R (T,3,3)``, ``cam_t (T,3)`` (α included),
    ``intrins (T,4)``; ``alpha``; ``floor`` (3,) the first floor plane's vector, or None.
    """

    name: str
    frame_index: np.ndarray
    track_ids: tuple[str, ...]
    vis: np.ndarray
    root_orient: np.ndarray
    trans: np.ndarray
    pose_body: np.ndarray
    shape: np.ndarray
    stature: np.ndarray
    joints: np.ndarray
    cam_R: np.ndarray
    cam_t: np.ndarray
    intrins: np.ndarray
    alpha: float
    floor: np.ndarray | None = None
    flags: tuple[str, ...] = ()

    @property
    def people(self) -> int:
        """Tracks fitted (0: a window without people, its cameras alone at alpha 1, SfM units)."""
        return len(self.track_ids)

    @classmethod
    def from_arrays(cls, name: str, d: Mapping, flags: Sequence[str] = ()) -> Window:
        f64 = lambda k: np.asarray(d[k], np.float64)
        floor = None
        if "floor_planes" in d and len(d["floor_planes"]):
            floor = np.asarray(d["floor_planes"], np.float64)[0]
        return cls(name, np.asarray(d["frame_index"], np.int64), tuple(str(t) for t in d["track_ids"]), np.asarray(d["vis"], np.int8),
                   f64("root_orient"), f64("trans"), f64("pose_body"), f64("shape"), f64("stature"), f64("joints"), f64("cam_R"),
                   f64("cam_t"), f64("intrins"), float(np.asarray(d["alpha"])), floor, tuple(flags))  # fmt: skip


@dataclass(frozen=True)
class Similarity:
    """``x -> s R x + t``."""

    s: float
    R: np.ndarray
    t: np.ndarray

    @classmethod
    def identity(cls) -> Similarity:
        return cls(1.0, np.eye(3), np.zeros(3))

    def then(self, outer: Similarity) -> Similarity:
        """``outer ∘ self`` (first self, then outer)."""
        return Similarity(outer.s * self.s, outer.R @ self.R, outer.s * outer.R @ self.t + outer.t)

    def inverse(self) -> Similarity:
        return Similarity(1.0 / self.s, self.R.T, -(self.R.T @ self.t) / self.s)

    def points(self, x: np.ndarray) -> np.ndarray:
        """(..., 3) points mapped."""
        return self.s * np.einsum("ij,...j->...i", self.R, x) + self.t


def shared_frames(a: Window, b: Window) -> tuple[np.ndarray, np.ndarray]:
    """Indices into ``a`` and ``b`` of the frames.h5 frames both windows hold."""
    _, ia, ib = np.intersect1d(a.frame_index, b.frame_index, assume_unique=True, return_indices=True)
    return ia, ib


def shared_joints(a: Window, b: Window) -> tuple[np.ndarray, np.ndarray]:
    """The 22 joints of every track both windows fitted, on the shared frames where both detected
    it: ``(xa (N,3), xb (N,3))`` corresponding points in each window's world."""
    ia, ib = shared_frames(a, b)
    xa, xb = [np.zeros((0, 3))], [np.zeros((0, 3))]
    for j, tid in enumerate(a.track_ids):
        if tid not in b.track_ids:
            continue
        k = b.track_ids.index(tid)
        ok = (a.vis[j, ia] == 1) & (b.vis[k, ib] == 1)
        xa.append(a.joints[j, ia[ok]].reshape(-1, 3))
        xb.append(b.joints[k, ib[ok]].reshape(-1, 3))
    return np.concatenate(xa), np.concatenate(xb)


def _fit(x: np.ndarray, y: np.ndarray) -> Similarity | None:
    """Umeyama ``y ≈ s R x + t``; None with fewer than 3 points or points without spread."""
    if len(x) < 3 or np.linalg.matrix_rank(x - x.mean(0), tol=1e-6) < 2:
        return None
    s, R, t = umeyama(x, y)
    return Similarity(float(s), np.asarray(R), np.asarray(t))


MIN_CAMERA_SPREAD_M = 0.01  # RMS spread of the shared camera centres below which they fix no scale


def _fit_cameras(prev: Window, cur: Window, ip: np.ndarray, ic: np.ndarray, joint_scale: float | None) -> tuple[Similarity, str]:
    """The similarity from the shared frames' cameras: the rotation from the camera orientations
    (the same camera seen from both worlds: ``R = R_prev(t)^T R_cur(t)``, chordal mean; determined
    even for a camera that stands still), scale and translation from the camera centres (the scale
    from the joints', or 1, when the centres spread less than :data:`MIN_CAMERA_SPREAD_M`, in
    ``cur``'s units). Returns it and where its scale comes from: ``cameras``, ``joints`` or
    ``none`` (1: nothing fixes it)."""
    R = project_so3(np.einsum("nji,njk->ik", prev.cam_R[ip], cur.cam_R[ic]))
    cp, cc = camera_centers(prev.cam_R[ip], prev.cam_t[ip]), camera_centers(cur.cam_R[ic], cur.cam_t[ic])
    dp, dc = cp - cp.mean(0), (cc - cc.mean(0)) @ R.T
    spread = float(np.sqrt((dc**2).sum(-1).mean()))
    if spread >= MIN_CAMERA_SPREAD_M:
        s, source = float((dp * dc).sum() / (dc**2).sum()), "cameras"
    else:
        s, source = (joint_scale, "joints") if joint_scale else (1.0, "none")
    return Similarity(s, R, cp.mean(0) - s * R @ cc.mean(0)), source


def _rms(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.sqrt(((x - y) ** 2).sum(-1).mean())) if len(x) else float("nan")


@dataclass(frozen=True)
class Alignment:
    """How window k was mapped into the sequence's world, and how well each cue agreed."""

    transform: Similarity  # into the sequence's world
    scale_joints: float  # the scale each cue gives against the previous window (NaN: not enough)
    scale_cameras: float
    align_rms_m: float  # shared joints after the applied transform
    camera_rms_m: float  # shared camera centres after it
    scale_source: str = ""  # what fixed the scale against the previous window: cameras, joints or none ("" for the first)


def anchor_window(windows: Sequence[Window]) -> int:
    """The window whose world is the sequence's: the first with people (a window without people
    has no metric scale of its own; module docstring).

    Raises:
        ValueError: no window has people.
    """
    for k, w in enumerate(windows):
        if w.people:
            return k
    raise ValueError(f"no window has people ({', '.join(w.name for w in windows)}: no track long enough): the cameras alone give no "
                     "metric scale; nothing to stitch")


def align_windows(windows: Sequence[Window], align: str = "cameras", anchor: int = 0) -> list[Alignment]:
    """The similarity of every window into the world of window ``anchor`` (module docstring,
    step 1): window k is fitted against window k-1, the maps composed outwards from the anchor.

    Raises:
        ValueError: a window shares no frame with its predecessor.
    """
    if align not in ALIGN:
        raise ValueError(f"align must be one of {ALIGN}, found {align!r}")
    out = [Alignment(Similarity.identity(), 1.0, 1.0, 0.0, 0.0)]  # relative maps first: window k into k-1's world
    for k in range(1, len(windows)):
        prev, cur = windows[k - 1], windows[k]
        ip, ic = shared_frames(prev, cur)
        if len(ip) == 0:
            raise ValueError(f"window {cur.name} shares no frame with {prev.name}")
        jp, jc = shared_joints(prev, cur)
        cp = camera_centers(prev.cam_R[ip], prev.cam_t[ip])
        cc = camera_centers(cur.cam_R[ic], cur.cam_t[ic])
        joints = _fit(jc, jp)
        cams, cam_source = _fit_cameras(prev, cur, ip, ic, joints.s if joints else None)
        by = {"joints": joints, "cameras": cams}
        rel = by[align] or by["cameras"]  # the cameras always determine one (no shared detected joints: the cameras)
        out.append(Alignment(
            rel,
            by["joints"].s if by["joints"] else float("nan"),
            by["cameras"].s,
            _rms(rel.points(jc), jp),
            _rms(rel.points(cc), cp),
            "joints" if rel is joints else cam_source,
        ))  # fmt: skip
    to_seq = {anchor: Similarity.identity()}
    for k in range(anchor + 1, len(windows)):
        to_seq[k] = out[k].transform.then(to_seq[k - 1])
    for k in range(anchor - 1, -1, -1):  # windows before the anchor: window k+1's map into k's, inverted
        to_seq[k] = out[k + 1].transform.inverse().then(to_seq[k + 1])
    return [replace(a, transform=to_seq[k]) for k, a in enumerate(out)]


def map_window(w: Window, T: Similarity) -> dict[str, np.ndarray]:
    """Window ``w``'s world-dependent arrays in the sequence's world (module docstring, step 2):
    ``pelvis (B,T,3)``, ``root_R (B,T,3,3)``, ``offsets (B,T,22,3)`` (joints minus pelvis, turned),
    ``J0 (B,3)`` (rest pelvis: pelvis - trans), ``cam_R (T,3,3)``, ``centres (T,3)``, ``floor`` (3,) or None."""
    pelvis = w.joints[:, :, 0]
    out = {
        "pelvis": T.points(pelvis),
        "root_R": np.einsum("ij,btjk->btik", T.R, Rotation.from_rotvec(w.root_orient.reshape(-1, 3)).as_matrix().reshape(w.root_orient.shape[:2] + (3, 3))),
        "offsets": np.einsum("ij,btnj->btni", T.R, w.joints - pelvis[:, :, None]),
        "J0": (pelvis - w.trans).mean(1),
        "cam_R": w.cam_R @ T.R.T,
        "centres": T.points(camera_centers(w.cam_R, w.cam_t)),
        "floor": None,
    }
    if w.floor is not None:
        n, d = _plane(w.floor)
        n2 = T.R @ n
        out["floor"] = _vector(n2, T.s * d + n2 @ T.t)
    return out


def _plane(v: np.ndarray) -> tuple[np.ndarray, float]:
    import torch

    from ..optim.floor import floor_from_vector

    n, d = floor_from_vector(torch.as_tensor(np.asarray(v, np.float64)))
    return n.numpy(), float(d)


def _vector(n: np.ndarray, d: float) -> np.ndarray:
    import torch

    from ..optim.floor import floor_to_vector

    return floor_to_vector(torch.as_tensor(n), torch.as_tensor(float(d))).numpy()


def blend_weights(windows: Sequence[Window], n_frames: int) -> np.ndarray:
    """(K, n_frames) weights of each window at each frame: 0 outside it, rising linearly from an
    inner edge (``frame - start + 1/2``, ``end - frame - 1/2``; the sequence's ends do not count),
    normalised over the windows covering the frame. Two overlapping windows cross-fade linearly."""
    K = len(windows)
    w = np.zeros((K, n_frames))
    first, last = min(int(x.frame_index[0]) for x in windows), max(int(x.frame_index[-1]) for x in windows)
    for k, x in enumerate(windows):
        f = x.frame_index
        s, e = int(f[0]), int(f[-1]) + 1
        lo = f - s + 0.5 if s > first else np.full(len(f), np.inf)
        hi = e - f - 0.5 if e - 1 < last else np.full(len(f), np.inf)
        w[k, f] = np.minimum(lo, hi)
    w[np.isinf(w)] = 1e9
    tot = w.sum(0, keepdims=True)
    return np.divide(w, tot, out=np.zeros_like(w), where=tot > 0)


def slerp_mean(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted slerp of rotations ``R (K,...,3,3)`` with weights ``w (K,...)`` (summing to 1 over
    K; zero-weight entries are skipped): successive slerps, exact for K = 2. Where every weight is
    0 the identity. Vectorised over ``...``: one batched geodesic step per window, ``acc <- acc
    exp(t log(acc^T R_k))`` with ``t = w_k / (w_1 + ... + w_k)``."""
    R = np.asarray(R, np.float64)
    K = R.shape[0]
    flatR, flatw = R.reshape(K, -1, 3, 3), np.asarray(w, np.float64).reshape(K, -1)
    acc = np.broadcast_to(np.eye(3), flatR.shape[1:]).copy()
    acc_w = np.zeros(flatR.shape[1])
    for k in range(K):
        on = flatw[k] > 0
        first = on & (acc_w == 0)
        acc[first] = flatR[k, first]
        step = on & ~first
        if step.any():
            t = flatw[k, step] / (acc_w[step] + flatw[k, step])
            rel = Rotation.from_matrix(np.swapaxes(acc[step], -1, -2) @ flatR[k, step]).as_rotvec()
            acc[step] = acc[step] @ Rotation.from_rotvec(rel * t[:, None]).as_matrix()
        acc_w[on] += flatw[k, on]
    return acc.reshape(R.shape[1:])


def stitch_windows(windows: Sequence[Window], n_frames: int, align: str = "cameras") -> dict:
    """Join the windows (ordered by start, all of the same sequence) into one sequence of
    ``n_frames`` frames (module docstring). Returns the ``stitch`` artifact's datasets plus
    ``"floor_offset_spread_m"``, ``"scale_spread"`` and ``"alpha_spread"`` (its attributes)."""
    K = len(windows)
    anchor = anchor_window(windows)
    al = align_windows(windows, align, anchor)
    mapped = [map_window(w, a.transform) for w, a in zip(windows, al)]
    ids: list[str] = []
    for w in windows:
        ids += [t for t in w.track_ids if t not in ids]
    B, N = len(ids), int(n_frames)
    W = blend_weights(windows, N)  # (K, N)

    # per window, per sequence track: arrays on the sequence's frames (missing: weight 0)
    rows = [[w.track_ids.index(t) if t in w.track_ids else -1 for t in ids] for w in windows]
    wt = np.zeros((K, B, N))  # track weights: the window's weight where the track is in its interval
    vis = np.full((B, N), -1, np.int8)
    for k, (w, r) in enumerate(zip(windows, rows)):
        for b, j in enumerate(r):
            if j < 0:
                continue
            v = w.vis[j]
            wt[k, b, w.frame_index] = W[k, w.frame_index] * (v >= 0)
            vis[b, w.frame_index] = np.maximum(vis[b, w.frame_index], v)
    tot = wt.sum(0)
    wt = np.divide(wt, tot, out=np.zeros_like(wt), where=tot > 0)
    mask = tot > 0

    def gather(key_fn, shape):
        """(K, B, N, *shape) of a per-track array (zeros where the window lacks the frame or track)."""
        a = np.zeros((K, B, N) + shape)
        for k, (w, r) in enumerate(zip(windows, rows)):
            for b, j in enumerate(r):
                if j >= 0:
                    a[k, b, w.frame_index] = key_fn(k, j)
        return a

    lin = lambda a: np.einsum("kbn,kbn...->bn...", wt, a)
    pelvis = lin(gather(lambda k, j: mapped[k]["pelvis"][j], (3,)))
    offsets = lin(gather(lambda k, j: mapped[k]["offsets"][j], (22, 3)))
    root_R = slerp_mean(gather(lambda k, j: mapped[k]["root_R"][j], (3, 3)), wt)
    pose_R = slerp_mean(
        gather(lambda k, j: Rotation.from_rotvec(windows[k].pose_body[j].reshape(-1, 3)).as_matrix().reshape(-1, 21, 3, 3), (21, 3, 3)),
        np.repeat(wt[..., None], 21, -1),
    )
    # one shape per track: the first window that fitted it
    first = [next(k for k in range(K) if rows[k][b] >= 0) for b in range(B)]
    shape = np.stack([windows[k].shape[rows[k][b]] for b, k in enumerate(first)])
    stature = np.array([windows[k].stature[rows[k][b]] for b, k in enumerate(first)])
    J0 = np.stack([mapped[k]["J0"][rows[k][b]] for b, k in enumerate(first)])
    trans = np.where(mask[..., None], pelvis - J0[:, None], 0.0)
    joints = np.where(mask[..., None, None], offsets + pelvis[:, :, None], 0.0)
    root = Rotation.from_matrix(root_R.reshape(-1, 3, 3)).as_rotvec().reshape(B, N, 3)
    pose = Rotation.from_matrix(pose_R.reshape(-1, 3, 3)).as_rotvec().reshape(B, N, 21, 3)

    # cameras: every window's frames (no track dependence)
    Wc = W[:, :, None]
    centres = np.zeros((K, N, 3))
    camR = np.tile(np.eye(3), (K, N, 1, 1))
    intr = np.zeros((K, N, 4))
    for k, (w, m) in enumerate(zip(windows, mapped)):
        centres[k, w.frame_index], camR[k, w.frame_index], intr[k, w.frame_index] = m["centres"], m["cam_R"], w.intrins
    cam_R = slerp_mean(camR, W)
    c = (Wc * centres).sum(0)
    cam_t = -np.einsum("nij,nj->ni", cam_R, c)
    intrins = (Wc * intr).sum(0)

    floor0 = mapped[anchor]["floor"]
    off, ang = np.full(K, np.nan), np.full(K, np.nan)
    if floor0 is not None:
        n0, d0 = _plane(floor0)
        for k, m in enumerate(mapped):
            if m["floor"] is not None:
                n, d = _plane(m["floor"])
                off[k] = d - d0
                ang[k] = np.degrees(np.arccos(np.clip(n @ n0, -1.0, 1.0)))
    scales = np.array([a.transform.s for a in al])
    pair = [al[k].scale_source if k > anchor else al[k + 1].scale_source if k < anchor else "" for k in range(K)]  # towards the anchor
    scale_from = ["people" if w.people else "neighbour" if pair[k] == "cameras" else "none" for k, w in enumerate(windows)]
    flags = [f"{w.name}: scale unknown: no people, and the cameras it shares with its neighbour do not move (centres spread < "
             f"{MIN_CAMERA_SPREAD_M} in its units): kept at the neighbour's" for w, f in zip(windows, scale_from) if f == "none"]
    alphas = np.array([w.alpha if w.people else np.nan for w in windows])  # a window without people has no alpha
    scales_people = np.where([w.people > 0 for w in windows], scales, np.nan)  # an empty window's scale is its SfM units' (no α)
    out = {
        "track_ids": np.array(ids, dtype=object),
        "frame_index": np.arange(N, dtype=np.int64),
        "vis": vis,
        "track_mask": mask,
        "root_orient": np.where(mask[..., None], root, 0.0),
        "trans": trans,
        "pose_body": np.where(mask[..., None, None], pose, 0.0),
        "shape": shape,
        "stature": stature,
        "alpha": np.float64(windows[anchor].alpha),
        "joints": joints,
        "cam_R": cam_R,
        "cam_t": cam_t,
        "intrins": intrins,
        "window_start": np.array([int(w.frame_index[0]) for w in windows], np.int64),
        "window_end": np.array([int(w.frame_index[-1]) + 1 for w in windows], np.int64),
        "window_alpha": alphas,
        "window_people": np.array([w.people for w in windows], np.int64),
        "window_scale_from": np.array(scale_from, dtype=object),
        "window_scale": scales,
        "window_rotation": np.stack([a.transform.R for a in al]),
        "window_translation": np.stack([a.transform.t for a in al]),
        "window_scale_joints": np.array([a.scale_joints for a in al]),
        "window_scale_cameras": np.array([a.scale_cameras for a in al]),
        "align_rms_m": np.array([a.align_rms_m for a in al]),
        "camera_rms_m": np.array([a.camera_rms_m for a in al]),
        "floor_offset_m": off,
        "floor_angle_deg": ang,
        "scale_spread": float(np.nanmax(scales_people) / np.nanmin(scales_people) - 1.0),
        "alpha_spread": float(np.nanmax(alphas) / np.nanmin(alphas) - 1.0),
        "anchor": windows[anchor].name,
        "stitch_flags": flags,
        "floor_offset_spread_m": float(np.nanmax(np.abs(off))) if np.isfinite(off).any() else float("nan"),
    }
    if floor0 is not None:
        out["floor_planes"] = floor0[None]
    return out
