"""The pelvis estimator re-run offline on a run's logged sensors, with other settings.

A run logs everything the estimator reads (`/joint_states`, `/sensors/foot_ft`,
`/sensors/imu`) and the ground truth it never reads (`/truth/base`). Feeding the logged
sensors through `PelvisEstimator` with changed settings gives, in seconds, the error those
settings would have had on the same motion, where a closed-loop run takes minutes. It is open
loop: the controller uses the estimate, so in a real run with other settings the robot itself
would move differently; a setting found here is confirmed by a run.

The robot, the task and the plan come from the log's attachments (the files the run used), so
the log alone is enough.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from contactplan.analysis.rundata import NotARunLog, is_urdf
from contactplan.control.estimator import PelvisEstimator
from contactplan.control.hardware import SensorData
from contactplan.log import read_attachments, read_messages
from contactplan.log.reader import LogFormatError
from contactplan.model.robot import RobotModel
from contactplan.plan.planfile import start_configuration
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import EstimatorSpec, TaskSpec

SENSOR_TOPICS = ("/joint_states", "/sensors/foot_ft", "/sensors/imu")
TRUTH, LOGGED = "/truth/base", "/estimate/base"


@dataclass
class PhaseError:
    """The estimate's error over one phase (from its `enter` to the next phase's)."""

    phase: str
    start_s: float
    rms: float  # [m] of the re-run estimate
    logged_rms: float  # [m] of the estimate the run logged
    final: list[float]  # re-run estimate minus truth at the phase's last tick [m]


@dataclass
class Reestimate:
    """Errors of the re-run estimate (and of the logged one) against the logged truth."""

    settings: dict[str, Any]  # the estimator settings used (task's, with the overrides)
    ticks: int
    rms: float
    max: float
    logged_rms: float
    logged_max: float
    reference_share: dict[str, float]  # share of the ticks each reference point was used
    phases: list[PhaseError] = field(default_factory=list)
    t: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    error: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    logged_error: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)

    def as_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k not in ("t", "error", "logged_error")}
        out["phases"] = [p.__dict__ for p in self.phases]
        return out


def parse_settings(items: Iterable[str]) -> dict[str, Any]:
    """`key=value` strings to estimator overrides (values read as YAML: 0.5, toe, null)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"'{item}': expected key=value, e.g. reference_force_fraction=0.5")
        out[key.strip()] = yaml.safe_load(value)
    return out


def _attached(path: Path) -> tuple[TaskSpec, RobotSpec, bytes, dict[str, Any]]:
    """Task, robot spec, URDF text and plan the run attached."""
    task = robot = urdf = plan = None
    for a in read_attachments(path):  # later copies supersede earlier ones
        if is_urdf(a):
            urdf = a.data
        elif a.name == "plan.json":
            plan = json.loads(a.data)
        elif a.name.endswith((".yaml", ".yml")):
            data = yaml.safe_load(a.data)
            if isinstance(data, dict) and "phases" in data:
                task = TaskSpec.model_validate(data)
            elif isinstance(data, dict) and "feet" in data:
                robot = RobotSpec.model_validate(data)
    missing = [n for n, v in (("task file", task), ("robot file", robot), ("URDF", urdf),
                              ("plan.json", plan)) if v is None]
    if missing:
        raise NotARunLog(f"{path}: the log has no attached {', '.join(missing)}")
    assert task is not None and robot is not None and urdf is not None and plan is not None
    return task, robot, urdf, plan


def _settings(task: TaskSpec, overrides: Mapping[str, Any]) -> EstimatorSpec:
    base = task.controller.estimator
    unknown = sorted(set(overrides) - set(EstimatorSpec.model_fields))
    if unknown:
        raise ValueError(f"unknown estimator setting(s) {unknown}; known: "
                         f"{sorted(EstimatorSpec.model_fields)}")
    try:
        return EstimatorSpec.model_validate({**base.model_dump(), **overrides})
    except ValidationError as error:
        first = error.errors()[0]
        raise ValueError(f"estimator setting {'.'.join(map(str, first['loc']))}: "
                         f"{first['msg']}") from None


def _wrenches(message: dict[str, Any]) -> dict[str, np.ndarray]:
    out = {}
    for s in message["sensors"]:
        force = s.get("force", [0.0, 0.0, s["upward_force"]])
        out[s["name"]] = np.array([*force, *s.get("torque", [0.0, 0.0, 0.0])], dtype=float)
    return out


def reestimate(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Reestimate:
    """Re-run the estimator over the log at `path` with the task's settings and `overrides`."""
    path = Path(path)
    if not path.is_file():
        raise NotARunLog(f"{path}: no such file")
    try:
        task, robot_spec, urdf, plan = _attached(path)
    except LogFormatError as error:
        raise NotARunLog(f"{path}: not an MCAP file") from error
    except ValidationError as error:
        raise NotARunLog(f"{path}: an attached task or robot file is not valid for this "
                         f"version: {error.errors()[0]['msg']}") from error
    spec = _settings(task, overrides or {})
    with tempfile.TemporaryDirectory() as tmp:
        urdf_path = Path(tmp) / "robot.urdf"
        urdf_path.write_bytes(urdf)
        robot = RobotModel(urdf_path, robot_spec)
    if robot.joint_names != plan["joint_names"]:
        raise NotARunLog(f"{path}: the attached plan is for other joints than the URDF")
    estimator = PelvisEstimator(robot, spec, task.controller.dt)
    estimator.reset(np.asarray(start_configuration(plan), dtype=float))

    wanted = (*SENSOR_TOPICS, TRUTH, LOGGED)
    pending: dict[float, dict[str, dict[str, Any]]] = {}
    t_out, err, logged, refs, phase_at = [], [], [], [], []
    phase, starts = "", []
    seen = {topic: 0 for topic in SENSOR_TOPICS}
    for topic, t, message in read_messages(path, [*wanted, "/phase"]):
        if topic == "/phase":
            if message.get("event") == "enter":
                phase = message["phase"]
                starts.append((phase, t))
            continue
        tick = pending.setdefault(t, {})
        tick[topic] = message
        if topic in seen:
            seen[topic] += 1
        if len(tick) < len(wanted):
            continue
        del pending[t]
        joints, imu = tick["/joint_states"], tick["/sensors/imu"]
        estimate = estimator.update(SensorData(
            time=t, q=np.asarray(joints["position"], dtype=float),
            dq=np.asarray(joints["velocity"], dtype=float),
            tau=np.asarray(joints["effort"], dtype=float),
            imu_orientation=np.asarray(imu["orientation"], dtype=float),
            imu_angular_velocity=np.asarray(imu["angular_velocity"], dtype=float),
            imu_linear_acceleration=np.asarray(imu["linear_acceleration"], dtype=float),
            foot_wrench=_wrenches(tick["/sensors/foot_ft"])))
        truth = np.asarray(tick[TRUTH]["position"], dtype=float)
        t_out.append(t)
        err.append(estimate.position - truth)
        logged.append(np.asarray(tick[LOGGED]["position"], dtype=float) - truth)
        refs.append(estimate.reference_point)
        phase_at.append(phase)
    if not t_out:
        absent = [topic for topic, n in seen.items() if n == 0]
        raise NotARunLog(f"{path}: no tick has every sensor the estimator reads"
                         + (f" (no {', '.join(absent)} messages: a log from before "
                            "/sensors/imu was logged?)" if absent else ""))
    error, logged_error = np.asarray(err), np.asarray(logged)
    norm, logged_norm = np.linalg.norm(error, axis=1), np.linalg.norm(logged_error, axis=1)
    names, counts = np.unique(refs, return_counts=True)
    labels = np.asarray(phase_at)
    phases = []
    for name, start in starts:
        mask = labels == name
        if mask.any():
            phases.append(PhaseError(name, start, float(np.sqrt(np.mean(norm[mask] ** 2))),
                                     float(np.sqrt(np.mean(logged_norm[mask] ** 2))),
                                     error[mask][-1].tolist()))
    return Reestimate(
        settings=spec.model_dump(), ticks=len(t_out),
        rms=float(np.sqrt(np.mean(norm**2))), max=float(norm.max()),
        logged_rms=float(np.sqrt(np.mean(logged_norm**2))), logged_max=float(logged_norm.max()),
        reference_share={str(n): float(c) / len(refs) for n, c in zip(names, counts,
                                                                       strict=True)},
        phases=phases, t=np.asarray(t_out), error=error, logged_error=logged_error)


def _changed(overrides: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in overrides.items()) or "none (the task's own)"


def reestimate_many(paths: Sequence[str | Path], overrides: Mapping[str, Any] | None = None,
                    workers: int | None = None) -> list[Reestimate]:
    """`reestimate` of each log (e.g. every trial of a campaign), in parallel processes: a
    setting that helps one run can hurt others, so settings are judged over many."""
    workers = max(1, min(len(paths), workers or os.cpu_count() or 1))
    if workers == 1:
        return [reestimate(path, overrides) for path in paths]
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(reestimate, paths, [dict(overrides or {})] * len(paths)))


def report_many(results: Sequence[Reestimate], paths: Sequence[str | Path],
                overrides: Mapping[str, Any]) -> list[str]:
    """The text `contactplan estimate` prints for several logs: one row each, and the mean."""
    lines = [f"estimator re-run on {len(results)} logs, changed settings: {_changed(overrides)}",
             f"  {'log':<44}{'RMS cm':>8}{'logged':>8}{'max cm':>8}{'logged':>8}"]
    for path, r in zip(paths, results, strict=True):
        name = str(path) if len(str(path)) <= 43 else "..." + str(path)[-40:]
        lines.append(f"  {name:<44}{r.rms * 100:8.2f}{r.logged_rms * 100:8.2f}"
                     f"{r.max * 100:8.2f}{r.logged_max * 100:8.2f}")
    better = sum(r.rms < r.logged_rms for r in results)
    lines.append(f"  {'mean':<44}{np.mean([r.rms for r in results]) * 100:8.2f}"
                 f"{np.mean([r.logged_rms for r in results]) * 100:8.2f}"
                 f"{np.mean([r.max for r in results]) * 100:8.2f}"
                 f"{np.mean([r.logged_max for r in results]) * 100:8.2f}")
    lines.append(f"  lower RMS than logged on {better} of {len(results)} logs (open loop: "
                 "confirm a setting with runs)")
    return lines


def report(result: Reestimate, overrides: Mapping[str, Any]) -> list[str]:
    """The text `contactplan estimate` prints."""
    lines = [
        f"estimator re-run on {result.ticks} ticks, changed settings: {_changed(overrides)}",
        f"  error against truth  {result.rms * 100:.2f} cm RMS, {result.max * 100:.2f} cm max"
        f"   (as logged: {result.logged_rms * 100:.2f} cm RMS, "
        f"{result.logged_max * 100:.2f} cm max)",
        "  reference points     " + ", ".join(
            f"{name} {share * 100:.0f} %" for name, share in
            sorted(result.reference_share.items(), key=lambda kv: -kv[1])),
        f"  {'phase':<20}{'RMS cm':>8}{'logged':>8}   error at its end [cm]",
    ]
    for p in result.phases:
        final = " ".join(f"{x * 100:+.1f}" for x in p.final)
        lines.append(f"  {p.phase:<20}{p.rms * 100:8.2f}{p.logged_rms * 100:8.2f}   {final}")
    lines.append("  (open loop: the robot's motion is the logged one; confirm a setting with "
                 "a run)")
    return lines


def plot(result: Reestimate, path: Path) -> Path:
    """PNG: each axis of the re-run estimate's error and of the logged one, phases marked."""
    from contactplan.analysis.plots import _figure, _save, _stride, phase_lines

    fig = _figure(9.0, 7.0)
    axes = list(fig.subplots(3, 1, sharex=True))
    for values, name, style in ((result.logged_error, "as logged", {"color": "0.55"}),
                                (result.error, "re-run", {"color": "tab:blue"})):
        t, v = _stride(result.t, values * 100.0)
        for i, ax in enumerate(axes):
            ax.plot(t, v[:, i], label=name, lw=1.0, **style)
    for ax, axis in zip(axes, "xyz", strict=True):
        ax.set_ylabel(f"estimate - truth, {axis} [cm]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("simulated time [s]")
    ends = [p.start_s for p in result.phases[1:]] + [float(result.t[-1])]
    phase_lines(axes, [{"phase": p.phase, "start_s": p.start_s, "end_s": end, "result": "exit"}
                       for p, end in zip(result.phases, ends, strict=True)])
    fig.suptitle(f"Pelvis estimate error: re-run {result.rms * 100:.2f} cm RMS, "
                 f"as logged {result.logged_rms * 100:.2f} cm RMS", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
