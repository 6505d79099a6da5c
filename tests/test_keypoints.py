"""The keypoints step: ViTPose-in-pkl, track_preds JSON (nested and flat), plain OpenPose, PoseTrack
annotations, the onnxruntime detector on a tiny ONNX model, thresholds and errors."""

import json

import numpy as np
import pytest

from datafixtures import (
    TruthTrack,
    image_names,
    op25_from_coco,
    phalp_frames,
    posetrack_annotations,
    write_frames,
    write_pkl,
    write_track_preds_tree,
)
from pose_models import constant_pose_model
from slahmr import ConfigError, InputError
from slahmr.frames import extract_frames
from slahmr.keypoints import import_keypoints
from slahmr.tracks import import_tracks

N = 30
A = TruthTrack(1, [i for i in range(2, 28) if i not in (10, 11)])  # 24 detections
B = TruthTrack(2, list(range(0, 25)))  # 25 detections
SHORT = TruthTrack(3, list(range(5, 12)))


def expected_coco(tr, frames, scale=1.0, thr=0.4):
    kp = tr.keypoints(np.asarray(frames))
    kp[..., :2] *= scale
    kp[kp[..., 2] < thr] = 0
    return kp


@pytest.fixture
def seq(tmp_path):
    names = image_names(N)
    write_frames(tmp_path / "imgs", names)
    extract_frames(tmp_path / "imgs", tmp_path / "w" / "frames.h5")
    return tmp_path, names


def test_vitpose_from_pkl_and_downscaled(seq):
    tmp, names = seq
    pkl = write_pkl(tmp / "s.pkl", phalp_frames(names, [A, B, SHORT]))
    import_tracks(tmp / "w" / "frames.h5", pkl, tmp / "w" / "tracks.h5")
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5")
    assert art.attrs["source_format"] == "vitpose_pkl" and art.attrs["conf_threshold"] == 0.4
    assert art["track_ids"].tolist() == ["002", "001"]  # tracks.h5 order: longest first
    kp = art["keypoints"]
    np.testing.assert_allclose(kp[1, A.frames], expected_coco(A, A.frames), rtol=1e-6)
    assert (kp[1, [0, 1, 10, 11, 28, 29]] == 0).all()  # no detection -> (0, 0, 0)
    assert (kp[1, A.frames, 4] == 0).all()  # conf 0.3 < 0.4: zeroed with x, y
    assert any("dropped by the track selection" in w for w in art.attrs["warnings"])  # SHORT's keypoints
    # downscaled frames: keypoints scale with the frames
    extract_frames(tmp / "imgs", tmp / "h" / "frames.h5", params={"max_side": 32})
    import_tracks(tmp / "h" / "frames.h5", pkl, tmp / "h" / "tracks.h5")
    half = import_keypoints(tmp / "h" / "tracks.h5", tmp / "h" / "frames.h5", tmp / "h" / "kp.h5")
    np.testing.assert_allclose(half["keypoints"][..., :2], 0.5 * kp[..., :2], rtol=1e-6)


@pytest.mark.parametrize("flat", [False, True])
def test_track_preds_json_nested_and_flat(seq, flat):
    tmp, names = seq
    tp = write_track_preds_tree(tmp / "tp", names, [A, B], flat=flat)
    import_tracks(tmp / "w" / "frames.h5", tp, tmp / "w" / "tracks.h5")
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5", {"conf_threshold": 0.2})
    assert art.attrs["source_format"] == "track_preds_json"
    np.testing.assert_allclose(art["keypoints"][0, B.frames], expected_coco(B, B.frames, thr=0.2), rtol=1e-6)
    assert (art["keypoints"][0, B.frames, 4, 2] == pytest.approx(0.3))  # kept at threshold 0.2


def test_plain_openpose_per_frame_matched_by_iou(seq):
    tmp, names = seq
    tp = write_track_preds_tree(tmp / "tp", names, [A, B])
    import_tracks(tmp / "w" / "frames.h5", tp, tmp / "w" / "tracks.h5")
    op = tmp / "openpose"
    op.mkdir()
    for i, n in enumerate(names):  # both people in one file, B first, flat BODY_25, plus a stranger
        people = []
        for tr in (B, A):
            if i in tr.frames:
                people.append({"pose_keypoints_2d": op25_from_coco(tr.keypoints(np.array([i]))[0]).reshape(-1).tolist()})
        stranger = np.zeros((25, 3))
        stranger[:, :2], stranger[:, 2] = [[300 + j, 300 + j] for j in range(25)], 0.9
        people.append({"pose_keypoints_2d": stranger.reshape(-1).tolist()})
        (op / f"{n[:-4]}_keypoints.json").write_text(json.dumps({"people": people}))
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5", {"path": str(op)})
    assert art.attrs["source_format"] == "openpose_json"  # auto: a folder of per-frame files
    np.testing.assert_allclose(art["keypoints"][1, A.frames], expected_coco(A, A.frames), rtol=1e-6)
    np.testing.assert_allclose(art["keypoints"][0, B.frames], expected_coco(B, B.frames), rtol=1e-6)
    assert any("not matched to a track" in w for w in art.attrs["warnings"])


def test_posetrack_tracks_and_keypoints(seq):
    tmp, names = seq
    ann = tmp / "ann.json"
    ann.write_text(json.dumps(posetrack_annotations("s", names, {0: list(range(0, 25)), 1: list(range(3, 30))})))
    tr = import_tracks(tmp / "w" / "frames.h5", ann, tmp / "w" / "tracks.h5")
    assert tr.attrs["source_format"] == "posetrack" and tr.attrs["has_params"] is False
    assert tr["track_ids"].tolist() == ["1", "0"] and (tr["cam_trans"] == 0).all()
    np.testing.assert_allclose(tr["boxes"][1, 4], [8, 7, 28, 29])
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5")
    kp = art["keypoints"]
    assert art.attrs["source_format"] == "posetrack"
    # COCO joint 5 (left_shoulder) = PoseTrack joint 5: x = 10 + 20 k + 5, y = 5 + 5 + i
    np.testing.assert_allclose(kp[0, 7, 5], [35, 17, 1])
    assert (kp[:, :, 1:3] == 0).all()  # PoseTrack has no eyes
    np.testing.assert_allclose(kp[0, 7, 3], [33, 15, 1])  # left_ear (PoseTrack 3)


# ---- the detector backend --------------------------------------------------------------------


def _crop_to_image(box, x_in, y_in, size=(192, 256)):
    """Model-input pixel -> image pixel for the top-down crop (padding 1.25, fixed aspect), by hand."""
    x0, y0, x1, y1 = box
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    w, h = 1.25 * (x1 - x0), 1.25 * (y1 - y0)
    ar = size[0] / size[1]
    w, h = (w, w / ar) if w > h * ar else (h * ar, h)
    return c[0] + x_in / size[0] * w - w / 2, c[1] + y_in / size[1] * h - h / 2


def test_rtmpose_detector_on_track_boxes(seq):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    tmp, names = seq
    pkl = write_pkl(tmp / "s.pkl", phalp_frames(names, [A]))
    tr = import_tracks(tmp / "w" / "frames.h5", pkl, tmp / "w" / "tracks.h5")
    peaks = [(20 + 8 * k, 30 + 10 * k) for k in range(17)]
    conf = [0.3 if k == 16 else 0.9 for k in range(17)]
    model = constant_pose_model(tmp / "rtm.onnx", "rtmpose", peaks, conf)
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5",
                           {"source": "onnx", "detector": {"model": str(model)}})
    assert art.attrs["source_format"] == "onnx" and art.attrs["source"] == str(model)
    kp = art["keypoints"][0]
    for t in (A.frames[0], A.frames[-1]):
        box = tr["boxes"][0, t]
        for k in (0, 7, 15):
            np.testing.assert_allclose(kp[t, k, :2], _crop_to_image(box, *peaks[k]), atol=1e-3)
        assert kp[t, 0, 2] == pytest.approx(0.9) and (kp[t, 16] == 0).all()  # 0.3 < 0.4 zeroed
    assert (kp[[0, 1, 10, 11]] == 0).all()  # only detected frames are run
    # the former name of the source runs the same detector
    again = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp2.h5",
                             {"source": "rtmlib", "detector": {"model": str(model)}})
    assert again.attrs["source_format"] == "onnx"
    np.testing.assert_array_equal(again["keypoints"], art["keypoints"])


def test_vitpose_detector_and_model_errors(seq):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    tmp, names = seq
    pkl = write_pkl(tmp / "s.pkl", phalp_frames(names, [A]))
    tr = import_tracks(tmp / "w" / "frames.h5", pkl, tmp / "w" / "tracks.h5")
    peaks = [(10 + 2 * k, 12 + 3 * k) for k in range(17)]
    model = constant_pose_model(tmp / "vit.onnx", "vitpose", peaks, [0.8] * 17)
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5",
                           {"source": "onnx", "detector": {"model": str(model), "kind": "vitpose"}})
    t = A.frames[3]
    box = tr["boxes"][0, t]
    # heatmap pixel (x, y) of a 48x64 map -> model input (x / 47 * 192, y / 63 * 256)
    x, y = _crop_to_image(box, peaks[4][0] / 47 * 192, peaks[4][1] / 63 * 256)
    np.testing.assert_allclose(art["keypoints"][0, t, 4], [x, y, 0.8], atol=0.05)
    with pytest.raises(InputError, match="pose model file not found"):
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp2.h5",
                         {"source": "onnx", "detector": {"model": str(tmp / "none.onnx")}})
    with pytest.raises(InputError, match="an rtmpose model has two outputs"):
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp2.h5",
                         {"source": "onnx", "detector": {"model": str(model), "kind": "rtmpose"}})
    with pytest.raises(ConfigError, match="detector.model is not set"):
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp2.h5", {"source": "onnx"})
    assert not (tmp / "w" / "kp2.h5").exists()


def test_keypoint_errors(seq):
    tmp, names = seq
    tp = write_track_preds_tree(tmp / "tp", names, [A])
    import_tracks(tmp / "w" / "frames.h5", tp, tmp / "w" / "tracks.h5")
    other = write_track_preds_tree(tmp / "other", names, [TruthTrack(7, A.frames)])
    with pytest.raises(InputError, match=r"track '007' has keypoints but is not a track of tracks.h5 \(tracks: \['001'\]"):
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5", {"path": str(other)})
    f = tp / "001" / "000005_keypoints.json"
    f.write_text(json.dumps({"people": [{"pose_keypoints_2d": [[1, 2, 3]] * 20}]}))
    with pytest.raises(InputError, match=r"000005_keypoints.json: person 0: 20 keypoints per person"):
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5")
    kp = [[1, 2, 0.9]] * 25
    kp[3] = [float("nan"), 1, 1]
    f.write_text(json.dumps({"people": [{"pose_keypoints_2d": kp}]}))
    with pytest.raises(InputError, match=r"000005_keypoints.json: person 0: keypoint 3 has a non-finite"):
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5")
    f.write_text(json.dumps({"people": []}))
    art = import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5")
    assert any("no person read as zeros" in w for w in art.attrs["warnings"])
    assert (art["keypoints"][0, 4] == 0).all()


def test_auto_source_runs_the_detector_when_a_model_is_set():
    from types import SimpleNamespace

    from slahmr.config import step_params
    from slahmr.keypoints import resolve_source

    tracks = SimpleNamespace(attrs={"source_format": "synth", "source": "truth.h5"}, path="tracks.h5")
    assert resolve_source(step_params("keypoints", {"detector": {"model": "m.onnx"}}), tracks) == ("onnx", None)
    assert resolve_source(step_params("keypoints", {"source": "rtmlib"}), tracks) == ("onnx", None)  # the alias
    with pytest.raises(InputError, match="no keypoint source"):
        resolve_source(step_params("keypoints", {}), tracks)
