"""Double-precision quaternion helpers ([x, y, z, w], PyBullet's order).

PyBullet's own transform helpers compute in single precision (errors ~1e-7), too coarse for
frames that must agree with pinocchio's kinematics.
"""

from __future__ import annotations

import numpy as np


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (sinc keeps small angles exact)."""
    angle = float(np.linalg.norm(r))
    return np.concatenate([0.5 * np.sinc(angle / (2.0 * np.pi)) * r, [np.cos(0.5 * angle)]])


_I, _J = [1, 2, 0], [2, 0, 1]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product along the last axis (np.cross costs ~40 us of axis bookkeeping)."""
    return a[..., _I] * b[..., _J] - a[..., _J] * b[..., _I]
