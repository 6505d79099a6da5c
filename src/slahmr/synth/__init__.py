"""Synthetic data: a static textured scene, a CPU renderer, camera trajectories, fitting problems.

* :mod:`slahmr.synth.scene`: textured rectangles (floor, walls, boxes) in a z-up world (metres,
  floor at z = 0) and a z-buffered per-pixel ray-plane renderer returning colour and depth;
* :mod:`slahmr.synth.trajectories`: camera trajectory generators (walk, pan, orbit, ...) and the
  replay of recorded TUM RGB-D trajectories, world-to-camera in OpenCV axes.

* :mod:`slahmr.synth.problem`: array-level fitting problems with a known answer (benchmarks, tests).

See ``docs/synth.md``.
"""

from .scene import Quad, Scene, Texture, box_quads, make_scene, render
from .trajectories import TRAJECTORIES, load_tum, make_trajectory, tum_trajectory

__all__ = [
    "TRAJECTORIES",
    "Quad",
    "Scene",
    "Texture",
    "box_quads",
    "load_tum",
    "make_scene",
    "make_trajectory",
    "render",
    "tum_trajectory",
]
