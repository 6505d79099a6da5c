"""Parity with the official SLAHMR code: numbers produced by running the official exporter
(`preproc/export_phalp.py`, main 58518fe) and loader helper (`data/tools.py: load_smpl_preds`,
slerp/interp1d gap filling) outside this repository on the pkl that `datafixtures.phalp_frames`
writes below. Only their outputs are stored (tests/data/official_phalp_export.npz)."""

import numpy as np
import pytest

from conftest import REPO
from datafixtures import TruthTrack, image_names, phalp_frames, write_frames, write_pkl
from slahmr.body.skeleton import COCO17_TO_OPENPOSE25
from slahmr.frames import extract_frames
from slahmr.keypoints import import_keypoints
from slahmr.tracks import import_tracks

N = 30
A = TruthTrack(1, [i for i in range(1, 28) if i not in (9, 10, 11)])
S = TruthTrack(2, list(range(3, 9)))
SHOTS = [1 if i == 15 else 0 for i in range(N)]


@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("parity")
    names = image_names(N)
    write_frames(tmp / "imgs", names)
    extract_frames(tmp / "imgs", tmp / "frames.h5")
    pkl = write_pkl(tmp / "seq.pkl", phalp_frames(names, [A, S], shots=SHOTS))
    tr = import_tracks(tmp / "frames.h5", pkl, tmp / "tracks.h5", {"min_length": 3})
    kp = import_keypoints(tmp / "tracks.h5", tmp / "frames.h5", tmp / "kp.h5")
    return tr, kp


@pytest.fixture(scope="module")
def official():
    with np.load(REPO / "tests" / "data" / "official_phalp_export.npz") as z:
        return {k: z[k] for k in z.files}


def test_export_values_match_the_official_exporter(ours, official):
    tr, _ = ours
    ids = tr["track_ids"].tolist()
    for tid, truth in (("001", A), ("002", S)):
        b = ids.index(tid)
        frames = [int(s) - 1 for s in official[f"{tid}/stems"]]  # 000001 -> frame 0
        assert frames == truth.frames
        np.testing.assert_allclose(tr["cam_trans"][b, frames], official[f"{tid}/cam_trans"], rtol=2e-6)
        np.testing.assert_allclose(tr["root_orient"][b, frames], official[f"{tid}/global_orient"], atol=2e-6)
        np.testing.assert_allclose(tr["pose_body"][b, frames], official[f"{tid}/body_pose"][:, :21], atol=2e-6)
        np.testing.assert_allclose(tr["betas"][b, frames], official[f"{tid}/betas"], atol=1e-6)
    assert tr["shot"].tolist() == official["shot_values"].tolist()


def test_gap_filling_matches_the_official_loader(ours, official):
    tr, _ = ours
    b = tr["track_ids"].tolist().index("001")
    inside = np.arange(A.frames[0], A.frames[-1] + 1)
    np.testing.assert_allclose(tr["root_orient"][b, inside], official["001/interp_orient"][inside], atol=2e-6)
    np.testing.assert_allclose(tr["pose_body"][b, inside], official["001/interp_pose"][inside, :21], atol=2e-6)
    np.testing.assert_allclose(tr["cam_trans"][b, inside], official["001/interp_trans"][inside], rtol=2e-6)
    np.testing.assert_allclose(tr["betas"][b, inside], official["001/interp_betas"][inside], atol=1e-6)
    outside = np.setdiff1d(np.arange(N), inside)
    assert (official["001/interp_trans"][outside] == 0).all() and (tr["cam_trans"][b, outside] == 0).all()


def test_keypoints_match_the_official_export_and_threshold(ours, official):
    _, kp = ours
    b = kp["track_ids"].tolist().index("001")
    op = official["001/keypoints"].copy()  # (K, 25, 3) as the official loader reads them
    op[op[..., 2] < 0.4] = 0  # the loader's MIN_KEYP_CONF
    frames = [int(s) - 1 for s in official["001/stems"]]
    np.testing.assert_allclose(kp["keypoints"][b, frames], op[:, list(COCO17_TO_OPENPOSE25)], rtol=1e-6)
