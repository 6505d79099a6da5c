"""Top-down views shared by the plots and the overlay video: the ground-plane axes of a world."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def ground_basis(up: Sequence[float]) -> np.ndarray:
    """Two orthonormal ground-plane axes ``(e1, e2)`` (2x3) for a top-down view along ``-up``.

    ``e1`` is the world x axis projected on the ground (z if x is nearly vertical) and
    ``e2 = up × e1``, so ``e1 × e2 = up``: seen from above, e1 points right and e2 up the page.
    For the project's y-down worlds (up = -y) this gives (x, z): x right, forward up the page.
    """
    u = np.asarray(up, np.float64)
    n = np.linalg.norm(u)
    if not n > 0:
        raise ValueError(f"up must be a non-zero 3-vector, got {up}")
    u = u / n
    ref = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = ref - (ref @ u) * u
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1)])
