"""Feed-forward joint torques for the current support set: tau = (g(q) - sum J^T f)[6:].

The plan's torques hold only at the planned poses with the planned contacts; while a foot
swings or a contact is released the support set differs, and a leg in the air must not be
commanded its stance torques. So a force distribution is recomputed at the desired pose for
the contacts that carry the robot now, at a modest rate, and low-pass filtered so a change of
support blends in instead of jumping.
"""

from __future__ import annotations

import numpy as np
import placo

from contactplan.control.reference import PlannedContact
from contactplan.model.robot import RobotModel


def _expr(a: np.ndarray, b: np.ndarray) -> placo.Expression:
    e = placo.Expression()
    e.A = np.atleast_2d(a)
    e.b = np.atleast_1d(b)
    return e


FOOT_PRESS_SHARE = 0.12  # of the robot's weight, per supporting foot
TORQUE_MARGIN = 0.9  # share of each joint's effort limit the static torques may use
# Soft weights of the force distribution, per N^2 of each residual: for a 175 kg robot a 1 N
# equilibrium residual costs what a 100 N shortfall under a floor costs, and a 100 N tangential
# force what a 17 N shortfall costs, so a squeeze no longer pays for meeting a floor. Measured
# on the reference task (session 15, in its environment's document): with the former
# tangential weight (10) the soft floors are still met by a lateral squeeze; 100, 250, 400 and
# 1000 each fail it somewhere else (the nominal run is sensitive to the feed-forward's
# details), 300 completes it.
EQUILIBRIUM_WEIGHT = 1e4
FLOOR_WEIGHT = 1.0
TANGENTIAL_WEIGHT = 300.0  # relative to a normal force's, in the least-effort term


class StaticTorques:
    """Recomputes tau_d every `period` ticks; first-order filter with `time_constant`."""

    def __init__(self, robot: RobotModel, dt: float, period: int = 20,
                 time_constant: float = 0.08) -> None:
        self.robot = robot
        self.foot_press = FOOT_PRESS_SHARE * robot.mass * 9.81  # N each supporting foot carries
        self.period = period
        self.alpha = min(1.0, dt * period / time_constant)
        self.tau: np.ndarray | None = None
        self.target: np.ndarray | None = None
        self.forces: dict[str, np.ndarray] = {}
        self._tick = 0
        self.failures = 0

    def solve(self, q: np.ndarray, contacts: list[PlannedContact],
              scales: dict[str, float] | None = None) -> np.ndarray | None:
        """Static torques at q for the least-effort force distribution (None if infeasible).

        Among the forces that balance the base within the friction boxes, take the smallest,
        with tangential components weighted far above the normal ones: commanding internal
        squeezing between contacts (which a min-torque-ratio optimum happily contains) would
        make the joints push the robot along its contacts. The lower bounds (the plan's
        `force_min`, the feet's minimum press) are soft: they give way before the equilibrium
        and before a squeeze does. `scales` (contact name -> factor) shrink a contact's force
        bounds, e.g. to unload a foot before it lifts.
        """
        robot = self.robot
        robot.update(q)
        gravity = robot.gravity(q)
        points = [p for c in contacts for p in c.points]
        if not points:
            return gravity[6:].copy()
        # feet in support press with at least a small share of the weight: a lightly loaded
        # position-controlled foot drifts off its surface
        floor = {id(p): self.foot_press / len(c.points)
                 for c in contacts if c.kind == "planar" for p in c.points}
        m = len(points)
        jt = np.zeros((robot.nv, 3 * m))
        frames = np.zeros((m, 3, 3))  # rows: normal, tangent u, tangent v
        for k, point in enumerate(points):
            jt[:, 3 * k : 3 * k + 3] = robot.jacobian(point["frame"])[:3].T
            frames[k] = [point["normal"], point["tangents"][0], point["tangents"][1]]
        problem = placo.Problem()
        local = problem.add_variable(3 * m)  # forces in each contact's (n, u, v) frame
        rotation = np.zeros((3 * m, 3 * m))
        for k in range(m):
            rotation[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = frames[k].T  # world = R^T local
        base = jt[:6] @ rotation
        # equilibrium as a very stiff soft constraint: off the support's edge (a weight shift
        # under way) this still returns the best-balancing forces instead of failing
        problem.add_constraint(_expr(base, -gravity[:6]) == 0).configure("soft",
                                                                      EQUILIBRIUM_WEIGHT)
        scale = scales or {}
        floors = np.array([scale.get(point["contact"], 1.0)
                           * max(point["force_min"], floor.get(id(point), 0.0))
                           for point in points])
        # rows: f_n >= 0 (m), f_n <= force_max (m), then per point +-f_u, +-f_v <= mu f_n
        a = np.zeros((6 * m, 3 * m))
        idx = np.arange(m)
        a[idx, 3 * idx] = -1.0
        a[m + idx, 3 * idx] = 1.0
        friction = 2 * m + 4 * idx
        mu = np.array([float(point["mu"]) for point in points])
        for j, (axis, sign) in enumerate(((1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0))):
            a[friction + j, 3 * idx + axis] = sign
            a[friction + j, 3 * idx] = -mu
        b = np.concatenate([np.zeros(m),
                            -np.array([p["force_max"] * scale.get(p["contact"], 1.0)
                                       for p in points]),
                            np.zeros(4 * m)])
        problem.add_constraint(_expr(a, b) <= 0)
        # the floors (the plan's lower bounds, the feet's minimum press) give way before the
        # equilibrium does: with the body off the place where they balance (a real body a few
        # centimetres from the planned one), hard floors leave only the tangential forces to
        # balance the moments, and the feed-forward then squeezes the feet against each other
        # along the ground, which drives a foot across it
        problem.add_constraint(_expr(a[:m], floors) <= 0).configure("soft", FLOOR_WEIGHT)
        # joint torques within the effort limits (soft, stiff): never plan loads the actuators
        # cannot carry, e.g. an elbow leaning on a bar
        joint_map = jt[6:] @ rotation
        limit = robot.effort * TORQUE_MARGIN
        over = np.vstack([-joint_map, joint_map])
        bound = np.concatenate([gravity[6:] - limit, -gravity[6:] - limit])
        problem.add_constraint(_expr(over / robot.effort.max(), bound / robot.effort.max())
                               <= 0).configure("soft", 1e3)
        weights = np.tile([1.0, TANGENTIAL_WEIGHT, TANGENTIAL_WEIGHT], m) / (robot.mass * 9.81)
        problem.add_constraint(_expr(np.diag(weights), np.zeros(3 * m)) == 0).configure(
            "soft", 1.0)
        try:
            problem.solve()
        except RuntimeError:
            return None
        forces = rotation @ np.asarray(local.value)
        self.forces = {p["frame"]: forces[3 * k : 3 * k + 3] for k, p in enumerate(points)}
        return gravity[6:] - jt[6:] @ forces

    def update(self, q: np.ndarray, contacts: list[PlannedContact],
               fallback: np.ndarray, scales: dict[str, float] | None = None) -> np.ndarray:
        """Call every tick; returns the filtered feed-forward torques."""
        if self._tick % self.period == 0:
            solved = self.solve(q, contacts, scales)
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
