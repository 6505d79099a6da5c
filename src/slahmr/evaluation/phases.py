"""The phases of the paper's ablation (Table 1), defined once: where each one is stored.

Every phase is read from one stage artifact (``stage<k>.h5``, ``docs/artifacts.md``):

=========================  ========  ==========  ========================  ===================  =======
phase (table row)          export    artifact    joints                    parameters           cameras
=========================  ========  ==========  ========================  ===================  =======
``PHALP+``                 --        stage1      ``baseline/phalp_joints`` --                   no
``PHALP+ w/ SfM``          init      stage1      ``baseline/init_joints``  ``baseline/init_*``  α = 1
``stage 1``                stage1    stage1      ``joints``                ``*``                × α
``stage 2 (w/o last...)``  stage2    stage2      ``joints``                ``*``                × α
``stage 3 (full system)``  stage3    stage3      ``joints``                ``*``                × α
=========================  ========  ==========  ========================  ===================  =======

``PHALP+`` is the tracker's output in each frame's camera (identity cameras): it has no world
parameters, so it is evaluated but not exported. The export name is the ``<phase>`` of
``world_results_<phase>.npz``.

The α convention: a stage artifact stores ``cam_t`` already multiplied by its solved scale α
(``alpha``). The stage's own fit lives in that scaled world; the baselines stored beside it live
in the world at α = 1, so their cameras are ``cam_t / α``. :func:`read_phase` is the one place
that applies this; callers get cameras that match the phase's joints, and the α they include.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .. import InputError, artifacts
from ..optim.ground import ground_status


@dataclass(frozen=True)
class Phase:
    """Where one phase is stored.

    Attributes:
        name: the table row (e.g. ``"PHALP+ w/ SfM"``).
        export: the ``<phase>`` of ``world_results_<phase>.npz``; None: not exported.
        stage: the stage artifact it is read from (``"stage1"``).
        joints_key: the dataset of its 22 SMPL joints, (B, T, 22, 3).
        params_prefix: prefix of its body parameters (``root_orient``, ``trans``, ``pose_body``;
            ``shape`` is the artifact's); None: the phase has none (camera-frame baseline).
        cameras: the phase is placed in the world by the estimated cameras.
        fitted: the stage's own fit (its α and its fallback flags apply), not a baseline at α = 1.
    """

    name: str
    export: str | None
    stage: str
    joints_key: str
    params_prefix: str | None
    cameras: bool
    fitted: bool


PHASES: tuple[Phase, ...] = (
    Phase("PHALP+", None, "stage1", "baseline/phalp_joints", None, cameras=False, fitted=False),
    Phase("PHALP+ w/ SfM", "init", "stage1", "baseline/init_joints", "baseline/init_", cameras=True, fitted=False),
    Phase("stage 1", "stage1", "stage1", "joints", "", cameras=True, fitted=True),
    Phase("stage 2 (w/o last stage)", "stage2", "stage2", "joints", "", cameras=True, fitted=True),
    Phase("stage 3 (full system)", "stage3", "stage3", "joints", "", cameras=True, fitted=True),
)
# The paper's ablation rows (Table 1), in order. Tables accept any other names too.
PAPER_PHASES: tuple[str, ...] = tuple(p.name for p in PHASES)
EXPORTED_PHASES: tuple[Phase, ...] = tuple(p for p in PHASES if p.export is not None)


@dataclass(frozen=True)
class PhaseData:
    """One phase of one chunk, as stored (float32 arrays of the artifact).

    Attributes:
        joints (BxTx22x3): the 22 SMPL joints, in the phase's world (camera frame for ``PHALP+``).
        track_mask (BxT): bool, the track has a result at this frame (``vis >= 0``).
        cam_R (Tx3x3), cam_t (Tx3): world-to-camera cameras matching ``joints`` (``cam_t``
            includes ``alpha``); None for phases without cameras.
        intrins (Tx4): fx, fy, cx, cy per frame (pixels of the extracted frames).
        alpha: the scale included in ``cam_t`` (1 for the baselines).
        params: ``root_orient (BxTx3)``, ``trans (BxTx3)``, ``pose_body (BxTx21x3)``,
            ``shape (BxS)``; None where the phase has no body parameters.
        fallbacks: fallback flags of the stage, for its own fit (empty for the baselines).
        stature (B,): each track's fitted stature (m; the baselines have the stage-1 shape's);
            None for artifacts without it.
        ground: the stage's use of the scene's ground (:func:`~slahmr.optim.ground.ground_status`;
            "" for the baselines and where it does not apply).
    """

    phase: Phase
    joints: np.ndarray
    track_mask: np.ndarray
    cam_R: np.ndarray | None
    cam_t: np.ndarray | None
    intrins: np.ndarray
    alpha: float
    params: dict[str, np.ndarray] | None
    fallbacks: tuple[str, ...]
    stature: np.ndarray | None = None
    ground: str = ""


def read_phase(art: artifacts.Artifact, phase: Phase) -> PhaseData:
    """The joints, cameras (α handled, see the module docstring) and parameters of ``phase``
    from its stage artifact ``art``."""
    stage_alpha = float(art["alpha"])
    alpha = stage_alpha if phase.fitted else 1.0
    cam_R = cam_t = None
    if phase.cameras:
        cam_R = np.asarray(art["cam_R"])
        cam_t = np.asarray(art["cam_t"]) if phase.fitted else np.asarray(art["cam_t"]) / stage_alpha
    params = None
    if phase.params_prefix is not None:
        p = phase.params_prefix
        params = {k: np.asarray(art[f"{p}{k}"]) for k in ("root_orient", "trans", "pose_body")}
        params["shape"] = np.asarray(art["shape"])
    return PhaseData(
        phase=phase,
        joints=np.asarray(art[phase.joints_key]),
        track_mask=np.asarray(art["vis"]) >= 0,
        cam_R=cam_R,
        cam_t=cam_t,
        intrins=np.asarray(art["intrins"]),
        alpha=alpha,
        params=params,
        fallbacks=tuple(str(f) for f in art.attrs.get("flags", [])) if phase.fitted else (),
        stature=np.asarray(art["stature"]) if "stature" in art.data else None,
        ground=ground_status(art.attrs.get("ground")) if phase.fitted else "",
    )


def read_stages(paths: Mapping[str, object]) -> dict[str, artifacts.Artifact]:
    """Read the stage artifacts that exist (``paths``: ``"stage1"``... -> path or None) and check
    that they describe the same tracks and frames as ``stage1`` (required)."""
    arts = {k: artifacts.read(v, k) for k, v in paths.items() if v}
    if "stage1" not in arts:
        raise InputError("the phases need stage1.h5 (the baselines and the track layout)")
    s1 = arts["stage1"]
    ids = [str(x) for x in s1["track_ids"]]
    for art in arts.values():
        if [str(x) for x in art["track_ids"]] != ids or not np.array_equal(art["frame_index"], s1["frame_index"]):
            raise InputError(f"{art.path}: tracks or frames differ from {s1.path}")
    return arts


def available_phases(arts: Mapping[str, artifacts.Artifact], exported: bool = False) -> list[tuple[Phase, artifacts.Artifact]]:
    """The phases whose stage artifact is in ``arts``, in table order (``exported``: only those
    written as ``world_results_<phase>.npz``)."""
    return [(p, arts[p.stage]) for p in (EXPORTED_PHASES if exported else PHASES) if p.stage in arts]
