"""Benchmark: whole-plan wall time with 1 and 2 workers, and value iteration on 6 x 1000.

Run ``python bench/bench_plan.py [TASK] [--repeat R] [--samples N] [--profile]``. TASK
defaults to ``tasks/car_egress.yaml`` when it exists, else the squat test task; ``--samples``
plans a temporary copy of the task whose sampled regions draw N points each (a realistic
candidate count for a small task). ``load_task`` + ``plan_task`` run ``--repeat`` times per
worker count, interleaved (1, 2, 1, 2, ...) so that a change in machine load hits both alike.
The report gives each count's best and median wall time, the candidate stage
(``planner._solve_all``: every candidate) apart from the rest, the wall time of each stage
(candidates, support poses, path checks, via poses: `STAGES`),
the CPU time of the process and its workers (CPU/wall near the worker count means the
workers had the cores; near 1 with 2 workers means something else had the other core),
the speed-up of the best runs, and whether every plan equals the first. Then
``bench/bench_value_iteration.py --layers 6 --nodes 1000`` runs as it is (it is the
value-iteration benchmark; this one only reports it, against the 1 s target on the path the
planner takes: cost arrays, no networkx graph). Timings are reported, not asserted.

``--baseline REV`` also plans the same task file with the code of git revision REV (``git
archive`` of the repository into a temporary directory) or of a directory REV holding a
``contactplan`` package, in a subprocess with that code first on ``PYTHONPATH``, interleaved
with the current code; it reports the ratios of wall and CPU times, both codes' stages, and
whether both give the same plan (every field but timings), candidates and sequence. The
baseline's code must accept the task file (a revision older than a spec field the task uses
cannot load it).

``--planner KEY=VALUE`` (repeatable) plans a temporary copy of the task with that setting of
its ``planner:`` section changed, e.g. the car egress, whose file pins the optimizer its run
was validated with, with the engine's defaults (``--planner warm_start=true --planner
exact_hinges=true --planner cost_tolerance=1e-6``); ``--baseline`` still plans the task as
its file is, so ``--baseline HEAD`` measures those settings against the file's in one run.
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
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from contactplan.analysis.reestimate import parse_settings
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


def with_samples(task: Path, samples: int | None, directory: Path,
                 planner: dict[str, Any] | None = None) -> Path:
    """A copy of the task in `directory` with every sampled region drawing `samples` points
    and the `planner` section's settings changed (the task itself when neither is given).

    Lets the small test task stand for a realistic candidate count (a 5-candidate plan says
    nothing about parallel speed-up), and one task be planned with other optimizer settings
    than its file pins. Robot and environment paths are made absolute.
    """
    if samples is None and not planner:
        return task
    document = yaml.safe_load(task.read_text())
    for key in ("robot", "environment"):
        document[key] = str((task.parent / document[key]).resolve())
    if samples is not None:
        for phase in document["phases"]:
            for contact in phase["contacts"]:
                if contact.get("region") is not None:
                    contact["region"]["samples"] = samples
    if planner:
        document["planner"] = {**document.get("planner", {}), **planner}
    suffix = (f"_{samples}_samples" if samples is not None else "") + \
        ("_" + "_".join(f"{k}-{v}" for k, v in planner.items()) if planner else "")
    copy = directory / f"{task.stem}{suffix}.yaml"
    copy.write_text(yaml.safe_dump(document, sort_keys=False))
    return copy


def planner_settings(items: list[str]) -> dict[str, Any]:
    """`--planner KEY=VALUE` items as a `planner:` mapping (values read as YAML)."""
    try:
        return parse_settings(items)
    except ValueError as error:
        raise SystemExit(f"--planner: {error}") from None


def _strip_timing(document: dict[str, Any]) -> dict[str, Any]:
    clean = json.loads(json.dumps(document))
    clean.pop("planning_time", None)
    for phase in clean["phases"]:
        for candidate in phase["candidates"]:
            candidate.pop("solve_time", None)
    return clean


STAGES = {  # planner function -> stage name in the report (wall time of each call)
    "_solve_all": "candidates",
    "candidate_support_poses": "supports",
    "best_pose_sequence": "path checks",
    "support_poses": "vias",
}


@dataclass
class PlanRun:
    """One whole plan: wall time, the part spent in the candidate stage, the document."""

    wall: float  # load_task + plan_task [s]
    candidates: float  # planner._solve_all: every candidate (and the pool's start) [s]
    cpu: float  # CPU time of this process and the workers [s]: what load cannot inflate
    document: dict[str, Any]
    feasible: bool
    stages: dict[str, float] = field(default_factory=dict)  # wall per stage (STAGES) [s]


def plan_once(task: Path, workers: int) -> PlanRun:
    """Load and plan the task, timing the stages of `STAGES` apart (wall)."""
    stages: dict[str, float] = {}
    originals = {name: getattr(planner, name) for name in STAGES if hasattr(planner, name)}

    def timed(name: str, function: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                stage = STAGES[name]
                stages[stage] = stages.get(stage, 0.0) + time.perf_counter() - t0
        return call

    started = time.perf_counter()
    cpu_started = _cpu_seconds()
    for name, function in originals.items():
        setattr(planner, name, timed(name, function))
    try:
        loaded = load_task(task)
        try:
            document, _ = plan_task(loaded, workers=workers)
            feasible = True
        except InfeasiblePlanError as error:
            document, feasible = error.document, False
    finally:
        for name, function in originals.items():
            setattr(planner, name, function)
    wall = time.perf_counter() - started
    return PlanRun(wall, stages.get("candidates", 0.0), _cpu_seconds() - cpu_started, document,
                   feasible, stages)


def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children (the pool workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def export_revision(revision: str, directory: Path) -> Path:
    """The repository at `revision` (its tracked files), unpacked into `directory`."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", revision],
        capture_output=True, check=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(directory, filter="data")
    return directory


def plan_in_subprocess(code: Path, task: Path, workers: int, out: Path) -> PlanRun:
    """`plan_once` run by the planner code in `code` (first on PYTHONPATH), in a new process."""
    environment = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(code)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--plan-once", str(task), str(workers),
         str(out)],
        env=environment, cwd=str(code), check=True,
    )
    record = json.loads(out.read_text())
    if not Path(record["code"]).is_relative_to(code.resolve()):
        raise RuntimeError(f"the baseline ran {record['code']}, not the code in {code}")
    return PlanRun(record["wall"], record["candidates"], record["cpu"], record["document"],
                   record["feasible"], record.get("stages", {}))


def _plan_once_to_file(task: Path, workers: int, out: Path) -> None:
    """Entry point of `plan_in_subprocess` (``--plan-once``): which contactplan ran is
    recorded so that a baseline cannot silently fall back to the current code."""
    import contactplan

    run = plan_once(task, workers)
    out.write_text(json.dumps({
        "wall": run.wall, "candidates": run.candidates, "cpu": run.cpu, "feasible": run.feasible,
        "stages": run.stages,
        "document": run.document, "code": str(Path(contactplan.__file__).resolve()),
    }, default=float))


def same_candidates(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Every candidate's record equal (timings aside)."""
    return _strip_timing(a)["phases"] == _strip_timing(b)["phases"]


def plan_differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """The top-level fields in which two documents differ (timings aside, and the URDF path,
    which is displayed relative to the working directory): [] for the same candidates,
    sequence, support and via poses, path checks and costs."""
    a, b = _strip_timing(a), _strip_timing(b)
    return sorted(k for k in set(a) | set(b) if k != "robot_urdf" and a.get(k) != b.get(k))


def stage_line(run: PlanRun) -> str:
    """The stages' wall times of one run, and what is left (set-up, value iteration...)."""
    parts = [f"{name} {run.stages[name]:.2f}" for name in STAGES.values() if name in run.stages]
    rest = run.wall - sum(run.stages.values())
    return ", ".join(parts + [f"rest {rest:.2f}"]) + " s"


def candidate_time(document: dict[str, Any]) -> tuple[int, float]:
    """Number of candidates and the sum of their solve times (optimizer only) [s]."""
    candidates = [c for phase in document["phases"] for c in phase["candidates"]]
    return len(candidates), float(sum(c["solve_time"] for c in candidates))


def run_value_iteration(layers: int, nodes: int) -> tuple[float, float] | None:
    """Run bench_value_iteration.py; print its report; return the seconds of the planner's
    path (cost arrays + value iteration) and of `best_sequence` on the networkx graph."""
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
    planner_path = re.search(r"planner total \(pose_layers \+ VI\):\s+([\d.]+) ms", out.stdout)
    graph_path = re.search(r"best_sequence from the graph:\s+([\d.]+) ms", out.stdout)
    if not planner_path or not graph_path:
        return None
    return float(planner_path.group(1)) / 1e3, float(graph_path.group(1)) / 1e3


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


def report_baseline(revision: str, runs: dict[int, list[PlanRun]],
                    baseline: dict[int, list[PlanRun]]) -> None:
    """Baseline revision vs the current code, best runs per worker count."""
    print(f"\nbaseline: the code of {revision}, the task file as it is, interleaved with the "
          "runs above")
    print(
        f"{'workers':>7} {'baseline s':>11} {'current s':>10} {'speed-up':>9} "
        f"{'baseline CPU s':>15} {'current CPU s':>14} {'CPU ratio':>10}"
    )
    for workers in runs:
        old = min(baseline[workers], key=lambda r: r.wall)
        new = min(runs[workers], key=lambda r: r.wall)
        print(
            f"{workers:7d} {old.wall:11.2f} {new.wall:10.2f} {old.wall / new.wall:8.2f}x "
            f"{old.cpu:15.2f} {new.cpu:14.2f} {old.cpu / new.cpu:9.2f}x"
        )
    for workers in runs:
        old = min(baseline[workers], key=lambda r: r.wall)
        new = min(runs[workers], key=lambda r: r.wall)
        print(f"  {workers} workers, stages (wall): baseline {stage_line(old)}")
        print(f"  {workers} workers, stages (wall): current  {stage_line(new)}")
    first = runs[next(iter(runs))][0].document
    old_first = baseline[next(iter(baseline))][0].document
    print(
        f"same plan as the baseline (every field, timings aside): "
        f"{plan_differences(first, old_first) or True}; "
        f"same candidates (every record, timings aside): "
        f"{same_candidates(first, old_first)}; same sequence: "
        f"{first.get('sequence') == old_first.get('sequence')} "
        f"(total cost {first.get('total_cost')} vs {old_first.get('total_cost')})"
    )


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
    parser.add_argument(
        "--planner",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="plan with this `planner:` setting of the task file changed, e.g. "
        "warm_start=false (repeatable; a temporary copy; `--baseline` plans the task as it is)",
    )
    parser.add_argument("--skip-plan", action="store_true")
    parser.add_argument("--skip-value-iteration", action="store_true")
    parser.add_argument("--profile", action="store_true", help="cProfile one serial plan")
    parser.add_argument("--top", type=int, default=20)
    parser.add_argument(
        "--baseline",
        metavar="REV",
        default=None,
        help="also plan with the code of git revision (or directory) REV, and compare",
    )
    parser.add_argument("--plan-once", nargs=3, metavar=("TASK", "WORKERS", "OUT"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.plan_once:
        task, workers, out = args.plan_once
        _plan_once_to_file(Path(task), int(workers), Path(out))
        return
    with tempfile.TemporaryDirectory() as directory:
        task = args.task or default_task()
        args.reference_task = task.stem == "car_egress"
        settings = planner_settings(args.planner)
        args.baseline_task = with_samples(task, args.samples, Path(directory))
        run(args, with_samples(task, args.samples, Path(directory), settings))


def run(args: argparse.Namespace, task: Path) -> None:
    blas = {k: os.environ.get(k, "unset") for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
        + ", ".join(f"{k}={v}" for k, v in blas.items())
    )

    if not args.skip_plan:
        runs: dict[int, list[PlanRun]] = {w: [] for w in args.workers}
        baseline: dict[int, list[PlanRun]] = {w: [] for w in args.workers}
        reference: dict[str, Any] | None = None
        same = True
        scratch = Path(tempfile.mkdtemp(prefix="bench_plan_"))
        code = None
        if args.baseline and (Path(args.baseline) / "contactplan").is_dir():
            code = Path(args.baseline).resolve()
        elif args.baseline:
            code = export_revision(args.baseline, scratch / "code")
        for _ in range(args.repeat):
            for workers in args.workers:
                result = plan_once(task, workers)
                runs[workers].append(result)
                clean = _strip_timing(result.document)
                reference = reference or clean
                same &= clean == reference
                if code is not None:
                    out = scratch / f"baseline_{workers}.json"
                    baseline[workers].append(plan_in_subprocess(code, args.baseline_task,
                                                                workers, out))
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
            print(f"        stages (wall): {stage_line(b)}")
        if 1 in best and 2 in best:
            print(
                f"speed-up 1 -> 2 workers (best runs): whole plan "
                f"{best[1].wall / best[2].wall:.2f}x, candidate stage "
                f"{best[1].candidates / best[2].candidates:.2f}x"
            )
        print(f"every plan equal to the first (timings aside): {same}")
        if code is not None:
            report_baseline(args.baseline, runs, baseline)
        shutil.rmtree(scratch, ignore_errors=True)
        if 2 in best and args.reference_task:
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
        planner_path, graph_path = seconds
        verdict = "met" if planner_path <= VALUE_ITERATION_TARGET else "MISSED"
        print(
            f"target value iteration <= {VALUE_ITERATION_TARGET:.0f} s, as the planner runs it "
            f"(pose_layers + sweeps): {verdict} ({planner_path:.3f} s; from a networkx graph: "
            f"{graph_path:.3f} s)"
        )
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
