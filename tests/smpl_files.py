"""Randomly generated SMPL-H / SMPL model files with the official key names and shapes.

Nothing here is a real body model: vertices, blend shapes, regressors and weights are random but
valid (regressor rows and skinning weights are non-negative and sum to 1), so ``smplx`` and the
project's backend can be compared on them. Real SMPL files are never committed.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from slahmr.body.skeleton import SMPL_PARENTS

V = 6890


def smplh_parents() -> list[int]:
    """The SMPL-H kinematic tree: 22 body joints, then 15 joints per hand (3 per finger)."""
    parents = list(SMPL_PARENTS)
    for wrist in (20, 21):
        for _finger in range(5):
            base = len(parents)
            parents += [wrist, base, base + 1]
    return parents


def smpl_parents() -> list[int]:
    return list(SMPL_PARENTS) + [20, 21]


def _rows_on_simplex(rng, n_rows, n_cols, k):
    out = np.zeros((n_rows, n_cols))
    for i in range(n_rows):
        cols = rng.choice(n_cols, size=k, replace=False)
        w = rng.random(k) + 0.1
        out[i, cols] = w / w.sum()
    return out


def random_model_arrays(kind: str = "smplh", seed: int = 0, num_betas: int | None = None) -> dict:
    """Arrays of a random model: ``kind`` is ``smplh`` (52 joints, 16 betas) or ``smpl`` (24, 10)."""
    rng = np.random.default_rng(seed)
    parents = smplh_parents() if kind == "smplh" else smpl_parents()
    J = len(parents)
    S = num_betas or (16 if kind == "smplh" else 10)
    kintree = np.stack([np.array(parents, np.int64), np.arange(J)])
    kintree[0, 0] = 4294967295  # as in the official files (uint32 -1)
    return {
        "v_template": rng.normal(size=(V, 3)) * 0.3,
        "shapedirs": rng.normal(size=(V, 3, S)) * 0.01,
        "posedirs": rng.normal(size=(V, 3, 9 * (J - 1))) * 0.002,
        "J_regressor": _rows_on_simplex(rng, J, V, 12),
        "kintree_table": kintree,
        "weights": _rows_on_simplex(rng, V, J, 3),
        "f": rng.integers(0, V, size=(13776, 3)).astype(np.uint32),
    }


def write_smplh_npz(path: Path, arrays: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: (v.astype(np.float32) if v.dtype == np.float64 else v) for k, v in arrays.items()})
    return path


def write_smpl_pkl(path: Path, arrays: dict) -> Path:
    """A chumpy-free SMPL pickle (sparse J_regressor and extra keys, like the official files)."""
    import scipy.sparse

    d = dict(arrays)
    d["J_regressor"] = scipy.sparse.csc_matrix(d["J_regressor"])
    d["bs_style"] = "lbs"
    d["bs_type"] = "lrotmin"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(d, fh, protocol=2)
    return path


def smplx_model(kind: str, path: Path, arrays: dict, num_betas: int):
    """The ``smplx`` reference model for a generated file (hands flat, as SLAHMR builds SMPL-H)."""
    import torch
    smplx = __import__("smplx")
    from smplx.utils import Struct

    if kind == "smpl":
        return smplx.SMPL(model_path=str(path), num_betas=num_betas, dtype=torch.float64)
    a = {k: np.asarray(v, np.float64) if k not in ("f", "kintree_table") else v for k, v in arrays.items()}
    # SLAHMR pads shapedirs to 300 components so that smplx accepts 16 betas (reference §3.1)
    sd = np.zeros((V, 3, 300))
    sd[:, :, : a["shapedirs"].shape[2]] = a["shapedirs"]
    a["shapedirs"] = sd
    a["hands_componentsl"] = np.zeros((0, 45))
    a["hands_componentsr"] = np.zeros((0, 45))
    a["hands_meanl"] = np.zeros(45)
    a["hands_meanr"] = np.zeros(45)
    return smplx.SMPLH(
        model_path=str(path), data_struct=Struct(**a), num_betas=num_betas, use_pca=False,
        flat_hand_mean=True, dtype=torch.float64,
    )


def check_interface(model) -> None:
    """What every backend must do, whatever its data (shapes, dtypes, conventions of the protocol)."""
    import torch

    from slahmr.body.skeleton import NUM_JOINTS

    S = model.num_shape
    dt = model.mean_shape().dtype
    g = torch.Generator().manual_seed(0)
    root = 0.4 * torch.randn(2, 3, 3, generator=g, dtype=dt)
    pose = 0.4 * torch.randn(2, 3, 21, 3, generator=g, dtype=dt)
    trans = torch.randn(2, 3, 3, generator=g, dtype=dt)
    shape = 0.5 * torch.randn(2, 1, S, generator=g, dtype=dt)
    mean = model.mean_shape()
    assert mean.shape == (S,) and float(model.shape_prior(mean)) == 0.0
    assert model.shape_prior(shape).shape == (2, 1) and (model.shape_prior(shape) > 0).all()
    out = model(root, pose, trans, shape, keypoints=True, vertices=True)
    assert out.joints.shape == (2, 3, NUM_JOINTS, 3) and out.joints.dtype == dt
    assert out.keypoints.shape == (2, 3, 17, 3)
    F = model.faces
    assert F.dtype == torch.long and F.shape[1] == 3 and 0 <= int(F.min()) and int(F.max()) < out.vertices.shape[-2]
    assert out.vertices.shape[:2] == (2, 3) and out.vertices.shape[-1] == 3
    assert model(root, pose, trans, shape).vertices is None  # vertices only on request
    assert model(root, pose, trans, shape, keypoints=False).keypoints is None
    assert model.joints(root, pose.reshape(2, 3, 63), trans, shape).shape == (2, 3, NUM_JOINTS, 3)
    assert model.keypoints(root, pose, trans, shape, layout="openpose25").shape == (2, 3, 25, 3)
    # pelvis at J0(shape) + trans whatever the pose; the rest joints are the zero-pose joints
    J0 = model.rest_joints(shape)[..., 0, :]
    assert torch.allclose(out.joints[..., 0, :], J0 + trans, atol=1e-5)
    zero = model.joints(torch.zeros(3, dtype=dt), torch.zeros(21, 3, dtype=dt), torch.zeros(3, dtype=dt), shape[:, 0])
    assert torch.allclose(zero, model.rest_joints(shape[:, 0]), atol=1e-6)
    # the root rotation acts about J0: joints - J0 - trans = R_root (zero-root joints - J0)
    from slahmr.geometry import rotvec_to_rotmat

    no_root = model.joints(torch.zeros_like(root), pose, torch.zeros_like(trans), shape) - J0[..., None, :]
    Rr = rotvec_to_rotmat(root)
    rotated = (Rr[..., None, :, :] @ no_root[..., None])[..., 0]
    assert torch.allclose(out.joints - J0[..., None, :] - trans[..., None, :], rotated, atol=1e-5)
    m64 = __import__("copy").deepcopy(model).to(torch.float64)
    assert m64.joints(root.double(), pose.double(), trans.double(), shape.double()).dtype == torch.float64
    # a tracker's SMPL convention: from_smpl and to_smpl are inverse, and the backend's pose does not
    # depend on where the tracker's pelvis is
    assert model.smpl_pelvis(torch.zeros(2, 3, 10, dtype=dt)).shape == (2, 3, 3)
    r, p, pel = model.from_smpl(root, pose, trans)
    assert r.shape == root.shape and p.shape == pose.shape and pel.shape == trans.shape
    r2, p2, pel2 = model.to_smpl(r, p, pel)
    assert torch.allclose(rotvec_to_rotmat(r2), Rr, atol=1e-5) and torch.allclose(rotvec_to_rotmat(p2), rotvec_to_rotmat(pose), atol=1e-5)
    assert torch.allclose(pel2, trans, atol=1e-5)
    r3, p3, pel3 = model.from_smpl(root, pose, trans + 1.0)
    assert torch.equal(r3, r) and torch.equal(p3, p) and torch.allclose(pel3, pel + 1.0, atol=1e-5)


def random_smpl_body(folder: Path, seed: int = 3, dtype=None):
    """An SMPL backend (float64) on a random SMPL model file written into ``folder``."""
    import torch

    from slahmr.body.smpl_body import SMPLBody

    path = write_smpl_pkl(Path(folder) / "SMPL_NEUTRAL.pkl", random_model_arrays("smpl", seed=seed))
    return SMPLBody.from_files(path, "smpl", "neutral", None, None, dtype=dtype or torch.float64)
