"""The pose optimizer's hinges, stopping rules and warm starts, against oracles of their own.

Hinge costs (keep-out, joint margin, collision) are one-sided: w min(v, 0)^2. Handed to the
QP as soft rows on the rows active at the current pose, a step that takes a row past its kink
is pulled back onto it and a row the step pushes in is not seen, so the iterates cycled and
every seated-chest candidate of the car egress ran into the trust-region floor unconverged.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from contactplan.plan import posture
from contactplan.plan.candidates import nominal_configurations, phase_candidates
from contactplan.plan.evaluate import Context, build_problem, judge
from contactplan.plan.planner import all_candidates, seeds
from contactplan.plan.posture import pose_cost_terms
from contactplan.spec.project import load_task

ROOT = Path(__file__).resolve().parents[1]
EGRESS = ROOT / "tasks" / "car_egress.yaml"


def _solve_rows(rows: posture._Rows, n: int) -> np.ndarray:
    qp, x = rows.problem(n)
    qp.solve()
    return np.asarray(x.value)


@pytest.mark.parametrize(("x0", "b", "expected"), [
    # min (x - x0)^2 + w min(x + b, 0)^2 with w = 3: the analytic minimiser
    (-2.0, 0.5, (-2.0 + 3 * -0.5) / (1 + 3)),  # pulled in past the kink: a compromise
    (1.0, 0.5, 1.0),  # the hinge is inactive at the optimum: no pull at all
    (-0.2, 0.5, -0.2),  # inactive now and at the optimum the nominal pull goes to
    (-1.0, -0.25, (-1.0 + 3 * 0.25) / 4),  # active now, stays active
    (2.0, -0.25, 2.0),  # active now, the step takes it out: no pull back onto the kink
])
def test_a_hinge_row_is_the_hinge_of_its_linearization(x0: float, b: float,
                                                       expected: float) -> None:
    blocks = posture._Blocks(1, 0)
    rows = posture._Rows(blocks, soft_equalities=False)
    rows.add_soft(blocks.on_dq(np.eye(1)), np.array([-x0]), 1.0)
    rows.add_hinge(np.eye(1), np.array([b]), 3.0)
    assert _solve_rows(rows, blocks.n)[0] == pytest.approx(expected, abs=1e-7)


def test_hinge_rows_of_several_groups_each_get_their_slack() -> None:
    """Two groups, three rows: each row's hinge acts on its own (an oracle by hand)."""
    blocks = posture._Blocks(2, 0)
    rows = posture._Rows(blocks, soft_equalities=False)
    rows.add_soft(blocks.on_dq(np.eye(2)), np.array([1.0, 1.0]), 1.0)  # towards (-1, -1)
    rows.add_hinge(np.array([[1.0, 0.0]]), np.array([0.5]), 1.0)  # x0 >= -0.5 (soft)
    rows.add_hinge(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([2.0, 2.0]), 1.0)  # |x1| <= 2
    x = _solve_rows(rows, blocks.n)
    # x0: min (x+1)^2 + (x+0.5)^2 -> -0.75; x1: both hinges inactive at -1
    np.testing.assert_allclose(x, [-0.75, -1.0], atol=1e-7)


@pytest.fixture(scope="module")
def egress() -> Context:
    """The car egress with the engine's optimizer settings (its task file pins the old
    ones, which its run was validated with)."""
    ctx = Context.from_task(load_task(EGRESS))
    defaults = posture.PostureSettings()
    ctx.optimizer.settings = dataclasses.replace(ctx.optimizer.settings,
                                                 exact_hinges=defaults.exact_hinges,
                                                 cost_tolerance=defaults.cost_tolerance)
    assert defaults.exact_hinges and defaults.cost_tolerance > 0
    return ctx


def _problems(ctx: Context, phase: str, count: int):
    loaded = ctx.loaded
    names = [p.name for p in loaded.task.phases]
    k = names.index(phase)
    nominal = nominal_configurations(loaded, ctx.robot)[k]
    return [build_problem(ctx, d, {}) for d in phase_candidates(loaded, ctx.env, k, nominal)
            [:count]]


def _settings(ctx: Context, **changes) -> posture.PostureSettings:
    keep = ctx.optimizer.settings
    ctx.optimizer.settings = dataclasses.replace(keep, **changes)
    return keep


def test_seated_chest_candidates_converge_with_exact_hinges(egress: Context) -> None:
    """`lean_forward` (chest over the thighs, hands by the dashboard): with Gauss-Newton rows
    on the active hinges every candidate ends at the trust-region floor, unconverged; with
    the exact hinges each converges, in fewer iterations, no costlier, and
    feasible where the old one is."""
    feasible, iterations = 0, [0, 0]
    for problem in _problems(egress, "lean_forward", 4):
        keep = _settings(egress, exact_hinges=False, cost_tolerance=0.0)
        try:
            old = egress.optimizer.solve(problem)
            old_cost = sum(pose_cost_terms(egress.optimizer, problem, old.q, old.forces).values())
        finally:
            egress.optimizer.settings = keep
        new = egress.optimizer.solve(problem)
        cost = sum(pose_cost_terms(egress.optimizer, problem, new.q, new.forces).values())
        assert not old.converged and old.history[-1] < 1e-3  # shrunk to the floor
        assert new.converged and new.iterations < old.iterations
        iterations[0] += old.iterations
        iterations[1] += new.iterations
        assert cost <= old_cost * (1 + 1e-3)
        ok = not judge(egress, problem, new.q)["violations"]
        assert ok or judge(egress, problem, old.q)["violations"]  # feasible if the old one is
        feasible += ok
    assert feasible >= 1
    assert iterations[1] <= 0.6 * iterations[0]


def test_the_rows_of_a_pinned_foot_are_left_out_without_changing_the_solve(
        egress: Context, monkeypatch: pytest.MonkeyPatch) -> None:
    """A sole pinned in all six directions (target and yaw given) cannot move in any step the
    QP allows, so its spheres' collision rows are constants: leaving them out changes no
    step (to rounding)."""
    problem = _problems(egress, "left_foot_out", 1)[0]
    assert egress.optimizer._fixed_joints(problem)  # both soles are pinned in this phase
    dropped = egress.optimizer.solve(problem)
    monkeypatch.setattr(posture.PostureOptimizer, "_fixed_joints", lambda self, p: [])
    kept = egress.optimizer.solve(problem)
    assert dropped.iterations == kept.iterations
    np.testing.assert_allclose(dropped.q, kept.q, atol=1e-8)


def test_stopping_when_the_costs_agree_keeps_the_pose(egress: Context) -> None:
    """The cost-window stop ends a solve whose costs no longer move: the pose it returns is
    as feasible and as cheap (to the tolerance) as running on to the step tolerance."""
    for problem in _problems(egress, "lean_out", 3):
        early = egress.optimizer.solve(problem)
        keep = _settings(egress, cost_tolerance=0.0)
        try:
            late = egress.optimizer.solve(problem)
        finally:
            egress.optimizer.settings = keep
        assert early.iterations <= late.iterations
        costs = [sum(pose_cost_terms(egress.optimizer, problem, r.q, r.forces).values())
                 for r in (early, late)]
        assert costs[0] == pytest.approx(costs[1], rel=1e-4)
        assert judge(egress, problem, early.q)["violations"] == \
            judge(egress, problem, late.q)["violations"]


def test_warm_starts_come_from_the_first_candidate_of_each_phase_and_nominal(
        egress: Context) -> None:
    descriptors = all_candidates(egress.loaded, egress)
    source = seeds(descriptors)
    first: dict[tuple[int, int], int] = {}
    for i, d in enumerate(descriptors):
        key = (d.phase, d.nominal)
        if key not in first:
            first[key] = i
            assert source[i] is None
        else:
            assert source[i] == first[key]
    assert len(first) == len(egress.loaded.task.phases)  # one nominal pose per phase here
