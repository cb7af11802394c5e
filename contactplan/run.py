"""Execute a planned task on the PyBullet emulator, log everything, judge success.

This is where the emulator, the controller and the log meet: the controller sees only the
`Hardware` interface; ground truth goes to the log and to the success check, never back.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from contactplan.analysis.unplanned import FORCE_SHARE
from contactplan.control.executor import ExecutionResult, Executor, TickRecord
from contactplan.control.hardware import Hardware
from contactplan.control.inputs import OperatorInputs
from contactplan.control.reference import planned_poses, planned_vias
from contactplan.emulator.emulator import Emulator, Truth
from contactplan.emulator.faults import Faults
from contactplan.log.writer import RunLogger
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.plan.planfile import start_configuration
from contactplan.spec.project import LoadedTask

TF_PERIOD = 20  # ticks: /tf at 50 Hz
CONTACT_PERIOD = 10  # ticks: /contacts/truth at 100 Hz
POINTS_PERIOD = 10  # ticks: /desired/points at 100 Hz


@dataclass
class RunSummary:
    success: bool
    reason: str
    phases_entered: list[str]
    phase_durations: dict[str, float]
    pelvis_tracking_rms: float
    estimator_rms: float
    estimator_max: float
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    final_contacts: list[dict[str, Any]] = field(default_factory=list)
    torque_clip_ratio: float = 0.0
    obstacle_contacts: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class ObstacleTally:
    """Which robot links pressed on obstacles during the run, for how long and how hard,
    from the contacts the recorder logs (every CONTACT_PERIOD ticks). A pair is listed once
    its force reached `least` [N] (the replay's grazing threshold, `analysis/unplanned.py`)."""

    def __init__(self, obstacles: set[str], least: float, period: float) -> None:
        self.obstacles = obstacles
        self.least = least
        self.period = period
        self.pairs: dict[tuple[str, str], dict[str, Any]] = {}

    def add(self, t: float, contacts: list[Any]) -> None:
        forces: dict[tuple[str, str], float] = {}
        for c in contacts:
            if c.body in self.obstacles:
                forces[(c.link, c.body)] = forces.get((c.link, c.body), 0.0) + c.normal_force
        for (link, body), force in forces.items():
            if force <= 1.0:  # as the success check counts a touch
                continue
            entry = self.pairs.setdefault((link, body), {
                "link": link, "body": body, "first_s": t, "duration_s": 0.0,
                "peak_force": 0.0, "peak_s": t})
            entry["duration_s"] += self.period
            if force > entry["peak_force"]:
                entry["peak_force"], entry["peak_s"] = force, t

    def listed(self) -> list[dict[str, Any]]:
        return sorted((dict(e) for e in self.pairs.values() if e["peak_force"] >= self.least),
                      key=lambda e: (e["first_s"], e["link"], e["body"]))


class _Recorder:
    """Logs every tick (controller side) plus ground truth from the emulator."""

    def __init__(self, logger: RunLogger, emulator: Emulator, robot: RobotModel,
                 obstacles: ObstacleTally | None = None) -> None:
        self.obstacles = obstacles
        self.log = logger
        self.emulator = emulator
        self.robot = robot
        self.names = robot.joint_names
        self.effort = robot.effort
        self._model_data = robot.model.createData()  # the QP's Data is never touched here
        self.ticks = 0
        self.truth_errors: list[float] = []
        self.estimate_errors: list[float] = []
        # The observer is called after the tick's physics step, when the emulator is already
        # at the next instant: what is read then belongs to the next record. So the truth of
        # each instant is read one call ahead (the first before the run starts), and every
        # topic of a record holds values of the record's own time.
        self._truth = emulator.truth()
        self._poses = emulator.link_poses()
        self.last_truth: Truth | None = None

    def __call__(self, r: TickRecord) -> None:
        log, t = self.log, r.time
        truth = self._truth
        if abs(truth.time - t) > 1e-9:
            raise RuntimeError(f"ground truth of t={truth.time:.6f} s for the record of "
                               f"t={t:.6f} s: the recorder missed a tick")
        self.last_truth = truth
        log.log("/truth/base", t, {"position": truth.position, "orientation": truth.orientation,
                                    "linear_velocity": truth.linear_velocity,
                                    "angular_velocity": truth.angular_velocity})
        e = r.estimate
        log.log("/estimate/base", t, {"position": e.position, "linear_velocity": e.velocity,
                                       "reference_point": e.reference_position,
                                       "reference_name": e.reference_point,
                                       "orientation": e.orientation})
        log.log("/desired/base", t, {"position": r.reference.pelvis,
                                      "linear_velocity": r.reference.pelvis_velocity})
        s = r.sensors
        log.log("/joint_states", t, {"name": self.names, "position": s.q, "velocity": s.dq,
                                      "effort": s.tau})
        log.log("/joint_commands", t, {"name": self.names, "position": r.theta_d,
                                        "velocity": r.thetadot_d, "effort": r.command})
        sensors = []
        for foot, wrench in s.foot_wrench.items():
            sensors.append({"name": foot, "upward_force": float(wrench[2]),
                            "force": wrench[:3], "torque": wrench[3:]})
        log.log("/sensors/foot_ft", t, {"sensors": sensors})
        log.log("/sensors/imu", t, {"orientation": s.imu_orientation,
                                     "angular_velocity": s.imu_angular_velocity,
                                     "linear_acceleration": s.imu_linear_acceleration})
        for event in r.events:
            log.phase(event.time, event.phase, event.event, event.reason)
        if self.ticks % POINTS_PERIOD == 0 and r.model_q is not None:
            self._log_points(r)
        if self.ticks % CONTACT_PERIOD == 0:
            log.log("/contacts/truth", t, {"contacts": [
                {"link": c.link, "body": c.body, "normal_force": c.normal_force,
                 "position": c.position, "points": c.points} for c in truth.contacts]})
            if self.obstacles is not None:
                self.obstacles.add(t, truth.contacts)
        if self.ticks % TF_PERIOD == 0:
            frames = [("world", name, pose[0], pose[1]) for name, pose in self._poses.items()]
            log.log_tf(t, frames)
        self.truth_errors.append(float(np.linalg.norm(r.reference.pelvis - truth.position)))
        self.estimate_errors.append(float(np.linalg.norm(e.position - truth.position)))
        self.ticks += 1
        self._truth = self.emulator.truth()  # the next record's instant
        if self.ticks % TF_PERIOD == 0:
            self._poses = self.emulator.link_poses()

    def _log_points(self, r: TickRecord) -> None:
        """`/desired/points`: each tracked point's reference and where the QP's model has it
        (a swing that lags its reference, or a model base drifting from the real one, shows
        here and nowhere else)."""
        assert r.model_q is not None
        model, data = self.robot.model, self._model_data
        pin.framesForwardKinematics(model, data, r.model_q)
        points = []
        for frame, target in r.reference.points.items():
            points.append({"name": frame, "position": target.position,
                           "velocity": target.velocity,
                           "model_position": data.oMf[self.robot.frame_id(frame)].translation,
                           "support": frame in r.hard})
        self.log.log("/desired/points", r.time, {
            "model_base": {"position": r.model_q[:3], "orientation": r.model_q[3:7]},
            "points": points})


def _phase_durations(result: ExecutionResult) -> dict[str, float]:
    starts: dict[str, float] = {}
    durations: dict[str, float] = {}
    for event in result.events:
        if event.event == "enter":
            starts[event.phase] = event.time
        elif event.phase in starts:
            durations[event.phase] = event.time - starts[event.phase]
    for phase, start in starts.items():
        durations.setdefault(phase, result.sim_time - start)
    return durations


def judge_success(loaded: LoadedTask, truth: Truth, result: ExecutionResult,
                  tracking_rms: float, robot: RobotModel,
                  obstacle_contacts: list[dict[str, Any]] | None = None) -> tuple[bool, str]:
    """The task's success criteria, on ground truth at the end of the run (and the obstacles
    touched during it, `ObstacleTally.listed`)."""
    task = loaded.task
    success = task.success
    if result.aborted:
        return False, f"aborted: {result.aborted}"
    if success.obstacle_force_max is not None:
        hardest = max(obstacle_contacts or [], key=lambda c: c["peak_force"], default=None)
        if hardest is not None and hardest["peak_force"] > success.obstacle_force_max:
            return False, (f"{hardest['link']} pressed on {hardest['body']} (an obstacle) with "
                           f"{hardest['peak_force']:.0f} N > {success.obstacle_force_max:g} N "
                           f"at {hardest['peak_s']:.2f} s")
    if result.phases_entered != [p.name for p in task.phases]:
        return False, f"entered phases {result.phases_entered}, not all in order"
    assert robot.spec is not None
    touching: dict[str, set[str]] = {}
    for c in truth.contacts:
        if c.normal_force > 1.0:
            touching.setdefault(c.link, set()).add(c.body)
    expected_links = {}
    for name, surface in success.final_contacts.items():
        link = robot.spec.feet[name].link if name in robot.spec.feet else robot.link_of(
            robot.frame_of(name))
        body = surface.split(".")[0]
        expected_links[link] = body
        if body not in touching.get(link, set()):
            return False, f"{name} does not rest on {surface} at the end"
    if success.only_final_contacts:
        for link, bodies in touching.items():
            extra = bodies - ({expected_links[link]} if link in expected_links else set())
            if extra:
                return False, f"{link} still touches {sorted(extra)} at the end"
    robot.update(truth.q)
    rotation = robot.rotation(robot.spec.base_link)
    tilt = float(np.arccos(np.clip(rotation[2, 2], -1, 1)))
    if tilt > success.tilt_max:
        return False, f"pelvis tilted {tilt:.2f} rad > {success.tilt_max:.2f} rad at the end"
    if success.pelvis_height_min is not None:
        soles = [robot.position(f.sole)[2] for f in robot.spec.feet.values()]
        height = float(truth.position[2] - np.mean(soles))
        if height < success.pelvis_height_min:
            return False, (f"pelvis {height:.2f} m above the soles < "
                           f"{success.pelvis_height_min:.2f} m")
    if tracking_rms > success.pelvis_tracking_rms_max:
        return False, (f"pelvis tracking RMS {tracking_rms * 100:.1f} cm > "
                       f"{success.pelvis_tracking_rms_max * 100:.1f} cm")
    return True, "all success criteria hold"


def build_executor(loaded: LoadedTask, plan: dict[str, Any], robot: RobotModel,
                   hardware: Hardware, observer: Callable[[TickRecord], None] | None = None,
                   inputs: OperatorInputs | None = None, profile: bool = False) -> Executor:
    """The executor of a plan exactly as `contactplan run` drives it: planned poses, support
    and via poses, and the environment for online collision avoidance. The benchmark builds
    its loops here too, so what it measures is what a run executes."""
    poses, supports = planned_poses(plan, robot, loaded.task)
    vias = planned_vias(plan, robot, loaded.task)
    return Executor(robot, loaded.task, poses, supports, hardware, inputs, observer, profile,
                    vias, Environment.from_spec(loaded.environment))


def execute(loaded: LoadedTask, plan: dict[str, Any], out_dir: Path, *, gui: bool = False,
            seed: int = 0, inputs_path: Path | None = None, max_time: float | None = None,
            profile: bool = False, faults: Faults | None = None,
            ) -> tuple[RunSummary, ExecutionResult]:
    """Run the plan on the emulator; writes `out_dir/run.mcap`.

    `faults` (a campaign trial's injected errors) reach the emulator only; the controller
    keeps the nominal model. `seed` seeds the emulator's sensor noise.
    """
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    q0 = np.asarray(start_configuration(plan), dtype=float)
    inputs = OperatorInputs.load(inputs_path, robot) if inputs_path else None
    out_dir.mkdir(parents=True, exist_ok=True)
    emulator = Emulator(loaded.robot, loaded.environment, q0, urdf=loaded.urdf_path,
                        dt=loaded.task.controller.dt, gui=gui, seed=seed, faults=faults)
    started = time.perf_counter()
    with emulator, RunLogger(out_dir / "run.mcap") as logger:
        for path in loaded.files():
            logger.attach(path.name, path.read_bytes(),
                          "application/xml" if path.suffix == ".urdf" else "application/yaml")
        logger.attach("plan.json", json.dumps(plan).encode(), "application/json")
        logger.metadata("robot", {"joint_names": json.dumps(robot.joint_names),
                                  "effort_limits": json.dumps(robot.effort.tolist()),
                                  "mass": f"{robot.mass:.4f}"})
        logger.metadata("run", {"task": loaded.task.name, "seed": str(seed)})
        if faults is not None:  # what was injected, for replay and failure analysis
            logger.metadata("faults", {"json": json.dumps(faults.as_dict())})
        obstacles = ObstacleTally({b.name for b in loaded.environment.bodies if b.obstacle},
                                  FORCE_SHARE * robot.mass * 9.81,
                                  CONTACT_PERIOD * loaded.task.controller.dt)
        recorder = _Recorder(logger, emulator, robot, obstacles)
        executor = build_executor(loaded, plan, robot, emulator, recorder, inputs, profile)
        result = executor.run(max_time)
        wall = time.perf_counter() - started
        truth = emulator.truth()
        tracking = float(np.sqrt(np.mean(np.square(recorder.truth_errors))))
        success, reason = judge_success(loaded, truth, result, tracking, robot,
                                        obstacles.listed())
        est = np.asarray(recorder.estimate_errors)
        summary = RunSummary(
            success=success, reason=reason, phases_entered=result.phases_entered,
            phase_durations=_phase_durations(result), pelvis_tracking_rms=tracking,
            estimator_rms=float(np.sqrt(np.mean(est**2))), estimator_max=float(est.max()),
            sim_time_s=result.sim_time, wall_time_s=wall,
            real_time_factor=result.sim_time / wall if wall > 0 else 0.0,
            final_contacts=[{"link": c.link, "body": c.body, "normal_force": c.normal_force}
                            for c in truth.contacts],
            torque_clip_ratio=float(emulator.info().get("clip_ratio", 0.0)),
            obstacle_contacts=obstacles.listed(),
        )
        logger.log("/run/summary", result.sim_time, {
            "success": summary.success, "reason": summary.reason,
            "sim_time_s": summary.sim_time_s, "wall_time_s": summary.wall_time_s,
            "real_time_factor": summary.real_time_factor})
    return summary, result
