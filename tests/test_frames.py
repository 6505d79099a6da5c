import os

import cv2
import numpy as np
import pytest

from conftest import make_frame, with_rotation, write_images, write_video
from slahmr import InputError, artifacts
from slahmr.frames import extract_frames, frame_paths, natural_key


def _extract(src, tmp_path, **params):
    return extract_frames(src, tmp_path / "out" / "frames.h5", params=params)


def test_video_keeps_source_rate_and_records_it(video30, tmp_path):
    art = _extract(video30, tmp_path)
    assert art.dims["N"] == 30
    assert art.attrs["fps"] == pytest.approx(30.0)
    assert art.attrs["source_fps"] == pytest.approx(30.0)
    np.testing.assert_array_equal(art["source_index"], np.arange(30))
    np.testing.assert_allclose(art["timestamp"], np.arange(30) / 30.0, atol=1e-3)
    assert (art["image_size"] == [160, 120]).all()
    paths = frame_paths(art)
    assert all(p.is_file() for p in paths)
    img = cv2.imread(str(paths[7]))
    # the white block of frame 7 sits at column 28
    assert img[10, 29].mean() > 200 and img[10, 60].mean() < 100


@pytest.mark.parametrize("fps,expected", [(15, list(range(0, 30, 2))), (10, list(range(0, 30, 3)))])
def test_fps_resampling_integer_ratios(video30, tmp_path, fps, expected):
    art = _extract(video30, tmp_path, fps=fps)
    assert art.attrs["fps"] == fps
    assert art["source_index"].tolist() == expected


def test_fps_resampling_picks_nearest_timestamp(video30, tmp_path):
    art = _extract(video30, tmp_path, fps=12)
    targets = np.arange(len(art["source_index"])) / 12.0
    # every chosen frame is a source frame nearest to its target time (either one on a tie)
    src_t = np.arange(30) / 30.0
    best = np.abs(src_t[None, :] - targets[:, None]).min(axis=1)
    chosen = np.abs(art["source_index"] / 30.0 - targets)
    np.testing.assert_allclose(chosen, best, atol=2e-3)
    assert len(art["source_index"]) == 12  # 1 s of video at 12 fps


def test_upsampling_is_refused(video30, tmp_path):
    with pytest.raises(InputError, match="exceeds the source rate"):
        _extract(video30, tmp_path, fps=60)


def test_range_by_index_and_by_seconds(video30, tmp_path):
    a = _extract(video30, tmp_path / "a", start=5, end=12)
    assert a["source_index"].tolist() == list(range(5, 12))
    b = _extract(video30, tmp_path / "b", start="0.5s", end="0.8s")
    assert b["source_index"].tolist() == list(range(15, 24))
    c = _extract(video30, tmp_path / "c", start=10, fps=10)
    assert c["source_index"].tolist() == [10, 13, 16, 19, 22, 25, 28]


def test_empty_range_is_an_error_and_writes_nothing(video30, tmp_path):
    with pytest.raises(InputError, match="no frames in the selected range"):
        _extract(video30, tmp_path, start=100)
    assert not (tmp_path / "out" / "frames.h5").exists()
    assert not (tmp_path / "out" / "frames").exists()
    assert not [p for p in (tmp_path / "out").iterdir()]  # no temp leftovers


def test_max_side_downscales_and_records_scale(video30, tmp_path):
    art = _extract(video30, tmp_path, max_side=80)
    assert (art.attrs["width"], art.attrs["height"]) == (80, 60)
    assert art.attrs["scale"] == pytest.approx(0.5)
    assert cv2.imread(str(frame_paths(art)[0])).shape == (60, 80, 3)
    big = _extract(video30, tmp_path / "big", max_side=1000)  # never upscales
    assert big.attrs["width"] == 160 and big.attrs["scale"] == 1.0


def test_rotation_metadata_is_honoured(video30, tmp_path):
    rotated = with_rotation(video30, tmp_path / "rot.mp4", 90)  # 90° counter-clockwise for display
    art = _extract(rotated, tmp_path / "r")
    assert art.attrs["rotation_deg"] == 270
    assert (art.attrs["width"], art.attrs["height"]) == (120, 160)
    img = cv2.imread(str(frame_paths(art)[0]))
    want = cv2.rotate(make_frame(0), cv2.ROTATE_90_COUNTERCLOCKWISE)
    assert np.abs(img.astype(int) - want.astype(int)).mean() < 12
    raw = _extract(rotated, tmp_path / "raw", rotate=False)
    assert raw.attrs["rotation_deg"] == 0 and raw.attrs["width"] == 160


def test_image_folder_natural_sort_and_link(tmp_path):
    names = [f"frame_{i}.png" for i in (0, 1, 2, 10, 11, 20)]
    src = write_images(tmp_path / "imgs", 6, names=names)
    art = _extract(src, tmp_path, image_fps=25)
    assert art["source_name"].tolist() == names
    assert art.attrs["fps"] == 25 and art.attrs["source_kind"] == "images"
    np.testing.assert_allclose(art["timestamp"], np.arange(6) / 25)
    first = frame_paths(art)[0]
    assert first.suffix == ".png"
    assert first.read_bytes() == (src / "frame_0.png").read_bytes()  # unchanged frames are not re-encoded


def test_image_folder_fps_subsampling_and_resize(tmp_path):
    src = write_images(tmp_path / "imgs", 10)
    art = _extract(src, tmp_path, image_fps=30, fps=10, max_side=80)
    assert art["source_index"].tolist() == [0, 3, 6, 9]
    assert all(p.suffix == ".jpg" for p in frame_paths(art))


def test_mixed_image_sizes_error_names_the_file(tmp_path):
    src = write_images(tmp_path / "imgs", 3)
    cv2.imwrite(str(src / "img_3.jpg"), np.zeros((50, 50, 3), np.uint8))
    with pytest.raises(InputError, match=r"img_3\.jpg: image size 50x50 differs"):
        _extract(src, tmp_path)
    assert not (tmp_path / "out" / "frames.h5").exists()


def test_empty_folder_and_missing_source(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no jpg/jpeg/png images"):
        _extract(tmp_path / "empty", tmp_path)
    with pytest.raises(InputError, match="not found"):
        _extract(tmp_path / "nope.mp4", tmp_path)


def test_corrupt_and_zero_frame_videos(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(os.urandom(4096))
    with pytest.raises(InputError, match="bad.mp4"):
        _extract(bad, tmp_path / "a")
    empty = write_video(tmp_path / "empty.mp4", n=0)
    with pytest.raises(InputError, match="empty.mp4"):
        _extract(empty, tmp_path / "b")
    assert not (tmp_path / "a" / "out").exists() or not any((tmp_path / "a" / "out").iterdir())


def test_corrupt_image_is_named(tmp_path):
    src = write_images(tmp_path / "imgs", 3)
    (src / "img_1.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(InputError, match=r"img_1\.jpg: unreadable image"):
        _extract(src, tmp_path)


def test_rerun_replaces_previous_output(video30, tmp_path):
    _extract(video30, tmp_path, fps=10)
    art = _extract(video30, tmp_path, fps=15)
    assert len(list((tmp_path / "out" / "frames").iterdir())) == 15
    assert artifacts.read(tmp_path / "out" / "frames.h5", "frames").dims["N"] == 15
    assert art.provenance["params"]["fps"] == 15


def test_natural_key():
    assert sorted(["a10", "a2", "A1"], key=natural_key) == ["A1", "a2", "a10"]
