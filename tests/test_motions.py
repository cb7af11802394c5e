"""Transition motion paths: endpoints, zero end velocities, clearance, rigid pivots."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from contactplan.control.motions import blend, min_jerk, pivot, slerp, swing_path


def test_min_jerk_starts_and_ends_at_rest() -> None:
    assert min_jerk(0.0) == (0.0, 0.0)
    assert min_jerk(1.0) == (1.0, 0.0)
    s, ds = min_jerk(0.5)
    assert abs(s - 0.5) < 1e-12 and ds > 1.0


def test_blend_derivative_matches_finite_differences() -> None:
    a, b = np.array([0.0, 1.0]), np.array([2.0, -1.0])
    for t in (0.3, 1.1, 1.9):
        _, rate = blend(a, b, t, 2.0)
        numeric = (blend(a, b, t + 1e-6, 2.0)[0] - blend(a, b, t - 1e-6, 2.0)[0]) / 2e-6
        assert np.allclose(rate, numeric, atol=1e-6)


def test_swing_lands_on_target_clears_the_higher_end_and_stops() -> None:
    start, end = np.array([0.0, 0.0, 0.0]), np.array([0.3, -0.1, 0.1])
    up = np.array([0.0, 0.0, 1.0])
    p0, v0 = swing_path(start, end, up, up, 0.03, 0.05, 0.0, 2.0)
    p1, v1 = swing_path(start, end, up, up, 0.03, 0.05, 2.0, 2.0)
    assert np.allclose(p0, start) and np.allclose(p1, end)
    assert np.allclose(v0, 0.0) and np.allclose(v1, 0.0)
    heights = [swing_path(start, end, up, up, 0.03, 0.05, t, 2.0)[0][2]
               for t in np.linspace(0.0, 2.0, 201)]
    assert max(heights) >= end[2] + 0.05 - 1e-9  # clearance above the higher end
    # it rises before it travels: at 10 % of the time it is mostly above the start
    p, _ = swing_path(start, end, up, up, 0.03, 0.05, 0.2, 2.0)
    assert p[2] > 2 * abs(p[0] - start[0])


def test_pivot_keeps_the_pivot_point_fixed_and_the_body_rigid() -> None:
    rotation = pin.rpy.rpyToMatrix(np.array([0.0, 0.0, 0.3]))
    position = np.array([1.0, 0.5, 0.0])
    toe = position + rotation @ np.array([0.13, 0.0, 0.0])
    turned = pin.exp3(np.array([0.0, 0.4, 0.0])) @ rotation
    moved = pivot(position, rotation, toe, turned)
    assert np.isclose(np.linalg.norm(moved - toe), np.linalg.norm(position - toe))
    assert np.allclose(turned.T @ (moved - toe), rotation.T @ (position - toe))


def test_slerp_ends_on_both_rotations() -> None:
    ra = pin.rpy.rpyToMatrix(np.array([0.1, 0.0, 0.0]))
    rb = pin.rpy.rpyToMatrix(np.array([0.0, 0.2, -0.5]))
    assert np.allclose(slerp(ra, rb, 0.0, 1.0), ra)
    assert np.allclose(slerp(ra, rb, 1.0, 1.0), rb)
