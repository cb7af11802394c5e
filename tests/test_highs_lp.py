"""`highs_lp.solve` against `scipy.optimize.linprog(method="highs")`, its oracle: the same
status, message and x to the bit, on the planner's own force LPs and on random ones
(feasible, infeasible, unbounded, with free, fixed and one-sided bounds)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.optimize import linprog

from contactplan.plan import forces, highs_lp
from contactplan.plan.candidates import nominal_configurations, phase_candidates
from contactplan.plan.evaluate import Context, build_problem
from contactplan.plan.statics import force_boxes, statics_matrices
from contactplan.spec.project import load_task

TASK = Path(__file__).resolve().parents[1] / "tasks" / "car_egress.yaml"


def _same(args: tuple[Any, ...], presolve: bool = False) -> None:
    c, a_ub, b_ub, a_eq, b_eq, bounds = args
    ours = highs_lp.solve(c, a_ub, b_ub, a_eq, b_eq, bounds, presolve=presolve)
    theirs = linprog(c, A_ub=a_ub if a_ub.size else None, b_ub=b_ub if a_ub.size else None,
                     A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs",
                     options={"presolve": presolve})
    assert ours.status == theirs.status
    assert ours.message == theirs.message
    if theirs.x is None:
        assert ours.x is None
    else:
        assert ours.x.dtype == theirs.x.dtype
        assert np.array_equal(ours.x.view(np.uint64), theirs.x.view(np.uint64))


def test_the_planners_force_lps_give_linprogs_results_to_the_bit(monkeypatch) -> None:
    """Every LP `min_torque_ratio` asks (both passes) at the nominal poses of the car egress
    phases, sitting to standing."""
    loaded = load_task(TASK)
    ctx = Context.from_task(loaded)
    nominals = nominal_configurations(loaded, ctx.robot)
    asked: list[tuple[Any, ...]] = []
    solve = highs_lp.solve

    def record(c, a_ub, b_ub, a_eq, b_eq, bounds, presolve=False):
        asked.append((c, a_ub, b_ub, a_eq, b_eq, bounds))
        return solve(c, a_ub, b_ub, a_eq, b_eq, bounds, presolve=presolve)

    monkeypatch.setattr(highs_lp, "solve", record)
    robot = ctx.robot
    for phase in range(len(loaded.task.phases)):
        for d in phase_candidates(loaded, ctx.env, phase, nominals[phase])[:2]:
            problem = build_problem(ctx, d, {})
            q = np.asarray(d.q_nominal)
            statics = statics_matrices(robot, q, problem.contacts)
            forces.min_torque_ratio(statics.base_map, statics.base_gravity, statics.joint_map,
                                    statics.joint_gravity, robot.effort,
                                    force_boxes(problem.contacts))
    monkeypatch.undo()  # compare with the function itself
    assert len(asked) >= 16
    for args in asked:
        _same(args)


def _random_lp(rng: np.random.Generator) -> tuple[Any, ...]:
    n = int(rng.integers(2, 14))
    m_ub, m_eq = int(rng.integers(0, 12)), int(rng.integers(0, 4))
    a_ub = rng.normal(size=(m_ub, n)) * (rng.random((m_ub, n)) < 0.6)
    a_ub[rng.random((m_ub, n)) < 0.05] = -0.0  # signed zeros are not entries either
    a_eq = rng.normal(size=(m_eq, n)) * (rng.random((m_eq, n)) < 0.7)
    x_feasible = rng.uniform(-1.0, 2.0, n)
    b_ub = a_ub @ x_feasible + rng.uniform(-0.3, 1.0, m_ub)  # sometimes infeasible
    b_eq = a_eq @ x_feasible
    c = rng.normal(size=n)
    bounds: list[tuple[float | None, float | None]] = []
    for _ in range(n):
        kind = rng.integers(0, 5)
        bounds.append([(0.0, None), (None, None), (-1.0, 2.0), (0.5, 0.5),
                       (None, 3.0)][kind])
    return c, a_ub, b_ub, a_eq, b_eq, bounds


@pytest.mark.parametrize("presolve", [False, True])
def test_random_lps_give_linprogs_results_to_the_bit(presolve: bool) -> None:
    rng = np.random.default_rng(11)
    statuses = set()
    for _ in range(300):
        args = _random_lp(rng)
        _same(args, presolve)
        statuses.add(linprog(args[0], A_ub=args[1] if args[1].size else None,
                             b_ub=args[2] if args[1].size else None, A_eq=args[3],
                             b_eq=args[4], bounds=args[5], method="highs",
                             options={"presolve": presolve}).status)
    assert {0, 2, 3} <= statuses  # optimal, infeasible and unbounded ones were compared


def test_unusual_input_goes_to_linprog_and_its_error() -> None:
    c = np.array([1.0, np.nan])
    with pytest.raises(ValueError):
        highs_lp.solve(c, np.ones((1, 2)), np.ones(1), np.zeros((0, 2)), np.zeros(0),
                       [(0.0, None)] * 2)
