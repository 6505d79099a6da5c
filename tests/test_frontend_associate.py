"""Association of per-frame people into tracks (hand-made scenes) and the tracking metrics."""

from __future__ import annotations

import numpy as np
import pytest

from slahmr import ConfigError, InputError
from slahmr.frontend.associate import (
    AssociateParams,
    Cameras,
    Observations,
    associate,
    location_cost,
)
from slahmr.frontend.metrics import tracking_metrics

F, W, H = 500.0, 640, 480
# COCO-17 offsets of a standing person from the mid-hip (m, OpenCV axes: y down)
BODY = np.array([
    [0, -0.75, 0], [0.03, -0.78, 0], [-0.03, -0.78, 0], [0.07, -0.76, 0], [-0.07, -0.76, 0], [0.18, -0.5, 0],
    [-0.18, -0.5, 0], [0.25, -0.25, 0], [-0.25, -0.25, 0], [0.28, 0, 0], [-0.28, 0, 0], [0.1, 0, 0], [-0.1, 0, 0],
    [0.1, 0.45, 0], [-0.1, 0.45, 0], [0.1, 0.9, 0], [-0.1, 0.9, 0],
])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def scene(people_w, R, t, present=None):
    """Detections of people at world mid-hips ``people_w`` (P, T, 3) seen by cameras x_c = R x_w + t.

    Returns (Observations, true person of each row)."""
    P, T, _ = people_w.shape
    rows = []
    for f in range(T):
        for k in range(P):
            if present is not None and not present[k, f]:
                continue
            xc = R[f] @ people_w[k, f] + t[f]
            p3 = xc + BODY
            uv = F * p3[:, :2] / p3[:, 2:] + [W / 2, H / 2]
            rows.append((f, np.concatenate([uv.min(0) - 5, uv.max(0) + 5]), np.c_[uv, np.ones(17)], xc, k))
    obs = Observations(np.array([r[0] for r in rows]), np.stack([r[1] for r in rows]), np.stack([r[2] for r in rows]),
                       np.stack([r[3] for r in rows]))
    return obs, np.array([r[4] for r in rows])


def switches(assigned: np.ndarray, truth: np.ndarray) -> int:
    """How often a person's track changes from one of its detections to the next."""
    n, last = 0, {}
    for a, g in zip(assigned, truth):
        if a < 0:
            continue
        n += int(g in last and last[g] != a)
        last[g] = a
    return n


def still(T):
    return np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3))


def test_fast_pan_swaps_on_image_cues_and_not_on_world_cues():
    # two people standing 1 m apart; between frames 9 and 10 the camera turns so that A lands where B was
    T = 20
    people = np.zeros((2, T, 3))
    people[0], people[1] = [0, 0, 5], [1.0, 0, 5]
    R = np.stack([rot_y(np.arctan2(1.0, 5.0) if f >= 10 else 0.0) for f in range(T)])
    t = np.zeros((T, 3))
    obs, truth = scene(people, R, t)
    assert switches(associate(obs, AssociateParams(w_3d=0)), truth) == 2  # image cues alone: A takes B's identity
    assert switches(associate(obs, AssociateParams()), truth) == 2  # camera-frame 3D moves with the camera too
    a = associate(obs, AssociateParams(), Cameras(R, t))
    assert switches(a, truth) == 0 and set(a.tolist()) == {0, 1}


def camera_jump(T=20):
    """Two people standing 1 m apart, 5 m away; the camera slides 1 m sideways between frames 9 and
    10 (metric translations ``t_m``; the tests' SfM units are 4 per metre). (obs, truth, R, t_m)."""
    people = np.zeros((2, T, 3))
    people[0], people[1] = [0, 0, 5], [1.0, 0, 5]
    R, _ = still(T)
    t_m = -np.where(np.arange(T)[:, None] >= 10, [1.0, 0, 0], [0.0, 0, 0])
    obs, truth = scene(people, R, t_m)
    return obs, truth, R, t_m


def test_a_camera_jump_needs_the_right_scale():
    obs, truth, R, t_m = camera_jump()
    assert switches(associate(obs, AssociateParams(w_3d=0)), truth) == 2
    assert switches(associate(obs, AssociateParams(), Cameras(R, 4 * t_m, alpha=1.0)), truth) == 2  # alpha = 1: 3 m off
    a = associate(obs, AssociateParams(), Cameras(R, 4 * t_m, alpha=0.25))  # the fits' alpha: metric again
    assert switches(a, truth) == 0 and set(a.tolist()) == {0, 1}


def test_crossing_with_the_rear_person_hidden():
    T = 40
    A = np.stack([np.linspace(-1.5, 1.5, T), np.zeros(T), np.full(T, 4.0)], -1)
    B = np.stack([np.linspace(2.25, -2.25, T), np.zeros(T), np.full(T, 6.0)], -1)
    uA, uB = F * A[:, 0] / A[:, 2], F * B[:, 0] / B[:, 2]
    present = np.ones((2, T), bool)
    present[1] = np.abs(uA - uB) > 60  # B walks behind A for a few frames
    assert 3 <= (~present[1]).sum() <= 8
    R, t = still(T)
    obs, truth = scene(np.stack([A, B]), R, t, present)
    for p, cams in ((AssociateParams(w_3d=0), None), (AssociateParams(), None), (AssociateParams(), Cameras(R, t))):
        a = associate(obs, p, cams)
        assert switches(a, truth) == 0 and set(a.tolist()) == {0, 1}
    # without a motion model B reappears far from where it vanished: a new track
    assert len(set(associate(obs, AssociateParams(w_3d=0, velocity=False)).tolist())) == 3


@pytest.mark.parametrize("gap, tracks", [(5, 1), (12, 1), (20, 2)])
def test_occlusion_keeps_the_identity_up_to_max_age(gap, tracks):
    T = 40
    A = np.stack([np.linspace(-1, 1, T), np.zeros(T), np.full(T, 5.0)], -1)[None]
    present = np.ones((1, T), bool)
    present[0, 10 : 10 + gap] = False
    R, t = still(T)
    obs, _ = scene(A, R, t, present)
    a = associate(obs, AssociateParams(max_age=15))
    assert (a >= 0).all() and len(set(a.tolist())) == tracks


def test_birth_needs_min_hits_and_a_tentative_track_dies_at_its_first_miss():
    T = 12
    A = np.tile([[0.0, 0, 5]], (T, 1))
    B = np.tile([[1.5, 0, 5]], (T, 1))
    present = np.zeros((2, T), bool)
    present[0] = True
    present[1, [3, 4, 6, 7, 8]] = True  # two hits, a miss, then three hits
    R, t = still(T)
    obs, truth = scene(np.stack([A, B]), R, t, present)
    a = associate(obs, AssociateParams(min_hits=3))
    b_rows = truth == 1
    assert (a[b_rows][:2] == -1).all()  # never confirmed: in no track
    assert len(set(a[b_rows][2:].tolist())) == 1 and a[b_rows][2] >= 0
    assert len(set(a.tolist()) - {-1}) == 2


def test_low_presence_is_ignored_and_the_3d_cost_splits_depth():
    T = 6
    R, t = still(T)
    obs, _ = scene(np.tile([[[0.0, 0, 5]]], (1, T, 1)), R, t)
    obs.presence = np.array([1, 1, 1, 1, 0.2, 1.0])
    a = associate(obs, AssociateParams())
    assert a[4] == -1 and (a[[0, 1, 2, 3, 5]] == 0).all()  # a low-presence detection is ignored; the track coasts
    # 1 m along the ray at 4 m depth (unit: 0.25 x depth) costs as much as 0.5 m across it
    assert location_cost(np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), 4.0, AssociateParams()) == pytest.approx(1.0)
    assert location_cost(np.array([0.5, 0, 0]), np.array([0, 0, 1.0]), 4.0, AssociateParams()) == pytest.approx(1.0)


def test_the_re_crop_link_breaks_a_tie():
    R, t = still(2)
    people = np.array([[[0.0, 0, 5], [-0.3, 0, 5]], [[0.0, 0, 5], [0.3, 0, 5]]])  # one person, then two equally near
    present = np.array([[True, True], [False, True]])
    obs, _ = scene(people, R, t, present)
    for linked in (1, 2):  # rows 1 and 2 are frame 1's detections
        obs.parent = np.array([-1, 0 if linked == 1 else -1, 0 if linked == 2 else -1])
        a = associate(obs, AssociateParams(min_hits=1))
        assert a[0] == a[linked] == 0


def test_associate_checks_its_inputs():
    with pytest.raises(ConfigError, match="unknown association parameters"):
        AssociateParams.from_dict({"w_iou": 1})
    R, t = still(4)
    obs, _ = scene(np.tile([[[0.0, 0, 5]]], (1, 4, 1)), R, t)
    with pytest.raises(InputError, match="cameras cover 2 frames"):
        associate(obs, AssociateParams(), Cameras(R[:2], t[:2]))
    obs.frame = obs.frame[::-1].copy()
    with pytest.raises(InputError, match="sorted by frame"):
        associate(obs)


# --------------------------------------------------------------------------------------------
# Tracking metrics
# --------------------------------------------------------------------------------------------


def boxes_at(xs):
    return np.array([[x - 20, 100, x + 20, 300] for x in xs], float)


def test_tracking_metrics_on_a_swap():
    # two people, four frames; the tracks swap them from frame 2 on
    gt = np.stack([boxes_at([100] * 4), boxes_at([300] * 4)])
    valid = np.ones((2, 4), bool)
    tracks = np.stack([boxes_at([100, 100, 300, 300]), boxes_at([300, 300, 100, 100])])
    m = tracking_metrics(gt, valid, tracks, np.ones((2, 4), bool))
    assert m["num_switches"] == 2
    assert m["mota"] == pytest.approx(1 - 2 / 8)  # no miss, no false positive, two switches over 8 objects
    assert m["idf1"] == pytest.approx(0.5)  # each track is right on half of its frames
    assert m["num_matches"] + m["num_switches"] == 8  # motmetrics counts a switching match apart


def test_tracking_metrics_misses_and_false_positives():
    gt = boxes_at([100, 100, 100])[None]
    tracks = np.stack([boxes_at([100, 100, 100]), boxes_at([500, 500, 500])])
    present = np.array([[True, False, True], [False, False, True]])
    m = tracking_metrics(gt, np.ones((1, 3), bool), tracks, present)
    assert (m["num_misses"], m["num_false_positives"], m["num_switches"]) == (1, 1, 0)
    assert m["mota"] == pytest.approx(1 - 2 / 3)
    assert m["idf1"] == pytest.approx(2 * 2 / (3 + 3))  # IDTP 2 over 3 ground-truth and 3 predicted boxes
    with pytest.raises(InputError, match="frames"):
        tracking_metrics(gt, np.ones((1, 3), bool), tracks[:, :2], present[:, :2])
