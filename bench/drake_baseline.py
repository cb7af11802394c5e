"""Drake + SNOPT baseline: the NLP of `slsqp_baseline.SlsqpBaseline`, solved by SNOPT.

SNOPT is a sparse SQP method (the one Drake's `InverseKinematics` uses): a second general-NLP
reference next to SLSQP, and the one robotics papers usually compare with. It gets exactly
the SLSQP baseline's problem (same variables x, same start, same objective `pose_cost_terms`,
same contact and base-equilibrium equalities, same force boxes and in-rectangle rows, joint
limits as bounds) through a `pydrake.solvers.MathematicalProgram`:

- the objective, the equalities and the in-rectangle rows are Python callables that pydrake
  evaluates on AutoDiffXd; each maps the incoming derivatives through the baseline's own
  analytic Jacobian (`ExtractValue`/`ExtractGradient`/`InitializeAutoDiff`, vectorized, so
  no per-element AutoDiffXd is built in Python). Finite differences or pydrake's own
  autodiff through pinocchio are not available here: pinocchio is not templated on
  AutoDiffXd from Python;
- the force boxes are linear and constant, so they go in as one `AddLinearConstraint`:
  SNOPT keeps linear rows satisfied at every iterate and differentiates them for free.
  Mathematically the same NLP; SLSQP linearizes them exactly too;
- the equality Jacobian's sparsity (contact rows do not depend on the forces) is declared,
  so SNOPT's sparse factorization sees only the structural nonzeros.

Major iterations are read from SNOPT's print file (pydrake's solver details carry only the
exit code); writing that file is part of the timed solve.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from slsqp_baseline import BaselineResult, SlsqpBaseline

from contactplan.plan.problem import PoseProblem

Evaluation = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # x -> (value, Jacobian)

# SNOPT exit codes (snopt 7.4 manual, section 8.6) that mean a solution was found
_SUCCESS_INFO = {1}
_MAJOR = re.compile(r"No\. of major iterations\s+(\d+)")
_MINOR = re.compile(r"No\. of iterations\s+(\d+)")


def drake_available() -> str | None:
    """None when pydrake with a usable SNOPT is importable here, else why not."""
    try:
        from pydrake.solvers import SnoptSolver
    except ImportError:
        return "not installed (pip install drake)"
    solver = SnoptSolver()
    if not solver.available():
        return "pydrake installed, but built without SNOPT"
    if not solver.enabled():
        return "pydrake's SNOPT is disabled (DRAKE_SNOPT_SOLVER_ENABLED=0)"
    return None


def _drake_callable(evaluate: Evaluation) -> Callable[[np.ndarray], np.ndarray]:
    """A vector function for `AddConstraint`, on float or AutoDiffXd arrays."""
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

    def wrapped(z: np.ndarray) -> np.ndarray:
        if z.dtype != object:
            return evaluate(np.asarray(z, dtype=float))[0]
        value, jac = evaluate(ExtractValue(z).ravel())
        return InitializeAutoDiff(value, jac @ ExtractGradient(z)).ravel()

    return wrapped


def _drake_scalar(evaluate: Evaluation) -> Callable[[np.ndarray], object]:
    """A scalar function for `AddCost`, on float or AutoDiffXd arrays."""
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue

    def wrapped(z: np.ndarray) -> object:
        if z.dtype != object:
            return float(evaluate(np.asarray(z, dtype=float))[0][0])
        value, jac = evaluate(ExtractValue(z).ravel())
        return AutoDiffXd(float(value[0]), (jac @ ExtractGradient(z)).ravel())

    return wrapped


def _pattern(mask: np.ndarray) -> list[tuple[int, int]]:
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(mask), strict=True)]


class SnoptBaseline:
    """SNOPT (through pydrake) on the pose NLP that an `SlsqpBaseline` defines."""

    def __init__(
        self,
        nlp: SlsqpBaseline,
        tolerance: float = 1e-6,
        count_iterations: bool = True,
        options: dict[str, float | int | str] | None = None,
    ) -> None:
        """tolerance: SNOPT's major feasibility and optimality tolerances (its defaults).

        count_iterations writes SNOPT's print file to read the major iterations from it.
        options: more SNOPT options by name, e.g. {"Hessian full memory": ...}.
        """
        self.nlp = nlp
        self.tolerance = tolerance
        self.count_iterations = count_iterations
        self.options = dict(options or {})
        self._directory = tempfile.mkdtemp(prefix="snopt-")
        self.last_message = ""
        self.minor_iterations = -1

    def solve(self, problem: PoseProblem) -> BaselineResult:
        from pydrake.solvers import (
            CommonSolverOption,
            MathematicalProgram,
            SnoptSolver,
            SolverOptions,
        )

        started, cpu = time.perf_counter(), time.process_time()
        nlp = self.nlp
        nlp.evaluations = 0
        robot, n_q = nlp.robot, nlp.n_q()
        x0 = nlp.initial(problem)
        n_x = x0.size
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(n_x, "x")

        def cost(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return np.array([nlp._cost(problem, y)]), nlp._cost_gradient(problem, y)[None]

        prog.AddCost(_drake_scalar(cost), vars=x)

        n_eq = nlp._equalities(problem, x0)[0].size
        equalities = prog.AddConstraint(
            _drake_callable(lambda y: nlp._equalities(problem, y)),
            np.zeros(n_eq),
            np.zeros(n_eq),
            vars=x,
        )
        mask = np.ones((n_eq, n_x), dtype=bool)
        mask[: n_eq - 6, n_q:] = False  # contact rows: pose only; the last 6 are the base rows
        equalities.evaluator().SetGradientSparsityPattern(_pattern(mask))

        n_rect = nlp.rectangles(problem, x0)[0].size
        if n_rect:
            rectangles = prog.AddConstraint(
                _drake_callable(lambda y: nlp.rectangles(problem, y)),
                np.zeros(n_rect),
                np.full(n_rect, np.inf),
                vars=x,
            )
            rect_mask = np.zeros((n_rect, n_x), dtype=bool)
            rect_mask[:, :n_q] = True
            rectangles.evaluator().SetGradientSparsityPattern(_pattern(rect_mask))

        a, b = nlp.force_box(problem)  # A x + b >= 0, only the force columns are nonzero
        prog.AddLinearConstraint(a[:, n_q:], -b, np.full(b.size, np.inf), x[n_q:])
        prog.AddBoundingBoxConstraint(robot.q_min, robot.q_max, x[6:n_q])

        solver = SnoptSolver()
        options = SolverOptions()
        for name in ("Major feasibility tolerance", "Major optimality tolerance"):
            options.SetOption(solver.solver_id(), name, self.tolerance)
        for name, value in self.options.items():
            options.SetOption(solver.solver_id(), name, value)
        print_file = Path(self._directory) / "snopt.out"
        if self.count_iterations:
            print_file.unlink(missing_ok=True)
            options.SetOption(CommonSolverOption.kPrintFileName, str(print_file))
        result = solver.Solve(prog, x0, options)
        info = int(result.get_solver_details().info)
        major = -1
        if self.count_iterations:
            text = print_file.read_text(errors="replace")
            found = _MAJOR.findall(text)
            minor = _MINOR.findall(text)
            major = int(found[-1]) if found else -1
            self.minor_iterations = int(minor[-1]) if minor else -1
        elapsed = (time.perf_counter() - started, time.process_time() - cpu)
        self.last_message = f"SNOPT info {info}"
        solution = np.asarray(result.GetSolution(x), dtype=float)
        return nlp.result(
            problem,
            solution,
            major,
            bool(result.is_success()) and info in _SUCCESS_INFO,
            self.last_message,
            elapsed,
        )

    def close(self) -> None:
        """Remove the print-file directory."""
        for path in Path(self._directory).glob("*"):
            path.unlink()
        os.rmdir(self._directory)
