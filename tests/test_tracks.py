"""The tracks step: PHALP / 4D-Humans pkl and track_preds JSON import, selection, interpolation,
rescaling, chunk views and errors."""

import json

import numpy as np
import pytest

from datafixtures import H, TruthTrack, W, image_names, phalp_frames, write_frames, write_pkl, write_shots, write_track_preds_tree
from slahmr import InputError
from slahmr.frames import extract_frames
from slahmr.importers.phalp import crop_camera_to_translation
from slahmr.tracks import chunk_tracks, import_tracks, select_tracks, ternary_visibility

N = 40
GAP = [12, 13, 14]
A = TruthTrack(1, [i for i in range(2, 36) if i not in GAP])  # 31 detections, gap 12-14
SHORT = TruthTrack(2, list(range(5, 15)))  # 10 detections: too short
ONE = TruthTrack(3, [20])  # a single detection


@pytest.fixture
def seq(tmp_path):
    names = image_names(N)
    write_frames(tmp_path / "imgs", names)
    frames = extract_frames(tmp_path / "imgs", tmp_path / "work" / "frames.h5")
    return tmp_path, names, frames


def test_crop_camera_formula_hand_computed():
    # H=480, W=640: f = 560; box 100x200 -> b = 200; s = 0.5: tz = 1120 / (100 + 1e-6)
    # centre (400, 300): tx' = 0.1 + tz * 80 / 560, ty' = -0.2 + tz * 60 / 560
    tz = 1120 / (100 + 1e-6)
    got = crop_camera_to_translation([0.5, 0.1, -0.2], [400, 300], 200, [480, 640])
    np.testing.assert_allclose(got, [0.1 + tz / 7, -0.2 + tz * 3 / 28, tz], rtol=1e-12)
    np.testing.assert_allclose(got, [1.7, 1.0, 11.2], atol=1e-6)
    batched = crop_camera_to_translation(np.tile([0.5, 0.1, -0.2], (2, 3, 1)), np.tile([400, 300], (2, 3, 1)),
                                         np.full((2, 3), 200.0), np.tile([480, 640], (2, 3, 1)))
    assert batched.shape == (2, 3, 3) and np.allclose(batched, got)


def _expected_trans(tr, t):
    b = tr.bbox_xywh(t)
    return crop_camera_to_translation(tr.cam_bbox(t), tr.center(t), b[:, 2:].max(1), np.tile([H, W], (len(t), 1)))


def test_4dhumans_pkl_import(seq):
    tmp, names, _ = seq
    pkl = write_pkl(tmp / "phalp" / "seq.pkl", phalp_frames(names, [A, SHORT, ONE], shots=[1 if i == 25 else 0 for i in range(N)]))
    art = import_tracks(tmp / "work" / "frames.h5", pkl, tmp / "work" / "tracks.h5")
    assert art.attrs["source_format"] == "4dhumans_pkl"
    assert art["track_ids"].tolist() == ["001"]
    sel = art.attrs["selection"]
    assert "a single detected frame" in sel["dropped"]["003"]
    assert "at most 10 detected frames" in sel["dropped"]["002"]
    assert sel["lengths"] == {"001": 31, "002": 10, "003": 1}
    vis = art["vis"][0]
    assert (vis[:2] == -1).all() and (vis[36:] == -1).all() and (vis[GAP] == 0).all()
    assert (vis[A.frames] == 1).all()
    assert art["interpolated"][0].tolist() == [i in GAP for i in range(N)]
    # detected frames carry the tracker's values; the gap is slerped (exact for these closed forms)
    t = np.arange(2, 36)
    np.testing.assert_allclose(art["root_orient"][0, 2:36], A.root_orient(t), atol=1e-5)
    np.testing.assert_allclose(art["pose_body"][0, 2:36], A.pose(t)[:, :21], atol=1e-5)
    np.testing.assert_allclose(art["betas"][0, 2:36], A.betas(t), atol=1e-6)
    det = np.array(A.frames)
    exp = _expected_trans(A, det)
    np.testing.assert_allclose(art["cam_trans"][0, det], exp, rtol=1e-5)
    for k in range(3):  # translation linear across the gap
        np.testing.assert_allclose(art["cam_trans"][0, GAP, k], np.interp(GAP, det, exp[:, k]), rtol=1e-5)
    assert (art["root_orient"][0, :2] == 0).all() and (art["cam_trans"][0, 36:] == 0).all()
    b = A.bbox_xywh(det)
    np.testing.assert_allclose(art["boxes"][0, det], np.c_[b[:, :2], b[:, :2] + b[:, 2:]], rtol=1e-6)
    assert art["shot"].tolist() == [0] * 25 + [1] * 15
    assert art.attrs["focal"] == pytest.approx(0.5 * (W + H))
    assert np.allclose(art["conf"][0, det], 0.95) and (art["conf"][0, GAP] == 0).all()


def test_release_pkl_keys_and_chunks(seq):
    tmp, names, _ = seq
    pkl = write_pkl(tmp / "seq.pkl", phalp_frames(names, [A, SHORT], flavour="release"))
    art = import_tracks(tmp / "work" / "frames.h5", pkl, tmp / "work" / "tracks.h5",
                        {"chunks": ["0-20", "20-40"], "min_length": 5})
    assert art.attrs["source_format"] == "phalp_pkl"
    assert art["track_ids"].tolist() == ["001", "002"]
    ch = art.attrs["selection"]["chunks"]
    assert ch["0-20"]["tracks"] == ["001", "002"] and ch["20-40"]["tracks"] == ["001"]
    view = chunk_tracks(art, "20-40")
    assert view["track_ids"] == ["001"] and view["interval"] == (20, 40)
    assert view["vis"].shape == (1, 20) and view["vis"][0, 0] == 1 and (view["vis"][0, 16:] == -1).all()
    with pytest.raises(InputError, match="chunk 'all' was not part"):
        chunk_tracks(art, "all")


def test_downscaled_frames_rescale_boxes_not_translation(seq, tmp_path):
    tmp, names, _ = seq
    pkl = write_pkl(tmp / "seq.pkl", phalp_frames(names, [A]))
    full = import_tracks(tmp / "work" / "frames.h5", pkl, tmp / "work" / "tracks.h5")
    small = extract_frames(tmp / "imgs", tmp / "half" / "frames.h5", params={"max_side": 32})
    assert small.attrs["scale"] == 0.5
    half = import_tracks(tmp / "half" / "frames.h5", pkl, tmp / "half" / "tracks.h5")
    np.testing.assert_allclose(half["boxes"], 0.5 * full["boxes"], rtol=1e-6)
    np.testing.assert_allclose(half["cam_trans"], full["cam_trans"])
    assert half.attrs["focal"] == pytest.approx(0.5 * full.attrs["focal"]) and half.attrs["image_scale"] == 0.5


def test_video_frames_matched_by_order_and_tracker_image_size(tmp_path):
    from conftest import write_video

    vid = write_video(tmp_path / "v.mp4", n=N, w=W, h=H)
    extract_frames(vid, tmp_path / "w" / "frames.h5")  # source names frame_000000 ...
    names = image_names(N)  # the tracker saw ffmpeg's 1-based 000001.jpg ...
    pkl = write_pkl(tmp_path / "s.pkl", phalp_frames(names, [A]))
    with pytest.raises(InputError, match="none of its 40 frames.*try steps.tracks.match: order"):
        import_tracks(tmp_path / "w" / "frames.h5", pkl, tmp_path / "w" / "tracks.h5")
    art = import_tracks(tmp_path / "w" / "frames.h5", pkl, tmp_path / "w" / "tracks.h5", {"match": "order"})
    assert (art["vis"][0, A.frames] == 1).all() and art["vis"][0, 12] == 0
    # JSON records no image size: say the tracker saw 2x larger images
    tp = write_track_preds_tree(tmp_path / "tp", [f"frame_{i:06d}.jpg" for i in range(N)], [A])
    big = import_tracks(tmp_path / "w" / "frames.h5", tp, tmp_path / "w" / "t2.h5", {"tracker_image_size": [2 * W, 2 * H]})
    same = import_tracks(tmp_path / "w" / "frames.h5", tp, tmp_path / "w" / "t3.h5")
    np.testing.assert_allclose(big["boxes"], 0.5 * same["boxes"], rtol=1e-6)
    assert big.attrs["image_scale"] == 0.5 and big.attrs["focal"] == pytest.approx(same.attrs["focal"])
    with pytest.raises(InputError, match="another aspect ratio"):
        import_tracks(tmp_path / "w" / "frames.h5", tp, tmp_path / "w" / "t4.h5", {"tracker_image_size": [W, 2 * H]})


def test_track_preds_json_with_shots_and_resampled_frames(seq):
    tmp, names, _ = seq
    tp = write_track_preds_tree(tmp / "slahmr" / "track_preds" / "s", names, [A, SHORT])
    shots = write_shots(tmp / "slahmr" / "shot_idcs" / "s.json", names, [0] * 20 + [1] * 20)
    # frames resampled 30 -> 15 fps: every second source frame
    extract_frames(tmp / "imgs", tmp / "r" / "frames.h5", params={"fps": 15})
    art = import_tracks(tmp / "r" / "frames.h5", tp, tmp / "r" / "tracks.h5",
                        {"shots": str(shots), "chunks": ["shot-0", "shot-1"], "min_length": 3})
    assert art.attrs["source_format"] == "track_preds_json" and "conf" not in art
    assert art.dims["T"] == 20
    assert art["shot"].tolist() == [0] * 10 + [1] * 10
    assert art["track_ids"].tolist() == ["001", "002"]
    sel = art.attrs["selection"]["chunks"]
    assert sel["shot-0"]["tracks"] == ["001", "002"] and sel["shot-1"]["tracks"] == ["001"]
    assert any("dropped by the frames step" in w for w in art.attrs["warnings"])
    # frame k of the resampled grid is source frame 2k
    det = [k for k in range(20) if 2 * k in A.frames]
    assert (art["vis"][0, det] == 1).all() and art["vis"][0, 6] == 0  # source 12 lies in the gap
    np.testing.assert_allclose(art["root_orient"][0, det], A.root_orient(2 * np.array(det)), atol=1e-6)
    # boxes from the confident keypoints (conf >= 0.4), enlarged by 10 %
    kp = A.keypoints(np.array([2]))[0]
    good = kp[kp[:, 2] >= 0.4]
    w, h = np.ptp(good[:, 0]), np.ptp(good[:, 1])
    np.testing.assert_allclose(art["boxes"][0, 1], [good[:, 0].min() - 0.1 * w, good[:, 1].min() - 0.1 * h,
                                                    good[:, 0].max() + 0.1 * w, good[:, 1].max() + 0.1 * h], rtol=1e-5)


def test_selection_rules():
    f = lambda n, s=0: np.arange(s, s + n)  # noqa: E731
    frames_of = {"001": f(30), "002": f(21), "003": f(20), "004": f(25, 50), "005": f(0), "006": f(1)}
    ch = {"all": (0, 100)}
    sel = select_tracks(frames_of, ch)
    assert sel.kept == ["001", "004", "002"]  # > 20 frames, longest first
    assert "at most 20" in sel.dropped["003"] and "empty" in sel.dropped["005"] and "single" in sel.dropped["006"]
    assert select_tracks(frames_of, ch, "longest-2").kept == ["001", "004"]
    assert select_tracks(frames_of, ch, max_tracks=1).kept == ["001"]
    assert "not among the 1 longest" in select_tracks(frames_of, ch, max_tracks=1).dropped["004"]
    assert select_tracks(frames_of, ch, "3-2").kept == ["002", "003"]
    assert select_tracks(frames_of, ch, ["004"]).kept == ["004"]
    with pytest.raises(InputError, match="track '009' is not in the source"):
        select_tracks(frames_of, ch, "009")
    # per chunk: 004 only qualifies in the second chunk; ties are broken by id
    sel = select_tracks({"a": f(30), "b": f(30), "c": f(25, 50)}, {"0-50": (0, 50), "50-100": (50, 100)}, max_tracks=1)
    assert sel.chunks["0-50"]["tracks"] == ["a"] and sel.chunks["50-100"]["tracks"] == ["c"]
    assert sel.kept == ["a", "b"][:1] + ["c"] and "not among the 1 longest" in sel.dropped["b"]


def test_ternary_visibility():
    d = np.array([[0, 1, 0, 0, 1, 0], [0, 0, 0, 0, 0, 0]], bool)
    assert ternary_visibility(d).tolist() == [[-1, 1, 0, 0, 1, -1], [-1] * 6]


def test_no_usable_track_is_a_clear_error(seq):
    tmp, names, _ = seq
    pkl = write_pkl(tmp / "seq.pkl", phalp_frames(names, [SHORT, ONE]))
    with pytest.raises(InputError, match=r"no usable track among 2 \(longest: 002 with 10 detected frames.*more than 20"):
        import_tracks(tmp / "work" / "frames.h5", pkl, tmp / "work" / "tracks.h5")
    assert not (tmp / "work" / "tracks.h5").exists()


def test_import_errors_name_file_and_frame(seq):
    tmp, names, _ = seq
    frames_h5 = tmp / "work" / "frames.h5"
    out = tmp / "work" / "tracks.h5"
    data = phalp_frames(names, [A])
    key = f"/data/imgs/{names[5]}"
    data[key]["camera_bbox"][0] = np.array([np.nan, 0, 0])
    with pytest.raises(InputError, match=r"seq\.pkl: frame '000006', track 001: camera_bbox has a non-finite"):
        import_tracks(frames_h5, write_pkl(tmp / "seq.pkl", data), out)
    data = phalp_frames(names, [A])
    del data[key]["center"]
    with pytest.raises(InputError, match=r"frame '000006': missing keys \['center'\]"):
        import_tracks(frames_h5, write_pkl(tmp / "seq.pkl", data), out)
    data = phalp_frames(names, [A])
    data[key]["smpl"][0]["body_pose"] = np.zeros((5, 3, 3))
    with pytest.raises(InputError, match=r"smpl.body_pose has shape \(5, 3, 3\)"):
        import_tracks(frames_h5, write_pkl(tmp / "seq.pkl", data), out)
    # tracker frames that frames.h5 (the whole source) lacks: another video
    data = phalp_frames(names + ["000099.jpg"], [TruthTrack(1, list(range(2, 41)))])
    with pytest.raises(InputError, match=r"frame '/data/imgs/000099.jpg' \(and 0 more\) is not a frame of"):
        import_tracks(frames_h5, write_pkl(tmp / "seq.pkl", data), out)
    with pytest.raises(InputError, match="none of its 3 frames"):
        import_tracks(frames_h5, write_pkl(tmp / "seq.pkl", phalp_frames(["a.jpg", "b.jpg", "c.jpg"], [A])), out)
    (tmp / "bad.pkl").write_bytes(b"not a pickle")
    with pytest.raises(InputError, match="bad.pkl: cannot load as a joblib pkl"):
        import_tracks(frames_h5, tmp / "bad.pkl", out)
    with pytest.raises(InputError, match="chunk '30-50' is out of range for a sequence of 40 frames"):
        import_tracks(frames_h5, write_pkl(tmp / "seq.pkl", phalp_frames(names, [A])), out, {"chunks": ["30-50"]})
    assert not out.exists()


def test_track_preds_errors(seq):
    tmp, names, _ = seq
    tp = write_track_preds_tree(tmp / "tp", names, [A])
    f = tp / "001" / "000010_smpl.json"
    d = json.loads(f.read_text())
    d["cam_trans"] = [0, float("nan"), 1]
    f.write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"000010_smpl.json: cam_trans has a non-finite value"):
        import_tracks(tmp / "work" / "frames.h5", tp, tmp / "t.h5")
    del d["cam_trans"]
    d["extra"] = 1
    f.write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"000010_smpl.json: missing keys \['cam_trans'\]"):
        import_tracks(tmp / "work" / "frames.h5", tp, tmp / "t.h5")
    d["cam_trans"] = [0, 0, 1]
    f.write_text(json.dumps(d))
    art = import_tracks(tmp / "work" / "frames.h5", tp, tmp / "t.h5")
    assert any("unknown key 'extra'" in w for w in art.attrs["warnings"])
