"""Live inverse kinematics for the pose editor: handles pull frames, contacts hold.

A PlaCo `KinematicsSolver` on the robot's own `RobotWrapper`. Every contact of the phase is
a heavily weighted task (a point on its target, or on its surface plane when the phase
samples its location; a foot's sole flat on the surface, at the given yaw), and each handle
is a light frame task, so dragging a hand bends the body around contacts that stay put.
Contacts are soft, not hard: a handle dragged out of reach then shows as a contact error on
the page instead of an infeasible QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import placo

from contactplan.model.robot import RobotModel
from contactplan.plan.problem import ContactTarget

CONTACT_WEIGHT = 1.0e4
DRAGGED_WEIGHT = 1.0  # position weight of the handle being dragged [1/m^2]
HELD_WEIGHT = 0.05  # the other handles: keep their frames roughly where they were
ORIENTATION_SHARE = 0.3  # orientation weight / position weight of a handle
REGULARIZATION = 1e-3


@dataclass
class HandleTask:
    """A frame task on one URDF frame, its target a 4x4 world transform."""

    frame: str
    task: placo.FrameTask
    target: np.ndarray


def _surface_plane_task(solver: placo.KinematicsSolver, frame: str,
                        contact: ContactTarget) -> placo.PositionTask:
    """The frame's height above the surface only: it may slide anywhere in the plane."""
    task = solver.add_position_task(frame, contact.surface.origin.copy())
    task.mask.set_axises("z", "custom")
    task.mask.R_custom_world = contact.surface.rotation.T.copy()
    return task


class ContactIK:
    """Inverse kinematics keeping a phase's contacts while handle targets move."""

    def __init__(self, robot: RobotModel, contacts: list[ContactTarget],
                 handles: dict[str, str]) -> None:
        self.robot = robot
        self.solver = placo.KinematicsSolver(robot.wrapper)
        self.solver.mask_fbase(False)
        self.solver.enable_joint_limits(True)
        self.solver.enable_velocity_limits(False)
        for k, contact in enumerate(contacts):
            self._add_contact(k, contact)
        self.handles: dict[str, HandleTask] = {}
        self.set_configuration(robot.q)
        for name, frame in handles.items():
            target = np.asarray(robot.wrapper.get_T_world_frame(frame))
            task = self.solver.add_frame_task(frame, target)
            task.configure(f"handle:{name}", "soft", HELD_WEIGHT, HELD_WEIGHT * ORIENTATION_SHARE)
            self.handles[name] = HandleTask(frame, task, target)
        self.solver.add_regularization_task(REGULARIZATION)

    def _add_contact(self, k: int, c: ContactTarget) -> None:
        name = f"contact:{k}:{c.name}"
        if c.position is not None:
            task = self.solver.add_position_task(c.anchor, c.position.copy())
        else:
            task = _surface_plane_task(self.solver, c.frame, c)
        task.configure(name, "soft", CONTACT_WEIGHT)
        if c.kind != "planar":
            return
        n = c.surface.normal
        if c.yaw is not None:
            x = c.yaw_direction
            rotation = np.column_stack([x, np.cross(n, x), n])
            orient = self.solver.add_orientation_task(c.frame, rotation)
        else:
            orient = self.solver.add_axisalign_task(c.frame, np.array([0.0, 0.0, 1.0]), n)
        orient.configure(f"{name}:orientation", "soft", CONTACT_WEIGHT)

    def set_configuration(self, q: np.ndarray) -> None:
        self.robot.wrapper.state.q = np.asarray(q, dtype=float).copy()
        self.robot.wrapper.update_kinematics()

    def frame_transform(self, frame: str) -> np.ndarray:
        """4x4 world transform of a frame at the solver's configuration."""
        return np.asarray(self.robot.wrapper.get_T_world_frame(frame))

    def solve(self, q: np.ndarray, dragged: str | None, target: np.ndarray | None,
              iterations: int = 30, tolerance: float = 1e-6) -> np.ndarray:
        """Move from q towards the dragged handle's target; the other handles hold loosely
        where their frames are at q (so the body neither springs back nor drifts towards
        an earlier, unreached target). Returns the new configuration."""
        self.set_configuration(q)
        for name, handle in self.handles.items():
            weight = DRAGGED_WEIGHT if name == dragged else HELD_WEIGHT
            handle.task.configure(f"handle:{name}", "soft", weight, weight * ORIENTATION_SHARE)
            if name == dragged and target is not None:
                handle.target = np.asarray(target, dtype=float)
            else:
                handle.target = self.frame_transform(handle.frame)
            handle.task.T_world_frame = handle.target
        for _ in range(iterations):
            before = self.robot.wrapper.state.q.copy()
            self.solver.solve(True)
            self.robot.wrapper.update_kinematics()
            step = self.robot.difference(before, self.robot.wrapper.state.q)
            if float(np.max(np.abs(step))) < tolerance:
                break
        return np.asarray(self.robot.wrapper.state.q, dtype=float).copy()
