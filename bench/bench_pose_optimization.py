"""Benchmark: one pose optimization, our sequential QP vs a general NLP (SLSQP), same problems.

Run ``python bench/bench_pose_optimization.py [TASK] [--count N] [--phase NAME|all]``.
TASK defaults to ``tasks/car_egress.yaml`` when it exists, else the squat test task. The
problems are the candidates of the phase with the most candidates (or of ``--phase``), the
first N with ``--count``. Each is solved by ``PostureOptimizer.solve`` and by
``bench/slsqp_baseline.py`` from the same nominal pose, alternately, in the same process;
both final poses go through the planner's own ``judge`` (LP forces) and through an
independent pinocchio oracle on each solver's own forces. Prints median and p90 time,
median iterations, worst contact error and base residuals, feasible and accurate fractions
(accurate: contacts < 1 mm and own-force base residual < 1e-2 N), and ours/SLSQP ratios.
Drake + SNOPT is compared too when ``pydrake`` is importable. ``--profile`` prints where our
optimizer spends its time. Timings are reported, not asserted.

BLAS threads default to 1 (``OPENBLAS_NUM_THREADS`` etc., set before numpy loads): SLSQP's
dense linear algebra would otherwise start OpenBLAS threads that keep spinning after it
returns and, on a 2-core machine, slow it and the next solve of ours 2-5x (measured; our
optimizer alone is not affected). Export the variables to override. ``--samples N`` solves a
temporary copy of the task whose sampled regions draw N points each.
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
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402
import placo  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_plan import default_task, with_samples  # noqa: E402
from slsqp_baseline import (  # noqa: E402
    SlsqpBaseline,
    drake_available,
    independent_base_residual,
    solve_with_snopt,
)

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

    time: float
    iterations: int
    contact_error: float  # m, by forward kinematics
    judge_residual: float  # L1 base residual of the planner's LP forces [N, N m]
    own_residual: float  # max base residual of the solver's own forces, pinocchio oracle
    feasible: bool  # no violation in `judge`
    converged: bool  # the solver's own flag
    cost: float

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
    time: float,
    iterations: int,
    converged: bool,
) -> Solve:
    verdict = judge(ctx, problem, q)
    own = independent_base_residual(ctx.loaded.urdf_path, q, _frames(problem), forces)
    cost = float(sum(pose_cost_terms(ctx.optimizer, problem, q, forces).values()))
    return Solve(
        time,
        iterations,
        float(max(verdict["errors"], default=0.0)),
        float(verdict["solution"].residual),
        own,
        not verdict["violations"],
        converged,
        cost,
    )


def solve_ours(ctx: Context, problem: PoseProblem) -> Solve:
    r = ctx.optimizer.solve(problem)
    return _judged(ctx, problem, r.q, r.forces, r.solve_time, r.iterations, r.converged)


def solve_baseline(
    ctx: Context, baseline: SlsqpBaseline, problem: PoseProblem, snopt: bool = False
) -> Solve:
    r = solve_with_snopt(baseline, problem) if snopt else baseline.solve(problem)
    return _judged(ctx, problem, r.q, r.forces, r.solve_time, r.iterations, r.success)


def summary(name: str, solves: list[Solve]) -> dict[str, float]:
    times = np.array([s.time for s in solves]) * 1e3
    iterations = [s.iterations for s in solves if s.iterations >= 0]
    row = {
        "median_ms": float(np.median(times)),
        "p90_ms": float(np.percentile(times, 90)),
        "iterations": float(np.median(iterations)) if iterations else float("nan"),
        "contact_mm": max(s.contact_error for s in solves) * 1e3,
        "judge_N": max(s.judge_residual for s in solves),
        "own_N": max(s.own_residual for s in solves),
        "feasible": float(np.mean([s.feasible for s in solves])),
        "accurate": float(np.mean([s.accurate for s in solves])),
        "converged": float(np.mean([s.converged for s in solves])),
    }
    print(
        f"{name:<8} {row['median_ms']:9.1f} {row['p90_ms']:8.1f} {row['iterations']:7.1f} "
        f"{row['contact_mm']:10.2e} {row['judge_N']:10.2e} {row['own_N']:10.2e} "
        f"{row['feasible']:8.2f} {row['accurate']:8.2f} {row['converged']:9.2f}"
    )
    return row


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
    parser.add_argument("--profile", action="store_true", help="cProfile our optimizer")
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    task = args.task or default_task()
    load_start = os.getloadavg()[0]

    with tempfile.TemporaryDirectory() as directory:
        loaded = load_task(with_samples(task, args.samples, Path(directory)))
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

    solve_ours(ctx, problems[0])  # warm-up: lazy imports and caches are not the solver
    solve_baseline(ctx, baseline, problems[0])
    ours: list[Solve] = []
    theirs: list[Solve] = []
    for problem in problems:
        for _ in range(args.repeat):
            ours.append(solve_ours(ctx, problem))
            theirs.append(solve_baseline(ctx, baseline, problem))
    print(
        f"\n{'solver':<8} {'median ms':>9} {'p90 ms':>8} {'iters':>7} {'contact mm':>10} "
        f"{'judge N':>10} {'own N':>10} {'feasible':>8} {'accurate':>8} {'converged':>9}"
    )
    a = summary("ours", ours)
    b = summary("SLSQP", theirs)
    costs = np.array(
        [(o.cost - t.cost) / max(abs(t.cost), 1e-12) for o, t in zip(ours, theirs, strict=True)]
    )
    print(
        f"\nours / SLSQP: median time {a['median_ms'] / b['median_ms']:.3f}, "
        f"p90 time {a['p90_ms'] / b['p90_ms']:.3f}, "
        f"median iterations {a['iterations'] / b['iterations']:.3f}; "
        f"pose cost (ours - SLSQP) / SLSQP: median {np.median(costs):+.2e}, "
        f"worst {costs[np.argmax(np.abs(costs))]:+.2e}"
    )
    meets = (
        a["median_ms"] <= TIME_TARGET * 1e3
        and a["contact_mm"] < CONTACT_TARGET * 1e3
        and a["own_N"] < RESIDUAL_TARGET
    )
    print(
        f"target median <= {TIME_TARGET * 1e3:.0f} ms at contacts < 1 mm and base residual "
        f"< 1e-2 N: {'met' if meets else 'MISSED'}"
    )

    why = drake_available()
    if why is None:
        snopt = [solve_baseline(ctx, baseline, p, snopt=True) for p in problems]
        print("\nDrake + SNOPT (same NLP):")
        c = summary("SNOPT", snopt)
        print(f"ours / SNOPT: median time {a['median_ms'] / c['median_ms']:.3f}")
    else:
        print(f"\nDrake + SNOPT: {why}")
    print(
        f"load average (1 min) at start {load_start:.2f}, at end {os.getloadavg()[0]:.2f} "
        f"on {os.cpu_count()} cores"
    )
    if args.profile:
        profile_ours(ctx, problems, args.top)


if __name__ == "__main__":
    main()
