"""The planner's fast paths give the numbers of the straightforward code they replace.

Oracles: the per-sphere loop for sphere centres; `Environment.body_distances` (every sphere
against every body, gradients included) plus the name-based exclusions for the nearest-body
query; placo fed one constraint per row (as the optimizer used to) for the stacked QP rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contactplan.model.collision_spheres import (
    robot_spheres,
    sphere_jacobians,
    sphere_jacobians_reference,
    sphere_positions,
    sphere_positions_reference,
)
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.plan import posture
from contactplan.plan.candidates import nominal_configurations, phase_candidates
from contactplan.plan.evaluate import Context, build_problem
from contactplan.spec.environment import BodySpec, EnvironmentSpec
from contactplan.spec.project import load_task

ROOT = Path(__file__).resolve().parents[1]
SQUAT = ROOT / "tests" / "data" / "squat_task.yaml"
SEATED = ROOT / "tests" / "data" / "seated_foot_out.yaml"


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    loaded = load_task(SQUAT)
    return RobotModel(loaded.urdf_path, loaded.robot)


def random_configuration(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    q = robot.neutral()
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(robot.q_min, robot.q_max)
    return q


def test_sphere_centres_and_jacobians_equal_the_per_sphere_loops(robot: RobotModel) -> None:
    spheres = robot_spheres(robot)
    assert len(spheres.joints) > 1  # several joints, so the grouping is exercised
    rng = np.random.default_rng(0)
    for trial in range(50):
        robot.update(random_configuration(robot, rng))
        positions = sphere_positions(robot, spheres)
        np.testing.assert_allclose(positions, sphere_positions_reference(robot, spheres),
                                   rtol=0.0, atol=1e-15)
        rows = None if trial % 5 == 0 else np.sort(
            rng.choice(len(spheres.radius), int(rng.integers(0, 40)), replace=False))
        np.testing.assert_allclose(
            sphere_jacobians(robot, spheres, positions, rows),
            sphere_jacobians_reference(robot, spheres, positions, rows), rtol=0.0, atol=1e-14,
        )
    # and the Jacobian is the derivative of the centre (central differences)
    q = random_configuration(robot, rng)
    robot.update(q)
    jac = sphere_jacobians(robot, spheres, sphere_positions(robot, spheres))
    for v in rng.choice(robot.nv, 5, replace=False):
        dv = np.zeros(robot.nv)
        dv[v] = 1e-6
        robot.update(robot.integrate(q, dv))
        plus = sphere_positions(robot, spheres)
        robot.update(robot.integrate(q, -dv))
        minus = sphere_positions(robot, spheres)
        np.testing.assert_allclose((plus - minus) / 2e-6, jac[:, :, v], atol=1e-6)


def mixed_environment() -> Environment:
    """Every primitive, tilted, plus the ground: each branch of the distance code."""
    bodies = [
        BodySpec(name="box", shape="box", size=(0.4, 0.3, 0.2), position=(0.3, -0.2, 0.5),
                 rpy=(0.3, -0.5, 1.1)),
        BodySpec(name="slab", shape="box", size=(1.0, 0.8, 0.05), position=(0.0, 0.0, 0.2)),
        BodySpec(name="cyl", shape="cylinder", radius=0.12, length=0.5,
                 position=(-0.4, 0.3, 0.6), rpy=(1.2, 0.4, -0.7)),
        BodySpec(name="post", shape="cylinder", radius=0.05, length=1.0,
                 position=(0.5, 0.5, 0.5)),
        BodySpec(name="ball", shape="sphere", radius=0.15, position=(0.1, 0.5, 0.9)),
    ]
    spec = EnvironmentSpec(name="mixed", bodies=bodies, ground={"height": 0.0})
    return Environment.from_spec(spec)


def oracle_query(env: Environment, points: np.ndarray, radii: np.ndarray,
                 exclude: list[set[str]]) -> tuple[np.ndarray, np.ndarray, list[str | None]]:
    """Nearest body from the all-pairs distances, exclusions applied by name."""
    d, g = env.body_distances(points)
    d = d.copy()
    for i, names in enumerate(exclude):
        for name in names:
            d[i, env.distance_names.index(name)] = np.inf
    best = np.argmin(d, axis=1)
    rows = np.arange(len(points))
    dist = d[rows, best]
    finite = np.isfinite(dist)
    grad = np.where(finite[:, None], g[rows, best], 0.0)
    names = [env.distance_names[j] if ok else None for j, ok in zip(best, finite, strict=True)]
    return dist - radii, grad, names


@pytest.mark.parametrize("environment", ["mixed", "ranger"])
def test_nearest_body_query_equals_all_pairs_oracle(environment: str) -> None:
    if environment == "mixed":
        env = mixed_environment()
    else:
        env = Environment.from_spec(load_task(SEATED).environment)
    rng = np.random.default_rng(1)
    surfaces = list(env.surfaces.values())
    for trial in range(40):
        points = rng.uniform([-1.0, -1.2, -0.1], [1.2, 1.0, 1.6], size=(120, 3))
        near = surfaces[trial % len(surfaces)]  # points around a face, in and out
        points[:40] = near.origin + rng.normal(scale=0.03, size=(40, 3))
        radii = rng.uniform(0.0, 0.08, len(points))
        exclude = [set(rng.choice(env.distance_names, rng.integers(0, 3), replace=False))
                   for _ in range(len(points))]
        exclude[0] = set(env.distance_names)  # nothing left: inf, zero gradient, no name
        dist, grad, names = oracle_query(env, points, radii, exclude)
        result = env.query(points, radii, exclude_per_point=exclude)
        np.testing.assert_allclose(result.distance, dist, rtol=0.0, atol=1e-14)
        np.testing.assert_allclose(result.gradient, grad, rtol=0.0, atol=1e-14)
        assert result.body == names
        # the mask path and a partial gradient request give the same rows
        mask = env.exclusion_mask(len(points), exclude_per_point=exclude)
        found = env.nearest(points, radii, mask)
        rows = np.flatnonzero(found.distance < 0.05)
        np.testing.assert_array_equal(found.gradient(rows), result.gradient[rows])
        np.testing.assert_array_equal(found.distance, result.distance)


def test_exclusion_mask_rejects_unknown_names() -> None:
    env = mixed_environment()
    with pytest.raises(KeyError):
        env.exclusion_mask(2, exclude_per_point=[{"box"}, {"nope"}])
    with pytest.raises(ValueError):
        env.exclusion_mask(3, exclude_per_point=[set()])


class _RowByRow(posture._Rows):
    """Hands placo one constraint per row, as the optimizer did before stacking them."""

    def problem(self, n: int):  # type: ignore[no-untyped-def]
        qp = posture.placo.Problem()
        qp.regularization = 1e-12
        x = qp.add_variable(n)

        def arrays(expression):  # type: ignore[no-untyped-def]
            b = np.atleast_1d(np.asarray(expression.b, dtype=float)).reshape(-1)
            return np.asarray(expression.A, dtype=float).reshape(len(b), -1), b

        equalities = [(a, b) for a, b in zip(self.eq_a, self.eq_b, strict=True)]
        equalities += [arrays(e) for e in self.eq_tail]
        for a, b in equalities:
            for i in range(len(b)):
                qp.add_constraint(posture._expr(a[i], b[i:i + 1]) == 0)
        inequalities = [(a, b) for a, b in zip(self.ineq_a, self.ineq_b, strict=True)]
        inequalities += [arrays(e) for e in self.ineq_tail]
        for a, b in inequalities:
            for i in range(len(b)):
                qp.add_constraint(posture._expr(a[i], b[i:i + 1]) <= 0)
        for soft in self.soft:
            if len(soft) == 2:
                a, b = arrays(soft[0])
                weight = soft[1]
            else:
                a, b, weight = soft
            qp.add_constraint(posture._expr(a, b) == 0).configure("soft", weight)
        self.add_hinges_to(qp, n)  # soft groups, as the optimizer's
        return qp, x


@pytest.mark.parametrize("task", [SQUAT, SEATED])
def test_stacked_qp_rows_solve_like_one_constraint_per_row(
    task: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    loaded = load_task(task)
    ctx = Context.from_task(loaded)
    ctx.optimizer.settings.max_iterations = 6
    nominals = nominal_configurations(loaded, ctx.robot)
    phase = max(range(len(loaded.task.phases)), key=lambda p: len(loaded.task.phases[p].contacts))
    descriptor = phase_candidates(loaded, ctx.env, phase, nominals[phase])[0]
    stacked = ctx.optimizer.solve(build_problem(ctx, descriptor, {}))
    monkeypatch.setattr(posture, "_Rows", _RowByRow)
    per_row = ctx.optimizer.solve(build_problem(ctx, descriptor, {}))
    assert stacked.iterations == per_row.iterations
    np.testing.assert_allclose(stacked.q, per_row.q, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(stacked.forces, per_row.forces, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("environment", ["mixed", "ranger"])
def test_distances_without_gradients_are_body_distances_to_the_bit(environment: str) -> None:
    """`body_distance_matrix` (the exact-collision bounds) drops the gradients only: every
    distance, inside and outside each shape and on an axis, bitwise that of `body_distances`."""
    env = mixed_environment() if environment == "mixed" else \
        Environment.from_spec(load_task(SEATED).environment)
    rng = np.random.default_rng(5)
    points = rng.uniform([-1.0, -1.2, -0.1], [1.2, 1.0, 1.6], size=(400, 3))
    for k, body in enumerate(env.bodies.values()):  # inside, at the centre, on the axis
        points[3 * k] = body.position
        points[3 * k + 1] = body.position + 0.01 * rng.normal(size=3)
        points[3 * k + 2] = body.position + body.rotation[:, 2] * 0.02
    d, _ = env.body_distances(points)
    fast = env.body_distance_matrix(points)
    assert fast.shape == d.shape and fast.dtype == d.dtype
    assert np.array_equal(fast.view(np.uint64), d.view(np.uint64))  # signs of zeros too


def test_a_failed_qp_is_retried_with_the_same_rows_made_soft() -> None:
    """`_soft_retry` (the rows of the QP that failed, equalities soft) is the QP that building
    every row again with soft equalities gives, to the bit: checked at every retry of a
    car-egress candidate whose hard equalities fail several times."""
    loaded = load_task(ROOT / "tasks" / "car_egress.yaml")
    ctx = Context.from_task(loaded)
    nominals = nominal_configurations(loaded, ctx.robot)
    optimizer = ctx.optimizer
    problem = build_problem(ctx, phase_candidates(loaded, ctx.env, 1, nominals[1])[2], {})
    asked: list[np.ndarray] = []
    qp, retry = optimizer._qp, optimizer._soft_retry

    def record(problem_, q, soft_equalities):
        asked.append(q.copy())
        return qp(problem_, q, soft_equalities)

    checked = []

    def compare():
        dq, forces = retry()
        again_dq, again_forces = qp(problem, asked[-1], True)
        checked.append(np.array_equal(dq, again_dq) and np.array_equal(forces, again_forces))
        return dq, forces

    optimizer._qp, optimizer._soft_retry = record, compare
    try:
        result = optimizer.solve(problem)
    finally:
        del optimizer._qp, optimizer._soft_retry
    assert result.qp_failures >= 3 and len(checked) == result.qp_failures
    assert all(checked)
