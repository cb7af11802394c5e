"""Micro-benchmark: one 1 kHz emulator tick of Atlas standing (PD + sensor reads + step).

Run ``python bench/bench_emulator.py [--seconds 5]``. The standing PD (robot.yaml gains plus
static feed-forward) is the one the emulator tests use (``tests/test_emulator.py``). Reports
median and p99 wall time per tick in microseconds, split into read (encoders, IMU, foot
F/T), control law, write (torque check and clip) and physics step, and the real-time factor
(simulated time / wall time). `--solver-iterations N` sets PyBullet's contact solver
iterations (its default is 50), to see what the physics step alone costs. Timings are
reported, not asserted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_emulator import FLAT, StandingPD, standing_pose  # noqa: E402

from contactplan.emulator import Emulator  # noqa: E402
from contactplan.spec.robot import RobotSpec  # noqa: E402
from contactplan.spec.urdf_source import locate_urdf, prepare_urdf  # noqa: E402
from contactplan.spec.validate import validate_source  # noqa: E402
from contactplan.spec.yaml_source import load_yaml  # noqa: E402


def _stats(name: str, samples: list[float]) -> None:
    us = np.array(samples) * 1e6
    print(f"  {name:<12} median {np.median(us):7.1f} us   p99 {np.percentile(us, 99):7.1f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time")
    parser.add_argument("--robot", type=Path, default=ROOT / "robots" / "atlas" / "robot.yaml")
    parser.add_argument("--solver-iterations", type=int, default=None,
                        help="PyBullet's numSolverIterations (default: PyBullet's, 50)")
    args = parser.parse_args()

    source = load_yaml(args.robot)
    spec: RobotSpec = validate_source(RobotSpec, source)
    urdf = prepare_urdf(spec, locate_urdf(spec, args.robot, source), source)
    q0 = standing_pose(urdf, spec)
    control = StandingPD(spec, urdf, q0)
    with Emulator(spec, FLAT, q0, urdf=urdf, solver_iterations=args.solver_iterations) as emu:
        reads, laws, writes, steps, ticks = [], [], [], [], []
        start = time.perf_counter()
        for _ in range(round(args.seconds / emu.dt)):
            t0 = time.perf_counter()
            data = emu.read()
            t1 = time.perf_counter()
            tau = control(data.q, data.dq)
            t2 = time.perf_counter()
            emu.write(tau)
            t3 = time.perf_counter()
            emu.step()
            t4 = time.perf_counter()
            reads.append(t1 - t0)
            laws.append(t2 - t1)
            writes.append(t3 - t2)
            steps.append(t4 - t3)
            ticks.append(t4 - t0)
        wall = time.perf_counter() - start
        weight = sum(w[2] for w in emu.read().foot_wrench.values())
        print(f"{spec.name}: {len(emu.joint_names)} joints, {emu.steps} ticks of {emu.dt} s")
        _stats("read", reads)
        _stats("control", laws)
        _stats("write", writes)
        _stats("step", steps)  # PyBullet's stepSimulation, then the base pose and IMU update
        _stats("tick", ticks)
        print(
            f"  real-time factor {emu.time / wall:.1f}x  (sim {emu.time:.1f} s, wall {wall:.2f} s)"
        )
        print(f"  final foot force sum {weight:.1f} N (weight {control.weight:.1f} N)")
        print(f"  info {emu.info()}")


if __name__ == "__main__":
    main()
