"""The scene's ground and the camera scale α in closed form (issue 19), as pure tensor functions.

The world of a chunk is its first camera (OpenCV axes, SfM units); cameras map it to each frame as
``x_c = R x_w + α t`` and the metric world is α × the SfM world. The cameras step fits a ground
plane ``n · X = d`` to the static scene's SfM points (unit normal ``n`` pointing up, ``d`` in SfM
units; :class:`Ground`), so the **metric floor is** ``n · X = α d``.

* **α from stance feet** (:func:`alpha_per_frame`, :func:`ground_alpha`). A foot joint seen at
  metric camera-frame position ``x_c`` in the camera ``(R, t)`` is at ``Rᵀ x_c + α c`` in the
  metric world (``c = −Rᵀ t``, the camera centre in SfM units). On the floor, with the joint
  ``h`` above the sole, ``n · (Rᵀ x_c) + α n · c = α d + h``, so

      α = (−n · (Rᵀ x_c) + h) / (n · c − d),

  the foot's metric drop below the camera along ``n`` (plus the joint's height above the sole)
  over the camera's height above the ground in SfM units. Each frame's lowest foot gives one
  value; :func:`ground_alpha` takes their median, then the median over **stance** frames only
  (:func:`stance_frames`: the lowest foot nearly still in the world at the current α), pooled over
  people and frames.
* **The ground term** (:func:`foot_heights`, :func:`ground_contact`): the lowest foot of every
  detected frame on the metric floor, robustly (a Geman-McClure penalty of its height, so flight
  phases and a wrong ground cost at most ``σ²`` per frame).

The feet are the SMPL toe joints 10 / 11 (:data:`slahmr.optim.floor.FEET`), :data:`SOLE_M`
above the sole. Where no ground is known the stages keep their behaviour without it and say so
(``ground`` attribute of the stage artifacts, docs/optimisation.md).

Shapes: ``B`` tracks, ``T`` frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..cameras.ground import read_ground
from ..geometry import camera_centers
from .floor import FEET
from .losses import gmof, masked_sum

SOLE_M = 0.045  # height of the SMPL toe joints (10 / 11) above the sole, metres


@dataclass(frozen=True)
class Ground:
    """A ground plane ``n · X = d`` of a chunk's SfM world.

    Attributes:
        normal (3,): unit normal, pointing up (towards the people), in the chunk's world.
        offset: ``d``, SfM units.
        status: where it comes from: ``found`` (the cameras step's fit to the SfM points) or
            ``oracle`` (benchmarks only: the true floor mapped into SfM units).
    """

    normal: tuple[float, float, float]
    offset: float
    status: str = "found"

    def tensors(self, dtype: torch.dtype = torch.float32) -> tuple[Tensor, Tensor]:
        """``(n (3,), d ())`` as tensors."""
        return torch.tensor(self.normal, dtype=dtype), torch.tensor(float(self.offset), dtype=dtype)

    def to_attr(self) -> dict[str, Any]:
        return {"status": self.status, "normal": [float(x) for x in self.normal], "offset": float(self.offset)}


def ground_from_cameras(cameras) -> tuple[Ground | None, str]:
    """The ground of a cameras artifact (``artifacts.read(..., "cameras")``) and, without one, why.

    The cameras step's fit (:func:`slahmr.cameras.ground.read_ground`, the one reader of the
    ``ground`` attribute), reduced to the plane the fits use."""
    a = cameras.attrs.get("ground")
    if not a:
        return None, "the cameras artifact has no ground plane"
    g = read_ground(cameras)
    if g is None:
        return None, f"no ground in the cameras artifact: {a.get('reason') or a.get('status')}"
    return Ground(tuple(float(x) for x in g.normal), float(g.offset), "found"), ""


# ---------------------------------------------------------------------------------------------
# α in closed form


def lowest_foot(points: Tensor, up: Tensor) -> Tensor:
    """The lower of the two foot joints along ``up`` (3,), of points (B,T,22,3) in any frame whose
    axes are the world's (world, or ``Rᵀ x_c``). (B,T,3)."""
    feet = points[..., list(FEET), :]  # (B,T,2,3)
    low = (feet @ up).argmin(-1)
    return torch.gather(feet, 2, low[..., None, None].expand(*low.shape, 1, 3))[..., 0, :]


def alpha_per_frame(rel: Tensor, centres: Tensor, n: Tensor, d: Tensor, sole: float = SOLE_M) -> Tensor:
    """Per-frame α of foot points on the floor: ``(−n · rel + sole) / (n · c − d)``.

    Args:
        rel (B,T,3): metric offsets of the feet from the camera in world axes, ``Rᵀ x_c``.
        centres (T,3): camera centres, SfM units; n (3,), d (): the ground (SfM units).
    Returns:
        (B,T) α (NaN where the camera is not above the ground).
    """
    height = centres @ n - d  # (T,) camera over the ground, SfM units
    drop = -(rel @ n) + sole  # (B,T) metres from the camera down to the sole
    return torch.where(height > 0, drop / height.clamp_min(1e-12), torch.full_like(drop, math.nan))


def stance_frames(feet: Tensor, mask: Tensor, fps: float, max_speed: float, half_window: int = 3) -> Tensor:
    """Frames where a foot point is nearly still: its mean speed over ``±half_window`` frames,
    ``|x_{t+k} − x_{t−k}| / (2k / fps)``, below ``max_speed`` (m/s). The window averages out the
    per-frame jitter of fitted feet (1 cm per frame is 0.4 m/s in a frame difference at 30 fps);
    near an interval's ends it shrinks to the frames there are.

    Args:
        feet (B,T,3) metric world positions; mask (B,T) bool.
    Returns:
        (B,T) bool, False outside ``mask`` and where no other masked frame is in the window.
    """
    B, T, _ = feet.shape
    speed = torch.full((B, T), math.inf, dtype=feet.dtype)
    t = torch.arange(T)
    for b in range(B):
        idx = torch.nonzero(mask[b]).flatten()
        if idx.numel() < 2:
            continue
        lo = torch.searchsorted(idx, t - half_window)  # first masked frame inside the window
        hi = torch.searchsorted(idx, t + half_window, right=True) - 1  # last one
        lo, hi = idx[lo.clamp(max=idx.numel() - 1)], idx[hi.clamp(min=0)]
        ok = hi > lo
        v = (feet[b, hi] - feet[b, lo]).norm(dim=-1) * fps / (hi - lo).clamp_min(1).to(feet.dtype)
        speed[b] = torch.where(ok, v, speed[b])
    return mask & (speed < max_speed)


@dataclass
class GroundAlpha:
    """The closed-form α of one chunk and how it was found (:func:`ground_alpha`)."""

    alpha: float  # NaN when there were too few usable frames
    frames: int  # usable (track, frame) values
    stance: int  # of them in stance (0: the all-frame median was kept)
    per_track: list[float]  # each track's median α over its stance (or usable) frames
    spread: float  # (75th - 25th percentile) / median of the values used

    def to_attr(self) -> dict[str, Any]:
        return {"alpha": _f(self.alpha), "frames": self.frames, "stance": self.stance,
                "per_track": [_f(a) for a in self.per_track], "spread": _f(self.spread)}


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def ground_alpha(
    joints: Tensor,
    alpha: float,
    cam_R: Tensor,
    cam_t: Tensor,
    mask: Tensor,
    ground: Ground,
    fps: float,
    max_speed: float = 0.3,
    sole: float = SOLE_M,
    iterations: int = 2,
    min_frames: int = 10,
) -> GroundAlpha:
    """α in closed form from the fitted feet of a stage (module docstring).

    Args:
        joints (B,T,22,3): a stage's world joints at its scale ``alpha`` (the camera-frame
            positions ``R x + alpha t`` are what counts; they do not depend on ``alpha`` being right).
        cam_R (T,3,3), cam_t (T,3): the chunk's cameras (SfM units); mask (B,T) bool: frames to use
            (detected); ground: the SfM ground; fps: frame rate.
        max_speed: m/s below which the lowest foot is in stance; iterations: stance refinements;
            min_frames: fewer stance frames keep the previous estimate.
    Returns:
        :class:`GroundAlpha` (α NaN when fewer than ``min_frames`` frames are usable).
    """
    with torch.no_grad():
        dtype = joints.dtype
        n, d = ground.tensors(dtype)
        x_c = torch.einsum("tij,btkj->btki", cam_R, joints) + alpha * cam_t[None, :, None]
        rel = torch.einsum("tji,btkj->btki", cam_R, x_c)  # Rᵀ x_c
        foot = lowest_foot(rel, n)  # (B,T,3)
        c = camera_centers(cam_R, cam_t)
        a_t = alpha_per_frame(foot, c, n, d, sole)
        usable = mask & torch.isfinite(a_t) & (a_t > 0)
        if int(usable.sum()) < min_frames:
            return GroundAlpha(math.nan, int(usable.sum()), 0, [math.nan] * joints.shape[0], math.nan)
        a, used, n_stance = float(a_t[usable].median()), usable, 0
        for _ in range(iterations):
            st = stance_frames(foot + a * c[None], usable, fps, max_speed)
            if int(st.sum()) < min_frames:
                break
            a, used, n_stance = float(a_t[st].median()), st, int(st.sum())
        vals = a_t[used]
        q = torch.quantile(vals, torch.tensor([0.25, 0.75], dtype=dtype))
        per = [float(a_t[b][used[b]].median()) if used[b].any() else math.nan for b in range(joints.shape[0])]
        return GroundAlpha(a, int(usable.sum()), n_stance, per, float((q[1] - q[0]) / a))


def rescale_world(trans: Tensor, centres: Tensor, alpha_from: float, alpha_to: float) -> Tensor:
    """World translations (B,T,3) moved from scale ``alpha_from`` to ``alpha_to`` keeping every
    camera-frame position: ``trans + (alpha_to − alpha_from) c_t`` (``centres`` (T,3) SfM units)."""
    return trans + (alpha_to - alpha_from) * centres[None]


# ---------------------------------------------------------------------------------------------
# the ground term


def foot_heights(joints: Tensor, n: Tensor, d: Tensor, sole: float = SOLE_M) -> Tensor:
    """Height of the lowest sole above the plane ``n · X = d`` (metric), (B,T), of world joints
    (B,T,22,3): the lower foot joint's height minus :data:`SOLE_M`."""
    h = joints[..., list(FEET), :] @ n - d  # (B,T,2)
    return h.min(-1).values - sole


def ground_contact(heights: Tensor, mask: Tensor, sigma: float) -> Tensor:
    """``sum gmof(h, sigma)`` over masked frames (m²): the lowest foot on the floor, robustly.

    Args:
        heights (B,T): :func:`foot_heights`; mask (B,T); sigma: metres.
    """
    return masked_sum(gmof(heights, sigma), mask)


def ground_summary(
    ground: Ground | None, reason: str, applies: bool, used: bool, estimate: GroundAlpha | None = None, **extra: Any
) -> dict[str, Any]:
    """The ``ground`` attribute of a stage artifact: the ground's status (``none`` with the
    reason), whether the stage's objective uses a ground (``applies``) and whether it did
    (``used``), and the closed-form α where one was computed."""
    out: dict[str, Any] = ground.to_attr() if ground is not None else {"status": "none", "reason": reason}
    if reason and ground is not None:
        out["reason"] = reason
    out["applies"], out["used"] = bool(applies), bool(used)
    if estimate is not None:
        out["closed_form"] = estimate.to_attr()
    out.update({k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in extra.items()})
    return out


def ground_status(attr: dict[str, Any] | None) -> str:
    """A stage's use of the ground for the tables (``ground`` attribute): its status where its
    objective uses a ground (``found``, ``oracle``; ``none``: there was none, the stage ran
    without it), "" where it does not apply (stage 1, the official objective)."""
    if not attr or not attr.get("applies"):
        return ""
    return str(attr["status"]) if attr.get("used") else "none"
