"""Tiny ONNX pose models with the RTMPose (SimCC) and ViTPose (heatmap) signatures, and the
deterministic images, boxes and raw model outputs of the rtmlib parity data
(tests/data/pose_parity.npz; see tests/data/README.md). Everything is a function of a seed."""

from __future__ import annotations

import numpy as np

SIZE = (192, 256)  # model input (W, H)


def _save(path, nodes, inits, outs, batch):
    import onnx
    from onnx import TensorProto, helper

    inp = helper.make_tensor_value_info("input", TensorProto.FLOAT, [batch, 3, SIZE[1], SIZE[0]])
    model = helper.make_model(helper.make_graph(nodes, "tiny_pose", [inp], outs, inits),
                              opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _outputs(kind, batch, split=2):
    from onnx import TensorProto, helper

    if kind == "rtmpose":
        return [helper.make_tensor_value_info("simcc_x", TensorProto.FLOAT, [batch, 17, split * SIZE[0]]),
                helper.make_tensor_value_info("simcc_y", TensorProto.FLOAT, [batch, 17, split * SIZE[1]])]
    return [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, [batch, 17, SIZE[1] // 4, SIZE[0] // 4])]


def constant_pose_model(path, kind, peaks, conf):
    """Outputs independent of the input (0 * its mean): one peak per keypoint at ``peaks``
    (17 x (x, y) in model-input pixels for rtmpose, heatmap pixels for vitpose) of height ``conf``."""
    from onnx import helper, numpy_helper

    nodes = [helper.make_node("ReduceMean", ["input"], ["m"], keepdims=1),
             helper.make_node("Mul", ["m", "zero"], ["z"]),
             helper.make_node("Reshape", ["z", "shape"], ["zr"])]
    inits = [numpy_helper.from_array(np.array(0.0, np.float32), "zero"),
             numpy_helper.from_array(np.ones(3 if kind == "rtmpose" else 4, np.int64), "shape")]
    if kind == "rtmpose":
        cx, cy = np.zeros((1, 17, 2 * SIZE[0]), np.float32), np.zeros((1, 17, 2 * SIZE[1]), np.float32)
        for k, (x, y) in enumerate(peaks):
            cx[0, k, int(2 * x)], cy[0, k, int(2 * y)] = conf[k], conf[k]
        inits += [numpy_helper.from_array(cx, "cx"), numpy_helper.from_array(cy, "cy")]
        nodes += [helper.make_node("Add", ["zr", "cx"], ["simcc_x"]), helper.make_node("Add", ["zr", "cy"], ["simcc_y"])]
    else:
        hm = np.zeros((1, 17, SIZE[1] // 4, SIZE[0] // 4), np.float32)
        for k, (x, y) in enumerate(peaks):
            hm[0, k, int(y), int(x)] = conf[k]
        inits.append(numpy_helper.from_array(hm, "hm"))
        nodes.append(helper.make_node("Add", ["zr", "hm"], ["heatmaps"]))
    return _save(path, nodes, inits, _outputs(kind, 1), 1)


def gaussian_bumps(rng, shape, sigma=2.0):
    """(K, h, w) unit Gaussians at random sub-pixel centres inside the map."""
    K, h, w = shape
    cx, cy = rng.uniform(3, w - 4, K), rng.uniform(3, h - 4, K)
    yy, xx = np.mgrid[:h, :w]
    return np.exp(-((xx - cx[:, None, None]) ** 2 + (yy - cy[:, None, None]) ** 2) / (2 * sigma**2))


def random_pose_model(path, kind, seed, dynamic_batch=False, split=2):
    """A model whose outputs depend on the crop: rtmpose = per-keypoint 1x1 conv, mean over rows
    (columns) and a random projection to the SimCC bins (``split`` per pixel); vitpose = Gaussian
    bumps + 0.05 x a 4x4 stride-4 conv of the input."""
    from onnx import helper, numpy_helper

    rng = np.random.default_rng(seed)
    batch = "N" if dynamic_batch else 1
    f32 = np.float32
    if kind == "rtmpose":
        inits = [numpy_helper.from_array(rng.normal(0, 1, (17, 3, 1, 1)).astype(f32), "wc"),
                 numpy_helper.from_array(rng.normal(0, 0.3, (SIZE[0], split * SIZE[0])).astype(f32), "mx"),
                 numpy_helper.from_array(rng.normal(0, 0.3, (SIZE[1], split * SIZE[1])).astype(f32), "my"),
                 numpy_helper.from_array(np.array(0.5, f32), "bias")]
        nodes = [helper.make_node("Conv", ["input", "wc"], ["c"]),
                 helper.make_node("ReduceMean", ["c"], ["rows"], axes=[2], keepdims=0),
                 helper.make_node("ReduceMean", ["c"], ["cols"], axes=[3], keepdims=0),
                 helper.make_node("MatMul", ["rows", "mx"], ["px"]),
                 helper.make_node("MatMul", ["cols", "my"], ["py"]),
                 helper.make_node("Add", ["px", "bias"], ["simcc_x"]),
                 helper.make_node("Add", ["py", "bias"], ["simcc_y"])]
    else:
        bumps = gaussian_bumps(rng, (17, SIZE[1] // 4, SIZE[0] // 4))[None].astype(f32)
        inits = [numpy_helper.from_array((0.05 * rng.normal(0, 1, (17, 3, 4, 4)) / 7).astype(f32), "wc"),
                 numpy_helper.from_array(bumps, "bumps")]
        nodes = [helper.make_node("Conv", ["input", "wc"], ["c"], strides=[4, 4]),
                 helper.make_node("Add", ["c", "bumps"], ["heatmaps"])]
    return _save(path, nodes, inits, _outputs(kind, batch, split), batch)


# ---- the parity cases ----------------------------------------------------------------------

CONST_RTM_PEAKS = [(20 + 8 * k, 30 + 10 * k) for k in range(17)]
CONST_RTM_CONF = [0.3 if k == 16 else (-0.2 if k == 3 else 0.9) for k in range(17)]  # k=3: no positive response
CONST_VIT_PEAKS = [(1 + 2 * k if k != 5 else 47, 12 + 3 * k if k != 6 else 0) for k in range(17)]  # k=5, 6 at edges
CONST_VIT_CONF = [0.8] * 17

PARITY_MODELS = ("rtmpose_const", "vitpose_const", "rtmpose_random", "vitpose_random", "rtmpose_random_batched")


def parity_model(name, folder):
    """Build the parity model ``name`` (one of PARITY_MODELS) in ``folder``; (path, kind)."""
    path = folder / f"{name}.onnx"
    kind = name.split("_")[0]
    if name == "rtmpose_const":
        return constant_pose_model(path, kind, CONST_RTM_PEAKS, CONST_RTM_CONF), kind
    if name == "vitpose_const":
        return constant_pose_model(path, kind, CONST_VIT_PEAKS, CONST_VIT_CONF), kind
    seed = {"rtmpose": 23, "vitpose": 12}[kind]  # seeds whose argmax margins are >= 1e-3 (relative) on these cases
    return random_pose_model(path, kind, seed, dynamic_batch=name.endswith("batched")), kind


def parity_images(seed=0):
    """Two BGR uint8 images (240x320 and 181x263): 8-pixel blocks of noise over a gradient."""
    rng = np.random.default_rng(seed)
    out = []
    for h, w in ((240, 320), (181, 263)):
        blocks = rng.integers(0, 160, (h // 8 + 1, w // 8 + 1, 3)).repeat(8, 0).repeat(8, 1)[:h, :w]
        grad = (np.arange(w)[None, :, None] * 60 // w + np.arange(h)[:, None, None] * 30 // h)
        out.append((blocks + grad).astype(np.uint8))
    return out


def parity_boxes(images, seed=1):
    """Per image: 4 xyxy boxes (float): a random one inside, a tall one, a wide one half outside
    the image, and a small one (crop upsampled). Returns a list of (4, 4) arrays."""
    rng = np.random.default_rng(seed)
    out = []
    for img in images:
        h, w = img.shape[:2]
        x0, y0 = rng.uniform(0, w / 2), rng.uniform(0, h / 2)
        boxes = [[x0, y0, x0 + rng.uniform(20, w / 2), y0 + rng.uniform(20, h / 2)],
                 [w * 0.3, h * 0.05, w * 0.3 + 25.3, h * 0.05 + 0.8 * h],
                 [-0.25 * w, 0.4 * h, 0.6 * w, 0.6 * h + 7.7],
                 [w / 2 + 0.37, h / 2 - 0.61, w / 2 + 9.1, h / 2 + 11.9]]
        out.append(np.asarray(boxes, np.float64))
    return out


def parity_outputs(seed=2, n=3):
    """Raw outputs to decode: SimCC (n, 17, 384), (n, 17, 512) of noise + Gaussian peaks, and
    heatmaps (n, 17, 64, 48) of Gaussian bumps + noise, with keypoint 2 of box 0 all negative
    and keypoint 4 of box 1 peaking at a corner."""
    rng = np.random.default_rng(seed)
    f32 = np.float32
    bins_x, bins_y = np.arange(2 * SIZE[0]), np.arange(2 * SIZE[1])
    mx, my = rng.uniform(0, 2 * SIZE[0], (n, 17, 1)), rng.uniform(0, 2 * SIZE[1], (n, 17, 1))
    sx = rng.uniform(0.2, 1.0, (n, 17, 1)) * np.exp(-((bins_x - mx) ** 2) / 50) + 0.02 * rng.normal(size=(n, 17, len(bins_x)))
    sy = rng.uniform(0.2, 1.0, (n, 17, 1)) * np.exp(-((bins_y - my) ** 2) / 50) + 0.02 * rng.normal(size=(n, 17, len(bins_y)))
    hm = np.stack([gaussian_bumps(rng, (17, SIZE[1] // 4, SIZE[0] // 4)) for _ in range(n)])
    hm = hm * rng.uniform(0.3, 1.0, (n, 17, 1, 1)) + 0.01 * rng.normal(size=hm.shape)
    sx[0, 2], sy[0, 2], hm[0, 2] = -np.abs(sx[0, 2]) - 0.1, -np.abs(sy[0, 2]) - 0.1, -np.abs(hm[0, 2]) - 0.1
    hm[1, 4] = 0.0
    hm[1, 4, -1, -1] = 0.7
    return sx.astype(f32), sy.astype(f32), hm.astype(f32)
