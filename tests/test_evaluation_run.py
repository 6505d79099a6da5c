"""slahmr evaluate / export on stage artifacts of a synthetic problem (test-only body model)."""

import json

import cv2
import numpy as np
import pygltflib
import pytest
import torch

from optim_problem import make_problem, write_chunk_artifacts
from slahmr import InputError, artifacts
from slahmr.body.skeleton import SMPL_JOINTS, SMPL_PARENTS
from slahmr.datasets.ground_truth import GroundTruth, write_gt_npz
from slahmr.evaluation.evaluate import ChunkEvaluation
from slahmr.evaluation.export import read_world_results
from slahmr.evaluation.export_cli import export_chunk, world_to_zup
from slahmr.evaluation.gltf import ZUP_TO_GLTF, decode_person
from slahmr.evaluation.report import write_report
from slahmr.evaluation.run import evaluate_files
from slahmr.mocap.bvh import read_bvh
from slahmr.optim.fit import run_fit
from toy_body import IdentityPosePrior, ToyBody

PARAMS = {"dtype": "float64", "stage1": {"steps": 5}, "stage2": {"steps": 10, "weights": {"pose_prior": 0.001}}}


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("eval")
    chunk, truth, body = make_problem(B=2, T=30, sfm_scale=2.0, speed=0.0)
    root = tmp / "dataset"
    seq = root / "seqA"
    (seq / "frames").mkdir(parents=True)
    N = chunk.T + 5
    for i in range(N):
        cv2.imwrite(str(seq / "frames" / f"{i:06d}.jpg"), np.full((480, 640, 3), 30, np.uint8))
    work = tmp / "work"
    work.mkdir()
    paths = write_chunk_artifacts(work, chunk, frame_dir=str(seq / "frames"))
    fi = np.arange(5, 5 + chunk.T)
    P = chunk.B
    valid = np.zeros((P, N), bool)
    valid[:, fi] = True
    joints = np.zeros((P, N, 22, 3))
    joints[:, fi] = truth["joints"].numpy()
    kp = np.zeros((P, N, 17, 3))
    kp[:, fi] = chunk.keypoints.numpy()
    write_gt_npz(seq / "gt.npz", GroundTruth(frame_index=np.arange(N), valid=valid, joints_world=joints, keypoints2d=kp, fps=30.0))
    models = (body, IdentityPosePrior(sigma=10.0))
    run_fit(1, *paths.values(), work / "stage1.h5", params=PARAMS, models=models)
    run_fit(2, *paths.values(), work / "stage2.h5", init=work / "stage1.h5", params=PARAMS, models=models)
    spec = {"name": "toy", "type": "generic", "root": str(root)}
    return {"tmp": tmp, "work": work, "paths": paths, "spec": spec, "body": body}


def test_bvh_of_a_track_with_a_gap_keeps_the_chunk_time(fitted, tmp_path):
    """A gap inside a track: its BVH still runs from the track's first to its last frame at the
    chunk's frame time, the gap's frames interpolated and listed in world.json; the frames with a
    result re-import onto the exported joints (1 mm), the filled ones lie between their neighbours."""
    from dataclasses import replace

    from slahmr.evaluation.export_cli import bvh_world, write_bvh_files
    from slahmr.evaluation.phases import available_phases, read_phase, read_stages

    arts = read_stages({"stage1": fitted["work"] / "stage1.h5", "stage2": fitted["work"] / "stage2.h5"})
    phase, art = [pa for pa in available_phases(arts, exported=True) if pa[0].export == "stage2"][0]
    d = read_phase(art, phase)
    mask = d.track_mask.copy()
    idx = np.flatnonzero(mask[0])
    gap = idx[8:13]
    mask[0, gap] = False
    d = replace(d, track_mask=mask)
    world = bvh_world(art)
    write_bvh_files(d, world, fitted["body"], ["000", "001"], 30.0, tmp_path)
    meta = json.loads((tmp_path / "bvh" / "world.json").read_text())
    assert meta["tracks"]["000"] == {"first_frame": int(idx[0]), "num_frames": int(idx[-1] - idx[0] + 1), "filled_frames": gap.tolist()}
    assert meta["tracks"]["001"]["filled_frames"] == []
    motion = read_bvh(tmp_path / "bvh" / "000.bvh")
    assert motion.num_frames == idx[-1] - idx[0] + 1 and motion.frame_time == pytest.approx(1 / 30)
    _, pos = motion.world()
    pos = pos[:, [motion.skeleton.index(n) for n in SMPL_JOINTS]]
    M = np.asarray(meta["matrix"])
    expected = d.joints[0].astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    rows = idx - idx[0]
    keep = ~np.isin(idx, gap)
    assert np.abs(pos[rows[keep]] - expected[idx[keep]]).max() < 1e-3
    root = pos[:, 0]
    a, b = root[gap[0] - idx[0] - 1], root[gap[-1] - idx[0] + 1]
    for f in gap - idx[0]:  # the filled pelvis lies inside the box of its two neighbours with results
        assert np.all(root[f] >= np.minimum(a, b) - 1e-9) and np.all(root[f] <= np.maximum(a, b) + 1e-9)


def test_evaluate_every_phase(fitted):
    w = fitted["work"]
    ev = evaluate_files(
        dataset_spec=fitted["spec"], seq="seqA", chunk="5-35", frames=fitted["paths"]["frames"], keypoints=fitted["paths"]["keypoints"],
        stages={"stage1": w / "stage1.h5", "stage2": w / "stage2.h5"}, out=w / "evaluate.h5",
    )
    rows = {r["phase"]: r for r in ev.rows}
    assert list(rows) == ["PHALP+", "PHALP+ w/ SfM", "stage 1", "stage 2 (w/o last stage)"]
    for r in rows.values():
        assert r["protocol"] == "smpl22-eval14" and np.isfinite(r["wa_mpjpe_mm"])
    # the fits improve on the tracker placed with the cameras at alpha = 1 (true scale 2.0)
    assert rows["stage 2 (w/o last stage)"]["w_mpjpe_mm"] < rows["PHALP+ w/ SfM"]["w_mpjpe_mm"]
    assert rows["stage 2 (w/o last stage)"]["wa_mpjpe_mm"] < rows["PHALP+ w/ SfM"]["wa_mpjpe_mm"]
    again = ChunkEvaluation.load(w / "evaluate.h5")
    assert [r["phase"] for r in again.rows] == list(rows)
    written = write_report([again], fitted["tmp"] / "results")
    md = (fitted["tmp"] / "results" / "toy" / "metrics.md").read_text()
    assert "stage 2 (w/o last stage)" in md and "smpl22-eval14" in md
    assert any(str(p).endswith("metrics.csv") for p in written["toy"])


def test_evaluate_without_ground_truth_is_a_clear_error(fitted, tmp_path):
    (tmp_path / "noGT" / "frames").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "noGT" / "frames" / "000000.jpg"), np.zeros((4, 4, 3), np.uint8))
    w = fitted["work"]
    with pytest.raises(InputError, match="no ground truth"):
        evaluate_files(
            dataset_spec={"name": "x", "type": "generic", "root": str(tmp_path)}, seq="noGT", chunk="all",
            frames=fitted["paths"]["frames"], keypoints=fitted["paths"]["keypoints"], stages={"stage1": w / "stage1.h5"},
            out=tmp_path / "evaluate.h5",
        )


def test_export_world_results_bvh_camera_and_video(fitted):
    w = fitted["work"]
    out = fitted["tmp"] / "results" / "toy" / "seqA" / "5-35"
    paths = export_chunk({"stage1": w / "stage1.h5", "stage2": w / "stage2.h5"}, fitted["paths"]["frames"], out, body=fitted["body"])
    names = sorted(str(p.relative_to(out)) for p in paths)
    assert names == sorted(["world_results_init.npz", "world_results_stage1.npz", "world_results_stage2.npz", "bvh/000.bvh", "bvh/001.bvh",
                            "bvh/world.json", "camera.glb", "overlay.mp4"])  # fmt: skip
    res = read_world_results(out / "world_results_stage2.npz")
    assert res.joints.shape == (2, 30, 22, 3) and float(res.world_scale[0, 0]) != 1.0
    assert res.frame_names[0] == "000005.jpg"
    assert res.betas is not None and res.phenotype is None  # not anny: SMPL-style betas
    assert np.isnan(res.floor_plane).all()  # stage 2 has no floor
    init = read_world_results(out / "world_results_init.npz")
    s1 = artifacts.read(w / "stage1.h5", "stage1")
    np.testing.assert_array_equal(init.cam_t[0], np.asarray(s1["cam_t"]) / float(s1["alpha"]))  # the baseline at alpha = 1
    np.testing.assert_array_equal(init.joints, np.asarray(s1["baseline/init_joints"]))
    assert float(init.world_scale[0, 0]) == 1.0
    assert int(cv2.VideoCapture(str(out / "overlay.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == 30
    assert b"avc1" in (out / "overlay.mp4").read_bytes()  # H.264
    motion = read_bvh(out / "bvh" / "000.bvh")
    assert motion.frame_time == pytest.approx(1 / 30)
    # round trip: the BVH re-imported by our reader gives the exported joints in the saved BVH world within 1 mm
    s2 = artifacts.read(fitted["work"] / "stage2.h5", "stage2")
    idx = np.flatnonzero(np.asarray(s2["vis"])[0] >= 0)
    world = json.loads((out / "bvh" / "world.json").read_text())
    M = np.asarray(world["matrix"])
    R, t = world_to_zup(np.array([0.0, -1.0, 0.0]), None)  # stage 2 has no floor: the camera world's -y is up
    np.testing.assert_allclose(M[:3, :3], R)
    np.testing.assert_allclose(M[:3, 3], t)
    assert world["floor_offset"] is None and world["phase"] == "stage2"
    expected = res.joints[0, idx].astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    _, positions = motion.world()  # joints in the file's (depth-first) order
    positions = positions[:, [motion.skeleton.index(n) for n in SMPL_JOINTS]]
    assert motion.num_frames == len(idx) and positions.shape == (len(idx), 22, 3)
    err = np.abs(positions - expected).max(axis=(0, 2))
    assert err.max() < 1e-3, err.round(4)
    # the camera in camera.glb: in the glTF world (y up) its centre is the BVH-world centre turned y-up
    g = pygltflib.GLTF2().load_binary(str(out / "camera.glb"))
    root = next(n for n in g.nodes if n.name == "world")
    np.testing.assert_allclose(np.asarray(root.matrix).reshape(4, 4).T[:3], ZUP_TO_GLTF @ M[:3])
    cam = next(n for n in g.nodes if n.name == "camera")
    centres = -np.einsum("tji,tj->ti", np.asarray(s2["cam_R"], np.float64), np.asarray(s2["cam_t"], np.float64))
    np.testing.assert_allclose(cam.translation, centres[0], atol=1e-6)
    assert len(g.animations) == 1 and {c.target.path for c in g.animations[0].channels} == {"translation", "rotation"}


def test_export_only_the_requested_outputs(fitted, tmp_path):
    w = fitted["work"]
    paths = export_chunk({"stage1": w / "stage1.h5"}, fitted["paths"]["frames"], tmp_path, outputs=["npz"], body=fitted["body"])
    assert sorted(p.name for p in paths) == ["world_results_init.npz", "world_results_stage1.npz"]
    with pytest.raises(InputError, match="unknown export outputs"):
        export_chunk({"stage1": w / "stage1.h5"}, fitted["paths"]["frames"], tmp_path, outputs=["gif"], body=fitted["body"])
    with pytest.raises(InputError, match="no mesh"):  # the toy body has no faces
        export_chunk({"stage1": w / "stage1.h5"}, fitted["paths"]["frames"], tmp_path, outputs=["glb"], body=fitted["body"])


class MeshedToyBody(ToyBody):
    """The toy body with a mesh: its 22 joints as vertices, a triangle per joint, parent and grandparent."""

    def forward(self, root_orient, pose_body, trans, shape, *, keypoints=True, vertices=False):
        out = super().forward(root_orient, pose_body, trans, shape, keypoints=keypoints)
        out.vertices = out.joints if vertices else None
        return out

    @property
    def faces(self):
        P = SMPL_PARENTS
        return torch.tensor([[j, P[j], P[P[j]]] for j in range(22) if P[j] > 0])


def test_scene_glb_holds_every_person_as_an_animated_mesh(fitted, tmp_path):
    w = fitted["work"]
    body = MeshedToyBody(torch.float64)
    stages = {"stage1": w / "stage1.h5", "stage2": w / "stage2.h5"}
    (path,) = export_chunk(stages, fitted["paths"]["frames"], tmp_path, outputs=["glb"], body=body, glb_every=4)
    assert path.name == "scene.glb"
    s2 = artifacts.read(w / "stage2.h5", "stage2")
    mask = np.asarray(s2["vis"]) >= 0
    g = pygltflib.GLTF2().load_binary(str(path))
    assert [m.name for m in g.meshes] == ["person 000", "person 001"] and len(g.cameras) == 1
    for b, tid in enumerate(["000", "001"]):
        idx = np.flatnonzero(mask[b])
        keys = np.append(idx[::4], idx[-1]) if idx[::4][-1] != idx[-1] else idx[::4]
        verts, times, faces = decode_person(path, f"person {tid}")
        assert verts.shape == (len(keys), 22, 3) and faces.shape == (len(body.faces), 3)  # one keyframe per 4 frames
        np.testing.assert_allclose(times * 30.0, keys, atol=1e-4)
        args = [torch.as_tensor(np.asarray(s2[k])[b, keys], dtype=torch.float64) for k in ("root_orient", "pose_body", "trans")]
        with torch.no_grad():
            want = body(*args, torch.as_tensor(np.asarray(s2["shape"][b]), dtype=torch.float64)[None], vertices=True).vertices
        np.testing.assert_allclose(verts, want.numpy(), atol=1e-6)  # every keyframe decodes to the body model's vertices
    # visibility: a step-interpolated scale per frame (1 inside the track)
    anim = g.animations[0]
    scale = next(c for c in anim.channels if c.target.path == "scale" and g.nodes[c.target.node].name == "person 000")
    assert anim.samplers[scale.sampler].interpolation == "STEP" and g.accessors[anim.samplers[scale.sampler].output].count == 30
    assert {c.target.path for c in anim.channels} == {"weights", "scale", "translation", "rotation"}
