"""Feed-forward joint torques for the current support set: tau = (g(q) - sum J^T f)[6:].

The plan's torques hold only at the planned poses with the planned contacts; while a foot
swings or a contact is released the support set differs, and a leg in the air must not be
commanded its stance torques. So the best force distribution (the planner's own LP) is
recomputed at the desired pose for the contacts that carry the robot now, at a modest rate,
and low-pass filtered so a change of support blends in instead of jumping.
"""

from __future__ import annotations

import numpy as np

from contactplan.control.reference import PlannedContact
from contactplan.model.robot import RobotModel
from contactplan.plan.forces import ContactBoxes, min_torque_ratio


class StaticTorques:
    """Recomputes tau_d every `period` ticks; first-order filter with `time_constant`."""

    def __init__(self, robot: RobotModel, dt: float, period: int = 20,
                 time_constant: float = 0.08) -> None:
        self.robot = robot
        self.period = period
        self.alpha = min(1.0, dt * period / time_constant)
        self.tau: np.ndarray | None = None
        self.target: np.ndarray | None = None
        self.forces: dict[str, np.ndarray] = {}
        self._tick = 0
        self.failures = 0

    def solve(self, q: np.ndarray, contacts: list[PlannedContact]) -> np.ndarray | None:
        """The torque-optimal static torques at q with these contacts (None if infeasible)."""
        robot = self.robot
        robot.update(q)
        gravity = robot.gravity(q)
        points = [p for c in contacts for p in c.points]
        if not points:
            return gravity[6:].copy()
        jt = np.zeros((robot.nv, 3 * len(points)))
        for k, point in enumerate(points):
            jt[:, 3 * k : 3 * k + 3] = robot.jacobian(point["frame"])[:3].T
        boxes = ContactBoxes(
            np.array([p["normal"] for p in points]),
            np.array([p["tangents"][0] for p in points]),
            np.array([p["tangents"][1] for p in points]),
            np.array([p["mu"] for p in points]),
            np.array([p["force_max"] for p in points]),
            np.array([p["force_min"] for p in points]),
        )
        solution = min_torque_ratio(jt[:6], gravity[:6], jt[6:], gravity[6:], robot.effort,
                                    boxes, refine=False)
        if not solution.ok:
            return None
        self.forces = {}
        for k, point in enumerate(points):
            self.forces[point["frame"]] = solution.forces[k]
        return np.asarray(solution.torques)

    def update(self, q: np.ndarray, contacts: list[PlannedContact],
               fallback: np.ndarray) -> np.ndarray:
        """Call every tick; returns the filtered feed-forward torques."""
        if self._tick % self.period == 0:
            solved = self.solve(q, contacts)
            if solved is None:
                self.failures += 1
                solved = fallback
            self.target = solved
            if self.tau is None:
                self.tau = solved.copy()
        self._tick += 1
        assert self.target is not None and self.tau is not None
        self.tau += (self.alpha / self.period) * (self.target - self.tau)
        return self.tau
