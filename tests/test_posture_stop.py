"""A pose solve whose steps cycle at the smallest trust region stops there, settled.

The collision hinges of the chest phases switch on and off from one QP to the next; without
the stopping rule such a solve ran on to its iteration cap with steps of a fraction of a
milliradian. The oracle is that old behaviour: run to the cap, the pose and its cost are the
same to within what those last steps can change, and both pass every check of the planner.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from contactplan.plan.candidates import phase_candidates
from contactplan.plan.evaluate import Context, build_problem, judge
from contactplan.plan.planner import nominal_configurations
from contactplan.plan.posture import PostureOptimizer, pose_cost_terms
from contactplan.spec.project import load_task

TASK = Path(__file__).resolve().parents[1] / "tasks" / "car_egress.yaml"


def test_a_cycling_solve_stops_before_its_cap_with_the_pose_of_the_cap() -> None:
    context = Context.from_task(load_task(TASK))
    loaded = context.loaded
    phase = [p.name for p in loaded.task.phases].index("left_foot_out")
    nominal = nominal_configurations(loaded, context.robot)[phase]
    problem = build_problem(context, phase_candidates(loaded, context.env, phase, nominal)[7],
                            {})
    optimizer = context.optimizer
    capped = PostureOptimizer(context.robot, context.env, optimizer.spheres,
                              dataclasses.replace(optimizer.settings, stop_when_settled=False))
    stopped = optimizer.solve(problem)
    full = capped.solve(problem)
    cap = optimizer.settings.max_iterations
    assert full.iterations == cap  # this candidate does cycle
    assert stopped.iterations < cap, stopped.iterations
    moved = np.max(np.abs(context.robot.difference(stopped.q, full.q)))
    assert moved < 0.02, moved
    cost = sum(pose_cost_terms(optimizer, problem, stopped.q, stopped.forces).values())
    cost_full = sum(pose_cost_terms(optimizer, problem, full.q, full.forces).values())
    assert abs(cost - cost_full) < 0.01 * cost_full, (cost, cost_full)
    assert not judge(context, problem, stopped.q)["violations"]
    assert not judge(context, problem, full.q)["violations"]
