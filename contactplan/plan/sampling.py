"""Low-discrepancy samples of contact locations inside a contact region.

The paper samples contact regions with a 2-D Halton sequence so that more samples can be
added later ("as needed") without clustering: the first ``n`` points of the sequence are well
spread, and points ``n..n+k`` fill the gaps they left. ``skip`` exposes exactly that: asking
for ``halton(k, skip=n)`` continues a previous ``halton(n)`` instead of starting over.

The sequence itself comes from :class:`scipy.stats.qmc.Halton`; this module only fixes the
conventions (seeding, fast-forward, mapping onto a rectangle) the planner relies on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

__all__ = ["halton", "sample_rectangle"]


def halton(
    n: int, dim: int = 2, skip: int = 0, scramble: bool = False, seed: int = 0
) -> NDArray[np.float64]:
    """Return points ``skip .. skip + n - 1`` of a Halton sequence, shape ``(n, dim)`` in [0, 1).

    Unscrambled, the sequence is the textbook one and starts at the origin (point 0 is all
    zeros); pass ``skip=1`` to drop it. Scrambled, the permutation depends only on ``seed``, so
    a plan is reproducible and ``skip`` still continues the same scrambled sequence.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if dim < 1:
        raise ValueError(f"dim must be >= 1, got {dim}")
    if skip < 0:
        raise ValueError(f"skip must be >= 0, got {skip}")
    engine = qmc.Halton(dim, scramble=scramble, rng=np.random.default_rng(seed))
    if skip:
        engine.fast_forward(skip)
    return engine.random(n)


def sample_rectangle(
    center_uv: Sequence[float] | NDArray[np.float64],
    size_uv: Sequence[float] | NDArray[np.float64],
    n: int,
    skip: int = 0,
    scramble: bool = False,
    seed: int = 0,
) -> NDArray[np.float64]:
    """Halton points in the axis-aligned rectangle ``center_uv +- size_uv / 2``, shape ``(n, 2)``.

    Coordinates are surface (u, v) coordinates; turning them into world points is the
    environment model's job. A zero size along an axis is allowed (a line or a point region).
    """
    center = np.asarray(center_uv, dtype=float).reshape(-1)
    size = np.asarray(size_uv, dtype=float).reshape(-1)
    if center.shape != (2,) or size.shape != (2,):
        raise ValueError(f"center_uv and size_uv must have 2 entries, got {center} and {size}")
    if not (np.all(np.isfinite(center)) and np.all(np.isfinite(size))):
        raise ValueError("center_uv and size_uv must be finite")
    if np.any(size < 0.0):
        raise ValueError(f"size_uv must be >= 0, got {size}")
    unit = halton(n, dim=2, skip=skip, scramble=scramble, seed=seed)
    return center + (unit - 0.5) * size
