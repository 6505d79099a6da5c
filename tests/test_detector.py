"""The onnxruntime pose detector's pre/post-processing: known answers, and parity with rtmlib 0.0.16
(numbers rtmlib produced outside the test run on the cases of pose_models.py: tests/data/pose_parity.npz)."""

import numpy as np
import pytest

import pose_models as pm
from conftest import REPO
from slahmr import ConfigError, InputError
from slahmr.keypoints import detector as det

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

XY_TOL, SCORE_TOL = 1e-3, 1e-5  # px, score


@pytest.fixture(scope="module")
def ref():
    with np.load(REPO / "tests" / "data" / "pose_parity.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def cases(ref):
    images = pm.parity_images()
    boxes = pm.parity_boxes(images)
    # the cases are regenerated from seeds: make sure they are the ones rtmlib saw
    assert [int(im.astype(np.int64).sum()) for im in images] == ref["image_sums"].tolist()
    np.testing.assert_array_equal(np.concatenate(boxes), ref["boxes"])
    return images, boxes


def _crops(image, boxes):
    centre, size = det.box_crops(boxes, pm.SIZE)
    return det.normalise(np.stack([det.crop_image(image, c, s, pm.SIZE) for c, s in zip(centre, size)]))


def _assert_matches(xy, score, ref_xy, ref_score):
    """Ours (xy, score) vs rtmlib's: equal where rtmlib's score > 0, (0, 0, 0) elsewhere."""
    ok = ref_score > 0
    np.testing.assert_allclose(xy[ok], ref_xy[ok], atol=XY_TOL, rtol=0)
    np.testing.assert_allclose(score[ok], ref_score[ok], atol=SCORE_TOL, rtol=0)
    assert (xy[~ok] == 0).all() and (score[~ok] == 0).all()


# ---- known answers ---------------------------------------------------------------------------


def test_box_crops_pad_and_fix_the_aspect():
    centre, size = det.box_crops(np.array([[10, 20, 50, 140], [0, 0, 200, 50]]), (192, 256))
    np.testing.assert_allclose(centre, [[30, 80], [100, 25]])
    # tall: 1.25 x (40, 120) = (50, 150) -> widened to 150 * 0.75; wide: (250, 62.5) -> heightened to 250 / 0.75
    np.testing.assert_allclose(size, [[112.5, 150], [250, 250 / 0.75]])


def test_crop_matrix_maps_the_crop_onto_the_model_input():
    centre, size = np.array([123.4, 56.7]), np.array([90.0, 120.0])
    m = det.crop_matrix(centre, size, (192, 256))
    pts = np.array([centre, centre + [45, 0], centre + [0, 60], centre - [45, 60]])
    np.testing.assert_allclose(pts @ m[:, :2].T + m[:, 2], [[96, 128], [192, 128], [96, 256], [0, 0]], atol=1e-3)


def test_crop_image_samples_the_box_bilinearly():
    img = np.repeat(np.arange(200, dtype=np.uint8)[None, :, None], 150, 0).repeat(3, 2)  # value = x
    centre, size = np.array([100.0, 70.0]), np.array([60.0, 80.0])
    crop = det.crop_image(img, centre, size, (192, 256))
    u = np.arange(192)
    expected = centre[0] + (u - 96) * 60 / 192  # image x of each crop column
    np.testing.assert_allclose(crop[128, :, 1], expected, atol=1.0)  # uint8 rounding, 1/32 px steps
    assert crop.shape == (256, 192, 3)
    outside = det.crop_image(img, np.array([-500.0, 70.0]), size, (192, 256))
    assert (outside == 0).all()  # black outside the image


def test_normalise_channel_order():
    crops = np.zeros((1, 2, 2, 3), np.uint8)
    crops[..., 0] = 10  # blue, as OpenCV reads it
    bgr, rgb = det.normalise(crops, "bgr"), det.normalise(crops, "rgb")
    assert bgr.shape == (1, 3, 2, 2) and bgr.dtype == np.float32
    np.testing.assert_allclose(bgr[0, :, 0, 0], (np.array([10, 0, 0]) - det.MEAN) / det.STD, rtol=1e-6)
    np.testing.assert_allclose(rgb[0, :, 0, 0], (np.array([0, 0, 10]) - det.MEAN) / det.STD, rtol=1e-6)
    with pytest.raises(ConfigError, match="channel_order"):
        det.normalise(crops, "rbg")
    many = np.random.default_rng(3).integers(0, 256, (2, 5, 4, 3)).astype(np.uint8)  # the table = the formula, exactly
    formula = ((many - np.asarray(det.MEAN)) / np.asarray(det.STD)).astype(np.float32).transpose(0, 3, 1, 2)
    np.testing.assert_array_equal(det.normalise(many), formula)


def test_decode_simcc_argmax_split_and_score():
    sx, sy = np.zeros((1, 17, 384), np.float32), np.zeros((1, 17, 512), np.float32)
    sx[0, :, 101], sy[0, :, 300] = 0.6, 0.8
    sx[0, 0, 7] = 0.6  # a tie: the first bin wins
    uv, score = det.decode_simcc(sx, sy, (192, 256))
    np.testing.assert_allclose(uv[0, 1], [50.5 / 192, 150 / 256])
    np.testing.assert_allclose(uv[0, 0], [3.5 / 192, 150 / 256])
    np.testing.assert_allclose(score, 0.7, rtol=1e-6)


def test_decode_heatmaps_finds_the_subpixel_peak():
    h, w = 64, 48
    true = np.array([[20.3, 30.7], [5.8, 50.25], [40.5, 12.1]])  # >= 6 px from the edges
    yy, xx = np.mgrid[:h, :w]
    hm = np.exp(-((xx - true[:, None, None, 0]) ** 2 + (yy - true[:, None, None, 1]) ** 2) / 8.0)
    hm = np.tile(hm, (6, 1, 1))[None, :17].astype(np.float32)
    uv, score = det.decode_heatmaps(hm)
    np.testing.assert_allclose(uv[0, :3] * [w - 1, h - 1], true, atol=0.02)  # argmax alone is off by up to 0.5
    assert (score > 0.9).all()


def test_to_keypoints_is_the_crop_affine():
    centre, size = np.array([[100.0, 50.0]]), np.array([[30.0, 40.0]])
    kp = det.to_keypoints(np.array([[[0, 0], [0.5, 0.5], [1, 1]]]), np.array([[0.5, 0.0, 0.9]]), centre, size)
    np.testing.assert_allclose(kp[0], [[85, 30, 0.5], [0, 0, 0], [115, 70, 0.9]])  # score 0: no point


# ---- parity with rtmlib ------------------------------------------------------------------------


def test_crops_match_rtmlib(ref, cases):
    images, boxes = cases
    pix = ref["crop_pixels"]
    x = np.concatenate([_crops(im, bx) for im, bx in zip(images, boxes)])
    stats = np.concatenate([x.mean((2, 3)), x[:, :, pix[:, 0], pix[:, 1]].reshape(len(x), -1)], 1)
    np.testing.assert_allclose(stats, ref["crop_stats"], atol=1e-5)


def test_decoders_match_rtmlib(ref, cases):
    sx, sy, hm = pm.parity_outputs()
    centre, size = det.box_crops(ref["boxes"][: len(sx)], pm.SIZE)
    kp = det.to_keypoints(*det.decode_simcc(sx, sy, pm.SIZE), centre, size)
    _assert_matches(kp[..., :2], kp[..., 2], ref["simcc_xy"], ref["simcc_score"])
    kp = det.to_keypoints(*det.decode_heatmaps(hm), centre, size)
    _assert_matches(kp[..., :2], kp[..., 2], ref["heatmap_xy"], ref["heatmap_score"])
    assert (ref["simcc_score"][0, 2] <= 0) and (ref["heatmap_score"][0, 2] <= 0)  # the negative keypoint is covered


@pytest.mark.parametrize("name", pm.PARITY_MODELS)
def test_models_match_rtmlib(tmp_path, ref, cases, name):
    images, boxes = cases
    path, kind = pm.parity_model(name, tmp_path)
    model = det.load_model(path, kind)
    assert model.batched == name.endswith("batched") and model.input_size == pm.SIZE
    kp = np.concatenate([model(im, bx) for im, bx in zip(images, boxes)])
    _assert_matches(kp[..., :2], kp[..., 2], ref[f"{name}/xy"], ref[f"{name}/score"])
    if name == "rtmpose_const":
        assert (ref[f"{name}/score"][:, 3] <= 0).all() and (kp[:, 3] == 0).all()


# ---- errors ----------------------------------------------------------------------------------


def test_model_signature_errors(tmp_path):
    import onnx

    path = pm.random_pose_model(tmp_path / "r.onnx", "rtmpose", 0)
    with pytest.raises(ConfigError, match="no CUDA provider"):
        det.load_model(path, "rtmpose", device="cuda")
    with pytest.raises(ConfigError, match="channel_order must be bgr or rgb"):
        det.load_model(path, "rtmpose", channel_order="rbg")
    m = onnx.load(str(path))
    m.graph.input[0].type.tensor_type.shape.dim[0].dim_value = 2
    onnx.save(m, str(tmp_path / "b2.onnx"))
    with pytest.raises(InputError, match="fixed batch of 2"):
        det.load_model(tmp_path / "b2.onnx", "rtmpose")
    with pytest.raises(InputError, match="SimCC x output has 192 bins; expected 384"):
        det.load_model(pm.random_pose_model(tmp_path / "s1.onnx", "rtmpose", 0, split=1), "rtmpose")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(InputError, match="junk.onnx: not a loadable ONNX model"):
        det.load_model(tmp_path / "junk.onnx", "rtmpose")


def test_detect_keypoints_rejects_empty_boxes(tmp_path):
    path = pm.random_pose_model(tmp_path / "r.onnx", "rtmpose", 0)
    model = det.load_model(path, "rtmpose")
    boxes = np.zeros((1, 2, 4), np.float32)
    boxes[0, 0] = [10, 10, 50, 90]
    boxes[0, 1] = [30, 40, 30, 40]
    with pytest.raises(InputError, match=r"f1.png: track row 0 has an empty or non-finite box \[30.0, 40.0, 30.0, 40.0\]"):
        det.detect_keypoints([tmp_path / "f0.png", tmp_path / "f1.png"], boxes, np.array([[True, True]]), model)
