"""The PyBullet hardware emulator: a `Hardware` whose physics is honest.

A floating base held only by real contacts, 1 kHz integration, pure torque control clipped at
the URDF effort limits, sensors derived from the simulated state (never the state itself),
and ground truth available separately for logging and scoring. The only reset is the
initial placement at `q0`.
"""

from __future__ import annotations

import tempfile
from collections import deque
from collections.abc import Callable
from dataclasses import InitVar, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from contactplan.control.hardware import SensorData
from contactplan.emulator.actuation import TorqueActuators
from contactplan.emulator.events import EventSchedule
from contactplan.emulator.faults import Faults, write_perturbed_urdf
from contactplan.emulator.geometry import cross, quat_matrix
from contactplan.emulator.render import Camera, render
from contactplan.emulator.sensors import GRAVITY, ContactSet, ImuModel, SensorNoise
from contactplan.emulator.world import (
    GROUND_NAME,
    Pose,
    RobotBody,
    add_patch,
    build_environment,
    clearance,
    move_body,
)
from contactplan.spec.environment import EnvironmentSpec
from contactplan.spec.robot import RobotSpec
from contactplan.spec.urdf_source import locate_urdf, prepare_urdf
from contactplan.spec.validate import validate_source
from contactplan.spec.yaml_source import load_yaml


@dataclass(frozen=True)
class ContactTruth:
    """Contact between one robot body (frame links folded in) and one environment body."""

    link: str
    body: str
    normal_force: float  # [N] sum over the contact points
    force: np.ndarray  # [N] total force on the robot, world frame
    position: np.ndarray  # [m] normal-force-weighted centre of the points, world frame
    points: int


@dataclass(frozen=True)
class Truth:
    """What really happened: for logging and scoring, never for the controller.

    `contacts` is grouped on first access, from the contact points of the instant the truth
    was taken (a logger reads it on one tick in ten: the grouping is most of a truth read).
    """

    time: float
    position: np.ndarray  # base URDF link frame origin, world [m]
    orientation: np.ndarray  # base orientation [qx, qy, qz, qw]
    linear_velocity: np.ndarray  # of the base origin, world frame [m/s]
    angular_velocity: np.ndarray  # world frame [rad/s]
    q: np.ndarray  # pinocchio convention [x, y, z, qx, qy, qz, qw, joints]
    v: np.ndarray  # pinocchio convention: base linear and angular velocity in base frame, dq
    contact_list: InitVar[list[ContactTruth] | Callable[[], list[ContactTruth]] | None] = None

    def __post_init__(
        self, contact_list: list[ContactTruth] | Callable[[], list[ContactTruth]] | None
    ) -> None:
        object.__setattr__(self, "_contacts", contact_list if contact_list is not None else [])

    @property
    def contacts(self) -> list[ContactTruth]:
        """Contacts grouped per (robot body, environment body)."""
        contacts = self._contacts  # type: ignore[attr-defined]
        if callable(contacts):
            contacts = contacts()
            object.__setattr__(self, "_contacts", contacts)
        return contacts


@dataclass(frozen=True)
class _Foot:
    links: list[int]  # foot link and the frame links welded to it
    sole: int  # PyBullet link index of the sole frame (-1: the base)


def group_contacts(
    cs: ContactSet, body_of_link: dict[int, str], environment: dict[int, str]
) -> list[ContactTruth]:
    """Contact points summed per (robot body, environment body): `body_of_link` maps a robot
    link index to its rigid body's name, `environment` a body id to its name."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, (link, body) in enumerate(zip(cs.link.tolist(), cs.body.tolist(), strict=True)):
        key = (body_of_link[link], environment[body])
        rows = groups.get(key)
        if rows is None:
            groups[key] = [i]
        else:
            rows.append(i)
    out = []
    for (link, body), rows in groups.items():
        fn = cs.normal_force[rows]
        total = float(fn.sum())
        weights = fn / total if total > 0.0 else np.full(len(rows), 1.0 / len(rows))
        out.append(
            ContactTruth(
                link=link,
                body=body,
                normal_force=total,
                force=cs.force[rows].sum(axis=0),
                position=weights @ cs.position[rows],
                points=len(rows),
            )
        )
    return out


def load_spec(path: str | Path, model: type[RobotSpec] | type[EnvironmentSpec]) -> Any:
    """Read a YAML spec file into its model (a `SpecError` names file, line and field)."""
    return validate_source(model, load_yaml(Path(path)))


class Emulator:
    """PyBullet world implementing `contactplan.control.hardware.Hardware`."""

    def __init__(
        self,
        robot: RobotSpec,
        environment: EnvironmentSpec,
        q0: np.ndarray,
        *,
        urdf: str | Path,
        dt: float = 0.001,
        gui: bool = False,
        noise: SensorNoise | None = None,
        seed: int = 0,
        joint_damping: float = 0.0,
        solver_iterations: int | None = None,
        faults: Faults | None = None,
    ) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        self.dt = float(dt)
        self.spec = robot
        self.faults = faults or Faults()
        if self.faults.latency_ticks < 0:
            raise ValueError(f"latency_ticks must be >= 0, got {self.faults.latency_ticks}")
        self.noise = noise or self.faults.noise or SensorNoise()
        self._rng = np.random.default_rng(seed)
        self._pending: deque[tuple[int, np.ndarray]] = deque()  # (due step, command)
        self.start_lift = 0.0  # [m] the start pose was raised by this to clear moved bodies
        self._events: EventSchedule | None = None
        self._cid = p.connect(p.GUI if gui else p.DIRECT)
        try:
            self._setup(robot, environment, Path(urdf), joint_damping, solver_iterations)
            self.robot.place(np.asarray(q0, dtype=float))
            self._inject(environment, np.asarray(q0, dtype=float))
        except BaseException:
            self.close()
            raise
        self.steps = 0
        self._contacts: ContactSet | None = None
        self._joints_at = -1  # step of the cached joint state (_joint_state)
        self._joints: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))
        self._refresh_base()
        self._base_at_collision = (self._base_pose[0], self._base_rotation)
        self.imu.update(self._base_velocity, self.dt)

    def _setup(
        self,
        spec: RobotSpec,
        environment: EnvironmentSpec,
        urdf: Path,
        joint_damping: float,
        solver_iterations: int | None,
    ) -> None:
        cid = self._cid
        p.setGravity(*GRAVITY, physicsClientId=cid)
        p.setTimeStep(self.dt, physicsClientId=cid)
        if solver_iterations is not None:
            p.setPhysicsEngineParameter(numSolverIterations=solver_iterations, physicsClientId=cid)
        self.environment = build_environment(cid, environment)
        if self.faults.inertia:  # the emulated robot's true inertias; the model keeps the URDF's
            with tempfile.TemporaryDirectory(prefix="contactplan-urdf-") as tmp:
                true_urdf = write_perturbed_urdf(urdf, self.faults.inertia, Path(tmp) / urdf.name)
                self.robot = RobotBody.load(cid, true_urdf)
        else:
            self.robot = RobotBody.load(cid, urdf)
        self.robot.configure_dynamics(joint_damping)
        self._configure_joint_faults(joint_damping)
        if spec.base_link != self.robot.base_link:
            raise ValueError(
                f"robot base_link '{spec.base_link}' is not the URDF root '{self.robot.base_link}'"
            )
        self.joint_names: list[str] = list(self.robot.joint_names)
        friction = None
        if self.faults.joint_friction:
            friction = np.array(
                [self.faults.joint_friction.get(n, 0.0) for n in self.robot.joint_names]
            )
        self.actuators = TorqueActuators(
            cid, self.robot.body, self.robot.joint_indices, self.robot.effort, friction
        )
        self.feet: dict[str, _Foot] = {}
        for name, foot in spec.feet.items():
            if foot.sole not in self.robot.link_index:
                raise ValueError(f"foot '{name}': sole frame '{foot.sole}' is not in the URDF")
            self.feet[name] = _Foot(
                self.robot.rigid_group(foot.link), self.robot.link_index[foot.sole]
            )
        self._body_of_link = self.robot.rigid_body_names()
        self._link_names = {i: n for n, i in self.robot.link_index.items()}
        self._soles = [f.sole for f in self.feet.values()]
        self._sole_links = [s for s in self._soles if s >= 0]
        self._foot_of_link = {
            link: k for k, foot in enumerate(self.feet.values()) for link in foot.links
        }
        self.imu = ImuModel(self.noise, self._rng)

    @classmethod
    def from_files(
        cls,
        robot_spec_path: str | Path,
        environment_spec_path: str | Path,
        q0: np.ndarray,
        **kwargs: Any,
    ) -> Emulator:
        """Build from `robot.yaml` (its URDF path is relative to it) and an environment file."""
        robot_spec_path = Path(robot_spec_path)
        source = load_yaml(robot_spec_path)
        robot: RobotSpec = validate_source(RobotSpec, source)
        environment: EnvironmentSpec = load_spec(environment_spec_path, EnvironmentSpec)
        urdf = prepare_urdf(robot, locate_urdf(robot, robot_spec_path, source), source)
        return cls(robot, environment, q0, urdf=urdf, **kwargs)

    # -- Hardware ----------------------------------------------------------------------------

    @property
    def physics_client(self) -> int:
        """PyBullet client id, for inspection (ray tests, debug drawing), never for control."""
        return self._cid

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.steps * self.dt

    def write(self, torques: np.ndarray) -> None:
        """Command joint torques, held until the next write; clipped to the effort limits.

        With an injected latency of k ticks, a command reaches the joints k physics steps
        after it is written (until then the previous one is held).
        """
        k = self.faults.latency_ticks
        if k == 0:
            self.actuators.write(torques)
        else:
            self._pending.append((self.steps + k, self.actuators.check(torques).copy()))

    def step(self) -> None:
        """Integrate one physics step with the held torque command."""
        while self._pending and self._pending[0][0] <= self.steps:
            self.actuators.write(self._pending.popleft()[1])
        if self._events is not None:
            self._events.before_step(self.steps)
        self.actuators.apply()
        self._base_at_collision = (self._base_pose[0], self._base_rotation)
        p.stepSimulation(physicsClientId=self._cid)
        self.steps += 1
        self._contacts = None
        self._refresh_base()
        self.imu.update(self._base_velocity, self.dt)

    def read(self) -> SensorData:
        """Sample encoders, load cells, foot F/T sensors and the IMU (with configured noise).

        The measured joint torque is the applied (clipped) command: what a hydraulic
        actuator's load cell reads, up to the drive's own friction, which is not modelled.
        """
        n = self.noise
        q, dq = self._joint_state()
        tau = self.actuators.applied.copy()
        if n.joint_position_sigma > 0.0:
            q = q + self._rng.normal(0.0, n.joint_position_sigma, q.shape)
        if n.joint_velocity_sigma > 0.0:
            dq = dq + self._rng.normal(0.0, n.joint_velocity_sigma, dq.shape)
        if n.joint_torque_sigma > 0.0:
            tau = tau + self._rng.normal(0.0, n.joint_torque_sigma, tau.shape)
        quat, gyro, accel = self.imu.measure(
            self._base_pose[1], self._base_rotation, self._base_omega
        )
        return SensorData(
            time=self.time,
            q=q,
            dq=dq,
            tau=tau,
            imu_orientation=quat,
            imu_angular_velocity=gyro,
            imu_linear_acceleration=accel,
            foot_wrench=self.foot_wrenches(noisy=True),
        )

    # -- sensors and truth ---------------------------------------------------------------------

    def foot_wrenches(self, noisy: bool = False) -> dict[str, np.ndarray]:
        """Wrench the environment applies on each foot, in its sole frame [fx fy fz tx ty tz]."""
        if not self.feet:
            return {}
        origins, rotations = self._sole_poses()
        w = self._contact_set().wrenches(self._foot_of_link, origins, rotations)
        n = self.noise
        if noisy and n.foot_force_sigma > 0.0:
            w[:, :3] += self._rng.normal(0.0, n.foot_force_sigma, (len(w), 3))
        if noisy and n.foot_torque_sigma > 0.0:
            w[:, 3:] += self._rng.normal(0.0, n.foot_torque_sigma, (len(w), 3))
        return dict(zip(self.feet, w, strict=True))

    def truth(self) -> Truth:
        """Ground-truth base state, configuration, velocity and contacts."""
        pos, orn = self._base_pose
        q_j, dq_j = self._joint_state()
        rt = self._base_rotation.T
        cs = self._contact_set()
        return Truth(
            time=self.time,
            position=pos.copy(),
            orientation=orn.copy(),
            linear_velocity=self._base_velocity.copy(),
            angular_velocity=self._base_omega.copy(),
            q=np.concatenate([pos, orn, q_j]),
            v=np.concatenate([rt @ self._base_velocity, rt @ self._base_omega, dq_j]),
            contact_list=partial(group_contacts, cs, self._body_of_link, self.environment),
        )

    def contacts(self) -> list[ContactTruth]:
        """Contacts grouped per (robot body, environment body)."""
        return group_contacts(self._contact_set(), self._body_of_link, self.environment)

    def link_poses(self) -> dict[str, Pose]:
        """World pose (position, quaternion xyzw) of every URDF link frame, for /tf."""
        indices = [i for i in self._link_names if i >= 0]
        states = p.getLinkStates(
            self.robot.body, indices, computeForwardKinematics=1, physicsClientId=self._cid
        )
        poses = {
            self._link_names[i]: (np.array(s[4]), np.array(s[5]))
            for i, s in zip(indices, states, strict=True)
        }
        poses[self.robot.base_link] = (self._base_pose[0].copy(), self._base_pose[1].copy())
        return poses

    def info(self) -> dict[str, Any]:
        """Run statistics: steps, simulated time, torque clipping (count and ratio)."""
        a = self.actuators
        total = a.samples * len(self.joint_names)
        return {
            "steps": self.steps,
            "time": self.time,
            "clip_count": int(a.clip_counts.sum()),
            "clip_ratio": float(a.clip_counts.sum() / total) if total else 0.0,
            "clip_count_per_joint": {
                n: int(c) for n, c in zip(self.joint_names, a.clip_counts, strict=True) if c
            },
        }

    def render(
        self, width: int = 640, height: int = 480, camera: Camera | None = None
    ) -> np.ndarray:
        """Offscreen RGB snapshot (height, width, 3) of the current scene."""
        return render(self._cid, width, height, camera or Camera())

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self._cid >= 0:
            p.disconnect(physicsClientId=self._cid)
            self._cid = -1

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass

    # -- fault injection -------------------------------------------------------------------

    def _configure_joint_faults(self, joint_damping: float) -> None:
        unknown = sorted(
            (set(self.faults.joint_damping) | set(self.faults.joint_friction))
            - set(self.robot.joint_names)
        )
        if unknown:
            raise ValueError(f"joint faults for joints not in the robot: {unknown}")
        for name, extra in self.faults.joint_damping.items():
            index = int(self.robot.joint_indices[self.robot.joint_names.index(name)])
            p.changeDynamics(
                self.robot.body,
                index,
                jointDamping=joint_damping + extra,
                physicsClientId=self._cid,
            )

    def _body_ids(self, name: str) -> list[int]:
        ids = [i for i, n in self.environment.items() if n == name]
        if not ids:
            raise ValueError(f"no environment body '{name}'")
        return ids

    def _inject(self, environment: EnvironmentSpec, q0: np.ndarray) -> None:
        """Apply the environment and event faults once the robot stands at its start pose."""
        f, cid = self.faults, self._cid
        for name, mu in f.body_friction.items():
            for body in self._body_ids(name):
                p.changeDynamics(body, -1, lateralFriction=mu, physicsClientId=cid)
        if f.placement:
            self._misplace(q0)
        half_heights = {b.name: 0.5 * b.size[2] for b in environment.bodies if b.size}
        ground = environment.ground.height if environment.ground is not None else 0.0
        for patch in f.patches:
            if patch.body == GROUND_NAME:
                host, top = None, 0.0
            else:
                if patch.body not in half_heights:
                    raise ValueError(f"friction patch on '{patch.body}', which is not a box")
                host, top = self._body_ids(patch.body)[0], half_heights[patch.body]
            pad = add_patch(cid, host, ground, top, patch.center, patch.size, patch.friction)
            self.environment[pad] = patch.body  # a part of its host for contacts and scoring
        if not (f.pushes or f.contact_losses):
            return
        self._events = EventSchedule(cid, self.robot.body, self.dt)
        for push in f.pushes:
            link = push.link or self.spec.torso_link
            if link not in self.robot.link_index:
                raise ValueError(f"push on '{link}', which is not a URDF link")
            self._events.add_push(push, self.robot.link_index[link])
        for loss in f.contact_losses:
            self._events.add_loss(loss, self._point_links(loss.point), self._body_ids(loss.body))

    def _point_links(self, point: str) -> list[int]:
        """Link indices of the rigid body carrying a robot point or foot."""
        if point in self.spec.feet:
            return self.feet[point].links
        frame = self.spec.points.get(point) or self.spec.hands.get(point)
        if frame is None or frame not in self.robot.link_index:
            raise ValueError(f"'{point}' is not a robot point or foot")
        return self.robot.rigid_group(self._body_of_link[self.robot.link_index[frame]])

    def _misplace(self, q0: np.ndarray) -> None:
        """Move the misplaced bodies; raise the start pose out of any new overlap."""
        cid, body = self._cid, self.robot.body
        ids = list(self.environment)
        before = clearance(cid, body, ids)
        for name, error in self.faults.placement.items():
            for env_body in self._body_ids(name):
                move_body(cid, env_body, error.offset, error.yaw)
        q = q0.copy()
        for _ in range(5):
            after = clearance(cid, body, ids)
            overlap = max(min(before[i], 0.0) - after[i] for i in ids)
            if overlap <= 1.0e-4:
                break
            q[2] += overlap + 5.0e-4
            self.robot.place(q)
        self.start_lift = float(q[2] - q0[2])

    # -- internals -----------------------------------------------------------------------------

    def _joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities now (fresh arrays; PyBullet is asked once per step:
        the sensor read and the ground truth of one tick share the query)."""
        if not self.actuators.indices:
            return np.zeros(0), np.zeros(0)
        if self._joints_at != self.steps:
            states = p.getJointStates(
                self.robot.body, self.actuators.indices, physicsClientId=self._cid
            )
            self._joints = (
                np.array([s[0] for s in states]),
                np.array([s[1] for s in states]),
            )
            self._joints_at = self.steps
        return self._joints[0].copy(), self._joints[1].copy()

    def _refresh_base(self) -> None:
        """Cache the base link pose and the velocity of its origin (PyBullet gives the COM's)."""
        body, cid = self.robot.body, self._cid
        com, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        position, orientation, rotation = self.robot.link_frame_from_inertial(com, com_orn)
        self._base_pose = (position, orientation)
        self._base_rotation = rotation
        v_com, omega = p.getBaseVelocity(body, physicsClientId=cid)
        self._base_omega = np.array(omega)
        self._base_velocity = np.array(v_com) + cross(
            self._base_omega, self._base_pose[0] - np.array(com)
        )

    def _contact_set(self) -> ContactSet:
        if self._contacts is None:
            points = p.getContactPoints(bodyA=self.robot.body, physicsClientId=self._cid)
            self._contacts = ContactSet.from_points(points, self.environment)
        return self._contacts

    def _sole_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3) origins and (K, 3, 3) rotations of the sole frames.

        PyBullet's cached link transforms (no forward kinematics) are those of the last step's
        collision detection, before integration (measured): the instant the contact points
        were found at, so moments about the sole are taken in one consistent geometry. A sole
        on the base uses the base pose kept from before the step for the same reason.
        """
        links = self._sole_links
        states = dict(
            zip(
                links,
                p.getLinkStates(self.robot.body, links, physicsClientId=self._cid) if links else [],
                strict=True,
            )
        )
        origins, rotations = [], []
        for sole in self._soles:
            if sole < 0:
                origins.append(self._base_at_collision[0])
                rotations.append(self._base_at_collision[1])
            else:
                state = states[sole]
                origins.append(state[4])
                rotations.append(quat_matrix(state[5]))
        return np.array(origins), np.array(rotations)
