"""Synthetic sequence specs and the built-in demo (light: no torch, no OpenCV).

A :class:`SequenceSpec` is everything :func:`slahmr.synth.demo.generate` needs to render one
sequence; the ``synth`` dataset adapter builds them from the configuration when the workflow is
planned, before anything is generated.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from .. import ConfigError

# slahmr.synth.trajectories.TRAJECTORIES (a test checks it) + the cameras made here
CAMERAS = ("walk", "follow", "pan", "handheld_pan", "orbit", "near_static", "static", "tum")
LAYOUTS = ("cross", "random")
TRUTHS = ("body", "skeleton")
GENERATOR_VERSION = 1


@dataclass(frozen=True)
class SequenceSpec:
    """One synthetic sequence. Every field is an option of ``slahmr synth generate`` and of a
    ``synth`` dataset's ``specs``/``overrides`` (docs/synth.md)."""

    name: str = "seq"
    frames: int = 100
    people: int = 1
    camera: str = "walk"  # walk | follow | pan | handheld_pan | orbit | near_static | static | tum
    camera_options: Mapping[str, Any] = field(default_factory=dict)  # keyword arguments of the trajectory
    clips: tuple = ()  # per person a clip name or a list of names (chained); default drawn by kind
    layout: str = "cross"  # cross: people cross the view; random: any heading
    occlude: bool = True  # people after the first pass between the camera and the first one
    width: int = 640
    height: int = 480
    fps: float = 30.0
    hfov_deg: float = 65.0
    seed: int = 0
    scene_seed: int = 0
    texture: str = "rich"
    shape_std: float = 1.0  # std of the standardised shape draws
    noise: float = 1.0  # scale of every tracker/detector error (0 = perfect upstream)
    image_noise: float = 2.0  # Gaussian sensor noise, grey levels
    jpeg_quality: int = 92
    image_format: str = "jpg"  # jpg | png (lossless)
    truth: str = "body"  # body: people of the fits' body model; skeleton: mocap skeletons (slahmr.synth.skeleton)

    def __post_init__(self):
        checks = [
            (self.frames >= 2, "frames must be at least 2"),
            (0 <= self.people <= 8, "people must be 0..8"),
            (self.camera in CAMERAS, f"camera must be one of {list(CAMERAS)}"),
            (self.layout in LAYOUTS, f"layout must be one of {list(LAYOUTS)}"),
            (self.width >= 32 and self.height >= 32, "width and height must be at least 32 pixels"),
            (self.fps > 0 and 10 <= self.hfov_deg <= 150, "fps must be positive and hfov_deg in 10..150"),
            (self.noise >= 0 and self.image_noise >= 0 and self.shape_std >= 0, "noise levels must be >= 0"),
            (1 <= self.jpeg_quality <= 100, "jpeg_quality must be 1..100"),
            (self.texture in ("rich", "low"), "texture must be rich or low"),
            (self.image_format in ("jpg", "png"), "image_format must be jpg or png"),
            (self.truth in TRUTHS, f"truth must be one of {list(TRUTHS)}"),
            (self.camera != "follow" or self.people >= 1, "camera follow needs at least one person"),
            (len(self.clips) <= self.people, f"{len(self.clips)} clip entries for {self.people} people"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ConfigError(f"synthetic sequence {self.name!r}: {msg}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "synthetic sequence") -> SequenceSpec:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"{where}: unknown keys {unknown}; known: {sorted(known)} (docs/synth.md)")
        kw = dict(d)
        if "clips" in kw:
            kw["clips"] = tuple(tuple(c) if isinstance(c, (list, tuple)) else c for c in kw["clips"])
        try:
            for f in fields(cls):
                if f.name in kw and f.type in ("int", "float") and not isinstance(kw[f.name], bool):
                    kw[f.name] = (int if f.type == "int" else float)(kw[f.name])
            return cls(**kw)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{where}: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["camera_options"] = dict(self.camera_options)
        d["clips"] = [list(c) if isinstance(c, tuple) else c for c in self.clips]
        return d

    @property
    def focal(self) -> float:
        return self.width / (2.0 * np.tan(np.radians(self.hfov_deg) / 2.0))

    @property
    def intrinsics(self) -> np.ndarray:
        """[fx, fy, cx, cy] pixels (square pixels, principal point at the image centre)."""
        return np.array([self.focal, self.focal, self.width / 2.0, self.height / 2.0])


# The built-in demo: one person with an egocentric walking camera; two people crossing in front of a
# handheld camera that follows one of them; four people in front of a camera held still.
DEMO: tuple[SequenceSpec, ...] = (
    SequenceSpec("walk1", frames=120, people=1, camera="walk", clips=("dataset-2_walk_normal_006",), seed=1),
    SequenceSpec("cross2", frames=120, people=2, camera="follow", clips=("dataset-2_walk_normal_006", "dataset-2_run_normal_006"), seed=2),
    SequenceSpec("crowd4", frames=100, people=4, camera="near_static", layout="random",
                 clips=("dataset-2_walk-turn-left_normal_006", "dataset-2_walk_normal_006", "131_01", "dataset-2_run_normal_006"), seed=3),
)
PRESETS: dict[str, tuple[SequenceSpec, ...]] = {"demo": DEMO, "none": ()}
