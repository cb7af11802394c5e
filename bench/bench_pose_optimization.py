"""Benchmark: one pose optimization, our sequential QP vs general NLPs (SLSQP, SNOPT).

Run ``python bench/bench_pose_optimization.py [TASK] [--count N] [--phase NAME|all]``.
TASK defaults to ``tasks/car_egress.yaml`` when it exists, else the squat test task. The
problems are the candidates of the phase with the most candidates (or of ``--phase``), the
first N with ``--count``. Each is solved by ``PostureOptimizer.solve``, by
``bench/slsqp_baseline.py`` (scipy SLSQP) and, when pydrake with SNOPT is importable (the
optional ``bench`` extra, ``pip install drake``), by ``bench/drake_baseline.py`` (the same
NLP handed to SNOPT through Drake's MathematicalProgram), from the same nominal pose,
interleaved problem by problem in the same process. Every final pose goes through the
planner's own ``judge`` (LP forces) and through an independent pinocchio oracle on each
solver's own forces. Prints median and p90 wall time, median CPU time, median iterations
(ours: QPs; SLSQP: its iterations; SNOPT: major iterations), worst contact error and base
residuals, feasible and accurate fractions (accurate: contacts < 1 mm and own-force base
residual < 1e-2 N), the solvers' exit messages, and the ratios ours/SLSQP and ours/SNOPT.
``--profile`` prints where our optimizer spends its time. Timings are reported, not
asserted. On a shared machine compare CPU times: wall times stretch with the load.

BLAS threads default to 1 (``OPENBLAS_NUM_THREADS`` etc., set before numpy loads): SLSQP's
dense linear algebra would otherwise start OpenBLAS threads that keep spinning after it
returns and, on a 2-core machine, slow it and the next solve of ours 2-5x (measured; our
optimizer alone is not affected). Export the variables to override. ``--samples N`` solves a
temporary copy of the task whose sampled regions draw N points each; ``--planner KEY=VALUE``
one whose ``planner:`` setting KEY is VALUE (the car egress pins the optimizer its run was
validated with; ``--planner exact_hinges=true --planner cost_tolerance=1e-6`` measures the
engine's defaults on its poses).
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import pstats  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402
import placo  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_plan import default_task, planner_settings, with_samples  # noqa: E402
from drake_baseline import SnoptBaseline, drake_available  # noqa: E402
from slsqp_baseline import BaselineResult, SlsqpBaseline, independent_base_residual  # noqa: E402

from contactplan.plan import posture  # noqa: E402
from contactplan.plan.candidates import nominal_configurations, phase_candidates  # noqa: E402
from contactplan.plan.evaluate import Context, build_problem, judge  # noqa: E402
from contactplan.plan.posture import pose_cost_terms  # noqa: E402
from contactplan.plan.problem import PoseProblem  # noqa: E402
from contactplan.spec.project import load_task  # noqa: E402

CONTACT_TARGET = 1e-3  # m
RESIDUAL_TARGET = 1e-2  # N
TIME_TARGET = 0.020  # s, median single pose


@dataclass
class Solve:
    """One solve, judged."""

    time: float  # wall [s], the solver's own measure
    cpu: float  # process CPU time of the same span [s]
    iterations: int  # ours: QP iterations; SLSQP: its iterations; SNOPT: major iterations
    contact_error: float  # m, by forward kinematics
    judge_residual: float  # L1 base residual of the planner's LP forces [N, N m]
    own_residual: float  # max base residual of the solver's own forces, pinocchio oracle
    feasible: bool  # no violation in `judge`
    converged: bool  # the solver's own flag
    cost: float
    message: str  # the solver's exit message (SNOPT: its exit code)

    @property
    def accurate(self) -> bool:
        return self.contact_error < CONTACT_TARGET and self.own_residual < RESIDUAL_TARGET


def select_problems(ctx: Context, phase: str | None, count: int | None) -> list[PoseProblem]:
    """Candidates of the phase with the most (or the named phase, or all), the first N."""
    loaded = ctx.loaded
    nominals = nominal_configurations(loaded, ctx.robot)
    per_phase = [
        phase_candidates(loaded, ctx.env, p, nominals[p]) for p in range(len(loaded.task.phases))
    ]
    names = [p.name for p in loaded.task.phases]
    if phase == "all":
        descriptors = [d for ds in per_phase for d in ds]
    elif phase is not None:
        if phase not in names:
            raise SystemExit(f"no phase '{phase}' in {loaded.task_path} (phases: {names})")
        descriptors = per_phase[names.index(phase)]
    else:
        descriptors = max(per_phase, key=len)
    if count is not None:
        descriptors = descriptors[:count]
    return [build_problem(ctx, d, {}) for d in descriptors]


def _frames(problem: PoseProblem) -> list[str]:
    return [f for c in problem.contacts for f in c.force_frames]


def _judged(
    ctx: Context,
    problem: PoseProblem,
    q: np.ndarray,
    forces: np.ndarray,
    times: tuple[float, float],
    iterations: int,
    converged: bool,
    message: str,
) -> Solve:
    verdict = judge(ctx, problem, q)
    own = independent_base_residual(ctx.loaded.urdf_path, q, _frames(problem), forces)
    cost = float(sum(pose_cost_terms(ctx.optimizer, problem, q, forces).values()))
    return Solve(
        times[0],
        times[1],
        iterations,
        float(max(verdict["errors"], default=0.0)),
        float(verdict["solution"].residual),
        own,
        not verdict["violations"],
        converged,
        cost,
        message,
    )


def solve_ours(ctx: Context, problem: PoseProblem) -> Solve:
    cpu = time.process_time()
    r = ctx.optimizer.solve(problem)
    cpu = time.process_time() - cpu
    message = "converged" if r.converged else "not converged"
    times = (r.solve_time, cpu)
    return _judged(ctx, problem, r.q, r.forces, times, r.iterations, r.converged, message)


def solve_baseline(
    ctx: Context, solve: Callable[[PoseProblem], BaselineResult], problem: PoseProblem
) -> Solve:
    """SLSQP's or SNOPT's solve (`SlsqpBaseline.solve`, `SnoptBaseline.solve`), judged."""
    r = solve(problem)
    times = (r.solve_time, r.cpu_time)
    return _judged(ctx, problem, r.q, r.forces, times, r.iterations, r.success, r.message)


HEADER = (
    f"{'solver':<8} {'median ms':>9} {'p90 ms':>8} {'cpu ms':>8} {'iters':>7} "
    f"{'contact mm':>10} {'judge N':>10} {'own N':>10} {'feasible':>8} {'accurate':>8} "
    f"{'converged':>9}"
)


def summary(name: str, solves: list[Solve]) -> dict[str, float]:
    """One row of the table; cpu ms is the median process CPU time per solve."""
    times = np.array([s.time for s in solves]) * 1e3
    iterations = [s.iterations for s in solves if s.iterations >= 0]
    row = {
        "median_ms": float(np.median(times)),
        "p90_ms": float(np.percentile(times, 90)),
        "cpu_ms": float(np.median([s.cpu for s in solves])) * 1e3,
        "iterations": float(np.median(iterations)) if iterations else float("nan"),
        "contact_mm": max(s.contact_error for s in solves) * 1e3,
        "judge_N": max(s.judge_residual for s in solves),
        "own_N": max(s.own_residual for s in solves),
        "feasible": float(np.mean([s.feasible for s in solves])),
        "accurate": float(np.mean([s.accurate for s in solves])),
        "converged": float(np.mean([s.converged for s in solves])),
    }
    print(
        f"{name:<8} {row['median_ms']:9.1f} {row['p90_ms']:8.1f} {row['cpu_ms']:8.1f} "
        f"{row['iterations']:7.1f} {row['contact_mm']:10.2e} {row['judge_N']:10.2e} "
        f"{row['own_N']:10.2e} {row['feasible']:8.2f} {row['accurate']:8.2f} "
        f"{row['converged']:9.2f}"
    )
    return row


def _ratio(a: dict[str, float], b: dict[str, float], key: str) -> float:
    return a[key] / b[key] if b[key] != 0 else float("nan")


def ratios(
    name: str, a: dict[str, float], b: dict[str, float], ours: list[Solve], theirs: list[Solve]
) -> None:
    """ours / theirs for time, iterations and the worst constraint violations; cost gap."""
    costs = np.array(
        [(o.cost - t.cost) / max(abs(t.cost), 1e-12) for o, t in zip(ours, theirs, strict=True)]
    )
    both = [o.feasible and t.feasible for o, t in zip(ours, theirs, strict=True)]
    print(
        f"ours / {name}: median time {_ratio(a, b, 'median_ms'):.3f}, "
        f"p90 time {_ratio(a, b, 'p90_ms'):.3f}, cpu {_ratio(a, b, 'cpu_ms'):.3f}, "
        f"median iterations {_ratio(a, b, 'iterations'):.3f}, "
        f"worst contact error {_ratio(a, b, 'contact_mm'):.2e}, "
        f"worst own base residual {_ratio(a, b, 'own_N'):.2e}, "
        f"feasible {a['feasible']:.2f} / {b['feasible']:.2f}"
    )
    print(
        f"  pose cost (ours - {name}) / {name}: median {np.median(costs):+.2e}, "
        f"worst {costs[np.argmax(np.abs(costs))]:+.2e}; "
        f"where both feasible ({sum(both)}): "
        + (f"median {np.median(costs[both]):+.2e}" if any(both) else "-")
    )


class _ProfiledProblem(placo.Problem):
    """placo.Problem whose calls cProfile can see (Boost.Python calls are not profiled)."""

    def add_constraint(self, constraint):  # noqa: ANN001, ANN201
        return super().add_constraint(constraint)

    def solve(self):  # noqa: ANN201
        return super().solve()


def profile_ours(ctx: Context, problems: list[PoseProblem], top: int) -> None:
    """cProfile of our optimizer alone over the problems: where the time goes."""
    profiler = cProfile.Profile()
    original = posture.placo
    posture.placo = SimpleNamespace(Problem=_ProfiledProblem, Expression=placo.Expression)
    try:
        profiler.enable()
        for problem in problems:
            ctx.optimizer.solve(problem)
        profiler.disable()
    finally:
        posture.placo = original
    for key in ("tottime", "cumulative"):
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).strip_dirs().sort_stats(key).print_stats(top)
        lines = out.getvalue().splitlines()
        start = next(i for i, line in enumerate(lines) if "ncalls" in line)
        print(f"\nour optimizer, top {top} by {key} ({len(problems)} solves):")
        print("\n".join(lines[start : start + top + 1]))


def _option(text: str) -> tuple[str, float | int | str]:
    """'NAME=VALUE' -> (NAME, int, float or str VALUE) for `SolverOptions.SetOption`."""
    name, _, value = text.partition("=")
    for kind in (int, float):
        try:
            return name.strip(), kind(value)
        except ValueError:
            pass
    return name.strip(), value.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", type=Path, nargs="?", default=None)
    parser.add_argument("--count", type=int, default=None, help="first N candidates only")
    parser.add_argument("--phase", default=None, help="phase name, or 'all' (default: largest)")
    parser.add_argument("--repeat", type=int, default=1, help="solves of each problem")
    parser.add_argument("--ftol", type=float, default=1e-6, help="SLSQP ftol")
    parser.add_argument(
        "--fd-gradient", action="store_true", help="SLSQP objective gradient by finite differences"
    )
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
        help="solve with this `planner:` setting of the task file changed, e.g. "
        "exact_hinges=true (repeatable; a temporary copy)",
    )
    parser.add_argument(
        "--snopt-tol", type=float, default=1e-6, help="SNOPT major feasibility/optimality tol"
    )
    parser.add_argument(
        "--snopt-option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra SNOPT option, e.g. 'Verify level=-1' (repeatable)",
    )
    parser.add_argument("--no-snopt", action="store_true", help="skip Drake + SNOPT")
    parser.add_argument("--profile", action="store_true", help="cProfile our optimizer")
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    task = args.task or default_task()
    load_start = os.getloadavg()[0]

    with tempfile.TemporaryDirectory() as directory:
        loaded = load_task(with_samples(task, args.samples, Path(directory),
                                        planner_settings(args.planner)))
    ctx = Context.from_task(loaded)
    problems = select_problems(ctx, args.phase, args.count)
    if not problems:
        raise SystemExit("no problems selected")
    baseline = SlsqpBaseline(
        ctx.optimizer, ftol=args.ftol, gradient="fd" if args.fd_gradient else "analytic"
    )
    check = baseline.check_derivatives(problems[0])
    phases = sorted({p.phase for p in problems})
    print(
        f"task {task.name}: {len(problems)} problems from {', '.join(phases)}, "
        f"x {args.repeat}; {len(baseline.initial(problems[0]))} NLP variables; "
        f"BLAS threads {os.environ['OPENBLAS_NUM_THREADS']}"
    )
    print(
        "SLSQP derivatives vs finite differences (relative): "
        + ", ".join(f"{k} {v:.1e}" for k, v in check.items())
    )

    why = drake_available() if not args.no_snopt else "skipped (--no-snopt)"
    snopt = None
    if why is None:
        snopt = SnoptBaseline(
            SlsqpBaseline(ctx.optimizer, gradient="fd" if args.fd_gradient else "analytic"),
            tolerance=args.snopt_tol,
            options=dict(_option(o) for o in args.snopt_option),
        )
    solvers: dict[str, Callable[[PoseProblem], Solve]] = {
        "ours": lambda p: solve_ours(ctx, p),
        "SLSQP": lambda p: solve_baseline(ctx, baseline.solve, p),
    }
    if snopt is not None:
        solvers["SNOPT"] = lambda p: solve_baseline(ctx, snopt.solve, p)
    for solve in solvers.values():  # warm-up: lazy imports and caches are not the solver
        solve(problems[0])
    results: dict[str, list[Solve]] = {name: [] for name in solvers}
    for problem in problems:  # interleaved, so that load changes hit every solver alike
        for _ in range(args.repeat):
            for name, solve in solvers.items():
                results[name].append(solve(problem))
    print(f"\n{HEADER}")
    rows = {name: summary(name, solves) for name, solves in results.items()}
    for name, solves in results.items():
        exits = Counter(s.message for s in solves)
        print(f"  {name} exits: " + ", ".join(f"{m} x{k}" for m, k in exits.most_common()))
    print()
    for name in rows:
        if name != "ours":
            ratios(name, rows["ours"], rows[name], results["ours"], results[name])
    a = rows["ours"]
    meets = (
        a["median_ms"] <= TIME_TARGET * 1e3
        and a["contact_mm"] < CONTACT_TARGET * 1e3
        and a["own_N"] < RESIDUAL_TARGET
    )
    print(
        f"target median <= {TIME_TARGET * 1e3:.0f} ms at contacts < 1 mm and base residual "
        f"< 1e-2 N: {'met' if meets else 'MISSED'}"
    )
    if snopt is None:
        print(f"Drake + SNOPT: {why}")
    else:
        snopt.close()
    print(
        f"load average (1 min) at start {load_start:.2f}, at end {os.getloadavg()[0]:.2f} "
        f"on {os.cpu_count()} cores"
    )
    if args.profile:
        profile_ours(ctx, problems, args.top)


if __name__ == "__main__":
    main()
