"""``slahmr export``: the outputs users take elsewhere, for one chunk.

Under ``out_dir`` (``results/<dataset>/<seq>/<chunk>/``), ``docs/outputs.md``:

* ``npz``: ``world_results_<phase>.npz`` for every exported phase that ran (``init``, ``stage1``,
  ``stage2``, ``stage3``; :mod:`slahmr.evaluation.phases`): the official key names plus world
  joints;
* ``bvh``: ``bvh/<track>.bvh``, each person's motion of the last stage in the **BVH world**
  (z up, metres, the floor at z = 0 when the last stage estimated one; Blender: Forward Y, Up Z),
  and ``bvh/world.json``, the transform from the ``world_results`` world to the BVH world;
* ``camera``: ``camera.glb``, the estimated camera of the last stage, animated, in the BVH world
  as Blender imports it (File > Import > glTF 2.0): it lines up with the BVH people;
* ``video``: ``overlay.mp4`` (H.264), the last stage projected on the input frames beside a
  top-down view;
* ``glb`` (not by default; the ``export_glb`` rule): ``scene.glb``, the people of the last stage
  as animated body-model meshes with the camera (:mod:`slahmr.evaluation.gltf`).
"""

from __future__ import annotations

import functools
import json
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from .. import InputError, artifacts
from ..body import load_body_model
from ..config import JSON_OPTION, parse_params_arg
from ..frames import frame_paths
from ..geometry.interpolation import fill_gaps_linear, fill_gaps_rotations
from ..mocap.export import write_body_bvh
from ..optim.floor import floor_from_vector  # the optimiser's torch stack (stage 3 floors)
from .export import WORLD, make_world_results, shape_key, write_world_results
from .gltf import ZUP_TO_GLTF, CameraTrack, MeshTrack, write_glb
from .phases import PhaseData, available_phases, read_phase, read_stages
from .video import render_overlay_video, track_color

log = logging.getLogger(__name__)

OUTPUTS = ("npz", "bvh", "camera", "video", "glb")
DEFAULT_OUTPUTS = ("npz", "bvh", "camera", "video")
_VERTEX_BATCH = 32  # frames per body-model call when meshing (bounds the skinning's memory)


def stage_floor(art: artifacts.Artifact) -> tuple[np.ndarray, float] | None:
    """(up normal (3,), offset) of the stage's first floor plane ``n · x = d``; None for stages
    without a floor (1, 2, or a stage 3 without people). Stage 3 stores ``floor_planes (F, 3)``; the first one is used."""
    if "floor_planes" not in art or not len(art["floor_planes"]):
        return None
    n, d = floor_from_vector(torch.as_tensor(np.asarray(art["floor_planes"], np.float64)[0]))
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


@dataclass(frozen=True)
class BvhWorld:
    """The BVH world of a chunk: ``x_bvh = R x + t`` for ``x`` in the ``world_results`` world.

    ``up`` is the up direction in the ``world_results`` world (the floor normal, else -y) and
    ``floor_offset`` the floor's ``d`` (None: no floor, z = 0 is then the first camera's height).
    """

    R: np.ndarray
    t: np.ndarray
    up: np.ndarray
    floor_offset: float | None

    @property
    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform."""
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = self.R, self.t
        return M

    def to_json(self, phase: str) -> dict[str, Any]:
        return {
            "from": f"world_results_{phase}.npz world: {WORLD}",
            "to": "BVH world: z up (the floor normal, else the first camera's -y), x along the first camera's x, "
            "same units; the floor at z = 0 when the phase estimated one",
            "matrix": self.matrix.tolist(),
            "convention": "x_bvh = matrix[:3, :3] @ x + matrix[:3, 3] (row-major 4x4)",
            "up": [float(v) for v in self.up],
            "floor_offset": self.floor_offset,
            "phase": phase,
        }


def bvh_world(art: artifacts.Artifact) -> BvhWorld:
    """The BVH world of a stage artifact: z up along its floor (else -y), floor at z = 0."""
    fl = stage_floor(art)
    up, offset = (fl[0], fl[1]) if fl is not None else (np.array([0.0, -1.0, 0.0]), None)
    R, t = world_to_zup(up, offset)
    return BvhWorld(R, t, up, offset)


def _shape_values(d: PhaseData, backend: str, body: Callable[[], Any]) -> np.ndarray:
    """The per-person shape as ``world_results`` stores it: anny's phenotype values, else the
    stored coefficients (SMPL betas)."""
    if shape_key(backend) != "phenotype":
        return d.params["shape"]
    with torch.no_grad():
        return body().phenotypes(torch.as_tensor(d.params["shape"], dtype=torch.float64)).numpy()


def write_phase_results(
    arts: Mapping[str, artifacts.Artifact], frame_names: np.ndarray, out_dir: Path, body: Callable[[], Any]
) -> list[Path]:
    """``world_results_<phase>.npz`` of every exported phase in ``arts``."""
    written = []
    for phase, art in available_phases(arts, exported=True):
        d = read_phase(art, phase)
        fl = stage_floor(art)
        backend = str(art.attrs["body_backend"])
        res = make_world_results(
            trans=d.params["trans"], root_orient=d.params["root_orient"], pose_body=d.params["pose_body"],
            shape=_shape_values(d, backend, body), cam_R=d.cam_R, cam_t=d.cam_t, intrins=d.intrins, track_mask=d.track_mask,
            joints=d.joints, track_ids=art["track_ids"], frame_names=frame_names, fps=float(art.attrs["fps"]), phase=phase.export,
            body_model=backend, world_scale=d.alpha, floor_plane=None if fl is None else fl[0] * fl[1],
        )  # fmt: skip
        written.append(write_world_results(out_dir / f"world_results_{phase.export}.npz", res))
    return written


def bvh_track_frames(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The frames a track's BVH holds: ``(frames, filled)``, every frame from its first result to
    its last (so the BVH's frame time is the chunk's), ``filled`` (bool, same length) where the
    track has no result and the motion is interpolated. ``mask`` (T,) bool, at least one True."""
    idx = np.flatnonzero(mask)
    frames = np.arange(idx[0], idx[-1] + 1)
    return frames, ~np.asarray(mask, bool)[frames]


def write_bvh_files(d: PhaseData, world: BvhWorld, body, track_ids: Sequence[str], fps: float, out_dir: Path) -> list[Path]:
    """``bvh/<track>.bvh`` of every track with at least two frames, and ``bvh/world.json``.

    A track's BVH runs from its first to its last frame with a result at the chunk's fps; the
    frames of a gap inside it (no result: occluded, or a window of a long video that lost it) are
    interpolated (slerp of the root and of every joint's rotation, linear translation) and listed
    in ``world.json`` (``tracks``: ``first_frame`` in the chunk, ``num_frames``, ``filled_frames``)."""
    shape = torch.as_tensor(d.params["shape"], dtype=torch.float64)
    written = []
    meta = world.to_json(d.phase.export)
    if len(track_ids) == 0:  # a chunk without people (a window of a long video): the world only
        return [_write_json(out_dir / "bvh" / "world.json", {**meta, "tracks": {}})]
    with torch.no_grad():
        rest = body.rest_joints(shape).numpy()  # (B,22,3) model frame
    tracks = {}
    for b, tid in enumerate(track_ids):
        valid = np.asarray(d.track_mask[b], bool)
        if valid.sum() < 2:
            continue
        frames, filled = bvh_track_frames(valid)
        ok = ~filled
        J0 = rest[b, 0]
        Rr = Rotation.from_rotvec(np.asarray(d.params["root_orient"][b, frames], np.float64)).as_matrix()
        root = Rotation.from_matrix(world.R[None] @ Rr).as_rotvec()
        trans = (world.R @ (np.asarray(d.params["trans"][b, frames], np.float64) + J0).T).T + world.t - J0
        pose = np.asarray(d.params["pose_body"][b, frames], np.float64)  # (n,21,3)
        if filled.any():
            root = fill_gaps_rotations(root, ok)[0]
            trans = fill_gaps_linear(trans, ok)[0]
            pose = np.stack([fill_gaps_rotations(pose[:, j], ok)[0] for j in range(pose.shape[1])], 1)
        written.append(write_body_bvh(out_dir / "bvh" / f"{tid}.bvh", root, pose, trans, rest[b], fps))
        tracks[str(tid)] = {"first_frame": int(frames[0]), "num_frames": int(len(frames)), "filled_frames": [int(f) for f in frames[filled]]}
    written.append(_write_json(out_dir / "bvh" / "world.json", {**meta, "tracks": tracks}))
    return written


def _write_json(path: Path, obj: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def camera_track(d: PhaseData, art: artifacts.Artifact) -> CameraTrack:
    """The phase's cameras with frame 0's intrinsics and the frame size, for :func:`write_glb`."""
    return CameraTrack(d.cam_R, d.cam_t, np.asarray(d.intrins)[0], (int(art.attrs["width"]), int(art.attrs["height"])))


def mesh_tracks(d: PhaseData, body, track_ids: Sequence[str], every: int = 1) -> list[MeshTrack]:
    """Each track's body-model mesh at every ``every``-th frame of its track (and its last).

    Vertices come from ``body.forward(..., vertices=True)`` on the phase's parameters, in the
    ``world_results`` world; ``every`` > 1 keeps fewer keyframes (smaller files), the viewer
    interpolates linearly between them.
    """
    if every < 1:
        raise InputError(f"glb keyframe step must be >= 1, got {every}")
    faces = body.faces.numpy()
    if faces.size == 0:
        raise InputError(f"body model {getattr(body, 'name', '?')!r} has no mesh (faces) to export")
    t = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float64)  # noqa: E731
    out = []
    for b, tid in enumerate(track_ids):
        idx = np.flatnonzero(d.track_mask[b])
        if idx.size == 0:
            continue
        keys = idx[::every] if idx[::every][-1] == idx[-1] else np.append(idx[::every], idx[-1])
        verts = []
        with torch.no_grad():
            for s in range(0, len(keys), _VERTEX_BATCH):
                k = keys[s : s + _VERTEX_BATCH]
                o = body(t(d.params["root_orient"][b, k]), t(d.params["pose_body"][b, k]), t(d.params["trans"][b, k]),
                         t(d.params["shape"][b])[None], keypoints=False, vertices=True)  # fmt: skip
                verts.append(o.vertices.numpy())
        rgb = tuple((c / 255.0) ** 2.2 for c in track_color(b)[::-1])  # BGR -> linear RGB
        out.append(MeshTrack(f"person {tid}", np.concatenate(verts), keys, d.track_mask[b], faces, rgb))
    return out


def export_chunk(
    stages: Mapping[str, str | Path],
    frames: str | Path,
    out_dir: str | Path,
    *,
    body_cfg: Mapping[str, Any] | None = None,
    outputs: Sequence[str] = DEFAULT_OUTPUTS,
    body=None,
    glb_every: int = 1,
) -> list[Path]:
    """Write the ``outputs`` (a subset of :data:`OUTPUTS`, see the module docstring) of one chunk;
    returns the written paths. ``body``: a loaded body model (default: the one ``body_cfg`` names,
    loaded only when an output needs it)."""
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise InputError(f"unknown export outputs {sorted(unknown)}; known: {list(OUTPUTS)}")
    out_dir = Path(out_dir)
    arts = read_stages(stages)
    fr = artifacts.read(frames, "frames")
    fi = np.asarray(arts["stage1"]["frame_index"])
    phase, art = available_phases(arts, exported=True)[-1]
    last = read_phase(art, phase)
    fps = float(art.attrs["fps"])
    ids = [str(x) for x in art["track_ids"]]
    world = bvh_world(art)

    @functools.cache
    def get_body():  # loaded once, and only for the outputs that need it
        m = (body if body is not None else load_body_model(body_cfg or {})).to(torch.float64)
        if getattr(m, "name", None) != art.attrs["body_backend"]:
            raise InputError(f"{art.path}: fitted with body model {art.attrs['body_backend']!r}, the export has {getattr(m, 'name', '?')!r}")
        return m

    written = []
    if "npz" in outputs:
        written += write_phase_results(arts, np.asarray(fr["file_name"])[fi], out_dir, get_body)
    if "bvh" in outputs:
        written += write_bvh_files(last, world, get_body(), ids, fps, out_dir)
    gltf_world = np.eye(4)
    gltf_world[:3] = ZUP_TO_GLTF @ world.matrix[:3]
    if "camera" in outputs:
        written.append(write_glb(out_dir / "camera.glb", gltf_world, fps, camera=camera_track(last, art)))
    if "glb" in outputs:
        people = mesh_tracks(last, get_body(), ids, glb_every)
        written.append(write_glb(out_dir / "scene.glb", gltf_world, fps, people=people, camera=camera_track(last, art)))
    if "video" in outputs:
        paths = [str(p) for p in np.asarray(frame_paths(fr))[fi]]
        written.append(
            render_overlay_video(
                out_dir / "overlay.mp4", paths, last.joints, last.track_mask, last.cam_R, last.cam_t, last.intrins, fps,
                up=tuple(world.up), track_ids=ids,
            )
        )
    log.info("%s: %d exports", out_dir, len(written))
    return written


def add_arguments(ap) -> None:
    ap.add_argument("frames", help="frames.h5 of the sequence")
    ap.add_argument("stage1", help="stage1.h5 of the chunk")
    ap.add_argument("out_dir", metavar="out-dir", help="output folder, results/<dataset>/<seq>/<chunk>")
    ap.add_argument("--stage2", help="stage2.h5 (if the chunk ran stage 2)")
    ap.add_argument("--stage3", help="stage3.h5 (if the chunk ran stage 3)")
    ap.add_argument("--body", help=f"the configuration's body section: {JSON_OPTION}")
    ap.add_argument(
        "--outputs", nargs="+", choices=OUTPUTS, default=list(DEFAULT_OUTPUTS),
        help=f"what to write (default: {' '.join(DEFAULT_OUTPUTS)}; glb: scene.glb with the people's meshes, docs/outputs.md)",
    )  # fmt: skip
    ap.add_argument("--glb-every", type=int, default=1, help="scene.glb: a mesh keyframe every N frames (default 1: every frame)")


def run(args) -> int:
    paths = export_chunk(
        {"stage1": args.stage1, "stage2": args.stage2, "stage3": args.stage3}, args.frames, args.out_dir,
        body_cfg=parse_params_arg(args.body, "--body"), outputs=args.outputs, glb_every=args.glb_every,
    )
    for p in paths:
        print(p)
    return 0
