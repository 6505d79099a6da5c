"""BVH reading (channel orders, position channels, End Sites, units, the CMU T-pose), writing, export."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from conftest import SHARED
from slahmr import InputError
from slahmr.body.skeleton import SMPL_JOINTS
from slahmr.mocap.bvh import euler_to_rotmat, has_synthetic_first_frame, parse_bvh, read_bvh, rotmat_to_euler, write_bvh
from slahmr.mocap.export import write_body_bvh
from slahmr.mocap.retarget import Y_UP_TO_Z_UP, bvh_targets
from slahmr.mocap.sources import BANDAI_NAMCO, CMU, SourceSet, detect, labels_for
from toy_body import LinearSkeletonModel

MOCAP = SHARED / "mocap"
BANDAI_CLIP = MOCAP / "bandai-namco-research-motiondataset/dataset/Bandai-Namco-Research-Motiondataset-1/data/dataset-1_walk_normal_001.bvh"
needs_shared = pytest.mark.skipif(not MOCAP.is_dir(), reason="needs ../shared/mocap")

# root: 6 channels rotation-first order after positions; "Mid": 6 channels (position channels
# replace its offset); "Tip": 3 channels in another order; End Site after Tip.
TOY = """HIERARCHY
ROOT Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Mid
  {
    OFFSET 5 0 0
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Tip
    {
      OFFSET 0 2 0
      CHANNELS 3 Yrotation Xrotation Zrotation
      End Site
      {
        OFFSET 0 0 1
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 0 0 0 1 0 0 0 0 0 0 0 0
0 0 0 90 0 0 1 0 0 0 0 0 90 0 0
"""


def test_parse_hierarchy_channels_and_end_sites():
    m = parse_bvh(TOY, "toy.bvh")
    sk = m.skeleton
    assert sk.names == ("Root", "Mid", "Tip") and sk.parents == (-1, 0, 1)
    np.testing.assert_array_equal(sk.offsets, [[0, 0, 0], [5, 0, 0], [0, 2, 0]])
    assert sk.channels[1] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert sk.rotation_order(0) == "ZXY" and sk.rotation_order(2) == "YXZ"
    assert sk.num_channels == 15 and list(sk.channel_start()) == [0, 6, 12]
    assert sk.end_parents == (2,) and np.allclose(sk.end_offsets, [[0, 0, 1]])
    assert m.num_frames == 2 and m.frame_time == pytest.approx(0.0333333)


def test_fk_position_channels_replace_offsets():
    m = parse_bvh(TOY)
    G, P = m.world()
    # frame 0: root at (1,2,3); Mid's position channels (1,0,0) replace its offset (5,0,0)
    np.testing.assert_allclose(P[0], [[1, 2, 3], [2, 2, 3], [2, 4, 3]], atol=1e-12)
    np.testing.assert_allclose(m.end_sites()[0], [[2, 4, 4]], atol=1e-12)
    # frame 1: root turned 90 deg about z: x -> y, y -> -x; Tip turned 90 deg about y (its End Site z -> x)
    np.testing.assert_allclose(P[1], [[0, 0, 0], [0, 1, 0], [-2, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(m.end_sites()[1], [[-2, 2, 0]], atol=1e-12)


@pytest.mark.parametrize("order", ["ZXY", "ZYX", "XYZ", "YXZ", "XZY", "YZX"])
def test_euler_channel_order_is_intrinsic(order):
    rng = np.random.default_rng(0)
    ang = rng.uniform(-80, 80, size=(5, 3))
    R = euler_to_rotmat(ang, order)
    np.testing.assert_allclose(R, Rotation.from_euler(order, ang, degrees=True).as_matrix(), atol=1e-12)
    # R = R_a1 R_a2 R_a3 explicitly
    e = [Rotation.from_euler(a, ang[:, k : k + 1], degrees=True).as_matrix() for k, a in enumerate(order)]
    np.testing.assert_allclose(R, e[0] @ e[1] @ e[2], atol=1e-12)
    np.testing.assert_allclose(euler_to_rotmat(rotmat_to_euler(R, order), order), R, atol=1e-12)


def test_parse_errors_name_file_and_line(tmp_path):
    with pytest.raises(InputError, match=r"bad.bvh: line 1: expected 'HIERARCHY'"):
        parse_bvh("ROOT x\n", "bad.bvh")
    with pytest.raises(InputError, match=r"line 5: CHANNELS 6: expected 6 names"):
        parse_bvh(TOY.replace("Zposition Zrotation Xrotation Yrotation\n  JOINT", "Zposition Zrotation Xrotation Wrotation\n  JOINT", 1), "bad.bvh")
    with pytest.raises(InputError, match=r"cut.bvh: expected 2 frames of 15 channel values, found 29 values.*frame 1 has 14"):
        parse_bvh(TOY.rstrip().rsplit(" ", 1)[0] + "\n", "cut.bvh")
    with pytest.raises(InputError, match="not found"):
        read_bvh(tmp_path / "none.bvh")


def _tpose_clip(first_real: bool) -> str:
    """A 2-joint CMU-like clip: frame 0 a rest pose (round angles) unless ``first_real``."""
    rows = []
    for t in range(40):
        a = 30 + 10 * np.sin(t / 5)
        rows.append(f"0 10 0 {a:.4f} 5.1234 {a / 2:.4f} 0 0 {a:.4f}")
    if not first_real:
        rows[0] = "0 10 0 0 0 0 0 0 0"
    head = (
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
        "JOINT Leg\n{\nOFFSET 0 -8 0\nCHANNELS 3 Zrotation Yrotation Xrotation\nEnd Site\n{\nOFFSET 0 -8 0\n}\n}\n}\n"
    )
    return head + f"MOTION\nFrames: {len(rows)}\nFrame Time: .0083333\n" + "\n".join(rows) + "\n"


def test_synthetic_first_frame_is_detected():
    assert has_synthetic_first_frame(parse_bvh(_tpose_clip(first_real=False)))
    assert not has_synthetic_first_frame(parse_bvh(_tpose_clip(first_real=True)))


@needs_shared
def test_real_files_cmu_tpose_units_and_bandai_six_channels():
    cmu = read_bvh(MOCAP / "cmu" / "01_01.bvh")
    assert cmu.skeleton.num_joints == 31 and cmu.num_frames == 2752 and cmu.fps == pytest.approx(120, rel=1e-4)
    assert has_synthetic_first_frame(cmu)
    assert not has_synthetic_first_frame(read_bvh(MOCAP / "cmu" / "131_01.bvh"))
    assert detect(cmu.skeleton.names) is CMU
    src = bvh_targets(cmu, CMU, fps=30)
    assert src.dropped_first_frame and src.source_fps == 120
    assert len(src.targets) == (2751 - 1) // 4 + 1  # 120 -> 30 fps, exact decimation
    head = src.targets[:, SMPL_JOINTS.index("head"), 2]
    assert 1.3 < np.median(head) < 1.6  # CMU units -> metres, z up
    bandai = read_bvh(BANDAI_CLIP)
    assert bandai.skeleton.num_joints == 22 and all(len(c) == 6 for c in bandai.skeleton.channels)
    assert not has_synthetic_first_frame(bandai)
    b = bvh_targets(bandai, detect(bandai.skeleton.names), fps=30)
    assert len(b.targets) == bandai.num_frames and 1.25 < np.median(b.targets[:, SMPL_JOINTS.index("head"), 2]) < 1.5
    lab = labels_for(BANDAI_NAMCO, BANDAI_CLIP)
    assert (lab.content, lab.style) == ("walk", "normal")
    assert labels_for(BANDAI_NAMCO, "dataset-1_walk-back_not-confident_001.bvh").style == "not-confident"


def test_units_and_up_axis():
    src = SourceSet(name="toy", direct={"pelvis": "Hips", "left_knee": "Leg"}, spine=(), unit_m=0.01, up="y", licence="x", attribution="")
    m = parse_bvh(_tpose_clip(first_real=True))
    _, P = m.world()
    out = bvh_targets(m, src, fps=120.0, drop_synthetic=False)
    assert out.targets.shape == (40, 22, 3) and out.source_fps == 120  # .0083333 s snaps to 120 fps
    for smpl, j in (("pelvis", 0), ("left_knee", 1)):
        x = out.targets[:, SMPL_JOINTS.index(smpl)]
        np.testing.assert_allclose(x, 0.01 * np.stack([P[:, j, 0], -P[:, j, 2], P[:, j, 1]], -1), atol=1e-12)  # y up -> z up
    assert list(out.kinds[[0, 4, 1]]) == [1, 1, 0]  # direct, direct, free (no spine given)


def test_write_read_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    names, parents = ["a", "b", "c", "d"], [-1, 0, 1, 0]
    offsets = rng.normal(size=(4, 3))
    R = Rotation.random(10 * 4, random_state=2).as_matrix().reshape(10, 4, 3, 3)
    pos = rng.normal(size=(10, 3))
    for order in ("ZXY", "XYZ"):
        p = write_bvh(tmp_path / f"x{order}.bvh", names, parents, offsets, R, pos, 1 / 60, order=order, end_sites={2: np.ones(3)})
        m = read_bvh(p)
        assert m.skeleton.names == ("a", "b", "c", "d") and m.skeleton.rotation_order(1) == order
        np.testing.assert_allclose(m.local_rotations(), R, atol=1e-5)
        np.testing.assert_allclose(m.local_translations()[:, 0], pos, atol=1e-6)
        assert m.skeleton.end_parents == (2, 3) and m.fps == pytest.approx(60)


@pytest.mark.parametrize("up", ["z", "y"])
def test_body_export_round_trip_within_1mm(tmp_path, up):
    model = LinearSkeletonModel()
    g = torch.Generator().manual_seed(3)
    T = 20
    ro = torch.randn(T, 3, generator=g, dtype=torch.float64)
    pb = 0.6 * torch.randn(T, 21, 3, generator=g, dtype=torch.float64)
    tr = torch.randn(T, 3, generator=g, dtype=torch.float64)
    sh = torch.tensor([0.3, -0.2, 0.1, 0.4], dtype=torch.float64)
    X = model.joints(ro, pb, tr, sh).numpy()
    rest = model.rest_joints(sh).numpy()
    path = write_body_bvh(tmp_path / "body.bvh", ro.numpy(), pb.numpy(), tr.numpy(), rest, 30.0, up=up)
    m = read_bvh(path)
    assert m.skeleton.names[0] == "pelvis" and set(m.skeleton.names) == set(SMPL_JOINTS)
    _, P = m.world()
    P = P[:, [m.skeleton.names.index(n) for n in SMPL_JOINTS]]
    if up == "y":
        P = P @ Y_UP_TO_Z_UP.T
    assert np.abs(P - X).max() < 1e-3
    # the rest pose stands upright: head above the pelvis along the file's up axis
    rp = m.skeleton.rest_positions()
    axis = 2 if up == "z" else 1
    assert rp[m.skeleton.names.index("head"), axis] - rp[0, axis] > 0.4


@needs_shared
def test_own_reader_matches_an_independent_fk_on_cmu():
    """Cross-check against scipy-composed transforms, joint by joint (no shared FK code)."""
    m = read_bvh(MOCAP / "cmu" / "131_01.bvh").frames(slice(0, 5))
    _, P = m.world()
    sk = m.skeleton
    start = sk.channel_start()
    for t in range(5):
        G, X = [None] * sk.num_joints, [None] * sk.num_joints
        for j in range(sk.num_joints):
            ch = sk.channels[j]
            vals = m.values[t, start[j] : start[j] + len(ch)]
            rot = [(c[0], v) for c, v in zip(ch, vals) if c.endswith("rotation")]
            Rj = Rotation.from_euler("".join(a for a, _ in rot), [v for _, v in rot], degrees=True).as_matrix()
            off = sk.offsets[j].copy()
            for c, v in zip(ch, vals):
                if c.endswith("position"):
                    off["XYZ".index(c[0])] = v
            p = sk.parents[j]
            G[j] = Rj if p < 0 else G[p] @ Rj
            X[j] = off if p < 0 else X[p] + G[p] @ off
        np.testing.assert_allclose(P[t], np.array(X), atol=1e-9)


def test_read_folder_name_as_bvh_is_an_input_error(tmp_path):
    (tmp_path / "d.bvh").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        read_bvh(tmp_path / "d.bvh")
