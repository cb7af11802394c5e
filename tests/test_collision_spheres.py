"""Box covers: spheres stay inside the box and leave only a bounded sliver of it uncovered."""

from __future__ import annotations

import numpy as np
import pytest

from contactplan.model.collision_spheres import MAX_BOX_SPHERE_RADIUS, _cover_box


@pytest.mark.parametrize("half", [(0.20, 0.20, 0.33), (0.13, 0.065, 0.02), (0.05, 0.05, 0.05)])
def test_box_cover_is_inside_and_tight(half: tuple[float, float, float]) -> None:
    h = np.array(half)
    centers, radius = _cover_box(h)
    assert radius <= MAX_BOX_SPHERE_RADIUS + 1e-12
    # inside: every sphere within the box
    assert np.all(np.abs(centers) + radius <= h + 1e-9)
    # tight: random points of the box surface are within the corner gap of some sphere
    rng = np.random.default_rng(0)
    points = rng.uniform(-h, h, size=(4000, 3))
    face = rng.integers(0, 3, size=len(points))
    points[np.arange(len(points)), face] = np.sign(rng.uniform(-1, 1, len(points))) * h[face]
    corners = np.array(np.meshgrid(*[[-x, x] for x in h], indexing="ij")).reshape(3, -1).T
    points = np.vstack([points, corners])
    outside = np.min(np.linalg.norm(points[:, None] - centers[None], axis=-1), axis=1) - radius
    assert outside.max() <= (np.sqrt(3.0) - 1.0) * radius + 1e-9
