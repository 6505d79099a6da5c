"""The chunked-horizon schedule of stage 3 (official ``MotionOptimizerChunks``; reference §2.5-2.6).

The rollout horizon starts at ``chunk_size`` frames and grows by ``chunk_size`` every
``chunk_steps`` outer L-BFGS steps, or earlier when the loss stops improving. Once the horizon
covers the whole sequence, ``max_chunk_steps`` more steps run. With the official settings
(chunk 10, init 20, chunk steps 20, max chunk steps 20) a 100-frame sequence has at most
``20 + 20 * (10 + 1) = 240`` steps.

The advance test after step ``i`` with ``change = previous loss - current loss`` (the loss being
the total minus the pose-prior term, as the official bookkeeping):

* stop if the horizon advanced at step ``i - 1`` and ``change == 0``;
* advance if ``(loss < 0 and change < neg_change)`` or ``i - last_advance >= max_chunk_steps``
  or ``(change < small_change and i - last_advance > min_chunk_steps)``.

Pure bookkeeping, no tensors: :class:`HorizonSchedule` is driven by the optimisation loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass
class HorizonSchedule:
    """State of the schedule for one sequence of ``length`` frames (official defaults)."""

    length: int
    chunk_size: int = 10
    init_steps: int = 20
    chunk_steps: int = 20
    max_chunk_steps: int = 20
    min_chunk_steps: int = 5
    small_change: float = 20.0
    neg_change: float = 100.0
    # state
    add_chunk: int = 0
    last_updated: int = 0
    prev_loss: float = math.inf
    reached_max_step: int = -1
    log: list[tuple[int, int, str]] = field(default_factory=list)  # (step, horizon, event)

    @classmethod
    def from_config(cls, length: int, cfg: Mapping[str, Any]) -> HorizonSchedule:
        """From a ``schedule`` config section; ``chunk_size: null`` is the whole length from the first step."""
        keys = ("chunk_size", "init_steps", "chunk_steps", "max_chunk_steps", "min_chunk_steps", "small_change", "neg_change")
        kw = {k: cfg[k] for k in keys if k in cfg}
        if "chunk_size" in kw and kw["chunk_size"] is None:
            kw["chunk_size"] = max(int(length), 1)
        return cls(length, **kw)

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.length / self.chunk_size)

    @property
    def num_steps(self) -> int:
        """The most outer steps the schedule can take."""
        return self.init_steps + self.chunk_steps * (self.n_chunks + 1)

    @property
    def reached_max(self) -> bool:
        """The horizon has been advanced ``n_chunks`` times (the official ``reached_max``)."""
        return self.add_chunk >= self.n_chunks

    def horizon(self, step: int) -> int:
        """Rollout horizon (frames, >= 2 and <= length) of outer step ``step``."""
        if step < self.init_steps and self.add_chunk == 0:
            h = self.chunk_size
        else:
            idx = max((step - self.init_steps) // self.chunk_steps + 1, self.add_chunk)
            h = self.chunk_size * (idx + 1)
        return max(2, min(h, self.length))

    def update(self, step: int, loss: float) -> bool:
        """Bookkeeping after outer step ``step`` with the step's loss; returns True to stop."""
        if self.reached_max and self.reached_max_step < 0:
            self.reached_max_step = step - 1
        if self.reached_max and step - self.reached_max_step >= self.max_chunk_steps:
            self.log.append((step, self.horizon(step), "done: final steps at the full horizon"))
            return True
        change = self.prev_loss - loss
        if self.last_updated == step - 1 and change == 0:
            self.log.append((step, self.horizon(step), "stop: no change after an advance"))
            return True
        since = step - self.last_updated
        if (loss < 0 and change < self.neg_change) or since >= self.max_chunk_steps or (change < self.small_change and since > self.min_chunk_steps):
            self.add_chunk += 1
            self.last_updated = step
            self.log.append((step, self.horizon(step + 1), "advance"))
        self.prev_loss = loss
        return False
