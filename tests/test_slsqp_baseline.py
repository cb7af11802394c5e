"""The SLSQP benchmark baseline's analytic derivatives match finite differences.

The baseline hands SLSQP (and, through it, SNOPT) the same NLP as our optimizer with analytic
derivatives; a gradient that drifts from the cost it differentiates makes the baseline slow
and its comparison unfair without any error (it did: the collision term's deficits, already
measured from the margin, had the margin subtracted a second time: 38 % off). Checked on
poses whose collision term is active: the seated car-egress candidates start with a thigh
on the seat frame.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from slsqp_baseline import SlsqpBaseline  # noqa: E402

from contactplan.plan.candidates import nominal_configurations, phase_candidates  # noqa: E402
from contactplan.plan.evaluate import Context, build_problem  # noqa: E402
from contactplan.plan.posture import pose_cost_terms  # noqa: E402
from contactplan.spec.project import load_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("task", "phase", "candidate"), [
    ("tests/data/squat_task.yaml", 1, 0),
    ("tasks/car_egress.yaml", 1, 0),
    ("tasks/car_egress.yaml", 2, 3),
])
def test_analytic_derivatives_match_finite_differences(task: str, phase: int,
                                                       candidate: int) -> None:
    loaded = load_task(ROOT / task)
    ctx = Context.from_task(loaded)
    nominals = nominal_configurations(loaded, ctx.robot)
    descriptor = phase_candidates(loaded, ctx.env, phase, nominals[phase])[candidate]
    problem = build_problem(ctx, descriptor, {})
    baseline = SlsqpBaseline(ctx.optimizer)
    x = baseline.initial(problem)
    point = baseline._at(x)
    terms = pose_cost_terms(ctx.optimizer, problem, point.q, point.forces)
    mismatch = baseline.check_derivatives(problem, x)
    print(task, phase, candidate, {k: f"{v:.1e}" for k, v in mismatch.items()},
          f"collision term {terms.get('collision', 0.0):.3g}")
    assert mismatch["objective"] < 1e-3
    assert mismatch["equalities"] < 1e-4
    assert mismatch["inequalities"] < 1e-4
    if task.endswith("car_egress.yaml"):
        assert terms["collision"] > 0.0  # the term this test is about is active
