"""Per-box cost of the keypoint detector's own pre/post-processing (run by hand).

    PYTHONPATH=src python bench/detector.py [--boxes 8] [--repeats 30]

On the parity images and the tiny ONNX models of tests/pose_models.py (256x192 input), times per
box: the crop (cv2.warpAffine), the normalisation (table lookup) against the float64 arithmetic
it replaces (the baseline, same numbers), SimCC and heatmap (DARK) decoding, and the whole
``PoseModel`` call including the tiny model's inference. Median of REPEATS runs. Prints
name=value lines. A real RTMPose-m / ViTPose-B costs tens of ms per box on CPU in inference alone,
so these figures are what the detector adds on top of the model.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))


def _ms(f, repeats: int) -> float:
    f()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--boxes", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()

    import numpy as np

    import pose_models as pm
    from slahmr.keypoints import detector as det

    image = pm.parity_images()[0]
    rng = np.random.default_rng(0)
    x0 = rng.uniform(0, 200, (args.boxes, 2))
    boxes = np.concatenate([x0, x0 + rng.uniform(30, 120, (args.boxes, 2))], 1)
    n = args.boxes
    centre, size = det.box_crops(boxes, pm.SIZE)
    crops = np.stack([det.crop_image(image, c, s, pm.SIZE) for c, s in zip(centre, size)])

    def arithmetic():
        x = (crops - np.asarray(det.MEAN)) / np.asarray(det.STD)
        return np.ascontiguousarray(x.transpose(0, 3, 1, 2), dtype=np.float32)

    assert np.array_equal(arithmetic(), det.normalise(crops))
    sx, sy, hm = pm.parity_outputs(n=n)
    t_crop = _ms(lambda: [det.crop_image(image, c, s, pm.SIZE) for c, s in zip(centre, size)], args.repeats)
    t_base = _ms(arithmetic, args.repeats)
    t_norm = _ms(lambda: det.normalise(crops), args.repeats)
    print(f"boxes={n}")
    print(f"crop_ms_per_box={t_crop / n:.3f}")
    print(f"normalise_float64_ms_per_box={t_base / n:.3f}")
    print(f"normalise_table_ms_per_box={t_norm / n:.3f}")
    print(f"normalise_speedup={t_base / t_norm:.1f}")
    print(f"decode_simcc_ms_per_box={_ms(lambda: det.decode_simcc(sx, sy, pm.SIZE), args.repeats) / n:.3f}")
    print(f"decode_heatmaps_ms_per_box={_ms(lambda: det.decode_heatmaps(hm), args.repeats) / n:.3f}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("rtmpose_random", "vitpose_random"):
            path, kind = pm.parity_model(name, Path(tmp))
            model = det.load_model(path, kind)
            print(f"{name}_call_ms_per_box={_ms(lambda model=model: model(image, boxes), args.repeats) / n:.3f}")


if __name__ == "__main__":
    main()
