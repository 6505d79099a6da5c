"""The ground plane from SfM points (slahmr.cameras.ground) on synthetic point sets."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from slahmr.cameras.ground import (
    camera_up,
    chunk_ground,
    fit_ground,
    fit_plane,
    people_up,
    read_ground,
)
from slahmr.config import step_params
from slahmr.geometry import camera_centers
from slahmr.optim.ground import alpha_per_frame, ground_from_cameras

P = step_params("cameras")["ground"]
# the SfM world of the tests: an arbitrary rotation and scale of a metric z-up world
Q = Rotation.from_euler("xyz", [100, 20, -35], degrees=True).as_matrix()  # metric -> SfM rotation
ALPHA = 3.7  # metres per SfM unit
UP = Q @ np.array([0.0, 0.0, 1.0])


def to_sfm(X):
    return (np.asarray(X) @ Q.T) / ALPHA


def floor(rng, n, z=0.0, half=5.0, noise=0.005):
    return np.c_[rng.uniform(-half, half, (n, 2)), z + rng.normal(0, noise, n)]


def walls(rng, n):
    """Four walls 4 m high around a 10 x 10 m room."""
    out = []
    for k in range(4):
        u = rng.uniform(-5, 5, n // 4)
        h = rng.uniform(0, 4, n // 4)
        side = 5.0 if k % 2 else -5.0
        out.append(np.c_[np.full_like(u, side), u, h] if k < 2 else np.c_[u, np.full_like(u, side), h])
    return np.concatenate(out)


def box(rng, n, centre, size, top):
    """A box standing on the floor: its top (n/2 points) and its four sides."""
    cx, cy = centre
    t = np.c_[rng.uniform(cx - size / 2, cx + size / 2, n // 2), rng.uniform(cy - size / 2, cy + size / 2, n // 2), np.full(n // 2, top)]
    s = rng.uniform(-size / 2, size / 2, n // 2)
    h = rng.uniform(0, top, n // 2)
    side = np.where(rng.random(n // 2) < 0.5, -size / 2, size / 2)
    sides = np.c_[cx + np.where(rng.random(n // 2) < 0.5, side, s), cy + np.where(rng.random(n // 2) < 0.5, s, side), h]
    return np.concatenate([t, sides])


def cameras(n=20, height=1.6):
    """A walk along x at ``height``, looking along +y with a slight down tilt: world-to-camera in the SfM world."""
    C = np.c_[np.linspace(-2, 2, n), np.full(n, -3.0), np.full(n, height)]
    c2w = Rotation.from_euler("x", -100, degrees=True).as_matrix()  # OpenCV camera: z forward along +y, y down
    R_m = np.tile(c2w.T, (n, 1, 1))  # world-to-camera, metric world
    R = R_m @ Q.T  # SfM world: X_m = Q^T X_s (up to scale)
    C_s = to_sfm(C)
    t = -np.einsum("nij,nj->ni", R, C_s)
    return R, t


def test_fit_plane_recovers_a_tilted_plane():
    rng = np.random.default_rng(0)
    X = to_sfm(floor(rng, 200, z=0.3, noise=0.0))
    n, d = fit_plane(X)
    n, d = (n, d) if n @ UP > 0 else (-n, -d)
    np.testing.assert_allclose(n, UP, atol=1e-9)
    assert d == pytest.approx(0.3 / ALPHA, abs=1e-9)


def test_floor_found_among_walls_boxes_and_clutter():
    rng = np.random.default_rng(1)
    X = np.concatenate([floor(rng, 1500), walls(rng, 1200), box(rng, 300, (1.0, 2.0), 1.0, 0.8), box(rng, 300, (-2.0, 1.0), 0.6, 1.2),
                        rng.uniform([-5, -5, 0], [5, 5, 4], (400, 3))])
    R, t = cameras()
    up = Rotation.from_rotvec(0.05 * np.array([1.0, -1.0, 0.0])).apply(UP)  # the people's up, 4 deg off (pelvis tilt)
    fit = fit_ground(to_sfm(X), camera_centers(R, t), up, "tracks", P, seed=0)
    assert fit.status == "found", fit.reason
    g = fit.ground
    assert np.degrees(np.arccos(g.normal @ UP)) < 0.5
    assert g.offset == pytest.approx(0.0, abs=0.01 / ALPHA)
    np.testing.assert_allclose(g.camera_heights(R, t), 1.6 / ALPHA, rtol=0.01)
    assert g.inliers >= 1400 and g.rms < 0.01 / ALPHA and g.up_source == "tracks"
    assert g.up_angle_deg == pytest.approx(np.degrees(0.05 * np.sqrt(2)), abs=0.5)


def test_a_box_top_with_more_points_than_the_visible_floor_is_not_the_ground():
    rng = np.random.default_rng(2)
    X = np.concatenate([floor(rng, 500), box(rng, 1600, (0.0, 2.0), 2.0, 0.7), walls(rng, 400)])  # top: 800 points
    R, t = cameras()
    fit = fit_ground(to_sfm(X), camera_centers(R, t), UP, "tracks", P, seed=0)
    assert fit.status == "found", fit.reason
    assert fit.ground.offset == pytest.approx(0.0, abs=0.01 / ALPHA)  # the floor, not the top at 0.7 m
    assert any(abs(pl["offset"] - 0.7 / ALPHA) < 0.01 / ALPHA for pl in fit.planes)  # the top was seen and passed over


def test_walls_and_clutter_without_a_floor_give_no_ground():
    rng = np.random.default_rng(3)
    R, t = cameras()
    X = np.concatenate([walls(rng, 2000), rng.uniform([-5, -5, 0], [5, 5, 4], (600, 3))])
    fit = fit_ground(to_sfm(X), camera_centers(R, t), UP, "tracks", P, seed=0)
    assert fit.status == "none" and fit.ground is None
    assert "no ground plane" in fit.reason
    clutter = rng.uniform([-5, -5, 0], [5, 5, 4], (3000, 3))
    fit = fit_ground(to_sfm(clutter), camera_centers(R, t), UP, "tracks", P, seed=0)
    assert fit.status == "none" and "no ground plane" in fit.reason
    assert fit.planes and all(pl["contrast"] < P["min_contrast"] for pl in fit.planes)  # slabs of clutter, not planes


def test_a_ceiling_above_the_cameras_and_too_few_points_give_no_ground():
    rng = np.random.default_rng(4)
    R, t = cameras()
    fit = fit_ground(to_sfm(floor(rng, 1000, z=3.0)), camera_centers(R, t), UP, "tracks", P, seed=0)
    assert fit.status == "none" and "not below every camera" in fit.reason
    fit = fit_ground(to_sfm(floor(rng, 20)), camera_centers(R, t), UP, "tracks", P, seed=0)
    assert fit.status == "none" and "too few scene points" in fit.reason


def test_a_floor_tilted_beyond_the_up_tolerance_is_refused():
    rng = np.random.default_rng(5)
    R, t = cameras()
    tilt = Rotation.from_euler("x", 40, degrees=True).as_matrix()
    X = floor(rng, 1000) @ tilt.T + [0, 0, -0.5]
    fit = fit_ground(to_sfm(X), camera_centers(R, t), UP, "tracks", P, seed=0)
    assert fit.status == "none"
    fit = fit_ground(to_sfm(X), camera_centers(R, t), UP, "cameras", P, seed=0)  # the cameras' up: 45 deg tolerance
    assert fit.status == "found" and fit.ground.up_angle_deg == pytest.approx(40, abs=0.5)


def test_fit_is_deterministic_for_a_seed():
    rng = np.random.default_rng(6)
    X = to_sfm(np.concatenate([floor(rng, 800), walls(rng, 800)]))
    R, t = cameras()
    a = fit_ground(X, camera_centers(R, t), UP, "tracks", P, seed=3)
    b = fit_ground(X, camera_centers(R, t), UP, "tracks", P, seed=3)
    assert np.array_equal(a.ground.normal, b.ground.normal) and a.ground.offset == b.ground.offset


def test_people_and_camera_up():
    R, _ = cameras(5)
    # standing people: body +y is world up; camera-frame root rotation = R_w2c @ (body-to-world)
    yaw = Rotation.from_euler("z", [[10], [80], [200]], degrees=True).as_matrix()
    body_to_world = Q @ np.einsum("bij,jk->bik", yaw, Rotation.from_euler("x", 90, degrees=True).as_matrix())  # body y -> world z
    root = np.einsum("tij,bjk->btik", R, body_to_world)
    det = np.ones((3, 5), bool)
    det[1, :3] = False
    up, spread, n = people_up(R, root, det)
    np.testing.assert_allclose(up, UP, atol=1e-9)
    assert spread == pytest.approx(0, abs=1e-4) and n == 12
    assert people_up(R, root, np.zeros((3, 5), bool))[0] is None
    assert np.degrees(np.arccos(camera_up(R) @ UP)) == pytest.approx(10, abs=1e-6)  # the cameras look 10 deg down


def test_chunk_ground_refuses_unset_root_orientations_and_reports_no_points():
    rng = np.random.default_rng(7)
    R, t = cameras()
    X = to_sfm(np.concatenate([floor(rng, 800), walls(rng, 400)]))
    zeros = np.tile(np.eye(3), (2, len(R), 1, 1))  # root orientation 0: people upside down in an OpenCV camera
    a = chunk_ground(X, np.full(len(X), 5), np.full(len(X), 0.5), np.full(len(X), 5.0), R, t, P, 0, zeros, np.ones((2, len(R)), bool))
    assert a["status"] == "found" and a["up_source"] == "cameras" and "unset" in a["up_note"]
    a = chunk_ground(X, np.full(len(X), 2), np.full(len(X), 0.5), np.full(len(X), 5.0), R, t, P)  # every track too short
    assert a["status"] == "none" and "too few" in a["reason"]
    a = chunk_ground(X, np.full(len(X), 5), np.full(len(X), 0.5), np.full(len(X), 0.3), R, t, P)  # depths uncertain
    assert a["status"] == "none" and "too few" in a["reason"]
    a = chunk_ground(np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0), R, t, P)
    assert a["status"] == "none" and "no SfM model" in a["reason"]


class _Art:
    def __init__(self, ground):
        self.attrs = {"ground": ground}


def test_closed_form_scale_from_feet_on_the_ground():
    """Feet on the metric floor seen from the SfM cameras give back α (within 1 % with 1 cm foot noise)."""
    rng = np.random.default_rng(8)
    R, t = cameras()
    X = to_sfm(np.concatenate([floor(rng, 1500), walls(rng, 600)]))
    attr = chunk_ground(X, np.full(len(X), 4), np.full(len(X), 0.3), np.full(len(X), 4.0), R, t, P)
    assert read_ground(_Art(attr)) is not None
    feet_world = np.c_[rng.uniform(-2, 2, (len(R), 2)) + [0, 1.5], np.abs(rng.normal(0, 0.01, len(R)))]  # metric, on the floor
    x_cam = np.einsum("tij,tj->ti", R, to_sfm(feet_world) * ALPHA) + ALPHA * t  # x_c = R X_m + α t
    plane, why = ground_from_cameras(_Art(attr))
    assert why == ""
    n, d = plane.tensors(torch.float64)
    rel = torch.as_tensor(np.einsum("tji,tj->ti", R, x_cam))[None]  # Rᵀ x_c
    alpha = alpha_per_frame(rel, torch.as_tensor(camera_centers(R, t)), n, d, sole=0.0).numpy()
    assert np.median(alpha) == pytest.approx(ALPHA, rel=0.01)
    assert read_ground(_Art({"status": "none", "reason": "x"})) is None
