"""Contact force LPs checked against rigid-body statics worked out independently.

The scenes are rigid boxes on point supports: the wrench map, the weight and the moment
balance are written here from first principles (np.cross), and the optimal ratios are
derived by hand or by an exact 1-D search over the one-parameter family of solutions.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from contactplan.plan.forces import (
    ContactBoxes,
    _local_problem,
    _project_to_world,
    feasible,
    min_torque_ratio,
    tangent_basis,
)

GRAVITY = 9.81
BOX_TOL = 1e-9


def wrench_map(points: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rows: total force, total moment about ``ref`` of point forces at ``points``."""
    n = len(points)
    g = np.zeros((6, 3 * n))
    for i, p in enumerate(points):
        for a, axis in enumerate(np.eye(3)):
            g[:3, 3 * i + a] = axis
            g[3:, 3 * i + a] = np.cross(p - ref, axis)
    return g


def weight_wrench(mass: float, com: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """What the supports must provide: lift the weight and cancel its moment about ``ref``."""
    lift = np.array([0.0, 0.0, mass * GRAVITY])
    return np.concatenate([lift, np.cross(com - ref, lift)])


def assert_static_equilibrium(points, forces, mass, com, atol=1e-6) -> None:
    weight = np.array([0.0, 0.0, -mass * GRAVITY])
    np.testing.assert_allclose(forces.sum(axis=0) + weight, 0.0, atol=atol)
    moment = np.cross(points - com, forces).sum(axis=0)
    np.testing.assert_allclose(moment, 0.0, atol=atol)


def assert_in_boxes(forces: np.ndarray, boxes: ContactBoxes) -> None:
    fn = np.einsum("ij,ij->i", forces, boxes.normal)
    f1 = np.einsum("ij,ij->i", forces, boxes.tangent1)
    f2 = np.einsum("ij,ij->i", forces, boxes.tangent2)
    assert np.all(fn >= boxes.f_min - BOX_TOL)
    assert np.all(fn <= boxes.f_max + BOX_TOL)
    assert np.all(np.abs(f1) <= boxes.mu * fn + BOX_TOL)
    assert np.all(np.abs(f2) <= boxes.mu * fn + BOX_TOL)


def rectangle(a: float, b: float) -> np.ndarray:
    # Corner order (+,+) (+,-) (-,-) (-,+): the null pattern of the vertical loads is (1,-1,1,-1).
    return np.array([[a, b, 0.0], [a, -b, 0.0], [-a, -b, 0.0], [-a, b, 0.0]])


def leg_actuators(n: int) -> np.ndarray:
    """One vertical actuator per support carrying its load: tau_i = -f_i.z (A_tau picks f_z)."""
    a_tau = np.zeros((n, 3 * n))
    a_tau[np.arange(n), 3 * np.arange(n) + 2] = 1.0
    return a_tau


def exact_min_max_ratio(base: np.ndarray, direction: np.ndarray, effort: np.ndarray) -> float:
    """min over s of max_i (base_i + s d_i) / e_i subject to base + s d >= 0, exactly.

    The objective is a max of lines in s, so the optimum is at a feasibility bound or where
    two lines cross: evaluate all those candidates.
    """
    slopes, offsets = direction / effort, base / effort
    lo = max((-base[i] / direction[i] for i in range(len(base)) if direction[i] > 0), default=-1e9)
    hi = min((-base[i] / direction[i] for i in range(len(base)) if direction[i] < 0), default=1e9)
    candidates = [lo, hi]
    for i, j in itertools.combinations(range(len(base)), 2):
        if slopes[i] != slopes[j]:
            s = (offsets[j] - offsets[i]) / (slopes[i] - slopes[j])
            if lo <= s <= hi:
                candidates.append(s)
    return min(float(np.max(offsets + s * slopes)) for s in candidates)


def flat_boxes(n: int, mu: float, f_max: float = 1e4, f_min: float = 0.0) -> ContactBoxes:
    return ContactBoxes.from_normals(np.tile([0.0, 0.0, 1.0], (n, 1)), mu, f_max, f_min)


@pytest.mark.parametrize(
    ("com_xy", "effort"),
    [
        ((0.0, 0.0), (200.0, 200.0, 200.0, 200.0)),
        ((0.05, -0.03), (100.0, 200.0, 150.0, 300.0)),
        ((-0.2, 0.15), (500.0, 80.0, 120.0, 90.0)),
    ],
)
def test_box_on_four_legs_matches_exact_min_max(com_xy, effort) -> None:
    mass, points = 60.0, rectangle(0.3, 0.2)
    com = np.array([*com_xy, 0.4])
    effort = np.array(effort)
    boxes = flat_boxes(4, mu=0.5)
    sol = min_torque_ratio(
        wrench_map(points, com),
        weight_wrench(mass, com, com),
        leg_actuators(4),
        np.zeros(4),
        effort,
        boxes,
    )
    assert sol.ok
    assert_static_equilibrium(points, sol.forces, mass, com)
    assert_in_boxes(sol.forces, boxes)
    np.testing.assert_allclose(sol.torques, -sol.forces[:, 2], atol=1e-12)
    assert sol.ratio == pytest.approx(np.max(sol.forces[:, 2] / effort), rel=1e-12)
    # Vertical loads = any particular solution + s * (1, -1, 1, -1).
    weight = mass * GRAVITY
    particular = np.linalg.lstsq(
        np.vstack([np.ones(4), points[:, 0], points[:, 1]]),
        np.array([weight, com[0] * weight, com[1] * weight]),
        rcond=None,
    )[0]
    oracle = exact_min_max_ratio(particular, np.array([1.0, -1.0, 1.0, -1.0]), effort)
    assert sol.ratio == pytest.approx(oracle, rel=2e-6)
    if com_xy == (0.0, 0.0):
        np.testing.assert_allclose(sol.forces[:, 2], weight / 4, rtol=1e-5)


def test_torque_minimisation_beats_arbitrary_distribution() -> None:
    # One weak leg: the best distribution unloads it along the (1,-1,1,-1) family until it and
    # its neighbours reach the same ratio: f_1 / e_1 = (W/4 - s) / E with f_1 = W/4 + s,
    # giving ratio = W / (2 (e_1 + E)). Equal sharing (the least-norm answer) gives W / (4 e_1).
    mass, points, com = 80.0, rectangle(0.25, 0.25), np.array([0.0, 0.0, 0.5])
    weak, strong = 60.0, 400.0
    effort = np.array([weak, strong, strong, strong])
    g, b = wrench_map(points, com), weight_wrench(mass, com, com)
    boxes = flat_boxes(4, mu=0.8)
    sol = min_torque_ratio(g, b, leg_actuators(4), np.zeros(4), effort, boxes)
    weight = mass * GRAVITY
    assert sol.ratio == pytest.approx(weight / (2 * (weak + strong)), rel=2e-6)
    least_norm = np.linalg.pinv(g) @ b
    assert np.max(least_norm[2::3] / effort) == pytest.approx(weight / (4 * weak), rel=1e-9)
    some_feasible = feasible(g, b, boxes)
    assert some_feasible.feasible
    for forces in (least_norm.reshape(4, 3), some_feasible.forces):
        other = np.max(np.abs(forces[:, 2]) / effort)
        assert other > 1.5 * sol.ratio
    assert sol.forces[0, 2] < weight / 8


def test_infeasible_when_com_outside_support_without_friction() -> None:
    # With mu = 0 only vertical forces exist. The CoM is d = 0.2 m beyond the x = +a edge:
    # any load F on that edge leaves |W - F| + F d (force + moment residual, moments about
    # the CoM), minimal at F = W for d < 1, so the least L1 residual is exactly W d.
    mass, a, d = 50.0, 0.3, 0.2
    points, com = rectangle(a, 0.2), np.array([a + d, 0.0, 0.6])
    g, b = wrench_map(points, com), weight_wrench(mass, com, com)
    boxes = flat_boxes(4, mu=0.0)
    result = feasible(g, b, boxes)
    assert not result.feasible and result.status == "infeasible"
    assert result.residual == pytest.approx(mass * GRAVITY * d, rel=1e-6)
    assert_in_boxes(result.forces, boxes)
    sol = min_torque_ratio(g, b, leg_actuators(4), np.zeros(4), np.full(4, 1e3), boxes)
    assert sol.status == "infeasible" and not sol.ok
    assert sol.residual == pytest.approx(result.residual, rel=1e-6)
    # Inside the support the same stance holds, with no residual.
    inside = np.array([a - d, 0.0, 0.6])
    ok = feasible(wrench_map(points, inside), weight_wrench(mass, inside, inside), boxes)
    assert ok.feasible and ok.residual < 1e-6


def slope_scene(theta: float, rotate_tangents: float, mu: float):
    """A block on an incline of angle theta (about world y); contacts in the slope plane."""
    down = np.array([np.cos(theta), 0.0, -np.sin(theta)])  # along the slope, downhill
    normal = np.array([np.sin(theta), 0.0, np.cos(theta)])
    side = np.cross(normal, down)
    points = np.array([u * down + v * side for u in (-0.3, 0.3) for v in (-0.2, 0.2)])
    com = 0.05 * normal
    c, s = np.cos(rotate_tangents), np.sin(rotate_tangents)
    t1, t2 = c * down + s * side, -s * down + c * side
    boxes = ContactBoxes(np.tile(normal, (4, 1)), np.tile(t1, (4, 1)), np.tile(t2, (4, 1)), mu, 1e4)
    origin = np.zeros(3)
    return points, com, boxes, wrench_map(points, origin), weight_wrench(20.0, com, origin)


@pytest.mark.parametrize(
    ("rotate", "mu_needed_factor"), [(0.0, 1.0), (np.pi / 4, 1.0 / np.sqrt(2.0))]
)
def test_slope_friction_threshold_follows_box_geometry(rotate, mu_needed_factor) -> None:
    # Holding the block takes a downhill-opposing friction of W sin(theta) against a normal
    # load W cos(theta). Tangents along the slope: the box admits it iff mu >= tan(theta).
    # Tangents turned 45 deg: the force splits equally on both, so mu >= tan(theta) / sqrt(2).
    theta = np.radians(25.0)
    threshold = np.tan(theta) * mu_needed_factor
    for mu, expect in ((threshold * 1.02, True), (threshold * 0.98, False)):
        points, com, boxes, g, b = slope_scene(theta, rotate, mu)
        result = feasible(g, b, boxes)
        assert result.feasible is expect, (mu, result.residual)
        if expect:
            assert_static_equilibrium(points, result.forces, 20.0, com)
            assert_in_boxes(result.forces, boxes)
        else:
            assert result.residual > 1e-3


def local_l1(forces: np.ndarray, boxes: ContactBoxes) -> float:
    """sum over contacts of f.n + |f.t1| + |f.t2|: the norm the refinement pass minimises."""
    comps = [
        np.einsum("ij,ij->i", forces, v) for v in (boxes.normal, boxes.tangent1, boxes.tangent2)
    ]
    return float(np.sum(comps[0]) + np.sum(np.abs(comps[1])) + np.sum(np.abs(comps[2])))


def world_frame_oracle(g, b, a_tau, g_j, effort, boxes) -> tuple[float, float]:
    """The optimum written directly in world forces, solved by HiGHS interior point.

    Returns the least worst ratio t*, then the least local L1 force norm among distributions
    whose ratio is at most t* (1 + 1e-6) + 1e-9 (what the refinement promises).
    """
    n = boxes.count
    m = 3 * n
    nv = m + 1 + 2 * n  # f, t, u (bounds on |f.t1|, |f.t2|)
    rows: list[np.ndarray] = []
    rhs: list[float] = []

    def add_row(coeffs: dict[int, np.ndarray | float], value: float) -> None:
        r = np.zeros(nv)
        for start, vals in coeffs.items():
            vals = np.atleast_1d(vals)
            r[start : start + len(vals)] += vals
        rows.append(r)
        rhs.append(value)

    for i in range(n):
        nrm, fi = boxes.normal[i], 3 * i
        add_row({fi: -nrm}, -boxes.f_min[i])
        if np.isfinite(boxes.f_max[i]):
            add_row({fi: nrm}, boxes.f_max[i])
        for k, tangent in enumerate((boxes.tangent1[i], boxes.tangent2[i])):
            for sign in (1.0, -1.0):
                add_row({fi: sign * tangent - boxes.mu[i] * nrm}, 0.0)
                add_row({fi: sign * tangent, m + 1 + 2 * i + k: -1.0}, 0.0)
    for j in range(len(g_j)):
        add_row({0: -a_tau[j] / effort[j], m: -1.0}, -g_j[j] / effort[j])
        add_row({0: a_tau[j] / effort[j], m: -1.0}, g_j[j] / effort[j])
    a_eq = np.hstack([g, np.zeros((6, 1 + 2 * n))])
    free = [(None, None)] * m

    def solve(cost: np.ndarray, t_max: float | None) -> float:
        res = linprog(
            cost,
            A_ub=np.array(rows),
            b_ub=np.array(rhs),
            A_eq=a_eq,
            b_eq=b,
            bounds=free + [(0.0, t_max)] + [(0.0, None)] * (2 * n),
            method="highs-ipm",
        )
        assert res.status == 0, res.message
        return float(res.fun)

    ratio = solve(np.eye(nv)[m], None)
    l1_cost = np.zeros(nv)
    l1_cost[:m] = boxes.normal.reshape(-1)
    l1_cost[m + 1 :] = 1.0
    return ratio, solve(l1_cost, ratio * (1 + 1e-6) + 1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_random_stances_respect_boxes_and_match_world_frame_oracle(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, nj, mass = int(rng.integers(3, 12)), int(rng.integers(1, 20)), 90.0
    points = rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 1.2], (n, 3))
    com = np.array([0.0, 0.0, 0.9]) + rng.normal(0.0, 0.05, 3)
    normals = rng.normal(0.0, 0.4, (n, 3)) + [0.0, 0.0, 1.0]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    t1, _ = tangent_basis(normals)
    angle = rng.uniform(0, np.pi, n)[:, None]  # arbitrary tangent orientation
    t2 = np.cross(normals, t1)
    t1, t2 = np.cos(angle) * t1 + np.sin(angle) * t2, -np.sin(angle) * t1 + np.cos(angle) * t2
    f_max = np.where(rng.random(n) < 0.3, np.inf, rng.uniform(300.0, 900.0, n))
    f_min = np.where(rng.random(n) < 0.3, rng.uniform(0.0, 20.0, n), 0.0)
    boxes = ContactBoxes(normals, t1, t2, rng.uniform(0.2, 1.0, n), f_max, f_min)
    g, b = wrench_map(points, com), weight_wrench(mass, com, com)
    a_tau = rng.normal(0.0, 0.3, (nj, 3 * n)) * (rng.random((nj, 3 * n)) < 0.5)
    g_j = rng.normal(0.0, 30.0, nj)
    effort = np.where(rng.random(nj) < 0.1, np.inf, rng.uniform(50.0, 400.0, nj))
    check = feasible(g, b, boxes)
    sol = min_torque_ratio(g, b, a_tau, g_j, effort, boxes)
    assert_in_boxes(sol.forces, boxes)
    assert_in_boxes(check.forces, boxes)
    assert check.feasible, check.residual  # these scenes are all holdable
    assert sol.ok, sol.message
    assert_static_equilibrium(points, sol.forces, mass, com, atol=1e-5)
    assert sol.residual < 1e-5
    np.testing.assert_allclose(sol.torques, g_j - a_tau @ sol.forces.reshape(-1), atol=1e-9)
    assert sol.ratio == pytest.approx(np.max(np.abs(sol.torques) / effort), rel=1e-12)
    oracle_ratio, oracle_l1 = world_frame_oracle(g, b, a_tau, g_j, effort, boxes)
    assert sol.ratio == pytest.approx(oracle_ratio, rel=3e-6, abs=1e-7)
    assert local_l1(sol.forces, boxes) == pytest.approx(oracle_l1, rel=1e-4)
    # A feasible but unoptimised distribution can never beat the optimum.
    assert np.max(np.abs(g_j - a_tau @ check.forces.reshape(-1)) / effort) >= sol.ratio - 1e-6


def test_refinement_picks_least_force_among_ratio_optima() -> None:
    # A block on four legs between two walls (normals +-x). Wall friction can take weight off
    # the legs only by squeezing the walls, which loads the "arm" actuators (tau = -f.n).
    # The first pass pins only the worst ratio; the refinement must return the least local
    # L1 force distribution among the ratio-optimal ones (checked by a world-frame LP).
    mass, com = 40.0, np.array([0.02, 0.01, 0.5])
    legs = rectangle(0.3, 0.3)
    walls = np.array([[-0.35, 0.0, 0.5], [0.35, 0.0, 0.5]])
    points = np.vstack([legs, walls])
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (4, 1)), [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]])
    boxes = ContactBoxes.from_normals(normals, 0.8, 1e4)
    g, b = wrench_map(points, com), weight_wrench(mass, com, com)
    a_tau = np.zeros((6, 18))
    for i, nrm in enumerate(normals):
        a_tau[i, 3 * i : 3 * i + 3] = nrm  # actuator i carries contact i's normal load
    effort = np.array([100.0, 100.0, 100.0, 100.0, 60.0, 60.0])
    args = (g, b, a_tau, np.zeros(6), effort, boxes)
    rough = min_torque_ratio(*args, refine=False)
    fine = min_torque_ratio(*args, refine=True)
    assert fine.ok and rough.ok
    assert fine.ratio == pytest.approx(rough.ratio, rel=2e-6)
    oracle_ratio, oracle_l1 = world_frame_oracle(*args)
    assert fine.ratio == pytest.approx(oracle_ratio, rel=2e-6)
    assert local_l1(fine.forces, boxes) == pytest.approx(oracle_l1, rel=1e-6)
    assert local_l1(fine.forces, boxes) <= local_l1(rough.forces, boxes) + 1e-6
    assert_static_equilibrium(points, fine.forces, mass, com)
    # The walls do carry weight here (else the legs alone would need ratio W / 400 > optimum).
    assert fine.ratio < mass * GRAVITY / 400.0 - 1e-3


def test_lower_normal_bound_and_upper_bound_are_enforced() -> None:
    # Square support of half-width a, CoM offset x: the front pair must carry
    # W (1 + x / a) / 2 in total. Minima of 30% W per leg sum to 120% W: never feasible.
    mass, a = 30.0, 0.2
    points = rectangle(a, a)
    weight = mass * GRAVITY

    def scene(x: float):
        com = np.array([x, 0.0, 0.3])
        return com, wrench_map(points, com), weight_wrench(mass, com, com)

    _, g, b = scene(0.02)
    assert not feasible(g, b, flat_boxes(4, 0.5, f_min=0.3 * weight)).feasible
    # x = 0.1: the front pair needs 0.75 W, more than 2 x 0.3 W, so a 0.3 W cap is infeasible.
    _, g_far, b_far = scene(0.1)
    assert not feasible(g_far, b_far, flat_boxes(4, 0.5, f_max=0.3 * weight)).feasible
    # x = 0.02: front legs 0.275 W each, back 0.225 W: inside [0.2 W, 0.3 W].
    com, g, b = scene(0.02)
    boxes = flat_boxes(4, 0.5, f_min=0.2 * weight, f_max=0.3 * weight)
    sol = min_torque_ratio(g, b, leg_actuators(4), np.zeros(4), np.full(4, 1e3), boxes)
    assert sol.ok
    assert_in_boxes(sol.forces, boxes)
    assert_static_equilibrium(points, sol.forces, mass, com)


def test_projection_lands_exactly_in_the_boxes() -> None:
    # The LP solver meets rows only to ~1e-7; the projection is what guarantees the boxes.
    rng = np.random.default_rng(1)
    normals = rng.normal(size=(5, 3)) + [0.0, 0.0, 2.0]
    boxes = ContactBoxes.from_normals(normals, 0.4, 100.0, f_min=1.0)
    problem = _local_problem(np.zeros((6, 15)), np.zeros(6), boxes)
    local = np.array(
        [[100.0 + 1e-7, 40.0 + 1e-6, -40.0], [1.0 - 1e-7, 0.0, 0.5], [50.0, -30.0, 1.0]]
        + [[20.0, 8.0, -8.0]] * 2
    )
    forces = _project_to_world(local.reshape(-1), problem)
    assert_in_boxes(forces, boxes)
    np.testing.assert_allclose(np.einsum("ij,ij->i", forces, boxes.normal)[3:], 20.0)


def test_tangent_basis_is_orthonormal_and_right_handed() -> None:
    rng = np.random.default_rng(0)
    normals = np.vstack([rng.normal(size=(50, 3)), np.eye(3), -np.eye(3)])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    t1, t2 = tangent_basis(normals)
    for u, v in ((t1, t2), (t1, normals), (t2, normals)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", u, v), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t1, axis=1), 1.0)
    np.testing.assert_allclose(np.cross(t1, t2), normals, atol=1e-12)
    t1_flat, t2_flat = tangent_basis([0.0, 0.0, 1.0])
    np.testing.assert_allclose(t1_flat, [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(t2_flat, [[0.0, 1.0, 0.0]])


def test_bad_inputs_are_rejected() -> None:
    z = np.array([[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="orthonormal"):
        ContactBoxes(z, [[1.0, 0.0, 0.1]], [[0.0, 1.0, 0.0]], 0.5, 100.0)
    with pytest.raises(ValueError, match="mu"):
        ContactBoxes.from_normals(z, -0.1, 100.0)
    with pytest.raises(ValueError, match="f_max"):
        ContactBoxes.from_normals(z, 0.5, 1.0, f_min=2.0)
    boxes = ContactBoxes.from_normals(z, 0.5, 100.0)
    with pytest.raises(ValueError, match="G must be"):
        feasible(np.zeros((6, 6)), np.zeros(6), boxes)
    with pytest.raises(ValueError, match="effort"):
        min_torque_ratio(np.zeros((6, 3)), np.zeros(6), np.zeros((1, 3)), [0.0], [0.0], boxes)


@pytest.mark.parametrize(("d", "slack", "held"), [(0.001, 1.0, True), (0.001, 0.1, False),
                                                  (0.2, 1.0, False)])
def test_a_stance_infeasible_by_a_hair_is_balanced_within_the_slack(d, slack, held) -> None:
    """A pose optimized with its forces on their bounds is balanced only to the solver's
    tolerance: the exact LP calls it infeasible. Without friction, a CoM d beyond the support
    edge misses equilibrium by exactly W d (see above): 0.49 N for 1 mm, within a 1 N slack
    (then solved, in the boxes, with that residual), not within 0.1 N, and 98 N for 20 cm."""
    mass, a = 50.0, 0.3
    points, com = rectangle(a, 0.2), np.array([a + d, 0.0, 0.6])
    g, b = wrench_map(points, com), weight_wrench(mass, com, com)
    boxes = flat_boxes(4, mu=0.0)
    exact = min_torque_ratio(g, b, leg_actuators(4), np.zeros(4), np.full(4, 1e3), boxes)
    assert exact.status == "infeasible"
    sol = min_torque_ratio(g, b, leg_actuators(4), np.zeros(4), np.full(4, 1e3), boxes,
                           equilibrium_slack=slack)
    assert sol.ok is held
    assert sol.residual == pytest.approx(mass * GRAVITY * d, rel=1e-6)
    assert_in_boxes(sol.forces, boxes)
    if held:  # the load sits on the edge nearest the CoM, the far legs carry nothing
        np.testing.assert_allclose(sol.forces[[0, 1], 2].sum(), mass * GRAVITY, rtol=1e-6)
        np.testing.assert_allclose(sol.forces[[2, 3], 2], 0.0, atol=1e-6)
        assert sol.ratio == pytest.approx(sol.forces[:, 2].max() / 1e3, rel=1e-6)


def test_a_degenerate_stance_the_simplex_leaves_undecided_is_still_judged() -> None:
    """A car-egress `lean_out` pose (both soles' corner forces at their lower bounds, a hair
    from balance) on which HiGHS's dual simplex ended with model status "Unknown": the judge
    then called a balanced pose unbalanced. The interior-point method decides it; the
    borderline rule then balances it within the slack."""
    data = np.load(Path(__file__).parent / "data" / "degenerate_stance_lp.npz")
    boxes = ContactBoxes(data["normal"], data["tangent1"], data["tangent2"], data["mu"],
                         data["f_max"], data["f_min"])
    solution = min_torque_ratio(data["base_map"], data["base_gravity"], data["joint_map"],
                                data["joint_gravity"], data["effort"], boxes,
                                equilibrium_slack=0.1)
    assert solution.status == "optimal"
    assert solution.residual < 0.1 and solution.ratio < 1.0
    # recomputed here: the forces balance the base to the slack and stay in their boxes
    f = solution.forces
    assert np.abs(data["base_map"] @ f.ravel() - data["base_gravity"]).sum() < 0.1
    normal = np.einsum("ij,ij->i", f, data["normal"])
    assert np.all(normal >= data["f_min"] - 1e-9) and np.all(normal <= data["f_max"] + 1e-9)
    for t in (data["tangent1"], data["tangent2"]):
        assert np.all(np.abs(np.einsum("ij,ij->i", f, t)) <= data["mu"] * normal + 1e-9)
