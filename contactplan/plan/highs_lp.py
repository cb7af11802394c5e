"""The force LPs handed to HiGHS as `scipy.optimize.linprog(method="highs")` hands them, minus
its per-call Python.

Every judged pose solves two small LPs (`forces.min_torque_ratio`), ~900 per plan, and
`linprog` spends about two thirds of each call outside HiGHS: validating and converting the
inputs, a sparse matrix object, checking each option against HiGHS's option table, the
marginals of every bound. The model and options are fixed here, so this module passes HiGHS
the same model (the cleaned arrays, the stacked constraint matrix in CSC with its nonzeros in
column order, infinities as `kHighsInf`) with the same options (built once per process), a
fresh solver per LP, and applies scipy's own status mapping and result check: the same
status, message and x to the bit (`tests/test_highs_lp.py` compares both on the planner's LPs
and on random ones). It uses scipy's bundled HiGHS (`scipy.optimize._highspy`, a private
module): `solve` falls back to `linprog` when that is missing or an input is unusual
(non-finite values, which `linprog` rejects with its own error).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult, linprog

try:  # scipy's private HiGHS bindings: the plain `linprog` path when they move
    from scipy.optimize._highspy import _core as _h
    from scipy.optimize._linprog_highs import _highs_to_scipy_status_message
    from scipy.optimize._linprog_util import _check_result
except ImportError:  # pragma: no cover - depends on the scipy version
    _h = None

TOL = 1e-9  # linprog's default `tol` (its result check uses sqrt(tol) * 10)


@functools.cache
def _options(presolve: bool) -> Any:
    """The HiGHS options `linprog(method="highs", options={"presolve": presolve})` sets: those
    of `_linprog_highs` that are not None (its `sense` and `solver` are skipped)."""
    options = _h.HighsOptions()
    options.presolve = "on" if presolve else "off"
    options.highs_debug_level = _h.HighsDebugLevel.kHighsDebugLevelNone
    options.log_to_console = False
    options.output_flag = False
    options.simplex_strategy = _h.simplex_constants.SimplexStrategy.kSimplexStrategyDual
    return options


def _finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.isfinite(a).all()) for a in arrays)


def solve(c: np.ndarray, a_ub: np.ndarray, b_ub: np.ndarray, a_eq: np.ndarray,
          b_eq: np.ndarray, bounds: list[tuple[float | None, float | None]],
          presolve: bool = False) -> OptimizeResult:
    """`linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds,
    method="highs", options={"presolve": presolve})`: its `status`, `message` and `x`
    (dense float arrays in, one (lower, upper) pair per variable, None for no bound)."""
    c = np.asarray(c, dtype=np.float64)
    a_ub, b_ub = np.asarray(a_ub, dtype=np.float64), np.asarray(b_ub, dtype=np.float64)
    a_eq, b_eq = np.asarray(a_eq, dtype=np.float64), np.asarray(b_eq, dtype=np.float64)
    n = len(c)
    plain = (_h is None or c.ndim != 1 or a_ub.ndim != 2 or a_eq.ndim != 2 or n == 0
             or a_ub.shape[1] != n or a_eq.shape[1] != n or b_ub.shape != (len(a_ub),)
             or b_eq.shape != (len(a_eq),) or len(bounds) != n
             or not _finite(c, a_ub, b_ub, a_eq, b_eq))
    if plain:
        return linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds,
                       method="highs", options={"presolve": presolve})
    # `_clean_bounds`: None (nan) -> -inf below, +inf above
    clean = np.array(bounds, dtype=float)
    clean[np.isnan(clean[:, 0]), 0] = -np.inf
    clean[np.isnan(clean[:, 1]), 1] = np.inf
    lb, ub = clean.T.copy()
    # `_linprog_highs`: lhs <= A x <= rhs with the equalities as lhs = rhs, inf -> kHighsInf
    lhs = np.concatenate((-np.ones_like(b_ub) * np.inf, b_eq))
    rhs = np.concatenate((b_ub, b_eq))
    for x in (rhs, lhs, lb, ub):
        infinite = np.isinf(x)
        x[infinite] = np.sign(x[infinite]) * _h.kHighsInf
    # `csc_array(np.vstack((A_ub, A_eq)))`: the nonzeros column by column, rows ascending
    by_column = np.vstack((a_ub, a_eq)).T
    nonzero = by_column != 0
    data = by_column[nonzero]
    indices = np.nonzero(nonzero)[1].astype(np.int32)
    indptr = np.concatenate(([0], np.cumsum(nonzero.sum(axis=1)))).astype(np.int32)
    rows = len(rhs)

    lp = _h.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = rows
    lp.a_matrix_.num_col_ = n
    lp.a_matrix_.num_row_ = rows
    lp.a_matrix_.format_ = _h.MatrixFormat.kColwise
    lp.col_cost_ = c
    lp.col_lower_ = lb
    lp.col_upper_ = ub
    lp.row_lower_ = lhs
    lp.row_upper_ = rhs
    lp.a_matrix_.start_ = indptr
    lp.a_matrix_.index_ = indices
    lp.a_matrix_.value_ = data
    highs = _h._Highs()
    x = fun = slack = con = None
    if highs.passOptions(_options(presolve)) == _h.HighsStatus.kError:
        status = highs.getModelStatus()
        message = highs.modelStatusToString(status)
    elif highs.passModel(lp) == _h.HighsStatus.kError:
        status = _h.HighsModelStatus.kModelError
        message = highs.modelStatusToString(status)
    elif highs.run() == _h.HighsStatus.kError:
        status = highs.getModelStatus()
        message = highs.modelStatusToString(status)
    else:
        status = highs.getModelStatus()
        info = highs.getInfo()
        if status != _h.HighsModelStatus.kOptimal:
            message = (f"model_status is {highs.modelStatusToString(status)}; primal_status is "
                       f"{highs.solutionStatusToString(info.primal_solution_status)}")
        else:
            solution = highs.getSolution()
            message = highs.modelStatusToString(status)
            x = np.array(solution.col_value)
            residual = rhs - solution.row_value
            slack, con = np.array(residual[:len(b_ub)]), np.array(residual[len(b_ub):])
            fun = info.objective_function_value
    code, text = _highs_to_scipy_status_message(status, message)
    code, text = _check_result(x, fun, code, slack, con, clean, TOL, text, None)
    return OptimizeResult(x=x, fun=fun, status=code, message=text, success=code == 0)
