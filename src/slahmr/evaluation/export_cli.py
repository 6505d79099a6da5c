"""``slahmr export``: the outputs users take elsewhere, for one chunk.

Under ``out_dir`` (``results/<dataset>/<seq>/<chunk>/``):

* ``world_results_<phase>.npz`` for ``init`` (the tracker placed with the cameras at alpha = 1),
  ``stage1``, ``stage2`` and ``stage3`` (when it ran): the official key names plus world joints
  (``docs/outputs.md``);
* ``bvh/<track>.bvh``: each person's motion of the last stage in a z-up, metres world whose
  floor is z = 0 when the last stage estimated one (Blender: Forward Y, Up Z);
* ``overlay.mp4``: the last stage projected on the input frames, beside a top-down view.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import artifacts
from ..config import parse_params_arg
from ..frames import frame_paths
from .export import make_world_results, write_world_results
from .video import render_overlay_video

log = logging.getLogger(__name__)

PHASE_FILES = {"init": ("stage1", "baseline/init_"), "stage1": ("stage1", ""), "stage2": ("stage2", ""), "stage3": ("stage3", "")}


def _floor(art: artifacts.Artifact) -> tuple[np.ndarray, float] | None:
    """(up normal, offset) of the artifact's first floor, if it has one (stage 3)."""
    if "floor_plane" not in art:
        return None
    from ..optim.floor import floor_from_vector

    n, d = floor_from_vector(torch.as_tensor(np.asarray(art["floor_plane"], np.float64).reshape(-1, 3)[0]))
    return n.numpy(), float(d)


def world_to_zup(up: np.ndarray, offset: float | None) -> tuple[np.ndarray, np.ndarray]:
    """A rotation (3x3) and translation taking the y-down camera world to a z-up world.

    z = ``up``; x keeps the camera's x as far as possible; the floor (``up . x = offset``) goes to
    z = 0 when ``offset`` is given.
    """
    z = up / np.linalg.norm(up)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    t = np.array([0.0, 0.0, -offset]) if offset is not None else np.zeros(3)
    return R, t


def export_chunk(
    stages: Mapping[str, str | Path],
    frames: str | Path,
    out_dir: str | Path,
    *,
    body_cfg: Mapping[str, Any] | None = None,
    video: bool = True,
    body=None,
) -> list[Path]:
    """Write the exports of one chunk; returns the written paths. ``body``: a loaded body model
    (default: the one ``body_cfg`` names)."""
    from ..body import load_body_model
    from ..mocap.export import write_body_bvh

    out_dir = Path(out_dir)
    arts = {k: artifacts.read(v, k) for k, v in stages.items() if v}
    fr = artifacts.read(frames, "frames")
    fi = np.asarray(arts["stage1"]["frame_index"])
    names = np.asarray(fr["file_name"])[fi]
    body = (body if body is not None else load_body_model(body_cfg or {})).to(torch.float64)
    written = []
    last = None
    for phase, (stage, prefix) in PHASE_FILES.items():
        art = arts.get(stage)
        if art is None:
            continue
        last = art
        mask = np.asarray(art["vis"]) >= 0
        joints = np.asarray(art["joints"] if not prefix else art["baseline/init_joints"])
        alpha = float(art["alpha"]) if not prefix else 1.0
        cam_t = np.asarray(art["cam_t"]) if not prefix else np.asarray(art["cam_t"]) / float(art["alpha"])
        fl = _floor(art)
        res = make_world_results(
            trans=np.asarray(art[f"{prefix}trans"]), root_orient=np.asarray(art[f"{prefix}root_orient"]),
            pose_body=np.asarray(art[f"{prefix}pose_body"]), betas=np.asarray(art["shape"]), cam_R=np.asarray(art["cam_R"]),
            cam_t=cam_t, intrins=np.asarray(art["intrins"]), track_mask=mask, joints=joints, track_ids=art["track_ids"],
            frame_names=names, fps=float(art.attrs["fps"]), phase=phase, body_model=str(art.attrs["body_backend"]),
            world_scale=alpha, floor_plane=None if fl is None else fl[0] * fl[1],
        )
        written.append(write_world_results(out_dir / f"world_results_{phase}.npz", res))
    # BVH of the last stage, in a z-up world
    fl = _floor(last)
    up, offset = (fl[0], fl[1]) if fl is not None else (np.array([0.0, -1.0, 0.0]), None)
    R, t = world_to_zup(up, offset)
    shape = torch.as_tensor(np.asarray(last["shape"]), dtype=torch.float64)
    with torch.no_grad():
        rest = body.rest_joints(shape).numpy()  # (B,22,3) model frame
    from scipy.spatial.transform import Rotation

    mask = np.asarray(last["vis"]) >= 0
    for b, tid in enumerate(last["track_ids"]):
        idx = np.flatnonzero(mask[b])
        if idx.size < 2:
            continue
        J0 = rest[b, 0]
        Rr = Rotation.from_rotvec(np.asarray(last["root_orient"][b, idx], np.float64)).as_matrix()
        root = Rotation.from_matrix(R[None] @ Rr).as_rotvec()
        trans = (R @ (np.asarray(last["trans"][b, idx], np.float64) + J0).T).T + t - J0
        written.append(
            write_body_bvh(out_dir / "bvh" / f"{tid}.bvh", root, np.asarray(last["pose_body"][b, idx], np.float64), trans, rest[b], float(last.attrs["fps"]))
        )
    if video:
        paths = [str(p) for p in np.asarray(frame_paths(fr))[fi]]
        written.append(
            render_overlay_video(
                out_dir / "overlay.mp4", paths, np.asarray(last["joints"]), mask, np.asarray(last["cam_R"]),
                np.asarray(last["cam_t"]), np.asarray(last["intrins"]), float(last.attrs["fps"]), up=tuple(up),
                track_ids=[str(x) for x in last["track_ids"]],
            )
        )
    log.info("%s: %d exports", out_dir, len(written))
    return written


def add_arguments(ap) -> None:
    ap.add_argument("--frames", required=True, help="frames.h5")
    ap.add_argument("--stage1", required=True)
    ap.add_argument("--stage2")
    ap.add_argument("--stage3")
    ap.add_argument("--out-dir", required=True, help="results/<dataset>/<seq>/<chunk>")
    ap.add_argument("--body", help="the body section as JSON (or @file)")
    ap.add_argument("--no-video", action="store_true", help="skip the overlay video")


def run(args) -> int:
    paths = export_chunk(
        {"stage1": args.stage1, "stage2": args.stage2, "stage3": args.stage3}, args.frames, args.out_dir,
        body_cfg=parse_params_arg(args.body), video=not args.no_video,
    )
    for p in paths:
        print(p)
    return 0
