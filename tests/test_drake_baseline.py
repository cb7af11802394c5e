"""The Drake + SNOPT benchmark baseline solves the same NLP as our optimizer (optional extra).

Skipped where pydrake with SNOPT is not installed (the `bench` extra). Checks that the
wrapper hands SNOPT the right problem: its pose passes the planner's `judge`, an independent
pinocchio model finds its own forces in equilibrium, and it lands on our optimizer's optimum
(same pose cost, same joints) from the same start.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pydrake.solvers")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from drake_baseline import SnoptBaseline, drake_available  # noqa: E402
from slsqp_baseline import SlsqpBaseline, independent_base_residual  # noqa: E402

from contactplan.plan.candidates import nominal_configurations, phase_candidates  # noqa: E402
from contactplan.plan.evaluate import Context, build_problem, judge  # noqa: E402
from contactplan.plan.posture import pose_cost_terms  # noqa: E402
from contactplan.spec.project import load_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(drake_available() is not None, reason=str(drake_available()))
@pytest.mark.parametrize(
    ("task", "phase", "candidate", "joint_tolerance"),
    [("tests/data/squat_task.yaml", 1, 0, 5e-3), ("tasks/car_egress.yaml", 1, 1, 3e-2)],
)
def test_snopt_reaches_our_optimum(task: str, phase: int, candidate: int,
                                   joint_tolerance: float) -> None:
    """squat: targeted planar feet; car egress right foot out: 5 contacts, seated on the jig.

    The seated candidate is one that both solvers find feasible (candidates 0, 2 and 3 put a
    thigh into the seat frame whoever solves them). SNOPT fails on the seated foot-out test
    task once its hip sits 3 cm forward on the jig (info 41 after one or two major iterations,
    100 N off equilibrium), which is why that task is not used here.
    """
    loaded = load_task(ROOT / task)
    ctx = Context.from_task(loaded)
    nominals = nominal_configurations(loaded, ctx.robot)
    descriptor = phase_candidates(loaded, ctx.env, phase, nominals[phase])[candidate]
    problem = build_problem(ctx, descriptor, {})

    snopt = SnoptBaseline(SlsqpBaseline(ctx.optimizer))
    try:
        theirs = snopt.solve(problem)
    finally:
        snopt.close()
    ours = ctx.optimizer.solve(problem)

    # SNOPT's optimality test may not pass where a resting link's hinge (no margin) is active:
    # the cost is not smooth there. Its iteration limit (info 32) or "current point cannot be
    # improved" (info 41) at a feasible point that matches ours (asserted below: equilibrium by
    # pinocchio, contacts, no violation, same cost and joints) is then the same answer.
    assert theirs.success or theirs.message in ("SNOPT info 32", "SNOPT info 41"), \
        theirs.message
    assert theirs.iterations > 0  # major iterations, read from SNOPT's print file
    frames = [f for c in problem.contacts for f in c.force_frames]
    assert independent_base_residual(loaded.urdf_path, theirs.q, frames, theirs.forces) < 1e-2
    verdict = judge(ctx, problem, theirs.q)
    assert max(verdict["errors"]) < 1e-6
    assert not verdict["violations"]
    assert ours.converged
    cost_ours = sum(pose_cost_terms(ctx.optimizer, problem, ours.q, ours.forces).values())
    assert theirs.cost == pytest.approx(cost_ours, rel=1e-3)
    # rad; the seated optimum is flat: equal costs (1e-3) up to 0.028 rad apart
    assert np.max(np.abs(theirs.q[7:] - ours.q[7:])) < joint_tolerance
