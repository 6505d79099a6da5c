"""The synthetic scene renderer and the camera trajectories."""

import numpy as np
import pytest
import torch

from conftest import SHARED
from slahmr import InputError
from slahmr.geometry import project
from slahmr.synth.scene import Quad, Texture, box_quads, make_scene, render, texture_image
from slahmr.synth.sequence import make_standins, standin_boxes
from slahmr.synth.trajectories import (
    TRAJECTORIES,
    c2w_to_w2c,
    centers_of,
    load_tum,
    look_at_c2w,
    make_trajectory,
    path_length,
    tum_trajectory,
    ypr_to_c2w,
)

K = np.array([250.0, 250.0, 160.0, 120.0])
W, H = 320, 240


def _gradient_texture(w=400, h=300) -> Texture:
    """R = column, G = row (scaled to 0..255), B constant: the texel is readable from the colour."""
    x = np.linspace(0, 255, w)[None, :].repeat(h, 0)
    y = np.linspace(0, 255, h)[:, None].repeat(w, 1)
    return Texture.from_image(np.stack([x, y, np.full_like(x, 90)], -1).astype(np.uint8))


def _camera(center, target):
    R_c2w = look_at_c2w(np.array([center], float), np.array([target], float))
    R, t = c2w_to_w2c(R_c2w, np.array([center], float))
    return R[0], t[0]


def _proj(R, t, X):
    xc = X @ R.T + t
    return project(torch.from_numpy(xc), torch.from_numpy(K)).numpy(), xc[:, 2]


def test_projected_points_land_where_the_texture_says_and_depth_is_right():
    tex = _gradient_texture()
    wall = Quad([-2.0, 5.0, 3.0], [4.0, 0, 0], [0, 0, -3.0], tex, name="wall")  # faces -y
    floor = Quad([-2.0, 5.0, 0.0], [4.0, 0, 0], [0, -6.0, 0], tex, name="floor")  # faces +z
    R, t = _camera([0.3, -1.0, 1.4], [0.0, 4.0, 1.0])
    img, depth, ids = render([wall, floor], K, R, t, W, H, return_ids=True)
    rng = np.random.default_rng(0)
    checked = 0
    for qi, q in enumerate((wall, floor)):
        ab = rng.uniform(0.1, 0.9, size=(200, 2))
        X = q.point(ab[:, 0], ab[:, 1])
        uv, z = _proj(R, t, X)
        px = np.floor(uv).astype(int)
        inside = (px[:, 0] >= 1) & (px[:, 0] < W - 1) & (px[:, 1] >= 1) & (px[:, 1] < H - 1) & (z > 0)
        for (u, v), (a, b), zz in zip(px[inside], ab[inside], z[inside]):
            if ids[v, u] != qi:
                continue  # hidden by the other quad
            r, g, _ = img[v, u].astype(float)
            # the pixel centre is within half a pixel of the projected point; the texture is smooth
            assert abs(r - 255 * a) < 6 and abs(g - 255 * b) < 6, (qi, a, b, r, g)
            assert depth[v, u] == pytest.approx(zz, rel=0.02)
            checked += 1
    assert checked > 150


def test_depth_is_exact_on_a_fronto_parallel_plane_and_sky_is_infinite():
    tex = _gradient_texture()
    wall = Quad([-5.0, 4.0, 5.0], [10.0, 0, 0], [0, 0, -5.0], tex)
    R, t = _camera([0.0, 0.0, 2.5], [0.0, 4.0, 2.5])  # looking along +y at the wall 4 m away
    img, depth = render([wall], K, R, t, W, H)
    hit = np.isfinite(depth)
    assert hit.mean() > 0.9
    np.testing.assert_allclose(depth[hit], 4.0, rtol=1e-5)
    # the wall's top edge (z = 5) is 2.5 m above the eye: row cy - f * 2.5 / 4 = 120 - 156 < 0 -> all rows hit;
    # looking up from below the bottom edge z = 0 -> rows below cy + f * 2.5 / 4 = 276 > H: all hit too
    back = [Quad([-5.0, 4.0, 5.0], [0, 0, -5.0], [10.0, 0, 0], tex)]  # same plane, facing away: culled
    _, d2 = render(back, K, R, t, W, H)
    assert np.isinf(d2).all()


def test_box_faces_point_outwards_and_the_scene_is_seeded():
    rng = np.random.default_rng(0)
    box = box_quads((1.0, 2.0), (1.0, 2.0, 0.5), rng, px_per_m=20)
    c = np.array([1.0, 2.0, 0.25])
    for q in box:
        mid = q.point(0.5, 0.5)
        assert float(q.normal @ (mid - c)) > 0, q.name
    a = texture_image(np.random.default_rng(3), 64, 48)
    b = texture_image(np.random.default_rng(3), 64, 48)
    c2 = texture_image(np.random.default_rng(4), 64, 48)
    assert np.array_equal(a, b) and not np.array_equal(a, c2)
    low = texture_image(np.random.default_rng(3), 64, 48, "low")
    assert low.std() < a.std() / 3


def test_scene_render_is_textured_everywhere_from_the_trajectories():
    scene = make_scene(0)
    for name in ("walk", "orbit", "pan"):
        R, t = make_trajectory(name, 5)
        img, depth = render(scene, K, R[2], t[2], W, H)
        assert np.isfinite(depth).mean() > 0.7  # walls are 5 m high: some sky
        assert img.std() > 20  # rich texture
        assert depth[np.isfinite(depth)].min() > 0.3


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_trajectories_are_rigid_cameras(name):
    R, t = make_trajectory(name, 60, fps=30.0, seed=1)
    assert R.shape == (60, 3, 3) and t.shape == (60, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    R2, t2 = make_trajectory(name, 60, fps=30.0, seed=1)
    assert np.array_equal(R, R2) and np.array_equal(t, t2)


def test_trajectory_motion_matches_its_description():
    R, t = make_trajectory("walk", 91)  # 3 s at 30 fps, 1 m/s
    assert path_length(R, t) == pytest.approx(3.0, rel=0.1)
    C = centers_of(R, t)
    assert 1.5 < C[:, 2].min() and C[:, 2].max() < 1.7  # head height with bob
    R, t = make_trajectory("pan", 30)
    assert np.ptp(centers_of(R, t), axis=0).max() < 1e-12  # pure rotation
    R, t = make_trajectory("orbit", 30)
    d = np.linalg.norm(centers_of(R, t)[:, :2] - np.array([0.0, 5.0]), axis=1)
    np.testing.assert_allclose(d, 4.0, atol=1e-9)
    fwd = R[:, 2, :]  # optical axis in the world = third row of world-to-camera R
    to_target = np.array([0.0, 5.0, 0.5]) - centers_of(R, t)
    cosang = (fwd * to_target).sum(1) / np.linalg.norm(to_target, axis=1)
    np.testing.assert_allclose(cosang, 1.0, atol=1e-9)
    R, t = make_trajectory("near_static", 60)
    assert path_length(R, t) < 0.05 and np.ptp(centers_of(R, t), axis=0).max() < 0.01
    R, t = make_trajectory("static", 10)
    assert path_length(R, t) == 0.0


def _write_tum(path, rows):
    lines = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
    lines += [" ".join(f"{v:.6f}" for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def test_tum_replay_resamples_by_timestamp_with_slerp(tmp_path):
    from scipy.spatial.transform import Rotation

    # a level camera panning left at 90 deg/s while moving 1 m/s along world x, at 10 Hz (+ a duplicate row)
    t0 = 1305031098.0
    rows = []
    for k in range(21):
        ts = t0 + 0.1 * k
        q = Rotation.from_matrix(ypr_to_c2w(np.radians(9.0 * k), 0.0, 0.0)[0]).as_quat()  # x, y, z, w
        rows.append([ts, 0.1 * k, 0.0, 1.5, *q])
    rows.insert(5, list(rows[4]))  # repeated timestamp
    p = tmp_path / "groundtruth.txt"
    _write_tum(p, rows)
    times, C, Rw = load_tum(p)
    assert len(times) == 21
    # resample at 30 fps without re-placement: compare the relative motion
    R, t = tum_trajectory(p, 31, fps=30.0, keep_gravity=False, position=(0.0, 0.0, 0.0), heading_deg=0.0)
    Cc = centers_of(R, t)
    assert path_length(R, t) == pytest.approx(1.0, abs=1e-6)  # 1 s at 1 m/s
    rel = np.einsum("ji,tjk->tik", R[0], R)  # R_0^T R_k: rotation of camera k relative to camera 0 (w2c)
    ang = np.degrees(np.linalg.norm(Rotation.from_matrix(rel).as_rotvec(), axis=1))
    np.testing.assert_allclose(ang, 3.0 * np.arange(31), atol=1e-3)  # 90 deg/s, linear in time (slerp)
    # float64 epoch timestamps resolve ~2e-7 s: positions agree to that
    np.testing.assert_allclose(np.linalg.norm(Cc - Cc[0], axis=1), np.arange(31) / 30.0, atol=1e-6)
    # with gravity kept, the first camera sits where asked and looks along the heading
    R, t = tum_trajectory(p, 10, position=(1.0, 2.0, None), heading_deg=90.0)
    c0 = centers_of(R, t)[0]
    np.testing.assert_allclose(c0, [1.0, 2.0, 1.5], atol=1e-9)  # recorded height kept
    f = R[0][2]
    assert np.degrees(np.arctan2(-f[0], f[1])) == pytest.approx(90.0, abs=1e-6)


def test_tum_replay_refuses_gaps_and_short_files(tmp_path):
    rows = [[100.0 + 0.01 * k, 0, 0, 0, 0, 0, 0, 1] for k in range(50)]
    rows += [[101.0 + 0.01 * k, 0, 0, 0, 0, 0, 0, 1] for k in range(50)]  # 0.5 s gap at 0.49 s
    p = tmp_path / "gt.txt"
    _write_tum(p, rows)
    with pytest.raises(InputError, match="gap"):
        tum_trajectory(p, 30)
    tum_trajectory(p, 10, start_s=1.0)  # after the gap it is fine
    with pytest.raises(InputError, match="lasts"):
        tum_trajectory(p, 100)
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n")
    with pytest.raises(InputError, match="8 numbers"):
        load_tum(bad)


@pytest.mark.shared
@pytest.mark.skipif(not (SHARED / "cameras" / "tum-rgbd").is_dir(), reason="needs ../shared/cameras/tum-rgbd")
def test_tum_replay_of_the_shared_recordings():
    root = SHARED / "cameras" / "tum-rgbd"
    R, t = tum_trajectory(root / "freiburg1_xyz-groundtruth.txt", 90, start_s=2.0)
    assert 0.3 < path_length(R, t) < 3.0
    C = centers_of(R, t)
    assert 1.0 < C[:, 2].min() and C[:, 2].max() < 2.0  # a handheld camera at desk height
    with pytest.raises(InputError, match="gap"):  # fr2_desk: 2 s gaps at 25.4 and 27.3 s, a 12 s dropout at 31.7 s
        tum_trajectory(root / "fr2_desk_groundtruth.txt", 300, start_s=25.0)


def test_standin_boxes_follow_the_billboards():
    rng = np.random.default_rng(0)
    st = make_standins(rng, [((0.0, 4.0), (0.5, 0.0))])
    R, t = make_trajectory("static", 20, center=(0.0, 0.0, 1.5), yaw_deg=0.0, pitch_deg=0.0)
    boxes, vis = standin_boxes(st, K, R, t, 30.0, W, H)
    assert (vis == 1).all()
    cx = boxes[0, :, [0, 2]].mean(0)
    assert np.all(np.diff(cx) > 0)  # walking to the right (+x) in the image
    # width 0.55 m at 4 m: 250 * 0.55 / 4 ≈ 34 px
    assert np.median(boxes[0, :, 2] - boxes[0, :, 0]) == pytest.approx(250 * 0.55 / 4, rel=0.1)
    img, depth, ids = render([], K, R[0], t[0], W, H, extra=[st[0].quad(0.0, centers_of(R, t)[0])], return_ids=True)
    ys, xs = np.nonzero(ids == 0)
    assert abs(xs.min() - boxes[0, 0, 0]) <= 1.5 and abs(xs.max() + 1 - boxes[0, 0, 2]) <= 1.5
