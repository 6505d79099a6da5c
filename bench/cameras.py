"""Speed and accuracy of the cameras step on rendered sequences with known cameras.

Renders sequences of the synthetic scene (slahmr.synth) along several trajectories — some with
moving textured billboards standing in for people, their boxes given as tracks so that SfM masks
them — runs ``slahmr.cameras.estimate_cameras`` on each and prints one line per sequence:

    seq=walk frames=100 expect=sfm method=sfm_global ok=1 ate_pct=0.05 ate_mm=2.6 rot_deg=0.03 sec_per_frame=0.21 checks=...

``ate_pct``: ATE after Sim(3) alignment as % of the path length (targets: ≤ 1 % on sequences with
translation); ``rot_deg``: mean rotation error after the best global rotation (target ≤ 0.5°);
``sec_per_frame``: wall time of the step per input frame (target ≤ 0.4 s on 2 cores);
``cpu_per_frame``: CPU time of the process per frame (COLMAP runs in one thread, so on an idle
machine the two agree; on a shared machine wall time grows with the load, CPU time does not); ``ok``: the
method class matches the expectation (sfm / rotation_only / static / low confidence; a near-static
camera may come out static or rotation-only: both hold the translation at zero). TUM replays need
``../shared`` (or ``SLAHMR_SHARED``) and are skipped without it.

    python bench/cameras.py                      # all sequences, 100 frames each
    python bench/cameras.py --only walk,pan      # a subset
    python bench/cameras.py --frames 60 --repeat 2   # shorter; rerun to check determinism

``--accuracy WORK`` runs the step instead on the sequences of an accuracy-bench folder
(``python bench/accuracy.py --dry-run --work WORK`` writes its config, ``snakemake --until
cameras --configfile WORK/config.yaml`` its frames and tracks), with the workflow's parameters
(the dataset's intrinsics held fixed) and its ground truth, and also scores the ground: the scale
it implies (true camera height over the SfM one, ``ground_alpha``) against the true scale of the
cameras (``alpha_true``, the Sim(3) of the ATE), and its normal against the true up::

    python bench/cameras.py --accuracy /tmp/slahmr-accuracy-2 [--existing]   # --existing: score the cameras.h5 there
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from slahmr import artifacts  # noqa: E402
from slahmr.cameras import estimate_cameras  # noqa: E402
from slahmr.cameras.metrics import trajectory_errors  # noqa: E402
from slahmr.frames import extract_frames  # noqa: E402
from slahmr.synth.scene import make_scene  # noqa: E402
from slahmr.synth.sequence import make_standins, render_sequence, standin_boxes, tracks_data  # noqa: E402
from slahmr.synth.trajectories import make_trajectory  # noqa: E402

SHARED = Path(os.environ.get("SLAHMR_SHARED", REPO.parent / "shared"))  # ../shared beside the checkout
TUM = SHARED / "cameras" / "tum-rgbd"
W, H = 640, 480
F = 320.0 / np.tan(np.radians(65.0 / 2))  # 65° horizontal field of view
K = np.array([F, F, W / 2, H / 2])

PEOPLE = {  # stand-ins: (start xy, velocity xy) in m, m/s
    "walk": [((0.6, -1.2), (0.0, 1.0)), ((-1.6, 1.0), (0.8, 0.1)), ((2.2, 3.0), (-0.7, -0.3))],
    "follow": [((-0.6, -3.2), (0.1, 0.8)), ((1.5, 0.0), (-0.6, 0.2))],
    "orbit": [((1.5, 4.0), (-0.6, 0.4)), ((-2.0, 3.0), (0.8, 0.3))],
}

# name: trajectory, options, people key, texture, expected class, intrinsics known
SEQUENCES = {
    "walk": ("walk", {}, None, "rich", "sfm", True),
    "walk_people": ("walk", {}, "walk", "rich", "sfm", True),
    "walk_estK": ("walk", {}, None, "rich", "sfm", False),
    "follow_people": ("follow", {}, "follow", "rich", "sfm", True),
    "orbit": ("orbit", {}, None, "rich", "sfm", True),
    "orbit_people": ("orbit", {}, "orbit", "rich", "sfm", True),
    "handheld_pan": ("handheld_pan", {}, None, "rich", "sfm", True),
    "pan": ("pan", {}, None, "rich", "rotation_only", True),
    "near_static": ("near_static", {}, None, "rich", "static|rotation_only", True),
    "static": ("static", {}, None, "rich", "static", True),
    "tum_fr1_xyz": ("tum", {"path": TUM / "freiburg1_xyz-groundtruth.txt", "start_s": 2.0}, None, "rich", "sfm", True),
    "tum_fr2_desk": ("tum", {"path": TUM / "fr2_desk_groundtruth.txt", "start_s": 3.0}, None, "rich", "sfm", True),
    "low_texture": ("walk", {}, None, "low", "low_confidence", True),
}


def render(name: str, n: int, root: Path, reuse: bool = False) -> tuple[Path, Path | None, np.ndarray, np.ndarray]:
    traj, opts, people, texture, _, _ = SEQUENCES[name]
    R, t = make_trajectory(traj, n, 30.0, seed=0, **opts)
    d = root / name
    if reuse and (d / "frames.h5").is_file() and artifacts.read(d / "frames.h5", "frames").dims["N"] == n:
        return d / "frames.h5", (d / "tracks.h5" if people else None), R, t
    if d.exists():
        shutil.rmtree(d)
    standins = make_standins(np.random.default_rng(7), PEOPLE[people]) if people else []
    render_sequence(make_scene(0, texture), K, R, t, W, H, d / "images", standins=standins, seed=1)
    frames = extract_frames(d / "images", d / "frames.h5", d / "frames", {"image_fps": 30.0})
    tracks = None
    if standins:
        boxes, vis = standin_boxes(standins, K, R, t, 30.0, W, H)
        data, attrs = tracks_data(boxes, vis, W, H, F)
        tracks = artifacts.write(d / "tracks.h5", "tracks", data, attrs)
    return frames.path, tracks, R, t


def classify(art) -> str:
    conf = art.attrs["diagnostics"].get("confidence", "high")
    m = art.attrs["method"]
    if conf == "low":
        return "low_confidence"
    return "sfm" if m.startswith("sfm") else m


def ground_errors(art, R_gt: np.ndarray, t_gt: np.ndarray, e: dict) -> dict:
    """The ground of a cameras artifact against the truth (synth: z up, floor z = 0, metres)."""
    if "ground" not in art.attrs:  # a schema-v1 file (main before the ground)
        return {}
    from slahmr.cameras.assemble import align_rotations
    from slahmr.cameras.ground import read_ground
    from slahmr.geometry import camera_centers

    g = read_ground(art)
    if g is None:
        return {"ground": "none"}
    h_sfm = g.camera_heights(art["R_w2c"], art["t_w2c"])
    h_true = camera_centers(R_gt, t_gt)[:, 2]
    alpha_g = float(np.median(h_true / h_sfm))
    Q = align_rotations(art["R_w2c"], R_gt)  # R_gt ≈ R Q: SfM world -> true world is Qᵀ
    n_true = Q.T @ g.normal
    out = {"ground": "found", "ground_alpha": alpha_g, "ground_normal_err_deg": float(np.degrees(np.arccos(np.clip(n_true[2], -1, 1)))),
           "ground_inliers": g.inliers, "ground_rms_rel": g.rms_rel, "ground_up_angle_deg": g.up_angle_deg}
    if np.isfinite(e["scale"]):
        out["ground_alpha_err_pct"] = 100 * abs(alpha_g / e["scale"] - 1)
    return out


def accuracy_sequences(work: Path, overrides: dict, out: Path, existing: bool, only: list[str] | None = None) -> int:
    """Run (or, with ``existing``, score) the cameras step on an accuracy-bench folder's sequences."""
    import yaml

    from slahmr.pipeline import Plan

    plan = Plan(yaml.safe_load((work / "config.yaml").read_text()))
    rows = []
    for ds in plan.datasets():
        for seq in plan.sequences(ds):
            if only and seq.name not in only:
                continue
            for chunk in plan.chunks(ds, seq.name) or ["all"]:
                frames_h5 = Path(plan.artifact("frames", ds, seq.name))
                tracks_h5 = Path(plan.artifact("tracks", ds, seq.name))
                if not frames_h5.is_file():
                    print(f"seq={seq.name} skipped=1 reason=no_frames ({frames_h5})")
                    continue
                gt = plan.ground_truth(ds, seq.name)
                if existing:
                    t0 = c0 = 0.0
                    path = Path(plan.artifact("cameras", ds, seq.name, chunk))
                    if not path.is_file():
                        print(f"seq={seq.name} skipped=1 reason=no_cameras ({path})")
                        continue
                    art = artifacts.read(path, "cameras")
                else:
                    p = {**plan.params("cameras", ds, seq.name, chunk), **overrides}
                    t0, c0 = time.perf_counter(), time.process_time()
                    art = estimate_cameras(frames_h5, out / seq.name / chunk / "cameras.h5", tracks_h5 if tracks_h5.is_file() else None, chunk, p)
                    t0, c0 = time.perf_counter() - t0, time.process_time() - c0
                src = np.asarray(artifacts.read(frames_h5, "frames")["source_index"])[np.asarray(art["frame_index"])]
                R_gt, t_gt = gt.cameras.R_w2c[src], gt.cameras.t_w2c[src]
                e = trajectory_errors(art["R_w2c"], art["t_w2c"], R_gt, t_gt)
                g = ground_errors(art, R_gt, t_gt, e)
                d = art.attrs["diagnostics"]
                rows.append(e["ate_pct"])
                sec = art.attrs["timings"]["total"] if "timings" in art.attrs else d.get("seconds", t0)  # v1 kept it in the diagnostics
                print(f"seq={seq.name} chunk={chunk} method={art.attrs['method']} confidence={d.get('confidence')} ate_pct={e['ate_pct']:.3f} "
                      f"ate_mm={1000 * e['ate_m']:.1f} path_m={e['path_m']:.2f} rot_deg={e['rot_deg']:.3f} rot_max_deg={e['rot_max_deg']:.3f} "
                      f"alpha_true={e['scale']:.3f} sec={sec:.1f} cpu={c0:.1f} points={art.dims.get('P', 0)} "
                      + " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in g.items())
                      + f" checks={','.join(d.get('checks_fired', [])) or 'none'}", flush=True)
    finite = [r for r in rows if np.isfinite(r)]
    print(f"mean_ate_pct={np.mean(finite):.3f} sequences_with_path={len(finite)} worst_ate_pct={max(finite):.3f}" if finite else "no sequence with a path")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", help="comma-separated sequence names")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--out", default="/tmp/slahmr-bench-cameras")
    ap.add_argument("--params", default="{}", help="steps.cameras overrides (JSON)")
    ap.add_argument("--repeat", type=int, default=1, help="run the step this many times per sequence (determinism)")
    ap.add_argument("--reuse", action="store_true", help="reuse rendered sequences already in --out")
    ap.add_argument("--accuracy", help="an accuracy-bench work folder: run the step on its sequences (see above)")
    ap.add_argument("--existing", action="store_true", help="with --accuracy: score the cameras.h5 the workflow wrote there")
    ap.add_argument("-v", action="store_true")
    args = ap.parse_args(argv)
    import json

    logging.basicConfig(level=logging.INFO if args.v else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.accuracy:
        return accuracy_sequences(Path(args.accuracy), json.loads(args.params), Path(args.out), args.existing, args.only.split(",") if args.only else None)
    names = args.only.split(",") if args.only else list(SEQUENCES)
    root = Path(args.out)
    root.mkdir(parents=True, exist_ok=True)
    overrides = json.loads(args.params)
    for name in names:
        traj, opts, people, texture, expect, known = SEQUENCES[name]
        if traj == "tum" and not Path(opts["path"]).is_file():
            print(f"seq={name} skipped=1 reason=no_shared_tum_file")
            continue
        frames_h5, tracks_h5, R_gt, t_gt = render(name, args.frames, root, args.reuse)
        p = dict(overrides)
        if known:
            p["intrins"] = K.tolist()
        digests = []
        for _rep in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            art = estimate_cameras(frames_h5, root / name / "cameras.h5", tracks_h5, "all", p)
            sec, cpu = time.perf_counter() - t0, time.process_time() - c0
            digests.append(np.concatenate([art["R_w2c"].ravel(), art["t_w2c"].ravel()]).tobytes())
        e = trajectory_errors(art["R_w2c"], art["t_w2c"], R_gt, t_gt)
        d = art.attrs["diagnostics"]
        got = classify(art)
        st = art["status"]
        counts = "/".join(f"{artifacts.CAMERA_STATUS[int(c)]}:{int(k)}" for c, k in zip(*np.unique(st, return_counts=True)))
        extra = ""
        if not known:
            extra = f" focal_px={d.get('estimated_focal_px', d.get('calibrated_focal_px'))} true_focal_px={F:.1f}"
        if args.repeat > 1:
            extra += f" identical_reruns={int(len(set(digests)) == 1)}"
        print(
            f"seq={name} frames={args.frames} expect={expect} method={art.attrs['method']} ok={int(got in expect.split('|'))} "
            f"ate_pct={e['ate_pct']:.3f} ate_mm={1000 * e['ate_m']:.1f} path_m={e['path_m']:.2f} rot_deg={e['rot_deg']:.3f} "
            f"rot_max_deg={e['rot_max_deg']:.3f} sec_per_frame={sec / args.frames:.3f} sec={sec:.1f} cpu_per_frame={cpu / args.frames:.3f} "
            f"keyframes={d.get('keyframes')} mappers={','.join(d.get('mappers_run', [])) or '-'} "
            f"rot_share={d.get('rot_only_pair_share', float('nan')):.2f} parallax_px={d.get('parallax_px', float('nan')):.2f} "
            f"flow_px={d.get('raw_flow_px', float('nan')):.2f} rot_range_deg={d.get('rotation_range_deg', float('nan')):.2f} "
            f"status={counts} checks={','.join(d.get('checks_fired', [])) or 'none'}{extra}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
