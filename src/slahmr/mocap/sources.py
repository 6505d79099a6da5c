"""Known motion-capture sources: joint maps to the 22 SMPL joints, units, axes, licences, labels.

A :class:`SourceSet` says how one dataset's skeleton corresponds to the body model's joints:

* ``direct``: SMPL joint -> source joint at the *same anatomical place* (hips, knees, ankles, toe
  bases, shoulders, elbows, wrists, neck base, head). These are the targets the retargeting error
  is reported on.
* ``spine``: source joints from the pelvis up to the source joint mapped to ``neck``. The SMPL
  pelvis and spine1-3 sit at different heights than any mocap rig's spine joints, so their targets
  are placed on this polyline (starting at the mid-point of the hips) at the arc-length fractions
  of the fitted body's own spine; they carry a lower weight and are reported separately.
* collars are left free (weight 0): neither rig has a joint where SMPL's collar is (Bandai-Namco's
  ``Shoulder_*`` sit at the neck, CMU's ``*Shoulder`` / ``*Collar`` coincide with the spine top).

See ``docs/mocap.md`` for the tables and the reasoning.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .. import InputError
from ..body.skeleton import SMPL_JOINTS
from ..config import read_yaml

CC_BY_NC = "CC BY-NC 4.0"
CMU_LICENCE = (
    "CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu): free for research and commercial use, "
    "may be copied, modified and redistributed; the data itself may not be resold"
)


@dataclass(frozen=True)
class SourceSet:
    """How a dataset's BVH skeleton maps to the body model (see the module docstring)."""

    name: str
    direct: dict[str, str]  # SMPL joint name -> source joint name
    spine: tuple[str, ...]  # source joints, pelvis region -> neck
    unit_m: float  # metres per file unit
    up: str  # the file's up axis: "y" or "z"
    licence: str
    attribution: str
    fps: float | None = None  # the nominal rate, if the frame times round it
    labels: str = ""  # how to read content/style labels from file names: "bandai" or ""

    def __post_init__(self):
        bad = [k for k in self.direct if k not in SMPL_JOINTS]
        if bad:
            raise ValueError(f"{self.name}: unknown SMPL joints {bad}")

    @property
    def required(self) -> set[str]:
        return set(self.direct.values()) | set(self.spine)

    def matches(self, names: tuple[str, ...] | list[str]) -> bool:
        return self.required <= set(names)


def _sided(table: dict[str, str], left: str, right: str) -> dict[str, str]:
    """Expand ``{"hip": "UpperLeg_{s}"}``-style entries into left_/right_ SMPL joints."""
    out = {}
    for smpl, src in table.items():
        if "{s}" in src:
            out[f"left_{smpl}"] = src.format(s=left)
            out[f"right_{smpl}"] = src.format(s=right)
        else:
            out[smpl] = src
    return out


BANDAI_NAMCO = SourceSet(
    name="bandai-namco",
    direct=_sided(
        {
            "hip": "UpperLeg_{s}",
            "knee": "LowerLeg_{s}",
            "ankle": "Foot_{s}",
            "foot": "Toes_{s}",
            "shoulder": "UpperArm_{s}",
            "elbow": "LowerArm_{s}",
            "wrist": "Hand_{s}",
            "neck": "Neck",
            "head": "Head",
        },
        "L",
        "R",
    ),
    spine=("Hips", "Spine", "Chest", "Neck"),
    unit_m=0.01,
    up="y",
    licence=CC_BY_NC,
    attribution=(
        "Bandai-Namco-Research-Motiondataset (c) 2022 Bandai Namco Research Inc., CC BY-NC 4.0; "
        "Kobayashi et al., arXiv:2306.08861 (2023); retargeted to the body model by slahmr (changed)"
    ),
    fps=30.0,
    labels="bandai",
)

_CMU_ATTRIBUTION = (
    "The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with "
    "funding from NSF EIA-0196217. BVH conversion by B. Hahne (cgspeed); retargeted by slahmr (changed)"
)
CMU_UNIT_M = 0.0254 / 0.45  # 1 CMU unit = 1/0.45 inch = 0.056444 m (CMU FAQ)

CMU = SourceSet(  # the "MotionBuilder-friendly" conversion
    name="cmu",
    direct=_sided(
        {
            "hip": "{s}UpLeg",
            "knee": "{s}Leg",
            "ankle": "{s}Foot",
            "foot": "{s}ToeBase",
            "shoulder": "{s}Arm",
            "elbow": "{s}ForeArm",
            "wrist": "{s}Hand",
            "neck": "Neck1",
            "head": "Head",
        },
        "Left",
        "Right",
    ),
    spine=("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1"),
    unit_m=CMU_UNIT_M,
    up="y",
    licence=CMU_LICENCE,
    attribution=_CMU_ATTRIBUTION,
    fps=120.0,
)

CMU_3DSMAX = SourceSet(  # the "3dsMax-friendly" conversion: same skeleton, other names
    name="cmu",
    direct=_sided(
        {
            "hip": "{s}Hip",
            "knee": "{s}Knee",
            "ankle": "{s}Ankle",
            "foot": "{s}Toe",
            "shoulder": "{s}Shoulder",
            "elbow": "{s}Elbow",
            "wrist": "{s}Wrist",
            "neck": "Neck",
            "head": "Head",
        },
        "Left",
        "Right",
    ),
    spine=("Hips", "lowerback", "Chest", "Chest2", "lowerneck", "Neck"),
    unit_m=CMU_UNIT_M,
    up="y",
    licence=CMU_LICENCE,
    attribution=_CMU_ATTRIBUTION,
    fps=120.0,
)

KNOWN: tuple[SourceSet, ...] = (BANDAI_NAMCO, CMU, CMU_3DSMAX)


def detect(names: tuple[str, ...] | list[str], where: str = "") -> SourceSet:
    """The known source set whose joints a skeleton has; InputError naming what is missing otherwise."""
    for s in KNOWN:
        if s.matches(names):
            return s
    near = min(KNOWN, key=lambda s: len(s.required - set(names)))
    raise InputError(
        f"{where}: unknown skeleton ({len(names)} joints: {', '.join(names[:8])}...); closest known "
        f"{near.name!r} lacks {sorted(near.required - set(names))}. Pass --joint-map with a YAML map (docs/mocap.md)"
    )


def load_joint_map(path: str | Path) -> SourceSet:
    """A user's source set from YAML: ``name, direct {smpl: source}, spine [..], unit_m, up, licence, attribution``."""
    path = Path(path)
    raw = read_yaml(path, "joint map") or {}
    missing = [k for k in ("name", "direct", "spine", "unit_m", "licence") if k not in raw]
    if missing:
        raise InputError(f"{path}: joint map lacks {missing}")
    try:
        return SourceSet(
            name=str(raw["name"]),
            direct={str(k): str(v) for k, v in raw["direct"].items()},
            spine=tuple(str(v) for v in raw["spine"]),
            unit_m=float(raw["unit_m"]),
            up=str(raw.get("up", "y")),
            licence=str(raw["licence"]),
            attribution=str(raw.get("attribution", "")),
            fps=raw.get("fps"),
        )
    except (ValueError, AttributeError, TypeError) as e:
        raise InputError(f"{path}: bad joint map: {e}") from None


@dataclass(frozen=True)
class Labels:
    content: str = ""
    style: str = ""
    extra: dict = field(default_factory=dict)


_BANDAI_NAME = re.compile(r"^(dataset-\d+)_(.+)_([^_]+)_(\d+)$")


def labels_for(source: SourceSet, path: str | Path) -> Labels:
    """Content/style labels where the source has them (Bandai-Namco: ``dataset-1_walk_normal_001``)."""
    stem = Path(path).stem
    if source.labels == "bandai":
        m = _BANDAI_NAME.match(stem)
        if m:
            return Labels(content=m.group(2), style=m.group(3), extra={"subset": m.group(1), "take": m.group(4)})
    return Labels()
