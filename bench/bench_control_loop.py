"""Benchmark: the 1 kHz closed loop (estimator, QP, servo) on the emulator, per tick.

Run ``python bench/bench_control_loop.py [TASK] [--seconds S] [--plan FILE] [--profile]
[--top N]``. TASK defaults to the squat test task (``tests/data/squat_task.yaml``: Atlas,
stand then one foot on a step). The plan comes from ``contactplan.cli.run_planner``, so the
plan cache is used (``CONTACTPLAN_CACHE``), or from ``--plan FILE`` (the same plan for runs
of two code versions, whose plan caches may differ).

Three loops of S simulated seconds each (default 5), in one process, each on a fresh
emulator of the task's robot and environment, started at the plan's first pose:

1. the executor as ``contactplan run`` builds it (``contactplan.run.build_executor``), logging every
   tick to a throw-away run.mcap through ``contactplan.run._Recorder``, with
   ``Executor(..., profile=True)``;
2. the same executor without an observer (no logging): the control loop alone;
3. a bare PD loop: read sensors, tau = plan torques + Kp (q_ref - q) - Kd dq with the robot
   file's servo gains, write, step. No estimator, reference, QP or static torques: the floor
   that physics and sensor reads set.

Per tick it reports p50 / p99 / mean / max [ms] of: the executor's own buckets (estimator;
``qp`` = reference + operator inputs + QP; ``servo`` = static torques + foot admittance +
servo law; ``hardware`` = write + physics step + sensor read), and, by timing wrappers on
the executor's parts, the reference generator, ``OnlinePoseOptimizer.step`` (the QP), the
PlaCo ``KinematicsSolver.solve`` inside it, the static torques and the servo law alone;
logging (the whole ``_Recorder`` call: ground-truth reads, JSON encoding, MCAP writes); the
whole tick (interval between successive ticks, everything included); the real-time factor
(simulated time / wall time of ``Executor.run``, set-up excluded); the process CPU time of
each loop (``time.process_time``, all threads: steadier than wall time on a shared machine).
Then our tick as a ratio to the bare PD tick, in wall time and in CPU time. ``--profile``
adds a fourth, cProfiled run of loop 1 and prints the top entries by own time and by
cumulative time (PyBullet calls appear by name; pinocchio and PlaCo calls are Boost.Python
functions that cProfile attributes to their Python caller, except
``KinematicsSolver.solve``, which the proxy makes visible as ``solve`` of this file).
Timings are reported, not asserted. Targets (issue): QP p99 <= 0.3 ms; closed loop >= 3x
real time headless.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from contactplan.cli import run_planner
from contactplan.control.executor import TickRecord
from contactplan.control.reference import planned_poses
from contactplan.emulator.emulator import Emulator
from contactplan.log.writer import RunLogger
from contactplan.model.robot import RobotModel
from contactplan.plan.planfile import read_plan_for, start_configuration
from contactplan.run import _Recorder, build_executor
from contactplan.spec.project import LoadedTask, load_task

ROOT = Path(__file__).resolve().parents[1]
QP_P99_TARGET = 0.3e-3  # s
REAL_TIME_TARGET = 3.0


class Timed:
    """Wraps a callable and records the wall time of every call."""

    def __init__(self, function: Callable[..., Any]) -> None:
        self.function = function
        self.samples: list[float] = []

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.function(*args, **kwargs)
        finally:
            self.samples.append(time.perf_counter() - t0)


class TimedSolver:
    """A PlaCo solver seen through a proxy that times `solve` (everything else passes).

    Its own `solve` method (not a `Timed`) so that cProfile lists the solve by this name.
    """

    def __init__(self, solver: Any) -> None:
        self._solver = solver
        self.samples: list[float] = []

    def solve(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self._solver.solve(*args)
        finally:
            self.samples.append(time.perf_counter() - t0)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._solver, name)


class TickClock:
    """Observer: times the wrapped observer, and the interval between successive ticks."""

    def __init__(self, inner: Callable[[TickRecord], None] | None) -> None:
        self.inner = inner
        self.logging: list[float] = []
        self.ticks: list[float] = []
        self._last: float | None = None

    def __call__(self, record: TickRecord) -> None:
        t0 = time.perf_counter()
        if self._last is not None:
            self.ticks.append(t0 - self._last)
        self._last = t0
        if self.inner is not None:
            self.inner(record)
            self.logging.append(time.perf_counter() - t0)


def stats(samples: list[float]) -> dict[str, float]:
    ms = np.asarray(samples) * 1e3
    if not len(ms):
        return {
            "p50": float("nan"),
            "p99": float("nan"),
            "mean": float("nan"),
            "max": float("nan"),
            "n": 0,
        }
    return {
        "p50": float(np.median(ms)),
        "p99": float(np.percentile(ms, 99)),
        "mean": float(ms.mean()),
        "max": float(ms.max()),
        "n": len(ms),
    }


def row(name: str, samples: list[float], note: str = "") -> None:
    s = stats(samples)
    print(
        f"  {name:<28}{s['p50']:9.3f}{s['p99']:9.3f}{s['mean']:9.3f}{s['max']:9.2f}"
        f"{s['n']:8d}  {note}"
    )


def header() -> None:
    print(f"  {'[ms per tick]':<28}{'p50':>9}{'p99':>9}{'mean':>9}{'max':>9}{'calls':>8}")


def new_emulator(loaded: LoadedTask, q0: np.ndarray) -> Emulator:
    """A fresh emulator at the plan's first pose (each measured loop gets its own)."""
    return Emulator(loaded.robot, loaded.environment, q0, urdf=loaded.urdf_path,
                    dt=loaded.task.controller.dt)


def run_executor(
    loaded: LoadedTask,
    plan: dict[str, Any],
    seconds: float,
    log_dir: Path | None,
    wrap_parts: bool = True,
) -> dict[str, Any]:
    """Loop 1 (log_dir given) or 2 (None): the executor built as contactplan.run.execute does.

    `wrap_parts=False` (the cProfile run) leaves only the solver proxy in place, so the
    profile lists the executor's own functions rather than the timing wrappers.
    """
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    emulator = new_emulator(loaded, np.asarray(start_configuration(plan), dtype=float))
    with emulator:
        logger = RunLogger(log_dir / "run.mcap") if log_dir is not None else None
        recorder = _Recorder(logger, emulator, robot) if logger is not None else None
        clock = TickClock(recorder)
        executor = build_executor(loaded, plan, robot, emulator, clock, profile=True)
        parts = {
            "reference": Timed(executor._reference),
            "qp_step": Timed(executor.qp.step),
            "statics": Timed(executor.statics.update),
            "servo_law": Timed(executor.servo.command),
        }
        if wrap_parts:
            executor._reference = parts["reference"]
            executor.qp.step = parts["qp_step"]
            executor.statics.update = parts["statics"]
            executor.servo.command = parts["servo_law"]
        solver = TimedSolver(executor.qp.solver)
        executor.qp.solver = solver
        cpu = time.process_time()
        try:
            result = executor.run(seconds)
        finally:
            cpu = time.process_time() - cpu
            if logger is not None:
                logger.finish()
        truth = emulator.truth()
        solves = executor.statics._tick // executor.statics.period + 1
    return {
        "result": result,
        "timings": executor.timings,
        "parts": parts,
        "solve": solver.samples,
        "clock": clock,
        "pelvis_z": float(truth.position[2]),
        "qp_fallbacks": executor.qp.fallbacks,
        "static_solves": solves,
        "period": executor.statics.period,
        "messages": logger.messages_written if logger is not None else 0,
        "cpu": cpu,
    }


def run_bare_pd(loaded: LoadedTask, plan: dict[str, Any], seconds: float) -> dict[str, Any]:
    """Loop 3: PD about the first planned pose with its planned torques fed forward."""
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    poses, _ = planned_poses(plan, robot, loaded.task)
    gains = robot.servo_gains()
    q_ref, tau_ff = poses[0].q[7:].copy(), poses[0].torques.copy()
    emulator = new_emulator(loaded, poses[0].q)
    reads, laws, steps, ticks = [], [], [], []
    with emulator:
        n = round(seconds / emulator.dt)
        cpu = time.process_time()
        started = time.perf_counter()
        data = emulator.read()
        for _ in range(n):
            t0 = time.perf_counter()
            tau = tau_ff + gains.kp * (q_ref - data.q) - gains.kd * data.dq
            t1 = time.perf_counter()
            emulator.write(tau)
            emulator.step()
            t2 = time.perf_counter()
            data = emulator.read()
            t3 = time.perf_counter()
            laws.append(t1 - t0)
            steps.append(t2 - t1)
            reads.append(t3 - t2)
            ticks.append(t3 - t0)
        wall = time.perf_counter() - started
        cpu = time.process_time() - cpu
        truth = emulator.truth()
    return {
        "cpu": cpu,
        "law": laws,
        "step": steps,
        "read": reads,
        "tick": ticks,
        "rtf": emulator.time / wall,
        "sim": emulator.time,
        "wall": wall,
        "pelvis_z": float(truth.position[2]),
        "z0": float(poses[0].q[2]),
    }


def report_executor(name: str, run: dict[str, Any], with_log: bool) -> float:
    result, timings, parts, clock = run["result"], run["timings"], run["parts"], run["clock"]
    status = (
        "finished"
        if result.completed
        else f"stopped: {result.aborted}"
        if result.aborted
        else "stopped"
    )
    rtf = result.sim_time / result.wall_time
    print(
        f"\n{name}: {result.sim_time:.3f} s simulated in {result.wall_time:.2f} s wall "
        f"-> real-time factor {rtf:.2f}  ({status}; phases {result.phases_entered}; "
        f"final pelvis z {run['pelvis_z']:.3f} m)"
    )
    ticks = len(timings["tick"])
    print(
        f"  CPU time (process, all threads) {run['cpu']:.2f} s: "
        f"{1e3 * run['cpu'] / ticks:.3f} ms per tick -> CPU real-time factor "
        f"{result.sim_time / run['cpu']:.2f}"
    )
    header()
    row("estimator", timings["estimator"])
    row("qp bucket", timings["qp"], "reference + inputs + QP")
    row("  reference", parts["reference"].samples)
    row("  QP (qp.step)", parts["qp_step"].samples, f"{run['qp_fallbacks']} all-soft fallbacks")
    row("    placo solve", run["solve"], "KinematicsSolver.solve calls")
    row("servo bucket", timings["servo"], "static torques + admittance + servo law")
    row(
        "  static torques",
        parts["statics"].samples,
        f"one force QP every {run['period']} ticks ({run['static_solves']} solves)",
    )
    row("  servo law", parts["servo_law"].samples)
    row("hardware", timings["hardware"], "write + physics step + sensor read")
    if with_log:
        row("logging", clock.logging, f"_Recorder, {run['messages']} messages")
    row("executor tick", timings["tick"], "estimator .. hardware")
    row("whole tick", clock.ticks, "tick to tick, everything")
    return rtf


def profile_run(loaded: LoadedTask, plan: dict[str, Any], seconds: float, top: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        profiler = cProfile.Profile()
        profiler.enable()
        run_executor(loaded, plan, seconds, Path(tmp), wrap_parts=False)
        profiler.disable()
    for key, title in (("tottime", "own time"), ("cumulative", "cumulative time")):
        stream = io.StringIO()
        pstats.Stats(profiler, stream=stream).strip_dirs().sort_stats(key).print_stats(top)
        text = stream.getvalue()
        start = text.find("   ncalls")
        print(f"\ncProfile of loop 1 ({seconds:g} s simulated), top {top} by {title}:")
        print(text[start:].rstrip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "task",
        nargs="?",
        type=Path,
        default=ROOT / "tests" / "data" / "squat_task.yaml",
        help="task file (default: tests/data/squat_task.yaml)",
    )
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time per loop")
    parser.add_argument("--profile", action="store_true", help="add a cProfiled run")
    parser.add_argument("--top", type=int, default=25, help="cProfile entries to print")
    parser.add_argument(
        "--plan",
        type=Path,
        default=None,
        help="use this plan.json instead of the planner's (cached) plan: the same plan for "
        "runs on different code versions",
    )
    args = parser.parse_args()

    load_start = os.getloadavg()[0]
    loaded = load_task(args.task)
    if args.plan is not None:
        plan, plan_path = read_plan_for(loaded, args.plan), args.plan
    else:
        plan, plan_path = run_planner(loaded, None, None, True, False)
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    print(
        f"task {loaded.task.name} ({args.task}), plan {plan_path}, sequence "
        f"{' -> '.join(plan['sequence'])}"
    )
    print(
        f"robot {loaded.robot.name}: {robot.nj} joints, nv {robot.nv}; dt "
        f"{loaded.task.controller.dt} s; {args.seconds:g} s simulated per loop; "
        f"{os.cpu_count()} cores, load average {load_start:.2f}"
    )

    with tempfile.TemporaryDirectory() as tmp:
        logged = run_executor(loaded, plan, args.seconds, Path(tmp))
    rtf_logged = report_executor("1. executor + logging (as contactplan run)", logged, True)
    bare_exec = run_executor(loaded, plan, args.seconds, None)
    rtf_control = report_executor("2. executor, no logging", bare_exec, False)
    pd = run_bare_pd(loaded, plan, args.seconds)
    print(
        f"\n3. bare PD loop: {pd['sim']:.3f} s simulated in {pd['wall']:.2f} s wall -> "
        f"real-time factor {pd['rtf']:.2f}  (pelvis z {pd['z0']:.3f} -> "
        f"{pd['pelvis_z']:.3f} m)"
    )
    print(
        f"  CPU time {pd['cpu']:.2f} s: {1e3 * pd['cpu'] / len(pd['tick']):.3f} ms per tick -> "
        f"CPU real-time factor {pd['sim'] / pd['cpu']:.2f}"
    )
    header()
    row("PD law", pd["law"])
    hardware = [a + b for a, b in zip(pd["step"], pd["read"], strict=True)]
    row("hardware", hardware, "write + physics step + sensor read")
    row("  write + step", pd["step"])
    row("  read", pd["read"])
    row("tick", pd["tick"])

    ours = stats(logged["clock"].ticks)
    ours_control = stats(bare_exec["clock"].ticks)
    base = stats(pd["tick"])
    qp = stats(logged["parts"]["qp_step"].samples)
    qp_control = stats(bare_exec["parts"]["qp_step"].samples)
    print("\nsummary")
    print(
        f"  whole tick / bare PD tick:  with logging p50 {ours['p50'] / base['p50']:.1f}x, "
        f"p99 {ours['p99'] / base['p99']:.1f}x, mean {ours['mean'] / base['mean']:.1f}x; "
        f"without logging p50 {ours_control['p50'] / base['p50']:.1f}x, "
        f"p99 {ours_control['p99'] / base['p99']:.1f}x, "
        f"mean {ours_control['mean'] / base['mean']:.1f}x"
    )
    cpu_ours = logged["cpu"] / len(logged["timings"]["tick"])
    cpu_control = bare_exec["cpu"] / len(bare_exec["timings"]["tick"])
    cpu_pd = pd["cpu"] / len(pd["tick"])
    print(
        f"  CPU per tick / bare PD CPU per tick: with logging {cpu_ours / cpu_pd:.2f}x, "
        f"without logging {cpu_control / cpu_pd:.2f}x ({1e3 * cpu_ours:.3f} / "
        f"{1e3 * cpu_control:.3f} / {1e3 * cpu_pd:.3f} ms)"
    )
    qp_met = "met" if qp["p99"] <= QP_P99_TARGET * 1e3 else "NOT met"
    print(
        f"  QP p99 {qp['p99']:.3f} ms (loop 1), {qp_control['p99']:.3f} ms (loop 2); target "
        f"<= {QP_P99_TARGET * 1e3:.1f} ms: {qp_met}"
    )
    print(
        f"  real-time factor {rtf_logged:.2f} with logging, {rtf_control:.2f} without, "
        f"{pd['rtf']:.2f} bare PD; target >= {REAL_TIME_TARGET:.0f}x: "
        f"{'met' if rtf_logged >= REAL_TIME_TARGET else 'NOT met'}"
    )
    if args.profile:
        profile_run(loaded, plan, args.seconds, args.top)
    print(f"\nload average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
