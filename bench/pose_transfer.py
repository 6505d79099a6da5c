"""Where pose and placement accuracy are lost between the tracker's SMPL-convention parameters and
stage 2 (the transfer onto the open body model), on the independent ground truth.

    python bench/pose_transfer.py --sequences 3 --seed 5 [--frames 60] [--work /tmp/pose-transfer] \
        [--label after] [--no-fit]

Generates ``--sequences`` sequences of ``bench/accuracy.py``'s draw with ``truth: skeleton``, each
twice (the default tracker noise under ``<work>/noisy``, and noise 0 under ``<work>/exact``: same
people and cameras), reads the tracker's ``track_preds`` back with the pipeline's importer and
prints PA-MPJPE (mm, the 14 evaluation joints, every detected frame of every track) against the
skeleton's joints of:

* ``a0 rest`` / ``a rest``: the tracker's rotations (noise 0 / noisy) on the canonical SMPL-like rest
  skeleton they are defined on (:func:`slahmr.synth.skeleton.canonical_rest`) -- the convention;
* ``b0 anny as is`` / ``b anny as is``: the same rotations put on anny's skeleton as they are (anny
  at its mean shape; what the fit did before the transfer);
* ``t0 anny transfer`` / ``t anny transfer``: the rotations transferred onto anny
  (:meth:`slahmr.body.base.BodyModel.from_smpl`, mean shape); ``t anny fitted``: the same at the
  person's fitted shape (the drawn body's).

Unless ``--no-fit``, it then runs the pipeline's frames, tracks, keypoints, cameras (``method: gt``:
the true cameras, metric, alpha fixed, so that only the bodies differ) and stages 1-2 on the noisy
sequences with the code on ``PYTHONPATH`` (outputs under ``<work>/<label>``: run it once per code
version with the same ``--work`` to compare), and prints per phase (the tracker as PHALP+ on the
body model, the world initialisation, stage 1, stage 2) PA-MPJPE and the camera-frame pelvis depth
ratio (prediction / truth; mean over person-frames). The tracker's own pelvis (SMPL's, ``cam_trans +
J0``) is reported too: its depth is in the tracker's focal ``0.5 (W + H)`` (``f_d``), the row
``tracker pelvis x f/f_d`` at the true focal.

Nothing is tuned; the numbers go to docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "bench"))

from accuracy import draw_specs  # noqa: E402

from slahmr import artifacts  # noqa: E402
from slahmr.body.kinematics import forward_kinematics  # noqa: E402
from slahmr.body.skeleton import SMPL_PARENTS  # noqa: E402
from slahmr.datasets.ground_truth import read_cameras_npz, read_gt_npz  # noqa: E402
from slahmr.evaluation.joints import eval14_from_smpl22  # noqa: E402
from slahmr.evaluation.metrics import align_per_frame, joint_errors  # noqa: E402
from slahmr.geometry import rotvec_to_rotmat  # noqa: E402
from slahmr.importers.common import ImportLog  # noqa: E402
from slahmr.importers.track_preds import read_smpl_json  # noqa: E402
from slahmr.synth import skeleton as sk  # noqa: E402
from slahmr.synth.demo import generate  # noqa: E402

STEPS = ("a0 rest", "a rest", "b0 anny as is", "b anny as is", "t0 anny transfer", "t anny transfer", "t anny fitted")
PHASES = ("tracker pelvis", "tracker pelvis x f/f_d", "PHALP+ (tracker on the body model)", "init", "stage 1", "stage 2")


def read_tracks(seq: Path) -> dict[int, dict[str, np.ndarray]]:
    """Person index -> {frames (K,), root_orient (K, 3) camera frame, pose_body (K, 21, 3), cam_trans (K, 3)}."""
    out = {}
    log = ImportLog()
    for d in sorted((seq / "track_preds").iterdir()):
        files = sorted(d.glob("*_smpl.json"))
        rows = [read_smpl_json(f, log) for f in files]
        out[int(d.name) - 1] = {"frames": np.array([int(f.name[:6]) - 1 for f in files]),
                                **{k: np.stack([r[k] for r in rows]) for k in ("root_orient", "pose_body", "cam_trans")}}
    return out


def pa_errors(pred22: np.ndarray, gt22: np.ndarray) -> np.ndarray:
    """Per-frame PA-MPJPE (N,) metres on the 14 evaluation joints."""
    p, g = eval14_from_smpl22(pred22), eval14_from_smpl22(gt22)
    return joint_errors(align_per_frame(p, g), g)


def rest_joints(rest: np.ndarray, root: np.ndarray, pose: np.ndarray) -> np.ndarray:
    local = rotvec_to_rotmat(torch.as_tensor(np.concatenate([root[:, None], pose], 1), dtype=torch.float64))
    return forward_kinematics(local, torch.from_numpy(rest), SMPL_PARENTS)[1].numpy()


def anny_joints(body, root: np.ndarray, pose: np.ndarray, shape, transfer: bool) -> np.ndarray:
    r, p, s = (torch.as_tensor(np.asarray(x), dtype=torch.float32) for x in (root, pose, shape))
    z = torch.zeros(len(root), 3)
    with torch.no_grad():
        if transfer:
            r, p, _ = body.from_smpl(r, p, z)
        return body.joints(r, p, z, s).double().numpy()


def camera_truth(seq: Path, p: int, frames: np.ndarray) -> np.ndarray:
    """(K, 22, 3) the skeleton's joints of person ``p`` in the camera frame of ``frames``."""
    gt = read_gt_npz(seq / "gt.npz")
    cams, _ = read_cameras_npz(seq / "cameras_gt.npz")
    return np.einsum("kij,knj->kni", cams.R_w2c[frames], gt.joints_world[p, frames]) + cams.t_w2c[frames][:, None]


def transfer_errors(seq_noisy: Path, seq_exact: Path, body) -> dict[str, list[np.ndarray]]:
    gt = read_gt_npz(seq_noisy / "gt.npz")
    people = json.loads(json.loads((seq_noisy / "meta.json").read_text())["description"])["people"]
    noisy, exact = read_tracks(seq_noisy), read_tracks(seq_exact)
    mean = body.mean_shape().double().numpy()
    transfer = hasattr(body, "from_smpl")
    out: dict[str, list[np.ndarray]] = {k: [] for k in STEPS}
    for p, n in noisy.items():
        if p not in exact:
            continue
        e = exact[p]
        common = np.intersect1d(n["frames"], e["frames"])
        i, j = np.searchsorted(n["frames"], common), np.searchsorted(e["frames"], common)
        truth = camera_truth(seq_noisy, p, common)
        rest = sk.canonical_rest(sk.bone_lengths(gt.joints_world[p]))
        fitted = np.asarray(people[p]["drawn_body"]["shape"])
        ro, pb, roe, pbe = n["root_orient"][i], n["pose_body"][i], e["root_orient"][j], e["pose_body"][j]
        out["a0 rest"].append(pa_errors(rest_joints(rest, roe, pbe), truth))
        out["a rest"].append(pa_errors(rest_joints(rest, ro, pb), truth))
        out["b0 anny as is"].append(pa_errors(anny_joints(body, roe, pbe, mean, False), truth))
        out["b anny as is"].append(pa_errors(anny_joints(body, ro, pb, mean, False), truth))
        if transfer:
            out["t0 anny transfer"].append(pa_errors(anny_joints(body, roe, pbe, mean, True), truth))
            out["t anny transfer"].append(pa_errors(anny_joints(body, ro, pb, mean, True), truth))
            out["t anny fitted"].append(pa_errors(anny_joints(body, ro, pb, fitted, True), truth))
    return out


# --------------------------------------------------------------------------------------------
# The pipeline's phases on the true cameras
# --------------------------------------------------------------------------------------------


def run_pipeline(work: Path, label: str, names: list[str], models) -> dict[str, Path]:
    """frames, tracks, keypoints, cameras (gt) and stages 1-2 of every noisy sequence; -> stage dirs."""
    from slahmr.cameras.step import estimate_cameras
    from slahmr.frames.step import extract_frames
    from slahmr.keypoints.step import import_keypoints
    from slahmr.optim.fit import run_fit
    from slahmr.pipeline import Plan
    from slahmr.tracks.step import import_tracks

    cfg = {"work_dir": str(work / label), "results_dir": str(work / label / "results"),
           "datasets": [{"name": "noisy", "type": "generic", "root": str(work / "noisy")}],
           "steps": {"cameras": {"method": "gt", "source": str(work / "noisy" / "{seq}" / "cameras_gt.npz")}}}
    plan = Plan(cfg)
    out = {}
    for seq in names:

        def a(step, chunk=None, seq=seq):
            return Path(plan.artifact(step, "noisy", seq, chunk))

        if not a("keypoints").is_file():
            extract_frames(plan.frame_source("noisy", seq), a("frames"), params=plan.params("frames", "noisy", seq))
            import_tracks(a("frames"), plan.tracks_inputs("noisy", seq)["source"], a("tracks"), params=plan.params("tracks", "noisy", seq))
            import_keypoints(a("tracks"), a("frames"), a("keypoints"), params=plan.params("keypoints", "noisy", seq))
        chunk = plan.chunks("noisy", seq)[0]
        if not a("stage2", chunk).is_file():
            estimate_cameras(a("frames"), a("cameras", chunk), a("tracks"), chunk, params=plan.params("cameras", "noisy", seq, chunk))
            fit = plan.params("fit", "noisy")
            run_fit(1, a("frames"), a("tracks"), a("keypoints"), a("cameras", chunk), a("stage1", chunk), params=fit, models=models)
            run_fit(2, a("frames"), a("tracks"), a("keypoints"), a("cameras", chunk), a("stage2", chunk), init=a("stage1", chunk),
                    params=fit, models=models)
        out[seq] = a("stage1", chunk).parent
    return out


def phase_errors(seq: Path, chunk_dir: Path, W: int, H: int) -> dict[str, tuple[list, list]]:
    """Per phase: (PA-MPJPE per person-frame, pelvis depth ratio per person-frame), detected frames."""
    s1, s2 = artifacts.read(chunk_dir / "stage1.h5", "stage1"), artifacts.read(chunk_dir / "stage2.h5", "stage2")
    _, K = read_cameras_npz(seq / "cameras_gt.npz")
    fi = np.asarray(s1["frame_index"])
    tracks = read_tracks(seq)
    out: dict[str, tuple[list, list]] = {k: ([], []) for k in PHASES}

    def add(name, pred, truth):
        out[name][0].append(pa_errors(pred, truth))
        out[name][1].append(pred[:, 0, 2] / truth[:, 0, 2])

    def camera(art, X):  # world (K, 22, 3) -> camera frame of the chunk's frames
        return np.einsum("kij,knj->kni", np.asarray(art["cam_R"], np.float64), X) + np.asarray(art["cam_t"], np.float64)[:, None]

    for b, tid in enumerate(s1["track_ids"]):
        p = int(tid) - 1
        det = np.flatnonzero(np.asarray(s1["vis"][b]) == 1)
        frames = fi[det]
        truth = camera_truth(seq, p, frames)
        tr = tracks[p]
        k = np.searchsorted(tr["frames"], frames)
        pel = (tr["cam_trans"][k] + sk.SMPL_J0)[:, None]  # the tracker's own pelvis, its focal f_d
        f = 0.5 * (K[frames, 0] + K[frames, 1])
        out["tracker pelvis"][1].append(pel[:, 0, 2] / truth[:, 0, 2])
        out["tracker pelvis x f/f_d"][1].append(pel[:, 0, 2] * f / (0.5 * (W + H)) / truth[:, 0, 2])
        add("PHALP+ (tracker on the body model)", np.asarray(s1["baseline/phalp_joints"][b], np.float64)[det], truth)
        add("init", camera({"cam_R": s1["cam_R"][det], "cam_t": np.asarray(s1["cam_t"])[det] / float(s1["alpha"])},
                           np.asarray(s1["baseline/init_joints"][b], np.float64)[det]), truth)
        for name, art in (("stage 1", s1), ("stage 2", s2)):
            add(name, camera({"cam_R": art["cam_R"][det], "cam_t": art["cam_t"][det]}, np.asarray(art["joints"][b], np.float64)[det]), truth)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--work", default="/tmp/slahmr-pose-transfer")
    ap.add_argument("--label", default="run", help="name of this code version's pipeline outputs under --work")
    ap.add_argument("--no-fit", action="store_true", help="only the tracker-level table")
    args = ap.parse_args()
    from slahmr.optim.fit import load_models

    torch.set_num_threads(1)
    body, prior = load_models({}, {}, torch.float32)[:2]
    work = Path(args.work)
    specs = draw_specs(args.sequences, args.seed, args.frames, "skeleton")
    total: dict[str, list[np.ndarray]] = {k: [] for k in STEPS}
    for spec in specs:
        a, b = work / "noisy" / spec.name, work / "exact" / spec.name
        if not (a / "meta.json").is_file():
            generate(spec, a, overwrite=True)
        if not (b / "meta.json").is_file():
            generate(replace(spec, noise=0.0), b, overwrite=True)
        errs = transfer_errors(a, b, body)
        print(f"{spec.name}: " + "  ".join(f"{k}={1000 * np.concatenate(v).mean():.1f}" for k, v in errs.items() if v), flush=True)
        for k, v in errs.items():
            total[k] += v
    print("\nPA-MPJPE (mm, 14 joints, mean over every detected person-frame):")
    for k, v in total.items():
        if v:
            e = np.concatenate(v)
            print(f"  {k:18s} {1000 * e.mean():6.1f}  (median {1000 * np.median(e):5.1f}, frames {e.size})")
    if args.no_fit:
        return 0
    dirs = run_pipeline(work, args.label, [s.name for s in specs], (body, prior))
    phases: dict[str, tuple[list, list]] = {k: ([], []) for k in PHASES}
    print(f"\nphases ({args.label}; true cameras, alpha fixed): PA-MPJPE mm / pelvis depth ratio (pred / truth)")
    for spec in specs:
        res = phase_errors(work / "noisy" / spec.name, dirs[spec.name], spec.width, spec.height)
        cells = []
        for k, (e, z) in res.items():
            phases[k][0].extend(e)
            phases[k][1].extend(z)
            pa = f"{1000 * np.concatenate(e).mean():.1f} / " if e else ""
            cells.append(f"{k}: {pa}{np.concatenate(z).mean():.3f}")
        print(f"  {spec.name}: " + "; ".join(cells), flush=True)
    print("overall:")
    for k, (e, z) in phases.items():
        pa = f"PA-MPJPE {1000 * np.concatenate(e).mean():6.1f}  " if e else " " * 17
        print(f"  {k:36s} {pa}depth ratio {np.concatenate(z).mean():.3f} (median {np.median(np.concatenate(z)):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
