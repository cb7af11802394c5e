"""Can the swinging limb follow its swing? A reach check of the chosen sequence's swings.

Both ends of a swing are planned poses, within the joint limits, but the way between them is
the controller's arc (`motions.swing_path`), which no pose optimization looked at. A seated
leg whose landing pose already has a hip joint at its limit cannot hold the foot up on that
arc: it comes down early and lands centimetres short, and nothing in the plan said so. This
module follows each swing's arc with the limb alone (its joints from the body to the swinging
frame; the body stays at the pose the swing starts from, as the real body does, held by its
other contacts), closest in the QP's own sense (position and sole orientation weighed alike)
within the joint limits, and reports how far the frame stays from the arc and which joints
are at a limit there.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from contactplan.control.motions import slerp, swing_path
from contactplan.model.exact_collision import Clearance
from contactplan.model.robot import RobotModel
from contactplan.plan.candidates import CandidateDescriptor
from contactplan.plan.evaluate import Context, build_problem
from contactplan.plan.problem import ContactTarget
from contactplan.spec.project import LoadedTask
from contactplan.spec.task import SwingMotion

SWING_SAMPLES = 24  # points checked along each arc (the landing itself included)
# m per rad: the QP weighs a sole's position [m] and orientation [rad] errors alike (both
# tasks get Table I's foot weight), so the check does too
ORIENTATION_SCALE = 1.0
AT_LIMIT = 1e-3  # rad: a joint this close to a limit is reported as at it
RETRY_MISS = 0.002  # m: an arc point missed by more is solved again from both ends' joints


@dataclass(frozen=True)
class SwingClearance:
    """The limb's closest approach to the environment along a swing's arc (exact geometry,
    the limb's own links only: the body stays where the swing starts)."""

    distance: float  # m, negative: penetration depth
    at: float  # where along the arc, 0 (lift-off) .. 1 (touchdown)
    pair: str | None  # link/body
    ends: float  # m, the limb's own clearance at lift-off or in the landing pose, the smaller
    q: list[float]  # the configuration there (the body at the swing's start, the limb on the arc)


@dataclass(frozen=True)
class SwingReach:
    """The worst point of one swing's arc: how far the limb stays from it, where, and why;
    with `clearance` when it was measured."""

    swing: str  # the task's point (a foot name, or a hand point)
    frame: str
    error: float  # m, the largest distance between the frame and its arc
    at: float  # where along the arc, 0 (lift-off) .. 1 (touchdown)
    limits: tuple[str, ...]  # joints at a limit there
    clearance: SwingClearance | None = None

    def as_record(self) -> dict[str, Any]:
        record: dict[str, Any] = {"swing": self.swing, "frame": self.frame,
                                  "reach_error": self.error, "at": self.at,
                                  "joints_at_limit": list(self.limits)}
        if self.clearance is not None:
            c = self.clearance
            record.update({"clearance": c.distance, "clearance_at": c.at,
                           "clearance_pair": c.pair, "clearance_ends": c.ends,
                           "clearance_q": c.q})
        return record


def limb_joints(robot: RobotModel, frame: str) -> list[int]:
    """The joints (pinocchio ids) from the floating base out to `frame` (revolute: one
    coordinate each)."""
    model = robot.model
    joint = int(model.frames[robot.frame_id(frame)].parentJoint)
    return [j for j in model.supports[joint] if j > 1]  # 0: universe, 1: the free flyer


class _Limb:
    """Forward kinematics of one frame as a function of its limb's joints, the rest of the
    robot held at `q_body`."""

    def __init__(self, robot: RobotModel, frame: str, q_body: np.ndarray) -> None:
        self.model = robot.model
        self.data = self.model.createData()  # the planner's Data is left alone
        self.fid = robot.frame_id(frame)
        self.joints = limb_joints(robot, frame)
        self.rows = np.array([self.model.joints[j].idx_q for j in self.joints])
        self.columns = np.array([self.model.joints[j].idx_v for j in self.joints])
        self.lower = self.model.lowerPositionLimit[self.rows]
        self.upper = self.model.upperPositionLimit[self.rows]
        self.q = q_body.copy()

    def placement(self, x: np.ndarray) -> pin.SE3:
        self.q[self.rows] = x
        pin.framesForwardKinematics(self.model, self.data, self.q)
        return self.data.oMf[self.fid]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        self.q[self.rows] = x
        return pin.computeFrameJacobian(self.model, self.data, self.q, self.fid,
                                        pin.LOCAL_WORLD_ALIGNED)[:, self.columns]

    def at_limit(self, x: np.ndarray) -> tuple[str, ...]:
        near = (x - self.lower < AT_LIMIT) | (self.upper - x < AT_LIMIT)
        return tuple(str(self.model.names[j]) for j, n in zip(self.joints, near, strict=True)
                     if n)


def _closest(limb: _Limb, target: np.ndarray, rotation: np.ndarray | None,
             starts: list[np.ndarray], scale: float = ORIENTATION_SCALE) -> np.ndarray:
    """The limb joints, within their limits, that bring the frame closest to `target` (and
    `rotation`, its error weighed by `scale` [m/rad]): bounded least squares from each
    start."""

    def residual(x: np.ndarray) -> np.ndarray:
        now = limb.placement(x)
        error = now.translation - target
        if rotation is None:
            return error
        return np.concatenate([error, scale * pin.log3(now.rotation @ rotation.T)])

    def jacobian(x: np.ndarray) -> np.ndarray:
        jac = limb.jacobian(x)  # placement() came first at x: the Data is current
        if rotation is None:
            return jac[:3]
        # d log3(E)/dt = Jlog3(E) E^T omega for E = R Rd^T, omega the world angular velocity
        error = limb.data.oMf[limb.fid].rotation @ rotation.T
        return np.vstack([jac[:3], scale * pin.Jlog3(error) @ error.T @ jac[3:]])

    best, cost = starts[0], np.inf
    for start in starts:
        found = least_squares(residual, np.clip(start, limb.lower, limb.upper), jac=jacobian,
                              bounds=(limb.lower, limb.upper), xtol=1e-10, ftol=1e-10)
        if found.cost < cost:
            best, cost = found.x, found.cost
    return best


# the limb's clearance to the environment at a configuration: distance [m] and link/body
ClearanceOf = Callable[[np.ndarray], Clearance]


def limb_clearance(ctx: Context, frame: str, contacts: list[ContactTarget]) -> ClearanceOf:
    """The exact clearance of the links of `frame`'s limb (`limb_joints`) to the environment,
    a planar contact's link and its neighbours left out against its own body (a sole on the
    floor it lifts from or lands on), as `ExactCollision.contact_skip` does for a pose."""
    joints = set(limb_joints(ctx.robot, frame))
    exact = ctx.exact
    contact_skip = exact.contact_skip([(c.frame, c.kind, c.surface.body) for c in contacts])

    def skip(index: int, body: str) -> bool:
        return exact.joints[index] not in joints or contact_skip(index, body)

    def measure(q: np.ndarray) -> Clearance:
        ctx.robot.update(q)
        return exact.clearance(skip)

    return measure


def swing_reach(robot: RobotModel, motion: SwingMotion, start: ContactTarget | None,
                end: ContactTarget, q_start: np.ndarray, q_end: np.ndarray,
                clearance_of: ClearanceOf | None = None) -> SwingReach:
    """Follow `motion`'s arc from the frame's place at `q_start` (the pose the swing starts
    from: the support pose, or the phase's pose) to its place at `q_end` (the next phase's
    pose), moving only the limb's joints, and report the worst distance to the arc. Each arc
    point is solved from the previous point's joints, and where that misses it, also from
    both ends' (the limb can switch between two ways of reaching). With `clearance_of`, also
    the limb's closest approach to the environment on the way, and its own clearance at the
    two ends (lift-off in `q_start`, the landing in `q_end`) to judge it against."""
    limb = _Limb(robot, end.frame, q_start)  # the body stays where the swing starts
    # the arc's ends: where the frame is in the start pose, and where it lands in its own
    a = limb.placement(q_start[limb.rows]).copy()
    b = _Limb(robot, end.frame, q_end).placement(q_end[limb.rows]).copy()
    normal_a = start.surface.normal if start is not None else np.array([0.0, 0.0, 1.0])
    planar = end.kind == "planar"
    # the swing's orientation weight is a share of the squared error's: its root scales it
    scale = ORIENTATION_SCALE * float(np.sqrt(motion.orientation_weight))
    x = q_start[limb.rows].copy()
    worst = SwingReach(motion.swing, end.frame, 0.0, 0.0, ())
    nearest: tuple[Clearance, float, np.ndarray] | None = None
    for s in np.linspace(0.0, 1.0, SWING_SAMPLES + 1)[1:]:
        target, _ = swing_path(a.translation, b.translation, normal_a, end.surface.normal,
                               motion.lift, motion.clearance, float(s), 1.0)
        rotation = slerp(a.rotation, b.rotation, float(s), 1.0) if planar else None
        x = _closest(limb, target, rotation, [x], scale)
        miss = float(np.linalg.norm(target - limb.placement(x).translation))
        if miss > RETRY_MISS:  # the previous point's way may not be the best one here
            x = _closest(limb, target, rotation, [x, q_start[limb.rows], q_end[limb.rows]],
                         scale)
            miss = float(np.linalg.norm(target - limb.placement(x).translation))
        if miss > worst.error:
            worst = SwingReach(motion.swing, end.frame, miss, float(s), limb.at_limit(x))
        if clearance_of is not None:
            q = limb.q.copy()  # placement() above left the limb at x
            found = clearance_of(q)
            if nearest is None or found.distance < nearest[0].distance:
                nearest = (found, float(s), q)
    if clearance_of is None or nearest is None:
        return worst
    ends = min(clearance_of(q_start).distance, clearance_of(q_end).distance)
    found, at, q = nearest
    return dataclasses.replace(worst, clearance=SwingClearance(
        found.distance, at, found.pair, ends, [float(v) for v in q]))


def swing_checks(ctx: Context, loaded: LoadedTask, descriptors: dict[str, CandidateDescriptor],
                 records: dict[str, dict[str, Any]], sequence: list[str],
                 transitions: list[dict[str, Any]]) -> None:
    """Add `swing_checks` (one `SwingReach.as_record` per swing motion) to each transition
    entry of the plan document, for the chosen sequence."""
    specs = {t.from_: t for t in loaded.task.transitions}
    for k, entry in enumerate(transitions):
        spec = specs.get(entry["from"])
        swings = [m for m in spec.motions if isinstance(m, SwingMotion)] if spec else []
        if not swings:
            continue
        here = build_problem(ctx, descriptors[sequence[k]], {})
        there = build_problem(ctx, descriptors[sequence[k + 1]], {})
        support = entry.get("support_pose")
        start = support["q"] if support and support.get("feasible") else \
            records[sequence[k]]["q"]
        checks = []
        for motion in swings:
            end = next((c for c in there.contacts if c.name == motion.swing), None)
            if end is None:  # a swing to no contact of the next phase: nothing to reach
                continue
            begin = next((c for c in here.contacts if c.name == motion.swing), None)
            touching = here.contacts + there.contacts  # either end's may touch
            checks.append(swing_reach(ctx.robot, motion, begin, end, unit_quaternion(start),
                                      unit_quaternion(records[sequence[k + 1]]["q"]),
                                      limb_clearance(ctx, end.frame, touching)).as_record())
        entry["swing_checks"] = checks


def unit_quaternion(q: Any) -> np.ndarray:
    """A configuration with its base quaternion normalised (plan files round it)."""
    out = np.array(q, dtype=float)
    out[3:7] /= np.linalg.norm(out[3:7])
    return out
