"""A pose that overlaps an obstacle is infeasible, by the exact geometry (plan/evaluate.py).

An obstacle is a body nothing may touch (a roof tube, a pedal): a candidate whose collision
primitives overlap one at all is rejected, while one clear of it by a few millimetres is not.
The scene: Atlas in the squat task's standing nominal pose, and a thin panel (an obstacle)
placed in front of its right hand, first 5 mm into the nearest link, then 5 mm clear of it.
The panel's distance is set from PyBullet's closest points (an oracle that shares no code
with the planner's coal-based check).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pybullet as p

from contactplan.emulator.world import RobotBody, build_environment
from contactplan.plan.evaluate import Context, build_problem, judge
from contactplan.plan.planner import all_candidates
from contactplan.spec.environment import BodySpec
from contactplan.spec.project import LoadedTask, load_task

TASK = Path(__file__).resolve().parent / "data" / "squat_task.yaml"
THICKNESS = 0.02  # [m] of the panel, along x


def _with_panel(loaded: LoadedTask, x: float, y: float, z: float) -> LoadedTask:
    panel = BodySpec(name="panel", shape="box", size=(THICKNESS, 0.3, 0.3), position=(x, y, z),
                     obstacle=True)
    env = loaded.environment.model_copy(update={"bodies": [*loaded.environment.bodies, panel]})
    return dataclasses.replace(loaded, environment=env)


def _pybullet_gap(loaded: LoadedTask, q: np.ndarray) -> float:
    """The robot's closest distance to the panel, by PyBullet."""
    cid = p.connect(p.DIRECT)
    try:
        bodies = build_environment(cid, loaded.environment)
        robot = RobotBody.load(cid, loaded.urdf_path)
        robot.place(q)
        panel = next(b for b, name in bodies.items() if name == "panel")
        return min(pt[8] for pt in p.getClosestPoints(robot.body, panel, 0.5,
                                                      physicsClientId=cid))
    finally:
        p.disconnect(cid)


def _collision_violations(loaded: LoadedTask, q: np.ndarray) -> list[str]:
    ctx = Context.from_task(loaded)
    problem = build_problem(ctx, all_candidates(loaded, ctx)[0], {})
    return [v for v in judge(ctx, problem, q)["violations"] if v.startswith("collision")]


def test_a_pose_overlapping_an_obstacle_is_infeasible_and_one_clear_of_it_is_not() -> None:
    loaded = load_task(TASK)
    ctx = Context.from_task(loaded)
    q = np.asarray(all_candidates(loaded, ctx)[0].q_nominal, dtype=float)
    ctx.robot.update(q)
    hand = ctx.robot.position(ctx.robot.frame_of("r_hand"))

    def placed(distance: float) -> LoadedTask:
        """The panel in front of the hand where PyBullet measures `distance` to the robot
        (bisection on its x)."""
        lo, hi = float(hand[0]) - 0.2, float(hand[0]) + 0.3  # inside, far in front
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if _pybullet_gap(_with_panel(loaded, mid, float(hand[1]), float(hand[2])), q) < \
                    distance:
                lo = mid
            else:
                hi = mid
        found = _with_panel(loaded, 0.5 * (lo + hi), float(hand[1]), float(hand[2]))
        assert abs(_pybullet_gap(found, q) - distance) < 2e-4
        return found

    into, clear = placed(-0.005), placed(0.005)
    [violation] = _collision_violations(into, q)
    assert "/panel penetrates 5 mm (exact geometry)" in violation
    assert _collision_violations(clear, q) == []
