"""The editing state of one nominal pose: the pose, its handles, IK, checks, optimize, save.

Everything the browser page does goes through an `EditSession`, so the whole editor works
(and is tested) without a browser: `drag` is what a moved transform handle sends, `optimize`
is the page's button, `save` writes the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from contactplan.edit.ik import ContactIK
from contactplan.edit.metrics import PoseReport, pose_report
from contactplan.edit.save import NominalEditError, NominalPose, save_nominal
from contactplan.model.collision_spheres import robot_spheres
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel, rotation_from_quat
from contactplan.plan.candidates import (
    CandidateDescriptor,
    nominal_configurations,
    region_samples,
)
from contactplan.plan.evaluate import Context, evaluate
from contactplan.plan.posture import PostureOptimizer, PostureSettings
from contactplan.plan.problem import contact_targets
from contactplan.spec.errors import SpecError, closest
from contactplan.spec.project import LoadedTask, load_task

DIGITS = 4  # written precision: 1e-4 rad, 0.1 mm
WRITE_THRESHOLD = 0.5 * 10.0**-DIGITS  # a joint differing less from its inherited value: omitted


def handle_frames(robot: RobotModel) -> dict[str, str]:
    """Handle name -> URDF frame: pelvis (base link), torso, every hand and foot sole."""
    spec = robot.spec
    assert spec is not None
    frames = {"pelvis": spec.base_link, "torso": spec.torso_link}
    frames.update(spec.hands)
    frames.update({foot: f.sole for foot, f in spec.feet.items()})
    return frames


def wxyz_to_matrix(position: np.ndarray, wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(wxyz, dtype=float)
    transform = np.eye(4)
    transform[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    transform[:3, 3] = position
    return transform


def matrix_to_wxyz(transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, z, w = pin.Quaternion(np.asarray(transform[:3, :3])).coeffs()
    return np.asarray(transform[:3, 3]).copy(), np.array([w, x, y, z])


def _within(value: float, lower: float, upper: float) -> float:
    """Round to the written precision without leaving the joint range."""
    scale = 10.0**DIGITS
    rounded = round(value, DIGITS)
    if rounded > upper:
        rounded = math.floor(upper * scale) / scale
    if rounded < lower:
        rounded = math.ceil(lower * scale) / scale
    return rounded


@dataclass
class SaveResult:
    path: Path
    joints_written: list[str]


class EditSession:
    """One phase's nominal pose being edited."""

    def __init__(self, loaded: LoadedTask, phase: str, nominal: int = 0) -> None:
        names = [p.name for p in loaded.task.phases]
        source = loaded.sources["task"]
        if phase not in names:
            raise SpecError([source.problem(("phases",), f"no phase '{phase}'",
                                            closest(phase, names))])
        self.phase_index = names.index(phase)
        count = len(loaded.task.phases[self.phase_index].nominal)
        if not 0 <= nominal < count:
            raise SpecError([source.problem(("phases", self.phase_index, "nominal"),
                                            f"phase '{phase}' has {count} nominal pose(s); "
                                            f"there is no nominal[{nominal}]")])
        self.nominal_index = nominal
        self.robot = RobotModel(loaded.urdf_path, loaded.robot)
        self.env = Environment.from_spec(loaded.environment)
        settings = PostureSettings.from_spec(loaded.task.planner)
        optimizer = PostureOptimizer(self.robot, self.env, robot_spheres(self.robot), settings)
        self.context = Context(loaded, self.robot, self.env, optimizer)
        self._read_file(loaded)
        self.phase = loaded.task.phases[self.phase_index]
        # sampled contacts are free on their surface while editing (their sample is chosen
        # when optimizing); fixed ones are held on their target
        self.contacts = contact_targets(self.robot, self.env, self.phase, {})
        self.handles = handle_frames(self.robot)
        self.q = self.file_q.copy()
        self.robot.update(self.q)
        self.ik = ContactIK(self.robot, self.contacts, self.handles)
        self.edited_q: np.ndarray | None = None  # the pose before the last optimization
        self.last_optimization: dict[str, Any] | None = None

    @property
    def loaded(self) -> LoadedTask:
        return self.context.loaded

    def _read_file(self, loaded: LoadedTask) -> None:
        """The file's pose of this nominal, and the one it inherits unspecified joints from."""
        self.context.loaded = loaded
        resolved = nominal_configurations(loaded, self.robot)
        spec = loaded.task.phases[self.phase_index].nominal[self.nominal_index]
        self.file_q = resolved[self.phase_index][self.nominal_index].copy()
        if spec.like is not None:
            like = [p.name for p in loaded.task.phases].index(spec.like)
            self.inherited_q = resolved[like][0].copy()
        elif self.phase_index > 0:
            self.inherited_q = resolved[self.phase_index - 1][0].copy()
        else:
            self.inherited_q = self.robot.neutral()
        self.written_joints = set(spec.joints)

    # --- editing ---------------------------------------------------------------------------

    def handle_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, wxyz) of a handle's frame at the present pose."""
        self.ik.set_configuration(self.q)
        return matrix_to_wxyz(self.ik.frame_transform(self.handles[name]))

    def drag(self, name: str, position: np.ndarray, wxyz: np.ndarray) -> PoseReport:
        """A handle moved to (position, wxyz): follow it with the contacts held."""
        if name not in self.handles:
            raise KeyError(f"no handle '{name}' (handles: {', '.join(self.handles)})")
        self.q = self.ik.solve(self.q, name, wxyz_to_matrix(position, wxyz))
        return self.report()

    def snap(self) -> PoseReport:
        """Pull the contacts onto their targets, moving the body as little as needed."""
        self.q = self.ik.solve(self.q, None, None, iterations=100)
        return self.report()

    def reset(self) -> PoseReport:
        """Back to the pose the file gives."""
        self.set_pose(self.file_q)
        return self.report()

    def set_pose(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float).copy()
        self.ik.set_configuration(self.q)

    def report(self) -> PoseReport:
        return pose_report(self.robot, self.contacts, self.q,
                           self.loaded.task.planner.equilibrium_tolerance)

    # --- pose optimization -----------------------------------------------------------------

    def _sample_locations(self) -> tuple[tuple[int, tuple[float, float]], ...]:
        """For each sampled contact, the region sample nearest to where the pose puts it."""
        self.robot.update(self.q)
        out = []
        for k, (spec, target) in enumerate(zip(self.phase.contacts, self.contacts, strict=True)):
            if spec.region is None:
                continue
            samples = region_samples(self.env, spec.region)
            uv = target.surface.to_uv(self.robot.position(target.anchor))
            best = samples[int(np.argmin(np.linalg.norm(samples - uv, axis=1)))]
            out.append((k, (float(best[0]), float(best[1]))))
        return tuple(out)

    def optimize(self) -> dict[str, Any]:
        """The planner's solve of this phase from the present pose (also its nominal).

        Sampled contacts take the sample nearest to where the pose puts them, so the result
        is exactly the candidate the planner would solve with this nominal pose.
        """
        descriptor = CandidateDescriptor(self.phase_index, 0, self.nominal_index,
                                         self._sample_locations(),
                                         tuple(float(v) for v in self.q))
        record = evaluate(self.context, descriptor)
        self.edited_q = self.q.copy()
        self.set_pose(np.asarray(record["q"]))
        self.last_optimization = record
        return record

    def back_to_edited(self) -> PoseReport:
        """Undo the last optimization."""
        if self.edited_q is not None:
            self.set_pose(self.edited_q)
            self.edited_q = None
        return self.report()

    # --- saving ------------------------------------------------------------------------------

    def nominal_pose(self) -> NominalPose:
        """What to write: the base, and each joint already written or not inherited as is."""
        q, robot = self.q, self.robot
        rpy = pin.rpy.matrixToRpy(rotation_from_quat(q[3:7]))
        joints: dict[str, float] = {}
        for j, name in enumerate(robot.joint_names):
            value = float(q[7 + j])
            if name in self.written_joints or abs(value - self.inherited_q[7 + j]) > (
                WRITE_THRESHOLD
            ):
                joints[name] = _within(value, float(robot.q_min[j]), float(robot.q_max[j]))
        position = tuple(round(float(v), DIGITS) for v in q[:3])
        return NominalPose(position, tuple(round(float(v), DIGITS) for v in rpy), joints)

    def _check_saved(self, path: Path, pose: NominalPose) -> None:
        """The new file must load, and read back as the edited pose (to the written digits)."""
        loaded = load_task(path)
        q = nominal_configurations(loaded, self.robot)[self.phase_index][self.nominal_index]
        joint_error = float(np.max(np.abs(q[7:] - self.q[7:])))
        base_error = float(np.max(np.abs(q[:3] - self.q[:3])))
        turn = pin.log3(rotation_from_quat(q[3:7]).T @ rotation_from_quat(self.q[3:7]))
        if joint_error > 1.5 * WRITE_THRESHOLD + 1e-9 or base_error > 1.5 * WRITE_THRESHOLD or (
            float(np.linalg.norm(turn)) > 4 * WRITE_THRESHOLD
        ):
            raise NominalEditError("the edited file does not read back as the edited pose "
                                   f"(joints off by {joint_error:.2g} rad, base by "
                                   f"{base_error:.2g} m)")

    def save(self) -> SaveResult:
        """Write the present pose as this nominal pose into the task file."""
        pose = self.nominal_pose()
        path = self.loaded.task_path
        save_nominal(path, self.phase_index, self.nominal_index, pose,
                     lambda tmp: self._check_saved(tmp, pose))
        self._read_file(load_task(path))
        return SaveResult(path, sorted(pose.joints))
