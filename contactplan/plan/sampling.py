"""Low-discrepancy samples of contact locations inside a contact region.

The paper samples contact regions with a 2-D Halton sequence so that more samples can be
added later ("as needed") without clustering: the first ``n`` points of the sequence are well
spread, and points ``n..n+k`` fill the gaps they left. ``skip`` exposes exactly that: asking
for ``halton(k, skip=n)`` continues a previous ``halton(n)`` instead of starting over.

The scrambled sequence comes from :class:`scipy.stats.qmc.Halton`; the unscrambled one is
computed here, with the arithmetic of scipy's (the same doubles, checked against it in
tests/test_sampling.py): importing `scipy.stats` costs half a second of every `contactplan`
command that plans. This module also fixes the conventions (seeding, fast-forward, mapping
onto a rectangle) the planner relies on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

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
    if not scramble:
        index = np.arange(skip, skip + n, dtype=np.int64)
        return np.column_stack([radical_inverse(index, base) for base in _primes(dim)]) \
            if n else np.zeros((0, dim))
    from scipy.stats import qmc  # only a scrambled sequence needs it (see the module doc)

    engine = qmc.Halton(dim, scramble=scramble, rng=np.random.default_rng(seed))
    if skip:
        engine.fast_forward(skip)
    return engine.random(n)


def radical_inverse(index: NDArray[np.int64], base: int) -> NDArray[np.float64]:
    """The van der Corput sequence at `index`: the base-`base` digits of each index mirrored
    behind the radix point, summed lowest digit first with the factor divided by the base at
    each step (scipy's order of operations, so the same doubles)."""
    value = np.zeros(len(index))
    quotient = index.copy()
    factor = 1.0 / base
    while np.any(quotient > 0):
        value += (quotient % base) * factor
        quotient //= base
        factor /= base
    return value


def _primes(count: int) -> list[int]:
    """The first `count` primes (the Halton bases)."""
    primes: list[int] = []
    candidate = 2
    while len(primes) < count:
        if all(candidate % p for p in primes if p * p <= candidate):
            primes.append(candidate)
        candidate += 1
    return primes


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
