"""The joint servo law (the paper's Eq. 8), as a torque command for a torque-driven robot.

cmd = tau_d + Kp (theta_d - theta) + Kd (thetadot_d - thetadot) + Kf (tau_d - tau).
On the paper's hydraulic robot `cmd` was a valve command and the static torque came from the valve's
pressure loop; here the command is a torque, so the static torque tau_d of the plan is fed
forward explicitly (without it, PD alone lets a pose whose CoM is off the support sag and
tip). Kf is zero except during a soft touchdown, when the ankle's position gains drop, its
torque target becomes zero and Kf > 0: the ankle yields and the sole settles flat. With the
emulator's torque sensor reading the applied torque, Kf < 1 keeps that loop stable.
"""

from __future__ import annotations

import numpy as np

from contactplan.model.robot import RobotModel, ServoGains

SOFT_POSITION_GAIN = 0.02  # fraction of Kp/Kd kept on a compliant ankle
AIR_ANKLE_DAMPING = 0.3  # fraction of Kd kept on the ankle of a foot in the air


class Servo:
    """Per-joint servo with switchable compliance (soft touchdown) on named joints."""

    def __init__(self, robot: RobotModel, compliant_kf: float) -> None:
        self.gains: ServoGains = robot.servo_gains()
        self.compliant_kf = compliant_kf
        self.robot = robot
        self._ankles: dict[str, np.ndarray] = {}
        if robot.spec is not None:
            for foot, spec in robot.spec.feet.items():
                self._ankles[foot] = self._chain_joints(spec.link, count=2)

    def _chain_joints(self, link: str, count: int) -> np.ndarray:
        """Indices of the `count` joints nearest to `link` on its path to the base."""
        model = self.robot.model
        joint = model.frames[model.getFrameId(link)].parentJoint
        indices = []
        while joint > 1 and len(indices) < count:
            indices.append(model.idx_vs[joint] - 6)
            joint = model.parents[joint]
        return np.array(indices, dtype=int)

    def command(self, theta_d: np.ndarray, thetadot_d: np.ndarray, tau_d: np.ndarray,
                theta: np.ndarray, thetadot: np.ndarray, tau: np.ndarray,
                compliant_feet: set[str] = frozenset(),
                airborne_feet: set[str] = frozenset()) -> np.ndarray:
        """Joint torques; `airborne_feet` get light ankle damping (a light foot rings with the
        stance damping), `compliant_feet` the soft-touchdown law."""
        kp, kd, kf = self.gains.kp, self.gains.kd, self.gains.kf
        target = tau_d
        if airborne_feet or compliant_feet:  # per-tick gains: copies, the robot's stay intact
            kp, kd, kf, target = kp.copy(), kd.copy(), kf.copy(), tau_d.copy()
        for foot in airborne_feet:
            ankle = self._ankles.get(foot)
            if ankle is not None:
                kd[ankle] *= AIR_ANKLE_DAMPING
        for foot in compliant_feet:
            ankle = self._ankles.get(foot)
            if ankle is None:
                continue
            kp[ankle] *= SOFT_POSITION_GAIN
            kd[ankle] *= SOFT_POSITION_GAIN
            kf[ankle] = self.compliant_kf
            target[ankle] = 0.0
        return target + kp * (theta_d - theta) + kd * (thetadot_d - thetadot) + kf * (target - tau)
