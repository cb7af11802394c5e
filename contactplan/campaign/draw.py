"""Turn a campaign file and one trial seed into concrete emulator faults.

Each section of the campaign draws from its own random stream, spawned from the trial seed
in a fixed order, so a trial is reproducible from its seed alone and switching one section
off leaves the others' draws unchanged. The draws need the task and its plan (where the
feet are planned to land, which contacts are held when) but never the emulator.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from contactplan.emulator.faults import (
    ContactLoss,
    Faults,
    FrictionPatch,
    InertiaError,
    Placement,
    Push,
)
from contactplan.emulator.sensors import SensorNoise
from contactplan.spec.campaign import GROUND_NAME, CampaignSpec, Interval
from contactplan.spec.project import LoadedTask
from contactplan.spec.task import MoveMotion, ReleaseMotion, SwingMotion, TaskSpec

STREAMS = ("model", "friction", "placement", "sensors", "latency", "push", "slip", "contact_loss")
PUSH_WINDOW_START = 1.0  # [s] default earliest push: after the controller has settled


@dataclass
class Trial:
    """One trial's faults and a flat summary of the draws (for the campaign's plot and failure
    analysis). The emulator's sensor noise is seeded with the trial seed itself."""

    seed: int
    faults: Faults
    parameters: dict[str, float]


def _uniform(rng: np.random.Generator, interval: Interval, size: int | None = None) -> Any:
    return rng.uniform(interval.low, interval.high, size)


def contact_bodies(task: TaskSpec) -> list[str]:
    """Environment bodies any contact of the task lies on, in order of first use."""
    names: list[str] = []
    for phase in task.phases:
        for contact in phase.contacts:
            body = contact.surface.split(".")[0]
            if body not in names:
                names.append(body)
    return names


def start_bodies(loaded: LoadedTask) -> set[str]:
    """Bodies under the feet in the first phase: the reference the others are misplaced to."""
    feet = set(loaded.robot.feet)
    return {c.surface.split(".")[0] for c in loaded.task.phases[0].contacts if c.point in feet}


def phase_holds(task: TaskSpec) -> list[tuple[float, float]]:
    """(start, end) [s] of each phase's hold on the nominal timeline (no waiting).

    An estimate from the task's durations alone: settle and hold, then per transition the
    support shift (when contacts lift), the motions and the final move.
    """
    transitions = {t.from_: t for t in task.transitions}
    out: list[tuple[float, float]] = []
    t = 0.0
    for k, phase in enumerate(task.phases):
        hold = phase.hold + (task.controller.settle if k == 0 else 0.0)
        out.append((t, t + hold))
        t += hold
        transition = transitions.get(phase.name)
        if transition is None or k + 1 == len(task.phases):
            t += MoveMotion().duration if k + 1 < len(task.phases) else 0.0  # a plain move
            continue
        motions = transition.motions
        lifts = any(isinstance(m, SwingMotion | ReleaseMotion) for m in motions)
        t += transition.shift if lifts else 0.0
        t += sum(m.duration for m in motions)
        if lifts and not any(isinstance(m, MoveMotion) for m in motions):
            t += transition.final_move
    return out


def _link_masses(urdf: Any) -> dict[str, float]:
    root = ET.parse(urdf).getroot()
    out: dict[str, float] = {}
    for link in root.iter("link"):
        mass = link.find("inertial/mass")
        if mass is not None:
            out[str(link.get("name"))] = float(mass.get("value", "0"))
    return out


def _rotation_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the environment file's convention."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


class TrialDrawer:
    """Draws trials of one campaign for one task and plan."""

    def __init__(self, spec: CampaignSpec, loaded: LoadedTask, plan: dict[str, Any]) -> None:
        self.spec = spec
        self.loaded = loaded
        self.plan = plan
        self.masses = _link_masses(loaded.urdf_path)
        self.joints = [(j.name, j.effort or 0.0) for j in loaded.urdf.actuated]
        self.holds = phase_holds(loaded.task)
        self.candidates = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}

    def draw(self, seed: int) -> Trial:
        """The faults of trial `seed` (any non-negative integer)."""
        if seed < 0:
            raise ValueError(f"a trial seed must be >= 0, got {seed}")
        streams = dict(zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS)), strict=True))
        rng = {name: np.random.default_rng(s) for name, s in streams.items()}
        values: dict[str, Any] = {}
        params: dict[str, float] = {}
        self._model(rng["model"], values, params)
        self._friction(rng["friction"], values, params)
        self._placement(rng["placement"], values, params)
        self._sensors(rng["sensors"], values, params)
        self._latency(rng["latency"], values, params)
        self._push(rng["push"], values, params)
        self._slip(rng["slip"], values, params)
        self._contact_loss(rng["contact_loss"], values, params)
        return Trial(seed, Faults(**values), params)

    # -- sections ------------------------------------------------------------------------------

    def _model(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        m = self.spec.model
        if m is None:
            return
        inertia: dict[str, InertiaError] = {}
        for name in self.masses:  # URDF order, so the draws are stable
            scale = 1.0 + rng.uniform(-m.mass_error, m.mass_error)
            offset = rng.uniform(-m.com_offset, m.com_offset, 3)
            inertia[name] = InertiaError(float(scale), tuple(float(v) for v in offset))
        friction = {n: float(_uniform(rng, m.joint_friction) * effort) for n, effort in self.joints}
        damping = {n: float(_uniform(rng, m.joint_damping)) for n, _ in self.joints}
        common = 1.0 + float(rng.uniform(-m.common_mass_error, m.common_mass_error))  # drawn last
        inertia = {n: InertiaError(e.mass_scale * common, e.com_offset) for n, e in inertia.items()}
        out.update(inertia=inertia, joint_friction=friction, joint_damping=damping)
        total = sum(self.masses.values())
        params["mass_total_error"] = (
            sum(self.masses[n] * (e.mass_scale - 1.0) for n, e in inertia.items()) / total
        )
        params["com_offset_rms"] = math.sqrt(
            sum(
                self.masses[n] * float(np.dot(e.com_offset, e.com_offset))
                for n, e in inertia.items()
            )
            / total
        )
        shares = [friction[n] / effort for n, effort in self.joints if effort > 0.0]
        params["joint_friction_share_mean"] = float(np.mean(shares)) if shares else 0.0
        params["joint_damping_mean"] = float(np.mean(list(damping.values()))) if damping else 0.0

    def _friction(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        f = self.spec.friction
        if f is None:
            return
        bodies = f.bodies if f.bodies is not None else contact_bodies(self.loaded.task)
        friction = {name: float(_uniform(rng, f.range)) for name in bodies}
        out["body_friction"] = friction
        params.update({f"friction.{name}": mu for name, mu in friction.items()})

    def _placement(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        pl = self.spec.placement
        if pl is None:
            return
        if pl.bodies is not None:
            bodies = list(pl.bodies)
        else:
            fixed = start_bodies(self.loaded) | {GROUND_NAME}
            bodies = [b for b in contact_bodies(self.loaded.task) if b not in fixed]
        placement: dict[str, Placement] = {}
        bound = np.asarray(pl.position)
        for name in bodies:
            offset = rng.uniform(-1.0, 1.0, 3) * bound
            yaw = float(rng.uniform(-pl.yaw, pl.yaw))
            placement[name] = Placement(tuple(float(v) for v in offset), yaw)
            for axis, value in zip("xyz", offset, strict=True):
                params[f"placement.{name}.{axis}"] = float(value)
            params[f"placement.{name}.yaw"] = yaw
        out["placement"] = placement

    def _sensors(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        s = self.spec.sensors
        if s is None:
            return
        gyro_bias = rng.uniform(-s.imu_gyro_bias, s.imu_gyro_bias, 3)
        accel_bias = rng.uniform(-s.imu_accel_bias, s.imu_accel_bias, 3)
        out["noise"] = SensorNoise(
            imu_orientation_sigma=s.imu_orientation_sigma,
            imu_gyro_sigma=s.imu_gyro_sigma,
            imu_gyro_bias=tuple(float(v) for v in gyro_bias),
            imu_accel_sigma=s.imu_accel_sigma,
            imu_accel_bias=tuple(float(v) for v in accel_bias),
            joint_position_sigma=s.joint_position_sigma,
            joint_velocity_sigma=s.joint_velocity_sigma,
            joint_torque_sigma=s.joint_torque_sigma,
            foot_force_sigma=s.foot_force_sigma,
            foot_torque_sigma=s.foot_torque_sigma,
        )
        params["imu_gyro_bias"] = float(np.linalg.norm(gyro_bias))
        params["imu_accel_bias"] = float(np.linalg.norm(accel_bias))

    def _latency(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        lat = self.spec.latency
        if lat is None:
            return
        ticks = int(rng.integers(lat.ticks_min, lat.ticks_max + 1))
        out["latency_ticks"] = ticks
        params["latency_ticks"] = float(ticks)

    def _push(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        push = self.spec.events.push
        if push is None:
            return
        happens = rng.random() < push.probability
        end = self.holds[-1][1]
        window = push.window or Interval(low=min(PUSH_WINDOW_START, end), high=end)
        time = float(_uniform(rng, window))
        force = float(_uniform(rng, push.force))
        angle = float(rng.uniform(0.0, 2.0 * math.pi))
        if not happens:
            params["push_force"] = 0.0
            return
        vector = (force * math.cos(angle), force * math.sin(angle), 0.0)
        out["pushes"] = [Push(time=time, duration=push.duration, force=vector)]
        params.update(push_force=force, push_time=time)

    def _touchdowns(self) -> list[tuple[str, str, np.ndarray]]:
        """(foot, surface, planned sole centre) of every swing that lands a foot on a top."""
        task, robot = self.loaded.task, self.loaded.robot
        index = {p.name: k for k, p in enumerate(task.phases)}
        sequence = self.plan.get("sequence", [])
        out = []
        for transition in task.transitions:
            k = index[transition.to]
            if k >= len(sequence) or sequence[k] not in self.candidates:
                continue
            contacts = self.candidates[sequence[k]]["contacts"]
            for motion in transition.motions:
                if not isinstance(motion, SwingMotion) or motion.swing not in robot.feet:
                    continue
                spec = next((c for c in task.phases[k].contacts if c.point == motion.swing), None)
                if spec is None or not spec.surface.endswith(".top"):
                    continue
                corners = set(robot.feet[motion.swing].corners)
                targets = [c["target"] for c in contacts if c["frame"] in corners]
                if targets:
                    out.append((motion.swing, spec.surface, np.mean(targets, axis=0)))
        return out

    def _slip(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        slip = self.spec.events.slip
        if slip is None:
            return
        happens = rng.random() < slip.probability
        mu = float(_uniform(rng, slip.friction))
        touchdowns = self._touchdowns()
        if not touchdowns:
            return
        foot, surface, centre = touchdowns[int(rng.integers(len(touchdowns)))]
        if not happens:
            params["slip_friction"] = float("nan")
            return
        body = surface.split(".")[0]
        local, size = centre[:2], np.asarray(slip.size, dtype=float)
        if body != GROUND_NAME:
            spec = next(b for b in self.loaded.environment.bodies if b.name == body)
            local = (_rotation_rpy(spec.rpy).T @ (centre - np.asarray(spec.position)))[:2]
            if spec.size is not None:  # keep the pad on the face
                half = 0.5 * np.asarray(spec.size[:2])
                lo = np.maximum(local - size / 2, -half)
                hi = np.minimum(local + size / 2, half)
                local, size = (lo + hi) / 2, np.maximum(hi - lo, 1.0e-3)
        patch = FrictionPatch(
            body, (float(local[0]), float(local[1])), (float(size[0]), float(size[1])), mu
        )
        out["patches"] = [patch]
        params["slip_friction"] = mu

    def _contact_loss(
        self, rng: np.random.Generator, out: dict[str, Any], params: dict[str, float]
    ) -> None:
        loss = self.spec.events.contact_loss
        if loss is None:
            return
        happens = rng.random() < loss.probability
        duration = float(_uniform(rng, loss.duration))
        feet = set(self.loaded.robot.feet)
        choices = [
            (k, c.point, c.surface.split(".")[0])
            for k, phase in enumerate(self.loaded.task.phases)
            for c in phase.contacts
            if c.kind == "point"
            and c.point not in feet
            and (loss.points is None or c.point in loss.points)
        ]
        if not choices:
            return
        k, point, body = choices[int(rng.integers(len(choices)))]
        start, end = self.holds[k]
        time = float(rng.uniform(start, max(start, end - duration)))
        if not happens:
            params["contact_loss_duration"] = 0.0
            return
        out["contact_losses"] = [ContactLoss(point, body, time, duration)]
        params["contact_loss_duration"] = duration
