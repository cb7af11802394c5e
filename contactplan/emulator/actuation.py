"""Joint actuation: pure torque control, clipped to the URDF effort limits like real drives.

PyBullet creates a velocity motor on every joint by default, which would silently hold the
robot; those are switched off once, and afterwards torques are the only joint input. An
injected Coulomb joint friction reuses that motor: a velocity motor with target 0 and a
force bound f is Bullet's implicit (chatter-free) friction of at most f, and it keeps acting
alongside the torque command (measured: a torque tau > f accelerates the joint like tau - f).
"""

from __future__ import annotations

import numpy as np
import pybullet as p


class TorqueActuators:
    """Holds the last torque command (zero-order hold) and applies it at every physics step.

    Bullet clears applied joint torques after each step, so the held command is re-sent each
    step; the clipping statistics count one sample per joint per step.
    """

    def __init__(
        self,
        cid: int,
        body: int,
        indices: np.ndarray,
        effort: np.ndarray,
        friction: np.ndarray | None = None,
    ) -> None:
        self.cid = cid
        self.body = body
        self.indices = [int(i) for i in indices]
        self.effort = np.asarray(effort, dtype=float)
        self._lower = -self.effort  # clip bounds, negated once
        self.command = np.zeros(len(self.indices))  # as written, before clipping
        self.applied = np.zeros(len(self.indices))  # clipped, what the joints receive
        self.clipped = np.zeros(len(self.indices), dtype=bool)
        self.clip_counts = np.zeros(len(self.indices), dtype=int)
        self.samples = 0
        if not self.indices:
            return
        p.setJointMotorControlArray(
            body,
            self.indices,
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(self.indices),
            forces=[0.0] * len(self.indices) if friction is None else [float(f) for f in friction],
            physicsClientId=cid,
        )

    def check(self, torques: np.ndarray) -> np.ndarray:
        """The command as a float array, or a ValueError if it has the wrong shape or NaNs."""
        tau = np.asarray(torques, dtype=float)
        if tau.shape != self.effort.shape:
            raise ValueError(f"torques have shape {tau.shape}, expected {self.effort.shape}")
        if not np.isfinite(tau).all():
            raise ValueError("torque command contains NaN or infinity")
        return tau

    def write(self, torques: np.ndarray) -> None:
        """Store a new command; values beyond the effort limit saturate."""
        tau = self.check(torques)
        self.command = tau.copy()
        # np.clip's wrapper costs more than the two ufuncs it amounts to (finite values only:
        # check() rejected NaN)
        self.applied = np.minimum(np.maximum(tau, self._lower), self.effort)
        self.clipped = np.abs(tau) > self.effort

    def apply(self) -> None:
        """Send the held command for the coming physics step."""
        self.samples += 1
        if not self.indices:
            return
        p.setJointMotorControlArray(
            self.body,
            self.indices,
            p.TORQUE_CONTROL,
            forces=self.applied.tolist(),
            physicsClientId=self.cid,
        )
        self.clip_counts += self.clipped
