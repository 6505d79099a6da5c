"""anny backend: SMPL conventions, fast == full path, parity with anny itself and with an SMPL skeleton.

The model is built once per session (anny reads its cached model data in about a second; the very
first build on a machine takes about a minute while anny caches it under ~/.cache/anny).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from slahmr.body import load_body_model
from slahmr.body.anny_body import (
    ANNY_TO_SMPL,
    PHENOTYPES,
    PRIOR_MEAN,
    PRIOR_STD,
    AnnyBody,
    bone_segments,
    phenotype_coefficients,
)
from slahmr.body.skeleton import COCO17, SMPL_JOINTS
from slahmr.config import schema
from slahmr.geometry import rotation_between, rotvec_to_rotmat
from smpl_files import check_interface, random_model_arrays, smplx_model

F64 = torch.float64
J = {n: i for i, n in enumerate(SMPL_JOINTS)}
K = {n: i for i, n in enumerate(COCO17)}


@pytest.fixture(scope="session")
def anny64():
    return AnnyBody(dtype=F64)


@pytest.fixture(scope="session")
def anny32():
    return load_body_model()  # the default configuration


def params(B, T, seed=0, dtype=F64, scale=0.6):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g, dtype=dtype)  # noqa: E731
    return scale * r(B, T, 3), scale * r(B, T, 21, 3), r(B, T, 3), r(B, 1, 6)


def zeros(*shape):
    return torch.zeros(*shape, dtype=F64)


def unit(v):
    return v / v.norm(dim=-1, keepdim=True)


def angle_deg(a, b):
    return math.degrees(float(torch.acos((unit(a) * unit(b)).sum(-1).clamp(-1, 1))))


def test_interface(anny32):
    assert anny32.name == "anny" and anny32.num_shape == 6
    check_interface(anny32)


def test_fast_path_equals_full_path(anny32, anny64):
    for model, dtype, tol in ((anny32, torch.float32, 1e-5), (anny64, F64, 1e-12)):
        root, pose, trans, shape = params(3, 4, seed=1, dtype=dtype)
        full = model(root, pose, trans, shape, vertices=True)
        assert (model.joints(root, pose, trans, shape) - full.joints).abs().max() < tol
        # keypoints: regressed from the skinned mesh (full) == from 22 transforms and moments
        assert (model.keypoints(root, pose, trans, shape) - full.keypoints).abs().max() < tol
        assert (model(root, pose, trans, shape).keypoints - full.keypoints).abs().max() < tol


def test_vertices_equal_anny_posed_in_world_parameterisation(anny64):
    """Our skinning == anny's own forward pass given the same per-bone rigid motions."""
    anny = pytest.importorskip("anny")
    ref = anny.Anny(skinning_method="lbs").to(F64)
    root, pose, _, shape = params(2, 1, seed=2)
    root, pose, shape = root[:, 0], pose[:, 0], 0.7 * shape[:, 0]
    ours = anny64(root, pose, zeros(2, 3), shape, vertices=True).vertices
    G, X, h = anny64.apose_transforms(root, pose, anny64.blend_coefficients(shape))
    C = torch.tensor(ANNY_TO_SMPL, dtype=F64)
    seg = torch.tensor(bone_segments(anny64.bone_labels, anny64.bone_parents))
    ph = anny64.phenotypes(shape)
    none = zeros(2, 0)
    rest = ref.get_rest_model(ref._get_phenotype_blendshape_coefficients(ph, none, none))
    heads = rest["rest_bone_heads"] @ C.T
    Gb = G[:, seg]
    W = torch.zeros(2, len(seg), 4, 4, dtype=F64)
    W[..., 3, 3] = 1
    W[..., :3, :3] = C.T @ Gb @ C @ rest["rest_bone_poses"][..., :3, :3]
    W[..., :3, 3] = ((Gb @ (heads - h[:, seg])[..., None])[..., 0] + X[:, seg]) @ C
    theirs = ref(pose_parameters=W, phenotype_kwargs=ph, pose_parameterization="world")["vertices"] @ C.T
    assert (theirs - ours).abs().max() < 1e-10
    # and the A-pose joints are anny's bone heads
    assert torch.allclose(anny64.apose_joints(shape)[:, J["left_knee"]], heads[:, anny64.bone_labels.index("lowerleg01.L")])


def test_phenotype_coefficients_match_anny(anny64):
    from anny.models.phenotype import make_phenotype_anchors, phenotype_blendshape_weights

    g = torch.Generator().manual_seed(3)
    p = torch.rand(300, 6, generator=g, dtype=F64) * 1.4 - 0.2  # includes values outside [0, 1]
    p[:6] = torch.tensor(PRIOR_MEAN, dtype=F64)
    p[6, 1], p[7, 3] = 1 / 3, 0.5  # exactly on interior anchors
    tables = {k[len("pheno_"):]: v for k, v in anny64.named_buffers() if k.startswith("pheno_")}
    for extrapolate in (False, True):
        ref = phenotype_blendshape_weights(p, list(PHENOTYPES), make_phenotype_anchors(F64), anny64.phenotype_mask, extrapolate=extrapolate)
        assert (phenotype_coefficients(p, tables, extrapolate) - ref).abs().max() < 1e-12
    # a NaN value (a wild line-search trial point) gives NaN weights in its row only, no index error
    q = p[:4].clone()
    q[1, 2] = float("nan")
    for extrapolate in (False, True):
        w = phenotype_coefficients(q, tables, extrapolate)
        assert torch.isnan(w[1]).any() and torch.isfinite(w[[0, 2, 3]]).all()


def test_zero_pose_is_a_tpose_in_the_smpl_frame(anny64):
    H = anny64.rest_joints(anny64.mean_shape())
    for side, sign in (("left", 1.0), ("right", -1.0)):
        e = torch.tensor([sign, 0.0, 0.0], dtype=F64)
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist")):
            d = H[J[f"{side}_{b}"]] - H[J[f"{side}_{a}"]]
            assert angle_deg(d, e) < 1e-6, (side, a, b)
        # legs hang down (within 10 degrees of -y, as in SMPL's rest pose)
        for a, b in (("hip", "knee"), ("knee", "ankle")):
            assert angle_deg(H[J[f"{side}_{b}"]] - H[J[f"{side}_{a}"]], torch.tensor([0.0, -1.0, 0.0], dtype=F64)) < 10
    # y-up, left = +x, faces +z
    assert H[J["head"], 1] - H[J["left_ankle"], 1] > 1.2
    assert H[J["neck"], 1] > H[J["spine3"], 1] > H[J["spine2"], 1] > H[J["spine1"], 1] > H[J["pelvis"], 1]
    assert H[J["left_hip"], 0] > 0 and H[J["left_shoulder"], 0] > 0 and H[J["right_hip"], 0] < 0
    kp = anny64.keypoints(zeros(3), zeros(21, 3), zeros(3), anny64.mean_shape())
    assert kp[K["nose"], 2] > H[J["head"], 2] + 0.05 and kp[K["left_eye"], 0] > 0 > kp[K["right_eye"], 0]
    assert H[J["left_foot"], 2] > H[J["left_ankle"], 2] + 0.08  # toes point forward
    V = anny64(zeros(3), zeros(21, 3), zeros(3), anny64.mean_shape(), vertices=True).vertices
    height = float(V[:, 1].max() - V[:, 1].min())
    assert 1.55 < height < 1.85  # the mean adult
    assert abs(float(V[:, 0].max()) - float(-V[:, 0].min())) < 1e-6  # left/right symmetric


def test_known_pose_bone_directions(anny64):
    z = anny64.mean_shape()

    def joints_with(**rot):
        pose = zeros(21, 3)
        root = zeros(3)
        for name, rv in rot.items():
            if name == "root":
                root = torch.tensor(rv, dtype=F64)
            else:
                pose[J[name] - 1] = torch.tensor(rv, dtype=F64)
        return anny64.joints(root, pose, zeros(3), z)

    h = math.pi / 2
    j = joints_with(left_shoulder=(0, 0, -h))  # SMPL: arm down along -y
    assert angle_deg(j[J["left_elbow"]] - j[J["left_shoulder"]], torch.tensor([0.0, -1, 0], dtype=F64)) < 1e-6
    j = joints_with(left_elbow=(0, -h, 0))  # SMPL: forearm forward along +z
    assert angle_deg(j[J["left_wrist"]] - j[J["left_elbow"]], torch.tensor([0.0, 0, 1], dtype=F64)) < 1e-6
    j = joints_with(right_shoulder=(0, 0, h))  # mirror: right arm down
    assert angle_deg(j[J["right_elbow"]] - j[J["right_shoulder"]], torch.tensor([0.0, -1, 0], dtype=F64)) < 1e-6
    j = joints_with(left_knee=(h, 0, 0))  # SMPL knee flexion: shin points backwards (-z)
    assert angle_deg(j[J["left_ankle"]] - j[J["left_knee"]], torch.tensor([0.0, 0, -1], dtype=F64)) < 10
    j = joints_with(left_hip=(-h, 0, 0))  # hip flexion: thigh forward (+z)
    assert angle_deg(j[J["left_knee"]] - j[J["left_hip"]], torch.tensor([0.0, 0, 1], dtype=F64)) < 10
    j = joints_with(root=(0, h, 0))  # turn left about +y: the body's left (+x) goes to -z
    assert angle_deg(j[J["left_shoulder"]] - j[J["right_shoulder"]], torch.tensor([0.0, 0, -1], dtype=F64)) < 1e-6
    j = joints_with(root=(math.pi, 0, 0))  # upside down: the head below the pelvis
    assert j[J["head"], 1] < j[J["pelvis"], 1] - 0.4


def test_same_joints_as_smpl_on_an_smpl_model_with_annys_skeleton(anny64, tmp_path):
    """An SMPL-H file whose rest joints are anny's T-pose: smplx must give anny's joints."""
    pytest.importorskip("smplx")
    z = 0.5 * torch.randn(6, generator=torch.Generator().manual_seed(4), dtype=F64)
    rest = anny64.rest_joints(z).numpy()
    a = random_model_arrays("smplh", seed=5)
    a["v_template"][:22] = rest
    a["J_regressor"][:22] = 0.0
    a["J_regressor"][np.arange(22), np.arange(22)] = 1.0
    path = tmp_path / "model.npz"
    np.savez(path, **a)
    ref = smplx_model("smplh", path, a, 16)
    root, pose, trans, _ = params(6, 1, seed=6, scale=0.8)
    root, pose, trans = root[:, 0], pose[:, 0], trans[:, 0]
    o = ref(betas=zeros(6, 16), global_orient=root, body_pose=pose.reshape(6, 63), transl=trans,
            left_hand_pose=zeros(6, 45), right_hand_pose=zeros(6, 45))
    ours = anny64.joints(root, pose, trans, z)
    # smplx's Rodrigues takes the norm of (rotvec + 1e-8): differences of ~1e-8 in float64
    assert (ours - o.joints[:, :22]).abs().max() < 1e-6
    assert (anny64(root, pose, trans, z).joints - o.joints[:, :22]).abs().max() < 1e-6


def test_shape_prior_and_phenotypes(anny64):
    z = torch.tensor([1.0, -2.0, 0.0, 0.5, 0.0, 0.0], dtype=F64)
    assert float(anny64.shape_prior(z)) == pytest.approx(1 + 4 + 0.25)
    p = anny64.phenotypes(z)
    assert torch.allclose(p, torch.tensor(PRIOR_MEAN, dtype=F64) + torch.tensor(PRIOR_STD, dtype=F64) * z)
    assert torch.allclose(anny64.shape_from_phenotypes(p), z)
    defaults = schema()["$defs"]["body"]["properties"]["anny"]["properties"]
    assert tuple(defaults["prior_mean"]["default"]) == PRIOR_MEAN and tuple(defaults["prior_std"]["default"]) == PRIOR_STD
    # taller phenotype -> longer legs; female -> narrower shoulders than male at the same height
    legs = lambda s: (anny64.rest_joints(s)[J["left_hip"]] - anny64.rest_joints(s)[J["left_ankle"]]).norm()  # noqa: E731
    assert legs(torch.tensor([0, 0, 0, 0, 2.0, 0], dtype=F64)) > legs(anny64.mean_shape()) + 0.02
    width = lambda s: anny64.rest_joints(s)[J["left_shoulder"], 0] * 2  # noqa: E731
    assert width(torch.tensor([-1.5, 0, 0, 0, 0, 0], dtype=F64)) > width(torch.tensor([1.5, 0, 0, 0, 0, 0], dtype=F64))


def test_gradients_finite_and_broadcasting(anny32):
    root, pose, trans, shape = [x.float().requires_grad_() for x in params(2, 5, seed=7)]
    j = anny32.joints(root, pose, trans, shape)
    kp = anny32.keypoints(root, pose, trans, shape)
    gs = torch.autograd.grad(j.sum() + kp.sum(), (root, pose, trans, shape))
    assert all(torch.isfinite(g).all() and g.abs().sum() > 0 for g in gs)
    # at the mean shape and the zero pose too (zero-angle rotations, interior anchors)
    z = torch.zeros(6, requires_grad=True)
    r = torch.zeros(3, requires_grad=True)
    out = anny32(r, torch.zeros(21, 3), torch.zeros(3), z, vertices=True)
    gs = torch.autograd.grad(out.joints.sum() + out.vertices.sum() + out.keypoints.sum(), (r, z))
    assert all(torch.isfinite(g).all() for g in gs) and gs[1].abs().sum() > 0
    assert torch.allclose(j, anny32.joints(root, pose, trans, shape.expand(2, 5, 6)), atol=1e-6)
    with pytest.raises(ValueError, match="standardised"):
        anny32.joints(root, pose, trans, torch.zeros(2, 1, 10))


def test_rotation_between():
    g = torch.Generator().manual_seed(8)
    a, b = torch.randn(50, 3, generator=g, dtype=F64), torch.randn(50, 3, generator=g, dtype=F64)
    R = rotation_between(a, b)
    assert torch.allclose((R @ unit(a)[..., None])[..., 0], unit(b), atol=1e-12)
    assert torch.allclose(R @ R.transpose(-1, -2), torch.eye(3, dtype=F64).expand(50, 3, 3), atol=1e-12)
    assert torch.allclose(torch.linalg.det(R), torch.ones(50, dtype=F64))
    # no twist: the axis is perpendicular to both directions
    axis = torch.linalg.cross(unit(a), unit(b))
    assert torch.allclose((R @ axis[..., None])[..., 0], axis, atol=1e-12)
    assert torch.allclose(rotation_between(torch.tensor([1.0, 0, 0]), torch.tensor([0.0, 1, 0])), rotvec_to_rotmat(torch.tensor([0, 0, math.pi / 2])), atol=1e-6)
