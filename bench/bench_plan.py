"""Benchmark: whole-plan wall time with 1 and 2 workers, and value iteration on 6 x 1000.

Run ``python bench/bench_plan.py [TASK] [--repeat R] [--samples N] [--profile]``. TASK
defaults to ``tasks/car_egress.yaml`` when it exists, else the squat test task; ``--samples``
plans a temporary copy of the task whose sampled regions draw N points each (a realistic
candidate count for a small task). ``load_task`` + ``plan_task`` run ``--repeat`` times per
worker count, interleaved (1, 2, 1, 2, ...) so that a change in machine load hits both alike.
The report gives each count's best and median wall time, the candidate stage
(``planner._solve_all``: pool start, workers' set-up, every candidate) apart from the rest,
the CPU time of the process and its workers (CPU/wall near the worker count means the
workers had the cores; near 1 with 2 workers means something else had the other core),
the speed-up of the best runs, and whether every plan equals the first. Then
``bench/bench_value_iteration.py --layers 6 --nodes 1000`` runs as it is (it is the
value-iteration benchmark; this one only reports it). Timings are reported, not asserted.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import re
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from contactplan.plan import planner
from contactplan.plan.planner import InfeasiblePlanError, plan_task
from contactplan.spec.project import load_task

ROOT = Path(__file__).resolve().parents[1]
PLAN_TARGET = 10.0  # s, whole car_egress plan on 2 cores
VALUE_ITERATION_TARGET = 1.0  # s, 6 layers x 1000 candidates


def default_task() -> Path:
    """The reference task when it exists, else the small squat task of the tests."""
    car = ROOT / "tasks" / "car_egress.yaml"
    return car if car.exists() else ROOT / "tests" / "data" / "squat_task.yaml"


def with_samples(task: Path, samples: int | None, directory: Path) -> Path:
    """A copy of the task in `directory` with every sampled region drawing `samples` points.

    Lets the small test task stand for a realistic candidate count (a 5-candidate plan says
    nothing about parallel speed-up). Robot and environment paths are made absolute.
    """
    if samples is None:
        return task
    document = yaml.safe_load(task.read_text())
    for key in ("robot", "environment"):
        document[key] = str((task.parent / document[key]).resolve())
    for phase in document["phases"]:
        for contact in phase["contacts"]:
            if contact.get("region") is not None:
                contact["region"]["samples"] = samples
    copy = directory / f"{task.stem}_{samples}_samples.yaml"
    copy.write_text(yaml.safe_dump(document, sort_keys=False))
    return copy


def _strip_timing(document: dict[str, Any]) -> dict[str, Any]:
    clean = json.loads(json.dumps(document))
    clean.pop("planning_time", None)
    for phase in clean["phases"]:
        for candidate in phase["candidates"]:
            candidate.pop("solve_time", None)
    return clean


@dataclass
class PlanRun:
    """One whole plan: wall time, the part spent in the candidate stage, the document."""

    wall: float  # load_task + plan_task [s]
    candidates: float  # planner._solve_all: pool start, workers' set-up, every candidate [s]
    cpu: float  # CPU time of this process and the workers [s]: what load cannot inflate
    document: dict[str, Any]
    feasible: bool


def plan_once(task: Path, workers: int) -> PlanRun:
    """Load and plan the task, timing the candidate stage (`planner._solve_all`) apart."""
    stage: list[float] = []
    solve_all = planner._solve_all

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return solve_all(*args, **kwargs)
        finally:
            stage.append(time.perf_counter() - t0)

    started = time.perf_counter()
    cpu_started = _cpu_seconds()
    planner._solve_all = timed
    try:
        loaded = load_task(task)
        try:
            document, _ = plan_task(loaded, workers=workers)
            feasible = True
        except InfeasiblePlanError as error:
            document, feasible = error.document, False
    finally:
        planner._solve_all = solve_all
    wall = time.perf_counter() - started
    return PlanRun(wall, sum(stage), _cpu_seconds() - cpu_started, document, feasible)


def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children (the pool workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def candidate_time(document: dict[str, Any]) -> tuple[int, float]:
    """Number of candidates and the sum of their solve times (optimizer only) [s]."""
    candidates = [c for phase in document["phases"] for c in phase["candidates"]]
    return len(candidates), float(sum(c["solve_time"] for c in candidates))


def run_value_iteration(layers: int, nodes: int) -> float | None:
    """Run bench_value_iteration.py; print its report; return its best_sequence time [s]."""
    script = Path(__file__).resolve().parent / "bench_value_iteration.py"
    out = subprocess.run(
        [sys.executable, str(script), "--layers", str(layers), "--nodes", str(nodes)],
        capture_output=True,
        text=True,
        check=False,
    )
    print(out.stdout.rstrip())
    if out.returncode != 0:
        print(out.stderr.rstrip(), file=sys.stderr)
        return None
    found = re.search(r"best_sequence from the graph:\s+([\d.]+) ms", out.stdout)
    return float(found.group(1)) / 1e3 if found else None


def profile_plan(task: Path, top: int) -> None:
    """cProfile of one serial plan (pinocchio/PlaCo calls count in their Python callers)."""
    profiler = cProfile.Profile()
    profiler.enable()
    plan_once(task, 1)
    profiler.disable()
    for key in ("cumulative", "tottime"):
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).strip_dirs().sort_stats(key).print_stats(top)
        lines = out.getvalue().splitlines()
        start = next(i for i, line in enumerate(lines) if "ncalls" in line)
        print(f"\nserial plan, top {top} by {key}:")
        print("\n".join(lines[start : start + top + 1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", type=Path, nargs="?", default=None)
    parser.add_argument("--repeat", type=int, default=2, help="plans per worker count")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--layers", type=int, default=6)
    parser.add_argument("--nodes", type=int, default=1000)
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        help="override every sampled region's sample count (a temporary copy)",
    )
    parser.add_argument("--skip-plan", action="store_true")
    parser.add_argument("--skip-value-iteration", action="store_true")
    parser.add_argument("--profile", action="store_true", help="cProfile one serial plan")
    parser.add_argument("--top", type=int, default=20)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as directory:
        run(args, with_samples(args.task or default_task(), args.samples, Path(directory)))


def run(args: argparse.Namespace, task: Path) -> None:
    blas = {k: os.environ.get(k, "unset") for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
        + ", ".join(f"{k}={v}" for k, v in blas.items())
    )

    if not args.skip_plan:
        runs: dict[int, list[PlanRun]] = {w: [] for w in args.workers}
        reference: dict[str, Any] | None = None
        same = True
        for _ in range(args.repeat):
            for workers in args.workers:
                result = plan_once(task, workers)
                runs[workers].append(result)
                clean = _strip_timing(result.document)
                reference = reference or clean
                same &= clean == reference
        first = runs[args.workers[0]][0]
        feasible = all(r.feasible for rs in runs.values() for r in rs)
        n, solving = candidate_time(first.document)
        print(
            f"\nplan {task.name}: {n} candidates, {len(first.document['phases'])} phases, "
            f"{'feasible' if feasible else 'INFEASIBLE'}; optimizer time summed over "
            f"candidates {solving:.2f} s"
        )
        print(
            f"{'workers':>7} {'best s':>8} {'median s':>9} {'candidate stage s':>18} "
            f"{'rest s':>7} {'CPU s':>7} {'CPU/wall':>8}"
        )
        best: dict[int, PlanRun] = {}
        for workers in args.workers:
            best[workers] = min(runs[workers], key=lambda r: r.wall)
            b = best[workers]
            median = float(np.median([r.wall for r in runs[workers]]))
            print(
                f"{workers:7d} {b.wall:8.2f} {median:9.2f} "
                f"{b.candidates:18.2f} {b.wall - b.candidates:7.2f} "
                f"{b.cpu:7.2f} {b.cpu / b.wall:8.2f}"
            )
        if 1 in best and 2 in best:
            print(
                f"speed-up 1 -> 2 workers (best runs): whole plan "
                f"{best[1].wall / best[2].wall:.2f}x, candidate stage "
                f"{best[1].candidates / best[2].candidates:.2f}x"
            )
        print(f"every plan equal to the first (timings aside): {same}")
        if 2 in best and task.stem == "car_egress":
            reached_target = best[2].wall <= PLAN_TARGET
            print(
                f"target whole car_egress plan <= {PLAN_TARGET:.0f} s on 2 workers: "
                f"{'met' if reached_target else 'MISSED'}"
            )

    if args.profile:
        profile_plan(task, args.top)
    if args.skip_value_iteration:
        print(f"load average at end {os.getloadavg()[0]:.2f}")
        return
    print(
        f"\nvalue iteration ({args.layers} layers x {args.nodes} candidates, "
        "bench/bench_value_iteration.py):"
    )
    seconds = run_value_iteration(args.layers, args.nodes)
    if seconds is not None:
        print(
            f"target value iteration <= {VALUE_ITERATION_TARGET:.0f} s: "
            f"{'met' if seconds <= VALUE_ITERATION_TARGET else 'MISSED'} ({seconds:.3f} s)"
        )
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
