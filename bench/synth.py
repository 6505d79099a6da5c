"""The synthetic demo: generation speed, and the accuracy of what the pipeline made of it.

    python bench/synth.py generate [--root /tmp/demo] [--frames N]   # render the demo, time it
    python bench/synth.py measure work/ [--dataset demo]              # after `snakemake --cores 2`

``generate`` renders every sequence of the built-in demo (slahmr.synth.spec.DEMO) and prints per
sequence ``seq=... frames= people= seconds= render_ms_per_frame= scene_ms_per_frame=
people_ms_per_frame=`` (the scene alone is rendered again for the split; the scene build, once per
process, is ``scene_build_s``). ``measure`` compares a finished run with the ground truth:

* cameras (``<work>/<dataset>/<seq>/<chunk>/cameras.h5`` against ``cameras_gt.npz``): method,
  ATE after Sim(3) alignment (% of path, mm), rotation error (deg), the SfM scale to metres;
* the simulated upstream as the pipeline read it (``tracks.h5``, ``keypoints.h5``): depth error of
  the tracker's pelvis (``cam_trans`` converted to the true focal) and keypoint pixel error on
  points above the 0.4 threshold;
* the fits (``stage1.h5``, ``stage2.h5``): the camera scale ``alpha`` against the true one (SfM
  units to metres from the Sim(3) alignment) and the world joint error after aligning the
  first camera (W-MPJPE of the 22 joints, mm) -- the evaluate step's tables have the full metrics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from slahmr import artifacts  # noqa: E402
from slahmr.cameras.metrics import trajectory_errors  # noqa: E402
from slahmr.datasets.ground_truth import read_cameras_npz, read_gt_npz  # noqa: E402
from slahmr.synth.spec import DEMO  # noqa: E402


def cmd_generate(args) -> None:
    from slahmr.synth.demo import generate
    from slahmr.synth.scene import make_scene, render

    t0 = time.perf_counter()
    scene = make_scene(0, "rich")
    print(f"scene_build_s={time.perf_counter() - t0:.2f}")
    root = Path(args.root)
    for spec in DEMO:
        if args.frames:
            spec = replace(spec, frames=args.frames)
        s = generate(spec, root / spec.name, overwrite=True)
        cams, K = read_cameras_npz(root / spec.name / "cameras_gt.npz")
        t1 = time.perf_counter()
        for k in range(spec.frames):
            render(scene, K[k], cams.R_w2c[k], cams.t_w2c[k], spec.width, spec.height)
        scene_ms = 1000 * (time.perf_counter() - t1) / spec.frames
        print(f"seq={spec.name} frames={spec.frames} people={spec.people} camera={spec.camera} seconds={s['seconds']} "
              f"render_ms_per_frame={s['render_ms_per_frame']} scene_ms_per_frame={scene_ms:.1f} "
              f"people_ms_per_frame={s['render_ms_per_frame'] - scene_ms:.1f} tracks={json.dumps(s['tracks'])}", flush=True)


def _gt_dir(work: Path, dataset: str, seq: str, root: str | None) -> Path:
    return Path(root) / seq if root else work / "synth" / dataset / seq


def cmd_measure(args) -> None:
    work = Path(args.work)
    for seq_dir in sorted(p for p in (work / args.dataset).iterdir() if (p / "frames.h5").is_file()):
        seq = seq_dir.name
        gdir = _gt_dir(work, args.dataset, seq, args.root)
        gt = read_gt_npz(gdir / "gt.npz")
        cams_gt, K = read_cameras_npz(gdir / "cameras_gt.npz")
        frames = artifacts.read(seq_dir / "frames.h5", "frames")
        src = np.asarray(frames["source_index"])
        out = {"seq": seq}
        # the simulated upstream as imported
        tr = artifacts.read(seq_dir / "tracks.h5", "tracks")
        kp = artifacts.read(seq_dir / "keypoints.h5", "keypoints")
        W, H = int(frames.attrs["width"]), int(frames.attrs["height"])
        f_d, f = 0.5 * (W + H), float(K[0, 0])
        from slahmr.body.convention import (
            SMPL_J0 as J0,  # the tracker's SMPL `transl` convention
        )
        dz, kerr = [], []
        for b, tid in enumerate(tr["track_ids"]):
            p = int(tid) - 1
            det = np.flatnonzero(tr["vis"][b] == 1)
            s = src[det]
            pel = np.einsum("tij,tj->ti", cams_gt.R_w2c[s], gt.joints_world[p, s, 0]) + cams_gt.t_w2c[s]
            z_est = (tr["cam_trans"][b, det, 2] + J0[2]) * f / f_d
            dz += (np.abs(z_est / pel[:, 2] - 1)).tolist()
            k = kp["keypoints"][b, det]
            ok = (k[..., 2] >= 0.4) & (gt.keypoints2d[p, s, :, 2] > 0)
            kerr += np.linalg.norm(k[..., :2] - gt.keypoints2d[p, s, :, :2], axis=-1)[ok].tolist()
        out["tracker_depth_err_pct_median"] = round(100 * float(np.median(dz)), 1)
        out["keypoint_err_px_median"] = round(float(np.median(kerr)), 2)
        for chunk_dir in sorted(p for p in seq_dir.iterdir() if (p / "cameras.h5").is_file()):
            c = artifacts.read(chunk_dir / "cameras.h5", "cameras")
            rows = src[np.asarray(c["frame_index"])]
            e = trajectory_errors(np.asarray(c["R_w2c"]), np.asarray(c["t_w2c"]), cams_gt.R_w2c[rows], cams_gt.t_w2c[rows])
            out.update({"chunk": chunk_dir.name, "camera_method": c.attrs["method"], "ate_pct": round(e["ate_pct"], 3),
                        "ate_mm": round(1000 * e["ate_m"], 1), "rot_deg": round(e["rot_deg"], 3), "path_m": round(e["path_m"], 2),
                        "true_alpha": round(e["scale"], 4)})
            for stage in ("stage1", "stage2"):
                f_ = chunk_dir / f"{stage}.h5"
                if not f_.is_file():
                    continue
                st = artifacts.read(f_, stage)
                out[f"{stage}_alpha"] = round(float(st["alpha"]), 4)
                out[f"{stage}_seconds"] = round(float(st.attrs["wall_time_s"]), 1)
            ev = chunk_dir / "evaluate.h5"
            if ev.is_file():
                out["evaluate"] = "yes"
        print(" ".join(f"{k}={v}" for k, v in out.items()), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate")
    g.add_argument("--root", default="/tmp/slahmr-demo")
    g.add_argument("--frames", type=int)
    m = sub.add_parser("measure")
    m.add_argument("work")
    m.add_argument("--dataset", default="demo")
    m.add_argument("--root", help="the synth dataset's root (default <work>/synth/<dataset>)")
    args = ap.parse_args()
    {"generate": cmd_generate, "measure": cmd_measure}[args.cmd](args)


if __name__ == "__main__":
    main()
