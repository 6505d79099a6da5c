"""The open front end: anchors, ROIs, NMS, layouts, placement, people on real photographs, the detect step."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("ai_edge_litert")

from slahmr import ArtifactError, ConfigError, InputError
from slahmr.body.skeleton import COCO17, SMPL_JOINTS
from slahmr.frontend import detector as D
from slahmr.frontend import roi as R
from slahmr.frontend.bodies import camera_root
from slahmr.frontend.layout import BLAZEPOSE33, smpl_targets, to_coco17
from slahmr.frontend.people import (
    FULL_FRAME,
    TILE,
    TRACKED,
    DetectParams,
    Models,
    people_in_frame,
)

DATA = Path(__file__).parent / "data" / "frontend"


@pytest.fixture(scope="module")
def models():
    return Models.load(DetectParams())


def rgb(name: str) -> np.ndarray:
    return np.ascontiguousarray(cv2.imread(str(DATA / name))[..., ::-1])


def hips(people) -> np.ndarray:
    """(P, 2) mid-hip pixel of each person, sorted by x."""
    h = np.array([q.lm.points[[23, 24], :2].mean(0) for q in people])
    return h[np.argsort(h[:, 0])]


# --------------------------------------------------------------------------------------------
# Geometry and decoding
# --------------------------------------------------------------------------------------------


def test_ssd_anchors_follow_the_published_layout():
    a = D.ssd_anchors()
    assert a.shape == (2254, 2) == (28 * 28 * 2 + 14 * 14 * 2 + 7 * 7 * 6, 2)
    np.testing.assert_allclose(a[0], [0.5 / 28, 0.5 / 28])
    np.testing.assert_allclose(a[1], a[0])  # two anchors per cell of the stride-8 layer
    np.testing.assert_allclose(a[2], [1.5 / 28, 0.5 / 28])  # x runs fastest
    np.testing.assert_allclose(a[1568], [0.5 / 14, 0.5 / 14])  # the stride-16 layer
    np.testing.assert_allclose(a[1960:1966], np.tile([0.5 / 7, 0.5 / 7], (6, 1)))  # three stride-32 layers share cells
    np.testing.assert_allclose(a[-1], [6.5 / 7, 6.5 / 7])


def test_decode_and_weighted_nms():
    raw = np.zeros((2254, 12))
    logits = np.full(2254, -10.0)
    logits[[0, 1]] = [3.0, 1.0]  # two anchors of one cell: one group
    raw[0, :4] = [1.0, 0.0, 10.0, 10.0]
    raw[1, :4] = [3.0, 0.0, 10.0, 10.0]
    raw[0, 4:6] = [0.0, 5.0]
    raw[1, 4:6] = [0.0, 7.0]
    logits[2253] = 2.0  # a far one stays on its own
    raw[2253, :4] = [0, 0, 20, 20]
    boxes, kp, scores = D.decode(raw, logits, 0.5)
    assert len(scores) == 3
    b, k, s = D.weighted_nms(boxes, kp, scores, 0.3)
    assert len(s) == 2 and s[0] == pytest.approx(1 / (1 + np.exp(-3.0)))
    w = np.array([1 / (1 + np.exp(-3.0)), 1 / (1 + np.exp(-1.0))])
    c = 0.5 / 28 * 224
    np.testing.assert_allclose(b[0, 0], c + (w @ [1.0, 3.0]) / w.sum() - 5.0)
    np.testing.assert_allclose(k[0, 0], [c, c + (w @ [5.0, 7.0]) / w.sum()])
    np.testing.assert_allclose(b[1], [6.5 / 7 * 224 - 10, 6.5 / 7 * 224 - 10, 6.5 / 7 * 224 + 10, 6.5 / 7 * 224 + 10])


def test_roi_from_points_turns_the_hip_to_shoulder_line_up():
    upright = R.roi_from_points(np.array([100.0, 200.0]), np.array([100.0, 150.0]), 1.25)
    np.testing.assert_allclose(upright, [100, 200, 125, 0])
    lying = R.roi_from_points(np.array([100.0, 200.0]), np.array([150.0, 200.0]), 1.0)
    np.testing.assert_allclose(lying, [100, 200, 100, np.pi / 2])
    # in the crop of the lying ROI, the scale point is straight above the centre, on the top edge (side = 2 x distance)
    A = np.linalg.inv(R.crop_to_frame(lying, 256))
    top = A[:2, :2] @ [150.0, 200.0] + A[:2, 2]
    np.testing.assert_allclose(top, [128, 0], atol=1e-9)


def test_crop_and_back_agree_pixel_for_pixel():
    img = np.zeros((300, 400, 3), np.uint8)
    img[120, 250] = 255
    roi = np.array([240.0, 130.0, 128.0, 0.3])
    c = R.crop(img, roi, 128)
    v, u = np.unravel_index(c[..., 0].argmax(), c.shape[:2])
    x, y = R.to_frame(np.array([u + 0.5, v + 0.5]), roi, 128)
    assert abs(x - 250.5) <= 1.0 and abs(y - 120.5) <= 1.0
    letter = R.crop(img, R.frame_roi(400, 300), 224)  # the letterbox: black bands above and below
    assert letter.shape == (224, 224, 3) and letter[:20].max() == 0


def test_heatmap_refinement_moves_to_the_peak():
    from slahmr.frontend.landmarks import refine_from_heatmaps

    hm = np.full((64, 64, 3), -20.0)
    yy, xx = np.mgrid[:64, :64]
    hm[..., 0] = 8.0 - ((xx - 20) ** 2 + (yy - 30) ** 2)  # a peak at cell (20, 30): its centre is 20.5 x 4 px
    hm[..., 2] = -1.0  # below 0.5 everywhere: not refined
    xy = np.array([[81.0, 121.0], [10.0, 10.0], [200.0, 100.0]])  # the first in the peak's cell, off its centre
    out = refine_from_heatmaps(xy, hm)
    np.testing.assert_allclose(out[0], [20.5 * 4, 30.5 * 4], atol=1e-6)
    np.testing.assert_allclose(out[1:], xy[1:])


def test_tiles_cover_the_frame_with_overlap():
    t = R.tile_rois(640, 427, 0.6, 0.3)
    side = 0.6 * 427
    assert np.allclose(t[:, 2], side) and len(t) == 4 * 2
    xs = np.unique(t[:, 0])
    assert xs[0] - side / 2 == pytest.approx(0) and xs[-1] + side / 2 == pytest.approx(640)
    assert (np.diff(xs) <= side * 0.7 + 1e-9).all()
    assert len(R.tile_rois(640, 427, 0.0, 0.3)) == 0


# --------------------------------------------------------------------------------------------
# Layouts and placement
# --------------------------------------------------------------------------------------------


def test_keypoint_mapping_by_name():
    pts = np.zeros((33, 5))
    pts[:, 0] = np.arange(33)
    pts[:, 3] = np.linspace(0, 1, 33)
    kp = to_coco17(pts)
    assert kp.shape == (17, 3)
    assert [BLAZEPOSE33[int(i)] for i in kp[:, 0]] == list(COCO17)
    np.testing.assert_allclose(kp[:, 2], pts[kp[:, 0].astype(int), 3])  # confidence = visibility
    assert kp[COCO17.index("left_eye"), 0] == 2 and kp[COCO17.index("right_hip"), 0] == 24


def test_smpl_targets_place_direct_joints_and_the_spine():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(4, 33, 3))
    rest = np.zeros((22, 3))
    rest[:, 1] = np.linspace(0, 1, 22)  # any monotone spine
    X, kinds = smpl_targets(w, rest)
    J = SMPL_JOINTS.index
    np.testing.assert_allclose(X[:, J("left_knee")], w[:, BLAZEPOSE33.index("left_knee")])
    np.testing.assert_allclose(X[:, J("head")], 0.5 * (w[:, 7] + w[:, 8]))
    np.testing.assert_allclose(X[:, J("right_foot")], 0.5 * (w[:, 30] + w[:, 32]))
    hip, sho = 0.5 * (w[:, 23] + w[:, 24]), 0.5 * (w[:, 11] + w[:, 12])
    for n in ("pelvis", "spine1", "spine2", "spine3"):  # on the hip -> shoulder segment
        d = X[:, J(n)] - hip
        s = (d * (sho - hip)).sum(-1) / ((sho - hip) ** 2).sum(-1)
        np.testing.assert_allclose(d, s[:, None] * (sho - hip), atol=1e-9)
    assert kinds[J("left_collar")] == 0 and kinds[J("left_wrist")] == 1 and kinds[J("spine2")] == 2


def test_camera_root_recovers_a_known_translation():
    rng = np.random.default_rng(1)
    X = rng.uniform(-0.5, 0.5, (2, 33, 3)) * [1, 3, 0.5]
    t = np.array([[0.4, -0.2, 4.0], [-1.0, 0.3, 7.5]])
    f, c = 600.0, (320.0, 240.0)
    P = X + t[:, None]
    uv = f * P[..., :2] / P[..., 2:] + c
    vis = np.ones((2, 33))
    vis[:, :5] = 0.1  # low-visibility points do not place the body
    uv[:, :5] += 40.0
    est, rms = camera_root(X, uv, vis, f, c)
    np.testing.assert_allclose(est, t, atol=1e-6)
    assert (rms < 1e-3).all()


def test_detect_params_reject_unknown_keys():
    with pytest.raises(ConfigError, match="unknown detect parameters"):
        DetectParams.from_dict({"tile_size": 3})
    with pytest.raises(ConfigError, match="detect_every"):
        DetectParams.from_dict({"detect_every": 0})


# --------------------------------------------------------------------------------------------
# People on photographs
# --------------------------------------------------------------------------------------------


def test_soccer_two_of_two(models):
    for tf in (0.0, 0.6):
        people, ran = people_in_frame(rgb("soccer.jpg"), [], True, models, DetectParams(track=False, tile_frac=tf))
        assert ran and len(people) == 2
        np.testing.assert_allclose(hips(people), [[225, 145], [405, 202]], atol=15)
    front = max(people, key=lambda q: q.lm.points[:33, 1].max())
    kp = to_coco17(front.lm.points)
    assert (kp[:, 2] > 0.5).sum() >= 15  # a fully visible player
    assert kp[COCO17.index("left_ankle"), 1] > kp[COCO17.index("left_knee"), 1] > kp[COCO17.index("left_hip"), 1]
    mask = front.grid_mask > 0.5
    r, c = (int(v * 320 / 600) for v in front.lm.points[[11, 12, 23, 24], :2].mean(0)[::-1])
    assert mask[r, c] and 0.02 < mask.mean() < 0.3  # the torso is inside the person's mask


def test_surf_five_of_five_with_tiles(models):
    img = rgb("surf.jpg")
    whole, _ = people_in_frame(img, [], True, models, DetectParams(track=False, tile_frac=0.0))
    tiled, _ = people_in_frame(img, [], True, models, DetectParams(track=False))
    assert len(whole) < 5  # the face-driven detector misses the small, crouched children on the whole frame
    assert len(tiled) == 5
    np.testing.assert_allclose(hips(tiled), [[131, 368], [202, 375], [368, 367], [401, 253], [533, 348]], atol=15)
    assert {q.source for q in tiled} <= {FULL_FRAME, TILE} and TILE in {q.source for q in tiled}


def test_astronaut_is_one_person(models):
    from skimage import data

    people, _ = people_in_frame(np.ascontiguousarray(data.astronaut()), [], True, models, DetectParams(track=False))
    assert len(people) == 1
    kp = to_coco17(people[0].lm.points)
    nose, l_sh, r_sh = kp[0], kp[5], kp[6]
    assert nose[1] < l_sh[1] and r_sh[0] < l_sh[0]  # facing the camera: her left shoulder on the image's right


def test_recrop_keeps_the_people_and_skips_the_detector(models):
    img = rgb("soccer.jpg")
    p = DetectParams()
    first, _ = people_in_frame(img, [], True, models, p)
    shifted = np.ascontiguousarray(np.roll(img, 6, axis=1))
    second, ran = people_in_frame(shifted, first, False, models, p)
    assert not ran and len(second) == 2 and {q.source for q in second} == {TRACKED}
    for q in second:
        np.testing.assert_allclose(q.lm.points[23:25, :2].mean(0), first[q.parent].lm.points[23:25, :2].mean(0) + [6, 0], atol=6)


# --------------------------------------------------------------------------------------------
# The detect step and its artifact
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def soccer_clip(tmp_path_factory):
    """frames.h5 of 4 frames (the soccer photograph panned by 5 px per frame) and its detections.h5."""
    from slahmr.frames import extract_frames

    root = tmp_path_factory.mktemp("clip")
    img = cv2.imread(str(DATA / "soccer.jpg"))
    (root / "src").mkdir()
    for i in range(4):
        cv2.imwrite(str(root / "src" / f"{i:06d}.png"), np.roll(img, 5 * i, axis=1))
    extract_frames(root / "src", root / "frames.h5")
    from slahmr.frontend.detect import detect

    detect(root / "frames.h5", root / "detections.h5", {"detect_every": 10})
    return root


def test_detect_step_writes_rows_masks_and_links(soccer_clip):
    from slahmr.frontend.schema import frame_rows, read_detections

    art = read_detections(soccer_clip / "detections.h5")
    assert art.dims["D"] == 8 and art.dims["N"] == 4 and art.attrs["detector_frames"] == 1
    rows = frame_rows(art["frame"], 4)
    assert [len(r) for r in rows] == [2, 2, 2, 2]
    assert (art["source"][2:] == TRACKED).all() and (art["parent"][:2] == -1).all()
    for t in range(1, 4):
        assert set(art["parent"][rows[t]].tolist()) == set(rows[t - 1].tolist())
        labels = set(np.unique(art["masks"][t]).tolist())
        assert labels == {-1, 0, 1}  # the frame's two people
    assert art["masks"].shape == (4, 213, 320) and art.attrs["mask_scale"] == pytest.approx(320 / 600)
    kp = art["keypoints"]
    b = art["boxes"]
    inside = (kp[..., 0] >= b[:, None, 0]) & (kp[..., 0] <= b[:, None, 2]) & (kp[..., 1] >= b[:, None, 1]) & (kp[..., 1] <= b[:, None, 3])
    assert inside[kp[..., 2] > 0.5].all()
    assert (art["cam_root"][:, 2] > 1).all() and (art["reproj_px"] < 20).all()
    from slahmr.frontend.detect import detect

    again = detect(soccer_clip / "frames.h5", soccer_clip / "again.h5", {"detect_every": 10})
    assert again.content_digest == art.content_digest  # deterministic
    with pytest.raises(ArtifactError, match="expected a 'detections' artifact"):
        read_detections(soccer_clip / "frames.h5")


def test_associate_step_writes_tracks_and_keypoints(soccer_clip):
    from slahmr import artifacts
    from slahmr.frontend.tracks_out import associate_step

    tr, kp = associate_step(soccer_clip / "frames.h5", soccer_clip / "detections.h5", soccer_clip / "tracks.h5",
                            soccer_clip / "keypoints.h5", {"tracks": {"min_length": 2}})
    assert tr.dims == {"B": 2, "T": 4} and tr.attrs["source_format"] == "detect" and tr.attrs["has_params"]
    assert (tr["vis"] == 1).all()
    assert list(kp["track_ids"]) == list(tr["track_ids"])
    assert (kp["keypoints"][..., 2][kp["keypoints"][..., 2] > 0] >= 0.4).all()
    # the players face the camera, upright: root orientation near a half turn about x (OpenCV axes)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(tr["root_orient"].reshape(-1, 3)).as_matrix()
    assert (R[:, 1, 1] < -0.7).all()  # the body's up (+y) points up in the image (-y)
    # the placement: tracks.h5 holds a tracker's SMPL-convention parameters; on the body model the
    # hip centre projects near the detected mid-hip
    import torch

    from slahmr.body.factory import load_body_model

    model = load_body_model()
    mean = model.mean_shape().float().expand(4, -1)
    root, pose, transl = (torch.from_numpy(np.asarray(tr[k][0], np.float32)) for k in ("root_orient", "pose_body", "cam_trans"))
    r, p, pelvis = model.from_smpl(root, pose, transl + model.smpl_pelvis(torch.zeros(4, 10)))
    J = model.joints(r, p, pelvis - model.rest_joints(mean)[:, 0], mean).double().numpy()
    f = tr.attrs["focal"]
    hips = J[:, 1:3].mean(1)
    uv = f * hips[:, :2] / hips[:, 2:] + [300, 200]
    hip = 0.5 * (kp["keypoints"][0, :, 11, :2] + kp["keypoints"][0, :, 12, :2])
    assert np.linalg.norm(uv - hip, axis=-1).max() < 40
    assert artifacts.read(soccer_clip / "keypoints.h5", "keypoints").dims["B"] == 2


def test_cli_commands_and_a_clip_without_people(tmp_path, capsys):
    import argparse

    from slahmr import InputError
    from slahmr.frames import extract_frames
    from slahmr.frontend import cli

    (tmp_path / "src").mkdir()
    for i in range(3):
        cv2.imwrite(str(tmp_path / "src" / f"{i}.png"), np.full((120, 160, 3), 90 + 10 * i, np.uint8))
    extract_frames(tmp_path / "src", tmp_path / "frames.h5")
    p = argparse.ArgumentParser()
    cli.add_detect_arguments(p)
    args = p.parse_args([str(tmp_path / "frames.h5"), str(tmp_path / "det.h5"), "--detect-every", "2", "--segmentation"])
    assert cli.run_detect(args) == 0
    assert "0 detections in 3 frames" in capsys.readouterr().out
    from slahmr.frontend.schema import read_detections

    art = read_detections(tmp_path / "det.h5")
    assert (art["masks"] == -1).all() and art["segmentation"].shape == (3, 120, 160)
    assert art.attrs["detector_frames"] == 2 and any("no person" in w for w in art.attrs["warnings"])
    q = argparse.ArgumentParser()
    cli.add_associate_arguments(q)
    args = q.parse_args([str(tmp_path / "frames.h5"), str(tmp_path / "det.h5"), str(tmp_path / "t.h5"), str(tmp_path / "k.h5"), "--no-bodies"])
    with pytest.raises(InputError, match="no person was tracked"):
        cli.run_associate(args)


def test_associate_step_with_cameras(soccer_clip):
    from slahmr import artifacts
    from slahmr.artifacts import CAMERA_STATUS
    from slahmr.frontend.tracks_out import associate_step

    cams = soccer_clip / "cameras.h5"
    artifacts.write(cams, "cameras", {
        "frame_index": np.arange(1, 4), "R_w2c": np.tile(np.eye(3), (3, 1, 1)), "t_w2c": np.zeros((3, 3)),
        "intrins": np.tile([500.0, 500, 300, 200], (3, 1)), "status": np.zeros(3, np.int8),
    }, {"method": "static", "units": "sfm", "opt_scale": False, "status_names": CAMERA_STATUS, "diagnostics": {},
        "width": 600, "height": 400})
    tr, _ = associate_step(soccer_clip / "frames.h5", soccer_clip / "detections.h5", soccer_clip / "tracks_c.h5",
                           soccer_clip / "keypoints_c.h5", {"tracks": {"min_length": 2}}, cameras_h5=cams, alpha=0.5,
                           bodies=False)
    assert tr.dims == {"B": 2, "T": 4} and not tr.attrs["has_params"] and (tr["cam_trans"] == 0).all()
    assert tr.provenance["params"]["alpha"] == 0.5 and tr.provenance["params"]["cameras"]
    with pytest.raises(InputError, match="unknown association parameter sections"):
        associate_step(soccer_clip / "frames.h5", soccer_clip / "detections.h5", soccer_clip / "t.h5", soccer_clip / "k.h5",
                       {"assoc": {}})
