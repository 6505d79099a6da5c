"""Where the world error comes from: W-MPJPE and WA-MPJPE of an accuracy run taken apart.

    PYTHONPATH=src python bench/world_error.py /tmp/slahmr-accuracy-2 [--phases "stage 2,stage 3"] [--csv out.csv]

Reads a ``bench/accuracy.py`` work folder (its ``config.yaml``, the stage artifacts and each
chunk's ``evaluate.h5`` for the track-to-person match) and recomputes, per sequence and phase, on
the same 14 evaluation joints and frames as the report:

- ``w``: W-MPJPE as reported (one similarity fitted on the first 2 evaluated frames of the first
  track, applied to everything; SLAHMR's ``fa_jmse``), and ``w10`` with 10 frames;
- ``w_rs``: the same but with WA's rotation and scale and only the translation taken from the
  first 2 frames: what W would be if the first frames fixed the origin only. ``W - w_rs`` is the
  part of W that the 2-frame fit's rotation and scale add (``rot_deg``: the angle between the
  2-frame rotation and WA's; ``scale_ratio``: their scales' ratio);
- ``orient_first_deg`` / ``orient_deg``: after WA's alignment, the angle of each frame's body
  orientation error (a rotation fitted to its 14 joints), on the 2 frames that W aligns on and on
  all frames;
- ``wa``: WA-MPJPE, split into ``wa_root`` (mean pelvis distance after WA's alignment: the
  trajectories) and ``wa_local`` (the error left with every frame's pelvis moved onto the
  truth's: orientation and pose);
- ``drift_mm_per_s``: the slope of the W error over time on the first track (how fast the
  2-frame alignment's error grows);
- ``acc``: SLAHMR's ``acc_norm`` as the report's Acc (mm/frame², differenced over the flattened
  list as the official code does: across track boundaries, gaps and the association's identity
  switches), ``acc_consecutive`` the same at the triplets of three consecutive frames of one
  (track, person) pair only (the report's Acc (consecutive)), and ``acc_broken_pct`` the share of triplets that are not.

The last lines are the means over the sequences (``mean_<column>=``). ``--ends N`` adds the body
orientation error (after WA's alignment, as ``orient_deg``) by a frame's distance from its track's
first and last evaluated frame, pooled over the sequences' tracks: ``ends_start_deg=`` (frames
0..N-1 after the start), ``ends_end_deg=`` (0..N-1 before the end) and ``ends_mid_deg=`` (the frames
at least N from both), per phase: whether the track starts are worse than the rest because they
are ends (both ends worse: the temporal terms' one-sided support) or because they are starts.
Nothing is written except ``--csv``. It does not run any fit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from slahmr import artifacts
from slahmr.config import read_yaml, section_params, step_params
from slahmr.evaluation.evaluate import evaluated_pairs
from slahmr.evaluation.joints import resolve_protocol
from slahmr.evaluation.metrics import (
    EVAL14_HIPS,
    accel_error_official,
    accel_error_official_at,
    align_first,
    align_global,
    consecutive_triplets,
    joint_errors,
)
from slahmr.evaluation.phases import read_stages
from slahmr.evaluation.run import phase_predictions, truth_and_keypoints
from slahmr.geometry.alignment import apply_similarity, umeyama
from slahmr.geometry.rotations import angle_between, rotation_angle


def orientation_errors(aligned: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(N,) degrees: each frame's body orientation error left after WA's alignment (``aligned``:
    the prediction under :func:`align_global`), a rotation fitted to its joints; ``orient_deg``'s
    per-frame values."""
    _, Rf, _ = umeyama(aligned, gt, with_scale=False)
    return np.degrees(rotation_angle(Rf))


def decompose(pred: np.ndarray, gt: np.ndarray, track: np.ndarray, frame: np.ndarray, fps: float,
              person: np.ndarray | None = None, ends: int = 0) -> dict[str, float]:
    """The columns of the module docs for one phase's flattened pairs (NxJx3, metres); with
    ``ends`` > 0 also ``_ends``, the :func:`end_profile` of the per-frame orientation errors."""
    s2, R2, _ = umeyama(pred[:2].reshape(-1, 3), gt[:2].reshape(-1, 3))
    aligned, (sg, Rg, _) = align_global(pred, gt)
    # WA's rotation and scale, the translation that puts the first 2 frames' centroid on the truth's
    c_p, c_g = pred[:2].reshape(-1, 3).mean(0), gt[:2].reshape(-1, 3).mean(0)
    t_rs = c_g - sg * Rg @ c_p
    w_rs = joint_errors(apply_similarity(sg, Rg, t_rs, pred.reshape(-1, 3)).reshape(pred.shape), gt)
    e_w = joint_errors(align_first(pred, gt, 2), gt)
    root_p, root_g = aligned[:, list(EVAL14_HIPS)].mean(1), gt[:, list(EVAL14_HIPS)].mean(1)  # the pelvis: mid-hips
    local = aligned - root_p[:, None] + root_g[:, None]
    rot_f = orientation_errors(aligned, gt)  # per frame: the body's orientation error left after WA
    first = track == track[0]
    tt = frame[first] / fps
    slope = float(np.polyfit(tt, e_w[first], 1)[0]) if first.sum() > 2 else float("nan")
    person = track if person is None else person
    cons = consecutive_triplets(track, person, frame)
    out = {
        "w": 1000 * e_w.mean(),
        "w10": 1000 * joint_errors(align_first(pred, gt, 10), gt).mean() if len(pred) >= 10 else float("nan"),
        "w_rs": 1000 * w_rs.mean(),
        "rot_deg": float(np.degrees(angle_between(R2, Rg))),
        "scale_ratio": float(s2 / sg),
        "orient_first_deg": float(rot_f[:2].mean()),
        "orient_deg": float(rot_f.mean()),
        "wa": 1000 * joint_errors(aligned, gt).mean(),
        "wa_root": 1000 * np.linalg.norm(root_p - root_g, axis=-1).mean(),
        "wa_local": 1000 * joint_errors(local, gt).mean(),
        "drift_mm_per_s": 1000 * slope,
        "acc": 1000 * accel_error_official(pred, gt),
        "acc_consecutive": 1000 * accel_error_official_at(pred, gt, cons),
        "acc_broken_pct": 100.0 * (1 - len(cons) / max(len(pred) - 2, 1)),
        "frames": len(pred),
    }
    if ends:
        out["_ends"] = end_profile(rot_f, track, frame, ends)
    return out


def end_profile(rot_deg: np.ndarray, track: np.ndarray, frame: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Sums and counts of per-frame values ``rot_deg`` (N,) by distance from the track's first and
    last evaluated frame: ``start_sum``/``start_n`` and ``end_sum``/``end_n`` (n,) for distances
    0..n-1, ``mid_sum``/``mid_n`` () for the frames at least ``n`` from both (pooled over calls by
    adding them)."""
    out = {k: np.zeros(n) for k in ("start_sum", "start_n", "end_sum", "end_n")}
    out.update(mid_sum=np.zeros(()), mid_n=np.zeros(()))
    for t in np.unique(track):
        m = track == t
        f, r = frame[m], rot_deg[m]
        i0, i1 = f - f.min(), f.max() - f
        for key, i in (("start", i0), ("end", i1)):
            near = i < n
            np.add.at(out[f"{key}_sum"], i[near], r[near])
            np.add.at(out[f"{key}_n"], i[near], 1)
        mid = (i0 >= n) & (i1 >= n)
        out["mid_sum"] += r[mid].sum()
        out["mid_n"] += mid.sum()
    return out


def sequence_rows(work: Path, spec: dict, seq: str, phases: list[str], cfg: dict, ends: int = 0) -> list[dict]:
    d = Path(work) / spec["name"] / seq
    chunks = [c for c in sorted(d.glob("shot-*")) + sorted(d.glob("[0-9]*-[0-9]*")) if (c / "evaluate.h5").exists()]
    if not chunks:
        return []
    p = step_params("evaluate", (cfg.get("steps") or {}).get("evaluate") or {})
    body_p = section_params("body", cfg.get("body") or {})
    protocol = resolve_protocol(p["joints"], body_p["backend"], body_p["h36m_regressor"])
    fr = artifacts.read(d / "frames.h5", "frames")
    fps = float(fr.attrs["fps"])
    rows = []
    for chunk_dir in chunks:
        stages = read_stages({k: chunk_dir / f"{k}.h5" if (chunk_dir / f"{k}.h5").exists() else None for k in ("stage1", "stage2", "stage3")})
        preds, ids, fi = phase_predictions(stages, protocol)
        gt, _ = truth_and_keypoints(spec, seq, fr, fi, protocol, p, body_p, d / "keypoints.h5", ids, "fitted")
        match = np.asarray(artifacts.read(chunk_dir / "evaluate.h5", "evaluate")["match"])
        for name in phases:
            ph = preds.get(name)
            if ph is None or ph.failed:
                continue
            flat, _, _ = evaluated_pairs(ph.joints, ph.track_mask, gt, match)
            if flat.n < 10:
                continue
            rows.append({"seq": seq, "chunk": chunk_dir.name, "phase": name,
                         **decompose(flat.pred, flat.gt, flat.track, flat.frame, fps, flat.person, ends)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("work", type=Path, help="a bench/accuracy.py work folder (holds config.yaml)")
    ap.add_argument("--phases", default="stage 2 (w/o last stage),stage 3 (full system)", help="comma-separated phase names of the report")
    ap.add_argument("--csv", type=Path, default=None)
    ap.add_argument("--ends", type=int, default=0, metavar="N", help="print the orientation error by distance (0..N-1 frames) from the track ends")
    args = ap.parse_args()
    cfg = read_yaml(args.work / "config.yaml", "the accuracy run's config")
    phases = [s.strip() for s in args.phases.split(",") if s.strip()]
    rows = []
    for spec in cfg["datasets"]:
        for s in spec["options"]["specs"]:
            rows += sequence_rows(Path(cfg["work_dir"]), spec, s["name"], phases, cfg, args.ends)
    if not rows:
        raise SystemExit(f"{args.work}: no evaluated chunk found")
    profiles = [(r["phase"], r.pop("_ends")) for r in rows if "_ends" in r]
    df = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_columns", 20, "display.float_format", "{:.1f}".format):
        print(df.to_string(index=False))
        last = df[df.phase == phases[-1]]
        print(f"\nmeans over {len(last)} chunks, {phases[-1]}:")
        for k in ("w", "w10", "w_rs", "rot_deg", "scale_ratio", "orient_first_deg", "orient_deg", "wa", "wa_root", "wa_local", "drift_mm_per_s", "acc", "acc_consecutive", "acc_broken_pct"):
            print(f"mean_{k}={last[k].mean():.3f}")
    for name in phases if args.ends else []:
        got = [e for ph, e in profiles if ph == name]
        if not got:
            continue
        tot = {k: sum(e[k] for e in got) for k in got[0]}
        fmt = lambda s, c: " ".join(f"{x:.1f}" for x in s / np.maximum(c, 1))  # noqa: E731
        print(f"\n{name}: orientation error (deg) by frames from the track ends ({int(tot['start_n'][0])} tracks)")
        print(f"ends_start_deg={fmt(tot['start_sum'], tot['start_n'])}")
        print(f"ends_end_deg={fmt(tot['end_sum'], tot['end_n'])}")
        print(f"ends_mid_deg={float(tot['mid_sum'] / max(tot['mid_n'], 1)):.1f}")
    if args.csv:
        df.to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
