"""Evaluation metrics, camera metrics and association against hand-computed cases."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slahmr import InputError
from slahmr.evaluation import association as A
from slahmr.evaluation import cameras as C
from slahmr.evaluation import joints as JP
from slahmr.evaluation import metrics as M
from slahmr.geometry import apply_similarity, umeyama

RNG = np.random.default_rng(0)


def _skeletons(n, j=14):
    """Random non-degenerate skeletons moving through space (N, J, 3), metres."""
    base = RNG.normal(size=(j, 3)) * 0.3
    path = np.cumsum(RNG.normal(size=(n, 3)) * 0.05, axis=0)
    return base[None] + path[:, None] + RNG.normal(size=(n, j, 3)) * 0.01


def _sim(s, R, t, x):
    return s * x @ R.T + t


# ---- joint metrics ----------------------------------------------------------------------


def test_known_similarity_gives_zero_for_all_three_alignments():
    gt = _skeletons(20)
    s, R, t = 1.7, Rotation.from_rotvec([0.3, -1.1, 0.4]).as_matrix(), np.array([2.0, -1.0, 5.0])
    pred = _sim(1 / s, R.T, -R.T @ t / s, gt)  # gt = s R pred + t
    assert M.w_mpjpe(pred, gt) == pytest.approx(0, abs=1e-9)
    assert M.wa_mpjpe(pred, gt) == pytest.approx(0, abs=1e-9)
    assert M.pa_mpjpe(pred, gt) == pytest.approx(0, abs=1e-9)


def test_per_frame_similarities_only_vanish_for_pa():
    gt = _skeletons(10)
    pred = np.stack([_sim(1 + 0.1 * i, Rotation.from_rotvec([0, 0.2 * i, 0]).as_matrix(), np.full(3, 0.3 * i), g) for i, g in enumerate(gt)])
    assert M.pa_mpjpe(pred, gt) == pytest.approx(0, abs=1e-9)
    assert M.wa_mpjpe(pred, gt) > 0.05
    assert M.w_mpjpe(pred, gt) >= M.wa_mpjpe(pred, gt)  # the global fit is optimal over all frames


def test_known_offset_gives_the_known_error():
    gt = _skeletons(10)
    d = np.array([0.06, 0.0, 0.08])  # |d| = 0.1 m
    pred = gt.copy()
    pred[2:] += d  # the first two frames are exact: the W alignment is the identity
    assert M.w_mpjpe(pred, gt) == pytest.approx(0.1 * 8 / 10, abs=1e-9)
    assert M.pa_mpjpe(pred, gt) == pytest.approx(0, abs=1e-9)  # a translation per frame absorbs it
    # a constant offset of every frame is absorbed by every alignment
    assert M.w_mpjpe(gt + d, gt) == pytest.approx(0, abs=1e-9)
    assert M.wa_mpjpe(gt + d, gt) == pytest.approx(0, abs=1e-9)
    # W-MPJPE's alignment only sees n_align frames; fitted on all of them it is WA-MPJPE
    assert M.w_mpjpe(pred, gt, n_align=10) == pytest.approx(M.wa_mpjpe(pred, gt))


def test_too_few_frames_give_nan():
    gt = _skeletons(1)
    assert math.isnan(M.w_mpjpe(gt, gt))
    assert M.wa_mpjpe(gt, gt) == pytest.approx(0, abs=1e-9)
    assert math.isnan(M.accel_error_official(gt, gt))
    empty = np.zeros((0, 14, 3))
    assert math.isnan(M.wa_mpjpe(empty, empty)) and math.isnan(M.pa_mpjpe(empty, empty))


def test_accel_definitions_on_a_known_trajectory():
    T, J, a, fps = 12, 14, 0.001, 30.0  # a: m/frame²
    t = np.arange(T, dtype=float)
    gt = np.zeros((T, J, 3))
    pred = np.zeros((T, J, 3))
    pred[..., 0] = 0.5 * a * t[:, None] ** 2  # constant acceleration a along x, every joint
    # official: per frame |a_gt| - |a_pred| = -a for each joint; L2 over 14 joints
    assert M.accel_error_official(pred, gt) == pytest.approx(math.sqrt(J) * a, rel=1e-9)
    centres = M.consecutive_triplets(np.zeros(T, int), np.zeros(T, int), np.arange(T))
    assert len(centres) == T - 2
    assert M.accel_error(pred, gt, centres, fps) == pytest.approx(a * fps**2, rel=1e-9)  # 0.9 m/s²
    # same magnitude, other direction: the official definition sees nothing, the standard one does
    gt[..., 1] = 0.5 * a * t[:, None] ** 2
    assert M.accel_error_official(pred, gt) == pytest.approx(0, abs=1e-12)
    assert M.accel_error(pred, gt, centres, fps) == pytest.approx(math.sqrt(2) * a * fps**2, rel=1e-9)


def test_triplets_never_cross_gaps_tracks_or_identity_switches():
    track = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    person = np.array([0, 0, 0, 0, 1, 1, 1, 0])
    frame = np.array([0, 1, 2, 4, 0, 1, 2, 3])
    assert M.consecutive_triplets(track, person, frame).tolist() == [1, 5]


def test_flattening_is_track_major_and_defines_the_first_two_frames():
    B, T, J = 2, 4, 14
    pred = RNG.normal(size=(B, T, J, 3))
    gt = RNG.normal(size=(2, T, J, 3))
    match = np.array([[1, 1, 1, 1], [0, 0, -1, 0]])
    valid = np.array([[False, False, True, True], [True, True, True, True]])
    f = M.flatten_matched(pred, gt, match, valid)
    assert list(zip(f.track, f.frame)) == [(0, 2), (0, 3), (1, 0), (1, 1), (1, 3)]  # (1, 2) is unmatched
    assert f.person.tolist() == [1, 1, 0, 0, 0]
    np.testing.assert_array_equal(f.gt[2], gt[0, 0])
    np.testing.assert_array_equal(f.pred[0], pred[0, 2])
    # W-MPJPE fits on flattened entries 0 and 1 = track 0, frames 2 and 3
    aligned = M.align_first(f.pred, f.gt)
    s, R, t = umeyama(f.pred[:2].reshape(-1, 3), f.gt[:2].reshape(-1, 3))
    np.testing.assert_allclose(aligned, apply_similarity(s, R, t, f.pred.reshape(-1, 3)).reshape(f.pred.shape))


def test_joint_metrics_bundle_matches_the_single_functions():
    gt = _skeletons(15)
    pred = gt + RNG.normal(size=gt.shape) * 0.02
    n = len(gt)
    f = M.Flattened(pred, gt, np.zeros(n, int), np.zeros(n, int), np.arange(n))
    jm = M.joint_metrics(f, fps=25.0)
    assert jm.w_mpjpe == pytest.approx(M.w_mpjpe(pred, gt))
    assert jm.wa_mpjpe == pytest.approx(M.wa_mpjpe(pred, gt))
    assert jm.pa_mpjpe == pytest.approx(M.pa_mpjpe(pred, gt))
    assert jm.pa_mpjpe <= jm.wa_mpjpe <= jm.w_mpjpe
    assert jm.n_triplets == n - 2 and jm.frame_w.shape == (n,)
    assert jm.accel_official_consecutive == pytest.approx(jm.accel_official)  # one track, no gap: every triplet counts


def test_the_consecutive_official_acc_leaves_out_boundaries_gaps_and_switches():
    """Each track predicted exactly up to its own offset: inside a track the accelerations agree,
    so only the triplets across the boundary (and the gap, and the identity switch) make the
    official Acc non-zero; at consecutive (track, person) triplets it is 0."""
    gt = _skeletons(20)
    pred = gt.copy()
    track = np.r_[np.zeros(10, int), np.ones(10, int)]
    person = np.r_[np.zeros(10, int), np.zeros(5, int), np.ones(5, int)]  # track 1 switches person at entry 15
    frame = np.r_[np.arange(10), np.arange(10)]
    frame[5:] += 2  # a gap inside track 0 after entry 4
    pred[10:] += 0.5
    pred[15:] += 0.5  # the switch: another person's offset
    pred[5:10] += 0.3  # the gap
    c = M.consecutive_triplets(track, person, frame)
    assert len(c) == 20 - 2 - 6  # centres 4, 5 (gap), 9, 10 (boundary), 14, 15 (switch) are out
    assert M.accel_error_official_at(pred, gt, c) == pytest.approx(0.0, abs=1e-12)
    assert M.accel_error_official(pred, gt) > 0.1
    jm = M.joint_metrics(M.Flattened(pred, gt, track, person, frame), fps=30.0)
    assert jm.accel_official_consecutive == pytest.approx(0.0, abs=1e-12) and jm.accel_official > 0.1
    assert np.isnan(M.accel_error_official_at(pred, gt, np.zeros(0, int)))


def test_joint_protocols():
    j22 = np.arange(22 * 3, dtype=float).reshape(22, 3)
    j14 = JP.eval14_from_smpl22(j22)
    assert j14.shape == (14, 3)
    np.testing.assert_array_equal(j14[M.EVAL14_HIPS[0]], j22[2])  # right hip
    np.testing.assert_array_equal(j14[M.EVAL14_HIPS[1]], j22[1])  # left hip
    reg = np.zeros((17, 5))
    reg[np.arange(17), np.arange(17) % 5] = 1
    r14 = JP.h36m14_regressor(reg)
    assert r14.shape == (14, 5) and r14[0, 6 % 5] == 1
    assert JP.regress_joints(r14, np.ones((3, 5, 3))).shape == (3, 14, 3)
    assert "H36M" in JP.protocol_caption("h36m14")
    with pytest.raises(InputError, match="unknown joint protocol"):
        JP.protocol_caption("coco")
    assert JP.resolve_protocol("auto", "anny", "reg.npy") == "smpl22-eval14"
    assert JP.resolve_protocol("auto", "smplh", "reg.npy") == "h36m14"
    assert JP.resolve_protocol("auto", "smplh", None) == "smpl22-eval14"
    with pytest.raises(InputError, match="h36m14 needs"):
        JP.resolve_protocol("h36m14", "anny", "reg.npy")
    with pytest.raises(InputError):
        JP.eval14_from_smpl22(np.zeros((14, 3)))


# ---- cameras ----------------------------------------------------------------------------


def _gt_cameras(T=25):
    ang = np.linspace(0, 1.5, T)
    centres = np.stack([3 * np.sin(ang), 0.2 * np.cos(3 * ang), 3 * (1 - np.cos(ang))], -1)
    R = Rotation.from_rotvec(np.stack([0.1 * ang, ang, 0.05 * np.sin(5 * ang)], -1)).as_matrix()
    t = -np.einsum("tij,tj->ti", R, centres)
    return R, t, centres


def _to_pred_world(R_gt, t_gt, s, Q, tau):
    """Cameras of the same rig in a world with x_gt = s Q x_pred + tau, in units 1/s of metres."""
    return R_gt @ Q, (np.einsum("tij,j->ti", R_gt, tau) + t_gt) / s


def test_ate_on_a_scaled_rotated_camera_path_is_zero():
    R, t, c = _gt_cameras()
    Q = Rotation.from_rotvec([0.4, 0.2, -0.9]).as_matrix()
    Rp, tp = _to_pred_world(R, t, 2.5, Q, np.array([1.0, 2.0, -3.0]))
    np.testing.assert_allclose(_sim(2.5, Q, np.array([1.0, 2.0, -3.0]), C.camera_centres(Rp, tp)), c, atol=1e-9)
    cm = C.camera_metrics(Rp, tp, R, t, alpha=1.0)
    assert cm.ate == pytest.approx(0, abs=1e-9) and cm.ate_pct == pytest.approx(0, abs=1e-7)
    assert cm.rre_deg == pytest.approx(0, abs=1e-5) and cm.are_deg == pytest.approx(0, abs=1e-5)
    assert not cm.degenerate
    steps = np.linalg.norm(np.diff(c, axis=0), axis=-1).sum()
    assert cm.path_length == pytest.approx(steps)


def test_scale_error_against_the_true_metric_scale():
    R, t, _ = _gt_cameras()
    Q, tau = Rotation.from_rotvec([0.0, 0.3, 0.0]).as_matrix(), np.zeros(3)
    # SfM cameras in units of 1/4 m: α_true = 4; the solver found α = 3 (t_pred includes it)
    R_sfm, t_sfm = _to_pred_world(R, t, 4.0, Q, tau)
    cm = C.camera_metrics(R_sfm, 3.0 * t_sfm, R, t, alpha=3.0)
    assert cm.alpha_true == pytest.approx(4.0, rel=1e-9)
    assert cm.alpha_rel_err == pytest.approx(abs(3.0 / 4.0 - 1), rel=1e-9)
    cm = C.camera_metrics(R_sfm, 4.0 * t_sfm, R, t, alpha=4.0)
    assert cm.alpha_rel_err == pytest.approx(0, abs=1e-9)


def test_relative_rotation_error_of_one_perturbed_frame():
    R, t, _ = _gt_cameras(T=11)
    theta = math.radians(3.0)
    Rp = R.copy()
    Rp[5] = Rotation.from_rotvec([0, 0, theta]).as_matrix() @ R[5]
    # pairs (4, 5) and (5, 6) are off by theta, the other 8 pairs exact
    assert C.relative_rotation_error(Rp, R, np.ones(11, bool)) == pytest.approx(2 * 3.0 / 10, rel=1e-6)
    valid = np.ones(11, bool)
    valid[5] = False
    assert C.relative_rotation_error(Rp, R, valid) == pytest.approx(0, abs=1e-6)
    assert C.absolute_rotation_error(R @ Rotation.from_rotvec([1, 2, 3]).as_matrix(), R, np.ones(11, bool)) == pytest.approx(0, abs=1e-5)


def test_static_camera_is_degenerate_not_a_crash():
    R, t, c = _gt_cameras()
    Rp = np.repeat(np.eye(3)[None], len(R), 0)
    cm = C.camera_metrics(Rp, np.zeros((len(R), 3)), R, t)
    assert cm.degenerate and math.isnan(cm.alpha_true) and math.isnan(cm.alpha_rel_err)
    assert cm.ate == pytest.approx(np.sqrt(((c - c.mean(0)) ** 2).sum(-1).mean()))
    few = C.camera_metrics(R[:2], t[:2], R[:2], t[:2])
    assert math.isnan(few.ate) and few.n_frames == 2


# ---- association ------------------------------------------------------------------------


def _kps_for_box(x0, y0, x1, y1, k=17, conf=0.9):
    kps = np.zeros((k, 3))
    kps[0] = (x0, y0, conf)
    kps[1] = (x1, y1, conf)
    kps[2:6] = ((x0 + x1) / 2, (y0 + y1) / 2, conf)
    return kps


def test_boxes_use_confident_keypoints_only():
    kps = _kps_for_box(10, 20, 50, 80)
    kps[6] = (0, 0, 0.0)  # missing point: never part of the box
    kps[7] = (0, 0, 0.8)  # (0, 0) placeholder even with a confidence
    kps[8] = (500, 500, 0.2)  # low confidence
    box, ok = A.keypoint_boxes(kps, min_conf=0.3)
    assert ok and box.tolist() == [10, 20, 50, 80]
    box, ok = A.keypoint_boxes(np.zeros((17, 3)))
    assert not ok and box.tolist() == [0, 0, 0, 0]


def test_iou_and_the_fixed_clipping():
    assert A.box_iou([0, 0, 2, 2], [1, 1, 3, 3]) == pytest.approx(1 / 7)
    assert A.box_iou([0, 0, 2, 2], [0, 0, 2, 2]) == pytest.approx(1.0)
    # diagonal, disjoint: both overlap sides are -1; the official clip of the product gives 1/1
    assert A.box_iou([0, 0, 1, 1], [2, 2, 3, 3]) == 0.0
    assert A.box_iou([0, 0, 0, 0], [0, 0, 0, 0]) == 0.0
    np.testing.assert_allclose(A.box_iou(np.array([[0, 0, 2, 2]]), np.array([[0, 0, 2, 2], [1, 0, 3, 2]])), [1, 1 / 3])


def test_association_one_to_one_threshold_and_counts():
    T = 3
    gt = np.stack([np.stack([_kps_for_box(10, 10, 110, 210)] * T), np.stack([_kps_for_box(300, 10, 400, 210)] * T)])  # (2, T, 17, 3)
    pred = np.zeros((3, T, 17, 3))
    pred[0] = _kps_for_box(305, 15, 400, 210)  # person 1
    pred[1] = _kps_for_box(10, 10, 110, 200)  # person 0
    pred[2] = _kps_for_box(600, 10, 700, 210)  # nobody
    pred[1, 2] = _kps_for_box(90, 10, 190, 210)  # frame 2: IoU with person 0 = 20*200/(2*20000-4000) = 1/9
    a = A.associate_keypoints(pred, gt, min_iou=0.3)
    assert a.match.tolist() == [[1, 1, 1], [0, 0, -1], [-1, -1, -1]]
    assert a.counts() == {"gt_frames": 6, "gt_no_box": 0, "gt_unmatched": 1, "matched": 5, "pred_frames": 9, "pred_unmatched": 4}
    a = A.associate_keypoints(pred, gt, min_iou=0.1)
    assert a.match[1, 2] == 0 and a.iou[1, 2] == pytest.approx(1 / 9)
    with pytest.raises(InputError, match="min_iou"):
        A.associate_keypoints(pred, gt, min_iou=0.0)


def test_hungarian_beats_greedy_and_argmax():
    # 1D boxes (same y extent): IoU(t0, p0) = 0.9 is the best pair, but taking it leaves person 1
    # (IoU 0.57 with t0, 0.17 with t1) unmatched; the assignment takes t0-p1 and t1-p0 (0.38)
    pb = np.array([[[0, 0, 10, 10]], [[5, 0, 14, 10]]], float)
    gb = np.array([[[1, 0, 10, 10]], [[-4, 0, 8, 10]]], float)
    ious = A.box_iou(pb[:, None, 0], gb[None, :, 0])
    np.testing.assert_allclose(ious, [[0.9, 8 / 14], [5 / 13, 3 / 18]])
    a = A.associate_boxes(pb, np.ones((2, 1), bool), gb, np.ones((2, 1), bool), min_iou=0.3)
    assert a.match[:, 0].tolist() == [1, 0]
    assert a.counts()["gt_unmatched"] == 0
