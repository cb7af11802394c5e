"""Double-precision quaternion helpers ([x, y, z, w], PyBullet's order).

PyBullet's own transform helpers compute in single precision (errors ~1e-7), too coarse for
frames that must agree with pinocchio's kinematics.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _floats(v: np.ndarray | Sequence[float]) -> list[float]:
    """Components as Python floats: the same values, but scalar arithmetic on them is several
    times cheaper than on numpy scalars (and gives the same IEEE results, operation by
    operation)."""
    if isinstance(v, np.ndarray) and v.dtype == np.float64:
        return v.tolist()
    return list(v)  # other dtypes keep their own scalar arithmetic


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b."""
    ax, ay, az, aw = _floats(a)
    bx, by, bz, bw = _floats(b)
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
    x, y, z, w = _floats(q)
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
    """Cross product along the last axis (np.cross costs ~40 us of axis bookkeeping).

    Two 3-vectors go through Python floats (about 1 us instead of 10); the same products and
    differences either way, so the results are identical to the last bit. Stacks keep the
    fancy indexing: its result's memory order (Fortran for a column slice) decides which BLAS
    path a later matrix product takes, and so that product's last bits.
    """
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        ax, ay, az = _floats(a)
        bx, by, bz = _floats(b)
        return np.array([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])
    return a[..., _I] * b[..., _J] - a[..., _J] * b[..., _I]
