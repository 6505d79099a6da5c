"""World-frame joint metrics: W-MPJPE, WA-MPJPE, PA-MPJPE and two acceleration errors.

Pure functions on numpy arrays (float64 inside). Lengths are metres in and out; the tables
convert to millimetres. The definitions follow SLAHMR's evaluation (``eval/tools.py``) as it
was meant to work; ``docs/evaluation.md`` lists every place where we differ from the published
script and why.

Evaluated frames are a flat list of ``N`` (track, frame) pairs: every frame where a predicted
track is matched to a ground-truth person, the person's ground truth is valid and the
prediction exists. :func:`flatten_matched` builds it in **track-major** order (all frames of
predicted track 0 in time order, then track 1, ...), exactly like the official boolean-mask
indexing of a (tracks, frames) array. "The first two valid frames" of W-MPJPE are therefore the
first two entries of that list: the first two evaluated frames of the lowest-index predicted
track that has any (or, if that track has only one, its frame and the next track's first).

Alignment uses :func:`slahmr.geometry.umeyama` (similarity with scale, ``gt ≈ s R pred + t``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import apply_similarity, umeyama

# Positions of the right and left hip in the 14-joint evaluation order (both protocols)
EVAL14_HIPS = (2, 3)


@dataclass(frozen=True)
class Flattened:
    """Matched (track, frame) pairs in track-major order, with both skeletons.

    Attributes:
        pred, gt (NxJx3): predicted and ground-truth joints of each evaluated pair (metres).
        track (N,): predicted-track index; person (N,): ground-truth person index; frame (N,).
    """

    pred: np.ndarray
    gt: np.ndarray
    track: np.ndarray
    person: np.ndarray
    frame: np.ndarray

    @property
    def n(self) -> int:
        return len(self.frame)


def flatten_matched(pred: np.ndarray, gt: np.ndarray, match: np.ndarray, valid: np.ndarray) -> Flattened:
    """Gather evaluated pairs in track-major order.

    Args:
        pred (BxTxJx3): predicted joints per track and frame.
        gt (GxTxJx3): ground-truth joints per person and frame.
        match (BxT): ground-truth person matched to each track and frame, ``-1`` for none.
        valid (BxT): bool, the pair is evaluated (matched, ground truth valid, prediction exists).
    Returns:
        :class:`Flattened` with ``N = valid.sum()`` entries.
    """
    valid = np.asarray(valid, bool) & (np.asarray(match) >= 0)
    b, t = np.nonzero(valid)  # row-major = track-major, time ascending inside a track
    g = np.asarray(match)[b, t]
    return Flattened(
        pred=np.asarray(pred, np.float64)[b, t],
        gt=np.asarray(gt, np.float64)[g, t],
        track=b,
        person=g,
        frame=t,
    )


def joint_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-frame mean joint distance: (NxJx3, NxJx3) -> (N,), metres."""
    return np.linalg.norm(np.asarray(pred) - np.asarray(gt), axis=-1).mean(-1)


def align_first(pred: np.ndarray, gt: np.ndarray, n_align: int = 2) -> np.ndarray:
    """W-MPJPE alignment: one similarity fitted on the first ``n_align`` frames, applied to all.

    Args:
        pred, gt (NxJx3): flattened evaluated frames (track-major, see module docs).
    Returns:
        (NxJx3) aligned prediction. Raises ValueError if ``N < n_align``.
    """
    if len(pred) < n_align:
        raise ValueError(f"W-MPJPE needs at least {n_align} evaluated frames, got {len(pred)}")
    s, R, t = umeyama(pred[:n_align].reshape(-1, 3), gt[:n_align].reshape(-1, 3))
    return apply_similarity(s, R, t, pred.reshape(-1, 3)).reshape(pred.shape)


def align_global(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """WA-MPJPE alignment: one similarity fitted on all N×J points.

    Returns:
        ``(aligned pred (NxJx3), (s, R, t))`` so callers can move other world points (camera
        centres, roots) into the ground-truth frame with the same transform.
    """
    s, R, t = umeyama(pred.reshape(-1, 3), gt.reshape(-1, 3))
    return apply_similarity(s, R, t, pred.reshape(-1, 3)).reshape(pred.shape), (s, R, t)


def align_per_frame(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """PA-MPJPE alignment: one similarity per frame over its J joints. (NxJx3) -> (NxJx3)."""
    s, R, t = umeyama(pred, gt)
    return apply_similarity(s, R, t, pred)


def w_mpjpe(pred: np.ndarray, gt: np.ndarray, n_align: int = 2) -> float:
    """Mean joint error after :func:`align_first` (metres). NaN if fewer than ``n_align`` frames."""
    if len(pred) < n_align:
        return float("nan")
    return float(joint_errors(align_first(pred, gt, n_align), gt).mean())


def wa_mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean joint error after :func:`align_global` (metres). NaN without frames."""
    if len(pred) == 0:
        return float("nan")
    return float(joint_errors(align_global(pred, gt)[0], gt).mean())


def pa_mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean joint error after :func:`align_per_frame` (metres). NaN without frames."""
    if len(pred) == 0:
        return float("nan")
    return float(joint_errors(align_per_frame(pred, gt), gt).mean())


def accel_error_official(pred: np.ndarray, gt: np.ndarray) -> float:
    """SLAHMR's ``acc_norm``: m/frame², over the flattened sequence as given.

    Per frame ``t`` (``1 <= t <= N-2``) and joint ``j``: the acceleration magnitude
    ``a_j(t) = |x_j(t+1) - 2 x_j(t) + x_j(t-1)|`` of the ground truth and of the (unaligned)
    prediction; the frame's error is the L2 norm over joints of the difference of magnitudes,
    ``|| a_gt(t) - a_pred(t) ||_2``; the metric is its mean over frames. The flattened list is
    differenced as one sequence, across gaps and track boundaries, as the official code does.

    Args:
        pred, gt (NxJx3).
    Returns:
        The error in metres per frame² (NaN if ``N < 3``).
    """
    if len(pred) < 3:
        return float("nan")
    return accel_error_official_at(pred, gt, np.arange(1, len(pred) - 1))


def accel_error_official_at(pred: np.ndarray, gt: np.ndarray, centres: np.ndarray) -> float:
    """:func:`accel_error_official` at the triplet centres ``centres`` (M,) only (m/frame²; NaN
    without centres). At :func:`consecutive_triplets` it leaves out the triplets that span a track
    boundary, a gap or an identity switch of the association, where the flattened truth "jumps"."""
    c = np.asarray(centres, np.int64)
    if len(c) == 0:
        return float("nan")
    a = lambda x: np.linalg.norm(x[c + 1] - 2 * x[c] + x[c - 1], axis=-1)  # noqa: E731  (M, J)
    return float(np.linalg.norm(a(gt) - a(pred), axis=-1).mean())


def consecutive_triplets(track: np.ndarray, person: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Centres ``i`` of flattened entries ``i-1, i, i+1`` that are three consecutive frames of one
    (track, person) pair (no gap, no track boundary, no identity switch). Returns indices (M,)."""
    if len(frame) < 3:
        return np.zeros(0, np.int64)
    same = lambda a: (a[:-2] == a[1:-1]) & (a[1:-1] == a[2:])  # noqa: E731
    ok = same(track) & same(person) & (frame[1:-1] - frame[:-2] == 1) & (frame[2:] - frame[1:-1] == 1)
    return np.nonzero(ok)[0] + 1


def accel_error(pred: np.ndarray, gt: np.ndarray, centres: np.ndarray, fps: float) -> float:
    """The usual acceleration error: mean over triplets and joints of ``|a_gt - a_pred|``, m/s².

    ``a(t) = (x(t+1) - 2 x(t) + x(t-1)) fps²`` is the second central difference at the sequence
    frame rate, computed only at ``centres`` (see :func:`consecutive_triplets`). Acceleration
    vectors depend on the world's orientation, so ``pred`` must already be rotated into the
    ground truth's frame (:func:`joint_metrics` uses a rigid fit without scale, so a wrong scale
    still counts, as in the official magnitude-based definition).

    Args:
        pred, gt (NxJx3): flattened frames; centres (M,): triplet centres; fps: frames per second.
    Returns:
        m/s², NaN when there is no triplet.
    """
    if len(centres) == 0:
        return float("nan")
    c = np.asarray(centres)
    d = lambda x: x[c + 1] - 2 * x[c] + x[c - 1]  # noqa: E731
    return float(np.linalg.norm(d(gt) - d(pred), axis=-1).mean() * fps**2)


@dataclass(frozen=True)
class JointMetrics:
    """Joint metrics of one phase on one chunk (metres, m/frame², m/s²) and the raw per-frame data.

    ``frame_w``, ``frame_wa``, ``frame_pa`` (N,) are per-frame mean joint errors (metres) in the
    order of the :class:`Flattened` pairs; ``wa_transform`` = ``(s, R, t)`` maps the prediction's
    world into the ground-truth world (None without frames).
    """

    w_mpjpe: float
    wa_mpjpe: float
    pa_mpjpe: float
    accel_official: float  # m/frame², SLAHMR's acc_norm
    accel_official_consecutive: float  # m/frame², the same at consecutive (track, person) triplets only
    accel: float  # m/s², mean per-joint |Δa| over consecutive triplets
    n_frames: int
    n_triplets: int
    frame_w: np.ndarray
    frame_wa: np.ndarray
    frame_pa: np.ndarray
    wa_transform: tuple[np.ndarray, np.ndarray, np.ndarray] | None


def joint_metrics(flat: Flattened, fps: float, n_align: int = 2) -> JointMetrics:
    """All joint metrics of one phase from its flattened evaluated pairs (see module docs)."""
    n = flat.n
    nan = np.full(n, np.nan)
    if n == 0:
        return JointMetrics(*(float("nan"),) * 6, 0, 0, nan, nan, nan, None)
    pred, gt = flat.pred, flat.gt
    frame_w = joint_errors(align_first(pred, gt, n_align), gt) if n >= n_align else nan
    aligned, tf = align_global(pred, gt)
    frame_wa = joint_errors(aligned, gt)
    frame_pa = joint_errors(align_per_frame(pred, gt), gt)
    centres = consecutive_triplets(flat.track, flat.person, flat.frame)
    _, R_rigid, _ = umeyama(pred.reshape(-1, 3), gt.reshape(-1, 3), with_scale=False)
    return JointMetrics(
        w_mpjpe=float(frame_w.mean()),
        wa_mpjpe=float(frame_wa.mean()),
        pa_mpjpe=float(frame_pa.mean()),
        accel_official=accel_error_official(pred, gt),
        accel_official_consecutive=accel_error_official_at(pred, gt, centres),
        accel=accel_error(pred @ R_rigid.T, gt, centres, fps),
        n_frames=n,
        n_triplets=len(centres),
        frame_w=frame_w,
        frame_wa=frame_wa,
        frame_pa=frame_pa,
        wa_transform=tf,
    )
