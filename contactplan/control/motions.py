"""Transition motions as time-parameterized paths: smooth moves, swings, foot rotations,
contact releases. Pure functions of time; no robot model, no physics.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def min_jerk(s: float) -> tuple[float, float]:
    """Minimum-jerk blend 10s^3 - 15s^4 + 6s^5 on [0, 1] and its derivative in s."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2


def blend(a: np.ndarray, b: np.ndarray, t: float, duration: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """Min-jerk interpolation from a to b over `duration`: value and time derivative."""
    s, ds = min_jerk(t / duration if duration > 0 else 1.0)
    rate = ds / duration if duration > 0 else 0.0
    return a + s * (b - a), rate * (b - a)


def slerp(ra: np.ndarray, rb: np.ndarray, t: float, duration: float) -> np.ndarray:
    s, _ = min_jerk(t / duration if duration > 0 else 1.0)
    return ra @ pin.exp3(s * pin.log3(ra.T @ rb))


def swing_path(start: np.ndarray, end: np.ndarray, normal_start: np.ndarray,
               normal_end: np.ndarray, lift: float, clearance: float, t: float,
               duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Lift off along the start normal, pass `clearance` above the higher end, land along the
    end normal.

    A cubic Bezier through start, above-start, above-end, end; both inner control points sit
    at the apex height, so the foot rises almost vertically before it travels (it clears the
    edge of a step it climbs) and descends almost vertically onto its target. A min-jerk
    profile in the curve parameter makes it leave and land with zero velocity.
    """
    up = np.array([0.0, 0.0, 1.0])
    apex = max(float(start @ up), float(end @ up)) + clearance
    # both inner control points at the height that puts the curve's midpoint at the apex
    height = (apex - 0.125 * (float(start @ up) + float(end @ up))) / 0.75
    height = max(height, float(start @ up) + lift, float(end @ up) + lift)
    p0 = start
    p1 = start + lift * normal_start
    p1 = p1 + (height - float(p1 @ up)) * up
    p2 = end + lift * normal_end
    p2 = p2 + (height - float(p2 @ up)) * up
    p3 = end
    s, ds = min_jerk(t / duration if duration > 0 else 1.0)
    rate = ds / duration if duration > 0 else 0.0
    position = ((1 - s) ** 3) * p0 + 3 * ((1 - s) ** 2) * s * p1 \
        + 3 * (1 - s) * s**2 * p2 + s**3 * p3
    tangent = 3 * (1 - s) ** 2 * (p1 - p0) + 6 * (1 - s) * s * (p2 - p1) + 3 * s**2 * (p3 - p2)
    return position, tangent * rate


def tilt_about(rotation: np.ndarray, axis_world: np.ndarray, angle: float) -> np.ndarray:
    """`rotation` turned by `angle` about a world axis."""
    return pin.exp3(angle * axis_world) @ rotation


def pivot(position: np.ndarray, rotation: np.ndarray, pivot_world: np.ndarray,
          new_rotation: np.ndarray) -> np.ndarray:
    """Where a frame goes when its body turns to `new_rotation` about a fixed world point."""
    local = rotation.T @ (position - pivot_world)
    return pivot_world + new_rotation @ local
