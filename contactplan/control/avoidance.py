"""Online collision avoidance: push links away from obstacles they come too close to.

The planned path keeps the planner's margin, but only at the poses and blend samples it
checked, and the body tracks it a few centimetres off; a torso a little too high under a
roof tube then jams on it and the tracking error grows until the run aborts. So every few
ticks the controller measures, with the planner's collision spheres and its own model of the
environment, how close each link is to the bodies it is not meant to touch, placing the body
at the estimated pelvis. Every link with a sphere closer than the margin gets a soft,
one-dimensional position task along the obstacle's normal that asks for the missing distance
back at `gain`; the other tasks (the planned path) are traded against it by weight, as in
Eq. 6. A link's task acts on its frame origin: for a link that does not turn much over a few
ticks, the sphere moves with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import placo

from contactplan.model.collision_spheres import robot_spheres, sphere_positions, touching_bodies
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.spec.task import AvoidanceSpec

Contact = tuple[str, str, str]  # (frame, "point" | "planar", environment body)


def _basis_with_z(normal: np.ndarray) -> np.ndarray:
    """A rotation whose rows are world axes of a frame with z along `normal`."""
    z = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.vstack([x, np.cross(z, x), z])


@dataclass
class Push:
    """A link too close to a body: the world normal away from it and the distance missing."""

    normal: np.ndarray
    missing: float
    body: str
    distance: float


class CollisionAvoidance:
    """Keeps the QP's links `margin` away from the environment (see the module docstring)."""

    def __init__(self, robot: RobotModel, environment: Environment, spec: AvoidanceSpec,
                 solver: placo.KinematicsSolver) -> None:
        self.robot = robot
        self.env = environment
        self.spec = spec
        self.solver = solver
        self.spheres = robot_spheres(robot)
        self.pushes: dict[str, Push] = {}  # link -> push, from the last query
        self.tasks: dict[str, placo.PositionTask] = {}
        self._masks: dict[frozenset[Contact], np.ndarray] = {}
        self._around: dict[str, np.ndarray] = {}
        self._tick = 0

    def _mask(self, contacts: frozenset[Contact]) -> np.ndarray:
        """Bodies each sphere is not pushed from: the contacts' (around their points), and,
        with `obstacles_only`, every body not marked `obstacle: true` (a seated robot's thighs
        rest on its seat without a planned contact there)."""
        if contacts not in self._masks:
            touching = touching_bodies(self.robot, self.spheres, sorted(contacts), self._around)
            if self.spec.obstacles_only:
                others = set(self.env.distance_names) - set(self.env.obstacles)
                touching = [t | others for t in touching]
            self._masks[contacts] = self.env.exclusion_mask(len(self.spheres.radius),
                                                            exclude_per_point=touching)
        return self._masks[contacts]

    def query(self, offset: np.ndarray, contacts: frozenset[Contact]) -> dict[str, Push]:
        """The links closer than the margin, with the robot model's kinematics as they are
        (the QP's configuration) shifted by `offset` (estimated minus model pelvis)."""
        positions = sphere_positions(self.robot, self.spheres) + offset
        found = self.env.nearest(positions, self.spheres.radius, self._mask(contacts))
        rows = np.flatnonzero(found.distance < self.spec.margin)
        gradients = found.gradient(rows)
        pushes: dict[str, Push] = {}
        for row, gradient in zip(rows, gradients, strict=True):
            link = self.spheres.link[row]
            distance = float(found.distance[row])
            if link in pushes and pushes[link].distance <= distance:
                continue
            norm = float(np.linalg.norm(gradient))
            if norm < 1e-9:
                continue
            body = self.env.distance_names[int(found.column[row])]
            pushes[link] = Push(gradient / norm, self.spec.margin - distance, body, distance)
        return pushes

    def update(self, offset: np.ndarray, contacts: frozenset[Contact], dt: float) -> None:
        """Call every tick after the model's kinematics are updated, before the QP solve."""
        if self._tick % self.spec.period == 0:
            self.pushes = self.query(offset, contacts)
        self._tick += 1
        for link, task in self.tasks.items():
            if link not in self.pushes:
                task.configure(f"avoid_{link}", "soft", 0.0)
        for link, push in self.pushes.items():
            if link not in self.tasks:
                self.tasks[link] = self.solver.add_position_task(link, np.zeros(3))
            task = self.tasks[link]
            task.mask.R_custom_world = _basis_with_z(push.normal)
            task.mask.set_axises("z", "custom")
            x = self.robot.position(link)
            task.target_world = x + dt * self.spec.gain * push.missing * push.normal
            task.configure(f"avoid_{link}", "soft", self.spec.weight)
