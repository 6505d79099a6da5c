"""bench/world_error.py's decomposition on constructed predictions with known answers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import world_error  # noqa: E402


def walker(T=60, seed=0):
    """A 14-joint body walking 1 m/s along x for T frames at 30 fps (NxJx3, track-major, one track)."""
    g = np.random.default_rng(seed)
    body = g.normal(scale=0.25, size=(14, 3))
    t = np.arange(T) / 30.0
    return body[None] + np.stack([t, 0 * t, 0 * t], -1)[:, None], np.zeros(T, int), np.arange(T)


def test_a_similarity_of_the_truth_has_no_error():
    gt, track, frame = walker()
    R = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    pred = 0.7 * gt @ R.T + np.array([3.0, -1.0, 0.5])
    d = world_error.decompose(pred, gt, track, frame, 30.0)
    for k in ("w", "w10", "w_rs", "wa", "wa_root", "wa_local", "rot_deg", "orient_first_deg", "orient_deg"):
        assert d[k] == pytest.approx(0.0, abs=1e-6), k
    assert d["scale_ratio"] == pytest.approx(1.0)


def test_a_turned_first_pose_shows_in_w_and_not_in_w_rs():
    """The first two frames' body turned by 10 degrees about its centre, the rest exact: W's
    2-frame fit takes the turn and spreads it over the whole walk (error growing with the distance:
    drift), WA's rotation does not, so ``w_rs`` stays small and ``rot_deg`` is about the turn."""
    gt, track, frame = walker(T=90)
    pred = gt.copy()
    R = Rotation.from_euler("z", 10, degrees=True).as_matrix()
    c = gt[:2].reshape(-1, 3).mean(0)
    pred[:2] = (gt[:2] - c) @ R.T + c
    d = world_error.decompose(pred, gt, track, frame, 30.0)
    assert d["rot_deg"] == pytest.approx(10.0, abs=0.5)
    assert d["orient_first_deg"] == pytest.approx(10.0, abs=0.5) and d["orient_deg"] < 0.5
    assert d["w"] > 10 * d["w_rs"] and d["w"] > 150.0  # mm: 10 degrees over a 3 m walk
    assert d["drift_mm_per_s"] > 100.0
    assert d["wa"] < 10.0


def test_acc_counts_the_triplets_across_a_track_boundary_and_acc_consecutive_does_not():
    """Two tracks, each predicted exactly up to its own offset: within a track the accelerations
    agree (``acc_consecutive`` 0), the official differencing over the flattened list spans the
    boundary and sees a jump that the truth does not have."""
    a, _, fa = walker(T=30, seed=1)
    b, _, fb = walker(T=30, seed=2)
    gt = np.concatenate([a, b + 5.0])
    pred = np.concatenate([a + 0.3, b + 5.0 - 0.3])
    track = np.r_[np.zeros(30, int), np.ones(30, int)]
    frame = np.r_[fa, fb]
    d = world_error.decompose(pred, gt, track, frame, 30.0)
    assert d["acc_consecutive"] == pytest.approx(0.0, abs=1e-9)
    assert d["acc"] > 10.0  # mm/frame²: two triplets of 58 carry a 0.6 m jump
    assert d["acc_broken_pct"] == pytest.approx(100 * 2 / 58)


def test_the_end_profile_counts_distances_from_each_tracks_own_ends():
    """Two tracks of 10 and 6 evaluated frames (the second from frame 20): values equal to the
    distance from the start come back as 0, 1, 2 at the start; at the end the value sums are those of
    each track's last frames; the middle holds the frames at least 3 from both ends."""
    track = np.r_[np.zeros(10, int), np.ones(6, int)]
    frame = np.r_[np.arange(10), 20 + np.arange(6)]
    value = (frame - np.where(track == 0, 0, 20)).astype(float)  # distance from the track's start
    e = world_error.end_profile(value, track, frame, 3)
    assert e["start_n"].tolist() == [2, 2, 2] and (e["start_sum"] / e["start_n"]).tolist() == [0, 1, 2]
    assert e["end_n"].tolist() == [2, 2, 2]
    assert e["end_sum"].tolist() == [9 + 5, 8 + 4, 7 + 3]
    assert e["mid_n"] == 4 + 0 and e["mid_sum"] == 3 + 4 + 5 + 6


def test_orientation_errors_are_the_per_frame_turn_left_after_wa():
    gt, track, frame = walker(T=40)
    pred = gt.copy()
    R = Rotation.from_euler("z", 8, degrees=True).as_matrix()
    c = gt[5].mean(0)
    pred[5] = (gt[5] - c) @ R.T + c
    rot = world_error.orientation_errors(world_error.align_global(pred, gt)[0], gt)
    assert rot[5] == pytest.approx(8.0, abs=0.5) and np.delete(rot, 5).max() < 0.5
