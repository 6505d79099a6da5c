"""Tracks in their own time (stage 3; docs/optimisation.md, *Tracks in their own time*).

Track ``b`` is stored relative to its first frame ``start_b``: step ``s`` is chunk frame
``start_b + s``; tracks shorter than the longest interval ``S`` are padded by repeating their last
frame. Observations (keypoints, cameras) are gathered into this time once, so a loss over the
valid steps ``s < min(H, length_b)`` is exactly the official loss over rollouts scattered into the
video timeline with the track mask; results go back with :meth:`TrackSync.scatter`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class TrackSync:
    """Each track's interval inside the chunk and the maps between chunk time and track time.

    Attributes:
        start (B,), length (B,): first frame and number of frames of each track's interval.
        index (BxS): chunk frame of each track step (clamped to the track's last frame: padding
            repeats it).
        valid (BxS): the step is inside the track's interval.
        T: chunk frames.
    """

    start: Tensor
    length: Tensor
    index: Tensor
    valid: Tensor
    T: int

    @classmethod
    def from_mask(cls, mask: Tensor) -> TrackSync:
        """From the (B,T) interval mask; each track's interval must be one non-empty run."""
        B, T = mask.shape
        start, length = [], []
        for b in range(B):
            idx = torch.nonzero(mask[b]).flatten()
            if idx.numel() == 0:
                raise ValueError(f"track {b} has no frames in the chunk")
            if int(idx[-1] - idx[0]) + 1 != idx.numel():
                raise ValueError(f"track {b}: its interval mask is not contiguous")
            start.append(int(idx[0]))
            length.append(idx.numel())
        start_t, length_t = torch.tensor(start), torch.tensor(length)
        S = int(length_t.max())
        s = torch.arange(S)
        index = torch.minimum(start_t[:, None] + s, (start_t + length_t - 1)[:, None])
        return cls(start_t, length_t, index, s[None] < length_t[:, None], T)

    @property
    def S(self) -> int:
        return self.index.shape[1]

    @property
    def B(self) -> int:
        return self.index.shape[0]

    def gather(self, x: Tensor) -> Tensor:
        """Per-track chunk data (BxTx...) -> track time (BxSx...)."""
        idx = self.index.reshape(self.B, self.S, *([1] * (x.dim() - 2))).expand(self.B, self.S, *x.shape[2:])
        return torch.gather(x, 1, idx)

    def gather_frames(self, x: Tensor) -> Tensor:
        """Per-frame chunk data shared by all tracks (Tx...) -> (BxSx...) (e.g. cameras)."""
        return x[self.index]

    def horizon_mask(self, H: int) -> Tensor:
        """(BxH) bool: the steps ``s < H`` inside each track's interval."""
        return self.valid[:, :H]

    def scatter(self, y: Tensor, H: int | None = None, fill: float = 0.0) -> tuple[Tensor, Tensor]:
        """Track-time values (BxH'x..., H' >= H) -> chunk time (BxTx...) and the (BxT) track mask.

        Steps ``s < min(H, length_b)`` land on frames ``start_b + s``; the other frames get ``fill``.
        """
        H = self.S if H is None else H
        m = self.horizon_mask(H)
        out = y.new_full((self.B, self.T, *y.shape[2:]), fill)
        mask = torch.zeros(self.B, self.T, dtype=torch.bool)
        b, s = torch.nonzero(m, as_tuple=True)
        out[b, self.index[b, s]] = y[b, s]
        mask[b, self.index[b, s]] = True
        return out, mask
