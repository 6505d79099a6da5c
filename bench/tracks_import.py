"""Import speed of the tracks and keypoints steps on a PHALP-sized pkl (run by hand).

    PYTHONPATH=src python bench/tracks_import.py [--frames 600] [--tracks 8]

Writes a synthetic 4D-Humans pkl (joblib, compress=3, the official dump settings) for FRAMES
frames and TRACKS tracks (each detected on ~85 % of its span, with stale entries), then times:
joblib.load alone (the baseline every importer pays), slahmr tracks, slahmr keypoints. Prints
name=value lines. Uses the fixture writers of tests/datafixtures.py.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--tracks", type=int, default=8)
    args = ap.parse_args()

    import joblib
    import numpy as np

    from datafixtures import TruthTrack, image_names, phalp_frames, write_frames, write_pkl
    from slahmr.frames import extract_frames
    from slahmr.keypoints import import_keypoints
    from slahmr.tracks import import_tracks

    rng = np.random.default_rng(0)
    tracks = []
    for k in range(args.tracks):
        s = int(rng.integers(0, args.frames // 4))
        e = int(rng.integers(3 * args.frames // 4, args.frames))
        frames = [i for i in range(s, e) if rng.random() < 0.85]
        tracks.append(TruthTrack(k + 1, frames))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        names = image_names(args.frames)
        write_frames(tmp / "imgs", names)
        extract_frames(tmp / "imgs", tmp / "w" / "frames.h5")
        t0 = time.perf_counter()
        pkl = write_pkl(tmp / "seq.pkl", phalp_frames(names, tracks))
        t_write = time.perf_counter() - t0
        t0 = time.perf_counter()
        joblib.load(pkl)
        t_load = time.perf_counter() - t0
        t0 = time.perf_counter()
        tr = import_tracks(tmp / "w" / "frames.h5", pkl, tmp / "w" / "tracks.h5", {"max_tracks": args.tracks})
        t_tracks = time.perf_counter() - t0
        t0 = time.perf_counter()
        import_keypoints(tmp / "w" / "tracks.h5", tmp / "w" / "frames.h5", tmp / "w" / "kp.h5")
        t_kp = time.perf_counter() - t0
        n_det = int((tr["vis"] == 1).sum())
        print(f"frames={args.frames}")
        print(f"tracks={tr.dims['B']}")
        print(f"detections={n_det}")
        print(f"pkl_mb={pkl.stat().st_size / 1e6:.2f}")
        print(f"pkl_write_s={t_write:.2f}")
        print(f"joblib_load_s={t_load:.2f}")
        print(f"tracks_step_s={t_tracks:.2f}")
        print(f"keypoints_step_s={t_kp:.2f}")
        print(f"tracks_over_load={t_tracks / t_load:.2f}")
        print(f"keypoints_over_load={t_kp / t_load:.2f}")
        print(f"tracks_us_per_detection={1e6 * t_tracks / n_det:.0f}")


if __name__ == "__main__":
    main()
