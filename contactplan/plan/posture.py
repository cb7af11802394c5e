"""Pose optimization (the paper's Eq. 1): a statically stable pose for one contact sample.

A sequence of QPs over (dq, f) built with `placo.Problem`. With the contact points held on
their targets, static equilibrium of the floating base is linear in the CoM c and the contact
forces f:  sum f_k = m g e_z  and  sum p_k x f_k = m g c x e_z,  so each QP keeps the
equilibrium rows exact in f and linear in dq through the CoM Jacobian. Planar contacts
constrain the sole frame (at most 6 independent rows, never the 12 rows of pinned corners)
and carry their forces at the corners. Costs (orientation, nominal, hand force) are
Gauss-Newton soft terms; the one-sided ones (hinge keep-out, joint margin, sphere-environment
collision) are hinges of their linearization, exact in the QP through slack variables, for
the rows within a band of their kink.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import placo

from contactplan.model.collision_spheres import (
    SphereSet,
    joint_placements,
    resting_bodies,
    sphere_jacobians,
    sphere_positions,
    touching_bodies,
)
from contactplan.model.environment import BOUND_SLACK, Environment, NearestBodies
from contactplan.model.robot import LWA, RobotModel
from contactplan.plan.problem import ContactTarget, PoseProblem
from contactplan.spec.task import PlannerSpec

GRAVITY = 9.81
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class PostureSettings:
    """Numerical settings of the sequential QP."""

    max_iterations: int = 60
    step_joint: float = 0.25  # rad per iteration
    step_base: float = 0.08  # m per iteration
    damping: float = 1e-3  # Levenberg-Marquardt weight on ||dq||^2
    tolerance: float = 1e-5  # stop when the step is this small (inf-norm)
    contact_tolerance: float = 1e-3
    # stop a solve whose steps cycle at the smallest trust region (False: run it on to
    # max_iterations, as before session 6; kept to compare the two)
    stop_when_settled: bool = True
    # hinge costs exact in the QP (`_Rows.add_hinge`; False: Gauss-Newton rows on the active
    # ones, as before session 18, kept to compare); rows (keep-out [m], collision [m], joint
    # margin [rad]) this close to their kink enter before they switch on
    exact_hinges: bool = True
    hinge_band: float = 0.02
    # stop when the costs at the last `cost_window` + 1 iterates agree within this share
    # (with the contacts held): 0 switches it off
    cost_tolerance: float = 1e-6
    cost_window: int = 3
    joint_hinge_band: float = 0.05


    @classmethod
    def from_spec(cls, planner: PlannerSpec) -> PostureSettings:
        """The settings a task file's `planner` section gives (the rest: defaults)."""
        return cls(max_iterations=planner.max_iterations,
                   contact_tolerance=planner.contact_tolerance,
                   exact_hinges=planner.exact_hinges, cost_tolerance=planner.cost_tolerance)


@dataclass
class PostureResult:
    """The optimized pose and how well it satisfies the contact constraints."""

    q: np.ndarray
    forces: np.ndarray  # (n_force_points, 3) from the last QP (not the torque-optimal ones)
    iterations: int
    converged: bool
    contact_error: float  # worst contact error [m] (planar: worst corner off the plane/target)
    solve_time: float
    qp_failures: int = 0
    history: list[float] = field(default_factory=list)


def _2d(a: np.ndarray) -> np.ndarray:
    """`np.atleast_2d` for the float arrays built here, without its generic overhead (it
    runs for every row of every QP)."""
    if type(a) is np.ndarray and a.dtype == np.float64:
        if a.ndim == 2:
            return a
        if a.ndim == 1:
            return a[None, :]
    return np.atleast_2d(a)


def _1d(b: np.ndarray) -> np.ndarray:
    """`np.atleast_1d` likewise."""
    if type(b) is np.ndarray and b.dtype == np.float64 and b.ndim >= 1:
        return b
    return np.atleast_1d(b)


def _expr(a: np.ndarray, b: np.ndarray) -> placo.Expression:
    e = placo.Expression()
    e.A = _2d(a)
    e.b = _1d(b)
    return e


class _Blocks:
    """Rows over the stacked QP variables x = [dq (nv), f (3 m)]."""

    def __init__(self, nv: int, m: int) -> None:
        self.nv = nv
        self.n = nv + 3 * m

    def on_dq(self, a: np.ndarray) -> np.ndarray:
        a = _2d(a)
        out = np.zeros((a.shape[0], self.n))
        out[:, : self.nv] = a
        return out

    def on_f(self, k: int, a: np.ndarray) -> np.ndarray:
        a = _2d(a)
        out = np.zeros((a.shape[0], self.n))
        out[:, self.nv + 3 * k : self.nv + 3 * k + 3] = a
        return out


def contact_errors(robot: RobotModel, contacts: list[ContactTarget]) -> list[float]:
    """Per contact: distance of the point (planar: of every corner) to its target/surface."""
    errors = []
    for c in contacts:
        if c.kind == "point":
            p = robot.position(c.frame)
            # a free point contact may be anywhere on its face, not off its edge in the plane
            target = c.position if c.position is not None else c.surface.closest(p)
            errors.append(float(np.linalg.norm(p - target)))
            continue
        worst = 0.0
        for corner in c.force_frames:
            p = robot.position(corner)
            worst = max(worst, abs(float(c.surface.normal @ (p - c.surface.origin))))
        if c.position is not None:
            anchor = robot.position(c.anchor)
            offset = anchor - c.position
            offset -= c.surface.normal * float(c.surface.normal @ offset)  # in-plane error
            worst = max(worst, float(np.linalg.norm(offset)))
        if c.yaw is not None:
            x = robot.rotation(c.frame)[:, 0]
            side = float(x @ np.cross(c.surface.normal, c.yaw_direction))
            worst = max(worst, abs(side) * 0.1)  # 0.1 m lever: yaw error as a corner shift
        errors.append(worst)
    return errors


@dataclass
class _Setup:
    """What one solve's QPs share: sizes and the rows that do not depend on q.

    Built once per `solve` (a problem is not changed while it is being solved). Rows are the
    ones the per-row code built, so the QPs are the same to the last bit.
    """

    problem: PoseProblem
    blocks: _Blocks
    force_frames: list[tuple[ContactTarget, str]]
    force_balance: placo.Expression  # sum f = m g e_z, divided by m g
    constant_inequalities: placo.Expression  # force boxes, joint limits, step bounds (b varies)
    force_box_b: np.ndarray  # (6 m,)
    damping: placo.Expression  # dq
    force_regularization: placo.Expression  # f
    nominal: placo.Expression  # joints (b varies)
    contact_force: list[tuple[placo.Expression, float]]  # forces of named contacts, weights
    excluded: np.ndarray | None  # (spheres, bodies) exclusion mask for the collision query
    resting: tuple[np.ndarray, np.ndarray] | None  # spheres resting on contact bodies, mask
    surfaces: list[_SurfaceAxes]  # per contact
    frame_ids: list[tuple[int, int]]  # per contact: pinocchio ids of its frame and its anchor
    force_frame_ids: list[int]  # per force point
    orientation_ids: list[tuple[str, int, float]]  # orientation costs: frame, id, weight
    # spheres on a link a planar contact fixes in all six directions (target and yaw given):
    # the QP's contact rows hold it, so their collision rows are constant over any step
    fixed_spheres: np.ndarray | None = None
    step_bounds: dict[float, np.ndarray] = field(default_factory=dict)  # -step per trust region
    moment: placo.Expression = field(default_factory=placo.Expression)  # reused every QP
    ready: dict[tuple, placo.ProblemConstraint] = field(default_factory=dict)  # see _Rows

    def prebuild(self, damping: float, nominal: float) -> None:
        """The placo constraints of the expressions above, made once per solve (`_Rows`):
        wrapping a 200-row expression costs as much as copying it twice. placo stores
        ``e == 0`` as e and ``e <= 0`` as (-A, 0 - b), the rules `sync_*` apply to the rows
        that change between QPs."""
        ready = self.ready
        ready[("eq", id(self.force_balance))] = self.force_balance == 0
        ready[("eq", id(self.moment))] = self.moment == 0
        ready[("le", id(self.constant_inequalities))] = self.constant_inequalities <= 0
        for expression, weight in [(self.damping, damping), (self.force_regularization, 1e-10),
                                   (self.nominal, nominal), *self.contact_force]:
            if weight > 0:
                constraint = expression == 0
                constraint.configure("soft", weight)
                ready[("soft", id(expression), weight)] = constraint

    def sync_bounds(self, b: np.ndarray) -> None:
        """`constant_inequalities.b = b`, and in its ``<= 0`` constraint."""
        self.constant_inequalities.b = b
        constraint = self.ready.get(("le", id(self.constant_inequalities)))
        if constraint is not None:
            constraint.expression.b = 0.0 - b

    def sync_nominal(self, b: np.ndarray, weight: float) -> None:
        """`nominal.b = b`, and in its soft constraint."""
        self.nominal.b = b
        constraint = self.ready.get(("soft", id(self.nominal), weight))
        if constraint is not None:
            constraint.expression.b = b

    def sync_moment(self, a: np.ndarray, b: np.ndarray) -> None:
        """`moment.A, moment.b = a, b`, and in its ``== 0`` constraint."""
        self.moment.A = a
        self.moment.b = b
        constraint = self.ready.get(("eq", id(self.moment)))
        if constraint is not None:
            constraint.expression.A = a
            constraint.expression.b = b


@dataclass(frozen=True)
class _SurfaceAxes:
    """A contact's surface frame, and the sole's side direction for a fixed yaw."""

    normal: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    origin: np.ndarray
    half_extents: tuple[float, float]
    side: np.ndarray | None  # normal x yaw direction (planar contact with a yaw)

    @classmethod
    def of(cls, c: ContactTarget) -> _SurfaceAxes:
        normal = c.surface.normal
        side = np.cross(normal, c.yaw_direction) if c.kind == "planar" and c.yaw is not None \
            else None
        return cls(normal, c.surface.u_axis, c.surface.v_axis, c.surface.origin,
                   c.surface.half_extents, side)


def _force_box_rows(blocks: _Blocks, force_frames: list[tuple[ContactTarget, str]]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's box friction model as `A x + b <= 0` rows, per force point in order."""
    rows, b = [], []
    for k, (c, _) in enumerate(force_frames):
        n, t1, t2 = c.surface.normal, c.surface.u_axis, c.surface.v_axis
        rows += [blocks.on_f(k, -n), blocks.on_f(k, n)]
        b += [np.array([c.force_min]), np.array([-c.force_max])]
        for t in (t1, t2):
            rows += [blocks.on_f(k, t - c.mu * n), blocks.on_f(k, -t - c.mu * n)]
            b += [np.zeros(1), np.zeros(1)]
    if not rows:
        return np.zeros((0, blocks.n)), np.zeros(0)
    return np.vstack(rows), np.concatenate(b)


Soft = tuple[np.ndarray, np.ndarray, float] | tuple[placo.Expression, float]


class _Rows:
    """The constraints of one QP, collected in order and handed to placo in a few blocks.

    placo stacks the hard equalities in the order they were added and the hard inequalities
    likewise, each group separately, and adds each soft row to the objective in order. Stacked
    blocks of hard rows therefore give the very same QP as one constraint per row (measured
    bit-for-bit on a whole plan), for three or four calls instead of ~90; rows that
    do not change within a solve come as ready-made placo expressions.
    """

    def __init__(self, blocks: _Blocks, soft_equalities: bool,
                 ready: dict[tuple, placo.ProblemConstraint] | None = None) -> None:
        self.blocks = blocks
        self.soft_equalities = soft_equalities
        # constraints made beforehand for some expressions, by (kind, id(expression)[, weight])
        # and equal to wrapping them now (`_Setup.prebuild`)
        self.ready = ready or {}
        self.eq_a: list[np.ndarray] = []  # dq columns only (the force columns are zero)
        self.eq_b: list[np.ndarray] = []
        self.eq_tail: list[placo.Expression] = []  # after eq_a, in order
        self.ineq_a: list[np.ndarray] = []
        self.ineq_b: list[np.ndarray] = []
        self.ineq_tail: list[placo.Expression] = []  # after ineq_a, in order
        self.soft: list[Soft] = []
        # hinge rows w * min(a dq + b, 0)^2 (`add_hinge`), exact in the QP through slacks
        self.hinges: list[tuple[np.ndarray, np.ndarray, float]] = []
        # with hard equalities: the equality and soft rows in call order, from which
        # `softened` makes the rows the same calls give with soft equalities
        self.log: list[tuple[Any, ...]] = []

    def equality(self, a: np.ndarray, b: np.ndarray) -> None:
        """``a dq + b = 0`` (``a`` covers the dq columns only)."""
        if self.soft_equalities:
            self.soft.append((self.blocks.on_dq(a), b, HARD_WEIGHT))
        else:
            assert not self.eq_tail, "array rows after expression rows would change the order"
            self.eq_a.append(_2d(a))
            self.eq_b.append(_1d(b))
            self.log.append(("eq", a, b))

    def equality_row(self, a: np.ndarray, b: float) -> None:
        """`equality` of one row (``a`` of shape (nv,), ``b`` a number)."""
        if self.soft_equalities:
            self.soft.append((self.blocks.on_dq(a), np.array([b]), HARD_WEIGHT))
        else:
            assert not self.eq_tail, "array rows after expression rows would change the order"
            self.eq_a.append(a[None, :])
            self.eq_b.append(np.array([b]))
            self.log.append(("row", a, b))

    def equality_expression(self, expression: placo.Expression) -> None:
        if self.soft_equalities:
            self.soft.append((expression, HARD_WEIGHT))
        else:
            self.eq_tail.append(expression)
            self.log.append(("expression", expression))

    def inequality(self, a: np.ndarray, b: np.ndarray) -> None:
        """``a x + b <= 0``."""
        assert not self.ineq_tail, "array rows after expression rows would change the order"
        self.ineq_a.append(_2d(a))
        self.ineq_b.append(_1d(b))

    def inequality_expression(self, expression: placo.Expression) -> None:
        """``expression <= 0``."""
        self.ineq_tail.append(expression)

    def add_soft(self, a: np.ndarray, b: np.ndarray, weight: float) -> None:
        if weight > 0:
            self.soft.append((a, b, weight))
            if not self.soft_equalities:
                self.log.append(("soft", self.soft[-1]))

    def add_soft_expression(self, expression: placo.Expression, weight: float) -> None:
        if weight > 0:
            self.soft.append((expression, weight))
            if not self.soft_equalities:
                self.log.append(("soft", self.soft[-1]))

    def add_hinge(self, a: np.ndarray, b: np.ndarray, weight: float) -> None:
        """``weight * sum min(a dq + b, 0)^2`` (``a`` covers the dq columns only): a one-sided
        cost, zero where the linearized value is non-negative.

        As ``min_{s >= 0} (a dq + b - s)^2`` with a slack s per row, so the QP sees the hinge
        itself and not its active rows frozen at the current pose: a soft equality on the
        rows active now would also pull a row that the step takes past zero back onto zero,
        and leave out a row that the step takes below it; the iterates then cycle across the
        kink (every solve ran into the trust-region shrink and stopped there, unconverged).
        """
        if weight > 0 and len(b):
            self.hinges.append((_2d(a), _1d(b), weight))

    def add_active(self, a: np.ndarray, b: np.ndarray, weight: float) -> None:
        """`add_hinge`'s cost as Gauss-Newton soft rows on the rows active now (b < 0): the
        optimizer's hinges before session 18, kept to compare (`exact_hinges`)."""
        active = np.flatnonzero(_1d(b) < 0.0)
        if len(active):
            self.add_soft(self.blocks.on_dq(_2d(a)[active]), _1d(b)[active], weight)

    def value_at_zero(self) -> float:
        """The QP's objective at x = 0: the costs at the pose the rows were built at (the
        terms on the forces, zero at x = 0, aside)."""
        total = 0.0
        for soft in self.soft:
            b = np.asarray(soft[0].b) if len(soft) == 2 else soft[1]
            total += soft[-1] * float(b @ b)
        for _, b, weight in self.hinges:
            low = np.minimum(b, 0.0)
            total += weight * float(low @ low)
        return total

    def softened(self) -> _Rows:
        """The rows these calls give with soft equalities (for the retry of a QP whose hard
        equalities have no solution): the same inequalities, and the soft rows in call order
        with each equality as a soft row of weight HARD_WEIGHT, as `equality*` build them."""
        assert not self.soft_equalities
        rows = _Rows(self.blocks, True, self.ready)
        rows.ineq_a, rows.ineq_b, rows.ineq_tail = self.ineq_a, self.ineq_b, self.ineq_tail
        rows.hinges = self.hinges
        for entry in self.log:
            if entry[0] == "soft":
                rows.soft.append(entry[1])
            elif entry[0] == "eq":
                rows.equality(entry[1], entry[2])
            elif entry[0] == "row":
                rows.equality_row(entry[1], entry[2])
            else:
                rows.equality_expression(entry[1])
        return rows

    def problem(self, n: int) -> tuple[placo.Problem, placo.Variable]:
        qp = placo.Problem()
        qp.regularization = 1e-12  # placo's default (1e-8) on forces in newtons biases poses
        x = qp.add_variable(n)
        if self.eq_a:
            dq = np.vstack(self.eq_a)
            a = np.zeros((len(dq), n))
            a[:, :dq.shape[1]] = dq
            qp.add_constraint(_expr(a, np.concatenate(self.eq_b)) == 0)
        ready = self.ready
        for expression in self.eq_tail:
            constraint = ready.get(("eq", id(expression)))
            qp.add_constraint(expression == 0 if constraint is None else constraint)
        if self.ineq_a:
            qp.add_constraint(_expr(np.vstack(self.ineq_a), np.concatenate(self.ineq_b)) <= 0)
        for expression in self.ineq_tail:
            constraint = ready.get(("le", id(expression)))
            qp.add_constraint(expression <= 0 if constraint is None else constraint)
        for soft in self.soft:
            if len(soft) == 2:
                constraint = ready.get(("soft", id(soft[0]), soft[1]))
                if constraint is None:
                    qp.add_constraint(soft[0] == 0).configure("soft", soft[1])
                else:
                    qp.add_constraint(constraint)
            else:
                qp.add_constraint(_expr(soft[0], soft[1]) == 0).configure("soft", soft[2])
        self.add_hinges_to(qp, n)
        return qp, x

    def add_hinges_to(self, qp: placo.Problem, n: int) -> None:
        """The hinge rows as soft rows on [x, s] (one group per `add_hinge` call) and s >= 0,
        the slacks s a variable after x (placo pads the narrower rows before them)."""
        if not self.hinges:
            return
        r = sum(len(b) for _, b, _ in self.hinges)
        qp.add_variable(r)
        k = 0
        for a, b, weight in self.hinges:
            rows = np.zeros((len(b), n + r))
            rows[:, :a.shape[1]] = a
            rows[np.arange(len(b)), n + k + np.arange(len(b))] = -1.0
            qp.add_constraint(_expr(rows, b) == 0).configure("soft", weight)
            k += len(b)
        slacks = np.zeros((r, n + r))
        slacks[:, n:] = -np.eye(r)
        qp.add_constraint(_expr(slacks, np.zeros(r)) <= 0)


MIN_TRUST_SCALE = 1e-3  # smallest trust-region factor on the step bounds
HARD_WEIGHT = 1e4  # weight of the equalities when a QP is retried with them soft
RESTING_MARGIN = 0.0  # m kept between a resting link and its contact's body: on it, not in it


@dataclass(eq=False)
class _FarBounds:
    """Lower bounds on each sphere's distance to the bodies it may not touch: `far` [m]
    (distance minus radius, as queried) held at `points`; a distance is 1-Lipschitz in the
    sphere's centre, so it is at least far - |p - points| at p. -inf: not queried yet."""

    excluded: np.ndarray  # the exclusion mask the bounds are for
    points: np.ndarray  # (N, 3)
    far: np.ndarray  # (N,)


class PostureOptimizer:
    """Solves pose problems for one robot in one environment (reusable across problems)."""

    def __init__(self, robot: RobotModel, env: Environment, spheres: SphereSet | None,
                 settings: PostureSettings | None = None) -> None:
        self.robot = robot
        self.env = env
        self.spheres = spheres
        self.settings = settings or PostureSettings()
        self.weight = robot.mass * GRAVITY
        self._scale = 1.0
        self._value = 0.0  # the last QP's objective at a zero step (`_Rows.value_at_zero`)
        self._setup: _Setup | None = None
        self._rows: tuple[_Rows, int, int] | None = None  # the last hard QP's rows (`_soft_retry`)
        self._around_cache: dict[str, np.ndarray] = {}
        self._mask_cache: dict[tuple[tuple[str, str, str], ...], np.ndarray] = {}
        self._far: dict[int, _FarBounds] = {}  # per exclusion mask (they are cached, read-only)
        self._resting_cache: dict[tuple[tuple[str, str, str], ...],
                                  tuple[np.ndarray, np.ndarray]] = {}

    def _setup_for(self, problem: PoseProblem) -> _Setup:
        """The rows shared by the QPs of one solve (rebuilt for every solve)."""
        robot = self.robot
        force_frames = [(c, f) for c in problem.contacts for f in c.force_frames]
        m = len(force_frames)
        blocks = _Blocks(robot.nv, m)
        force_rows = np.zeros((3, blocks.n))
        for k in range(m):
            force_rows += blocks.on_f(k, np.eye(3))
        boxes, box_b = _force_box_rows(blocks, force_frames)
        joints = blocks.on_dq(np.hstack([np.zeros((robot.nj, 6)), np.eye(robot.nj)]))
        eye = blocks.on_dq(np.eye(robot.nv))
        reg = np.zeros((3 * m, blocks.n))
        reg[:, robot.nv:] = np.eye(3 * m)
        contact_force = []
        k = 0
        for c in problem.contacts:
            weight = problem.costs.contact_force.get(c.name, 0.0)
            for _ in c.force_frames:
                if weight > 0:
                    contact_force.append((_expr(blocks.on_f(k, np.eye(3)), np.zeros(3)), weight))
                k += 1
        inequalities = np.vstack([boxes, joints, -joints, eye, -eye])
        excluded = resting = fixed = None
        if self.spheres is not None:
            excluded = self._exclusion_mask(problem)
            resting = self._resting_for(problem)
            if self.settings.exact_hinges:  # the old rows, cycling, amplify any rounding
                fixed = np.isin(self.spheres.joint, self._fixed_joints(problem))
        return _Setup(
            problem=problem,
            blocks=blocks,
            force_frames=force_frames,
            force_balance=_expr(force_rows / self.weight, -np.array([0.0, 0.0, 1.0])),
            constant_inequalities=_expr(inequalities, np.zeros(len(inequalities))),
            force_box_b=box_b,
            damping=_expr(eye, np.zeros(robot.nv)),
            force_regularization=_expr(reg, np.zeros(3 * m)),
            nominal=_expr(joints, np.zeros(robot.nj)),
            contact_force=contact_force,
            excluded=excluded,
            resting=resting,
            surfaces=[_SurfaceAxes.of(c) for c in problem.contacts],
            frame_ids=[(robot.frame_id(c.frame), robot.frame_id(c.anchor))
                       for c in problem.contacts],
            force_frame_ids=[robot.frame_id(frame) for _, frame in force_frames],
            orientation_ids=[(frame, robot.frame_id(frame), weight)
                             for frame, weight in problem.costs.orientation.items()],
            fixed_spheres=fixed,
        )

    def _fixed_joints(self, problem: PoseProblem) -> list[int]:
        """The joints whose bodies a planar contact pins in all six directions: its sole's
        target (u, v through the anchor on the same body, height) and yaw are given."""
        frames = self.robot.model.frames
        out = []
        for c in problem.contacts:
            if c.kind != "planar" or c.position is None or c.yaw is None:
                continue
            joint = int(frames[self.robot.frame_id(c.frame)].parentJoint)
            if int(frames[self.robot.frame_id(c.anchor)].parentJoint) == joint:
                out.append(joint)
        return out

    def _prebuilt_setup(self, problem: PoseProblem) -> _Setup:
        """`_setup_for`, with the placo constraints of its expressions made (`prebuild`)."""
        setup = self._setup_for(problem)
        setup.prebuild(self.settings.damping, problem.costs.nominal)
        return setup

    def _current_setup(self, problem: PoseProblem) -> _Setup:
        if self._setup is None or self._setup.problem is not problem:
            self._setup = self._prebuilt_setup(problem)
        return self._setup

    # --- one QP --------------------------------------------------------------------------

    def _qp(self, problem: PoseProblem, q: np.ndarray, soft_equalities: bool
            ) -> tuple[np.ndarray, np.ndarray]:
        robot, s = self.robot, self.settings
        setup = self._current_setup(problem)
        robot.update(q)
        blocks = setup.blocks
        m = len(setup.force_frames)
        rows = _Rows(blocks, soft_equalities, setup.ready)

        # contact constraints. The pinocchio accessors of `RobotModel` (`jacobian`, `position`,
        # `rotation`) called directly with the frame ids of the set-up: the same arrays (a
        # rotation is copied to C order as `rotation` does, so every product below gets the
        # same operands in the same layout), without a name lookup per call.
        model, data, oMf = robot.model, robot.data, robot.data.oMf
        for c, axes, (fid, anchor_id) in zip(problem.contacts, setup.surfaces, setup.frame_ids,
                                             strict=True):
            jac = pin.getFrameJacobian(model, data, fid, LWA)
            p = oMf[fid].translation.copy()
            n = axes.normal
            if c.position is not None:
                anchor_jac = pin.getFrameJacobian(model, data, anchor_id, LWA)[:3] \
                    if c.anchor != c.frame else jac[:3]
                anchor = oMf[anchor_id].translation.copy()
                if c.kind == "planar":
                    # the sole plane is fixed by the rows below: pin the anchor's (u, v) only,
                    # plus the sole's height, so no row is redundant
                    for axis in (axes.u_axis, axes.v_axis):
                        rows.equality_row(axis @ anchor_jac, axis @ (anchor - c.position))
                    rows.equality_row(n @ jac[:3], n @ (p - axes.origin))
                else:
                    rows.equality(anchor_jac, anchor - c.position)
            else:
                rows.equality_row(n @ jac[:3], n @ (p - axes.origin))
                local = p - axes.origin
                for axis, half in ((axes.u_axis, axes.half_extents[0]),
                                   (axes.v_axis, axes.half_extents[1])):
                    row = blocks.on_dq(axis @ jac[:3])
                    coordinate = float(axis @ local)
                    if abs(coordinate) <= half:  # stay on the surface
                        rows.inequality(row, np.array([coordinate - half]))
                        rows.inequality(-row, np.array([-coordinate - half]))
                    else:  # off its edge: pull it back on (a hard bound could be out of reach)
                        edge = np.sign(coordinate) * half * 0.9
                        rows.add_soft(row, np.array([coordinate - edge]), HARD_WEIGHT)
            if c.kind == "planar":
                rot = oMf[fid].rotation.copy()
                z_axis, x_axis = rot[:, 2], rot[:, 0]
                dz = -pin.skew(z_axis) @ jac[3:]
                for t in (axes.u_axis, axes.v_axis):
                    rows.equality_row(t @ dz, t @ z_axis)
                if axes.side is not None:
                    dx = -pin.skew(x_axis) @ jac[3:]
                    rows.equality_row(axes.side @ dx, axes.side @ x_axis)

        # static equilibrium, linear in (c, f) with the force points where they are now
        com, jcom = robot.com(), robot.com_jacobian()
        w = self.weight
        moment_rows = np.zeros((3, blocks.n))
        if m:
            # pin.skew(p) = [[0, -z, y], [z, 0, -x], [-y, x, 0]] per force point, added to its
            # zero block entry by entry (the same sums as one += pin.skew per point)
            points = np.array([oMf[i].translation for i in setup.force_frame_ids])
            block = moment_rows[:, robot.nv:]
            block[0, 1::3] += -points[:, 2]
            block[0, 2::3] += points[:, 1]
            block[1, 0::3] += points[:, 2]
            block[1, 2::3] += -points[:, 0]
            block[2, 0::3] += -points[:, 1]
            block[2, 1::3] += points[:, 0]
        perp = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # c -> c x e_z
        moment_rows[:, :robot.nv] -= w * (perp @ jcom)
        rows.equality_expression(setup.force_balance)
        setup.sync_moment(moment_rows / w, -perp @ com)
        rows.equality_expression(setup.moment)

        # force boxes (the paper's box friction model), joint limits and step bounds
        qj = q[7:]
        bound = setup.step_bounds.get(self._scale)  # -step for this trust region, kept
        if bound is None:
            step = np.full(robot.nv, s.step_joint * self._scale)
            step[:3] = s.step_base * self._scale
            bound = setup.step_bounds[self._scale] = -step
        setup.sync_bounds(np.concatenate([setup.force_box_b, qj - robot.q_max, robot.q_min - qj,
                                          bound, bound]))
        rows.inequality_expression(setup.constant_inequalities)

        # costs
        hinge = rows.add_hinge if s.exact_hinges else rows.add_active
        self._costs(problem, q, blocks, rows.add_soft, rows.add_soft_expression, hinge)
        rows.add_soft_expression(setup.damping, s.damping)
        rows.add_soft_expression(setup.force_regularization, 1e-10)
        self._rows = (rows, blocks.n, m) if not soft_equalities else None
        if s.cost_tolerance > 0:  # only the cost-window stop reads it
            self._value = rows.value_at_zero()
        qp, x = rows.problem(blocks.n)
        qp.solve()
        value = np.asarray(x.value)
        return value[: robot.nv], value[robot.nv:].reshape(m, 3)

    def _soft_retry(self) -> tuple[np.ndarray, np.ndarray]:
        """`_qp(problem, q, soft_equalities=True)` after `_qp(problem, q, False)` raised: the
        same rows (the kinematics, costs and collision query of that call, which depend on q
        alone), with the equalities soft, without computing them again."""
        assert self._rows is not None, "no QP with hard equalities to retry"
        rows, n, m = self._rows
        qp, x = rows.softened().problem(n)
        qp.solve()
        value = np.asarray(x.value)
        nv = self.robot.nv
        return value[:nv], value[nv:].reshape(m, 3)

    def _costs(self, problem: PoseProblem, q: np.ndarray, blocks: _Blocks, soft,
               soft_expression, hinge) -> None:
        robot, costs = self.robot, problem.costs
        setup = self._current_setup(problem)
        # orientation of named frames towards their nominal orientation (the accessors of
        # `RobotModel` by frame id, as in `_qp`)
        model, data, oMf = robot.model, robot.data, robot.data.oMf
        for frame, fid, weight in setup.orientation_ids:
            target = self._nominal_rotation(problem, frame)
            rot = oMf[fid].rotation.copy()
            error = pin.log3(rot @ target.T)
            soft(blocks.on_dq(pin.getFrameJacobian(model, data, fid, LWA)[3:]), error, weight)
        # joints towards the nominal pose
        setup.sync_nominal(q[7:] - problem.q_nominal[7:], costs.nominal)
        soft_expression(setup.nominal, costs.nominal)
        # external force on named contacts (e.g. the hands)
        for expression, weight in setup.contact_force:
            soft_expression(expression, weight)
        # hinge keep-out costs r(x) = min(x, 0)^2 on the points' coordinates, exact in the
        # QP (`_Rows.add_hinge`) for the rows within `hinge_band` of their kink
        band = self.settings.hinge_band if self.settings.exact_hinges else 0.0
        for h in costs.keep_out:
            axis = AXES[h.axis]
            p = robot.position(h.point)[axis]
            near_min = h.min is not None and p - h.min < band
            near_max = h.max is not None and h.max - p < band
            if near_min or near_max:  # the Jacobian only for a hinge that may switch on
                row = robot.jacobian(h.point)[axis]
                if near_min:
                    hinge(row, np.array([p - h.min]), h.weight)
                if near_max:
                    hinge(-row, np.array([h.max - p]), h.weight)
        # joints near their limits: the same hinge on the distance to the margin's edge
        if costs.joint_margin_weight > 0 and costs.joint_margin > 0:
            qj = q[7:]
            lower = robot.model.lowerPositionLimit[7:] + costs.joint_margin
            upper = robot.model.upperPositionLimit[7:] - costs.joint_margin
            for side, value in ((1.0, qj - lower), (-1.0, upper - qj)):
                near = np.flatnonzero(value < (self.settings.joint_hinge_band
                                               if self.settings.exact_hinges else 0.0))
                if len(near):
                    rows = np.zeros((len(near), robot.nv))
                    rows[np.arange(len(near)), 6 + near] = side
                    hinge(rows, value[near], costs.joint_margin_weight)
        # collision: hinge on the signed distance of robot spheres to the environment
        if self.spheres is not None and costs.collision_weight > 0:
            placements = joint_placements(robot, self.spheres)  # for centres and Jacobians
            positions = sphere_positions(robot, self.spheres, placements)
            deficit, grad, rows = self._near(problem, positions, costs.collision_margin, band)
            if setup.fixed_spheres is not None and len(rows):
                moving = ~setup.fixed_spheres[rows]  # the others' rows are constant
                deficit, grad, rows = deficit[moving], grad[moving], rows[moving]
            if len(rows):
                jac = sphere_jacobians(robot, self.spheres, positions, rows, placements)
                hinge(np.einsum("ni,niv->nv", grad, jac), deficit, costs.collision_weight)

    def _near(self, problem: PoseProblem, positions: np.ndarray, margin: float,
              band: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Spheres (at `positions`) closer than `margin` (+ `band`) to a body they may not
        touch, or than RESTING_MARGIN (+ `band`) to a body they may only rest on: (distance -
        that margin, gradient, sphere). With a band, spheres not in the margin yet come too
        (deficit in [0, band)): the QP's hinge (`_Rows.add_hinge`) sees the spheres its step
        may push in.

        Only the spheres that may be within the margin are queried (`_FarBounds`: a sphere
        whose distance was d where it was last queried is at least d - (how far it has moved
        since) from every body now). The query of a sphere gives its distance, nearest body and
        gradient to the last bit whichever other spheres it is asked with, so the rows, their
        distances and gradients are those of querying every sphere. The resting spheres (a
        few dozen, on their contact's body only) are queried every time.
        """
        assert self.spheres is not None
        excluded = self._excluded(problem)
        state, step = self._far_bounds(excluded, positions)
        # `not (far enough)` rather than `close`: a nan position is queried, never skipped
        ask = np.flatnonzero(~(state.far - step > margin + band + BOUND_SLACK))
        resting, mask = self._resting(problem)
        if len(ask) and len(resting):  # both in one query (`_nearest_both`)
            both = self._nearest_both(positions, ask, excluded[ask], resting, mask)
            na = len(ask)
            state.far[ask] = both.distance[:na]  # what `_query` records
            state.points[ask] = positions[ask]
            near = np.flatnonzero(both.distance[:na] < margin + band)
            sunk = np.flatnonzero(both.distance[na:] < RESTING_MARGIN + band)
            deficit = np.concatenate([both.distance[near] - margin,
                                      both.distance[na + sunk] - RESTING_MARGIN])
            # one gradient call for both: each row's gradient is computed by itself
            grad = both.gradient(np.concatenate([near, na + sunk]))
            return deficit, grad, np.concatenate([ask[near], resting[sunk]])
        deficit, grad, rows = np.zeros(0), np.zeros((0, 3)), ask[:0]
        if len(ask):
            found = self._query(state, excluded, positions, ask)
            near = np.flatnonzero(found.distance < margin + band)
            deficit, grad, rows = found.distance[near] - margin, found.gradient(near), ask[near]
        if len(resting):
            radius = self.spheres.radius
            on = self.env.nearest(positions[resting], radius[resting], mask)
            sunk = np.flatnonzero(on.distance < RESTING_MARGIN + band)
            if len(sunk):
                deficit = np.concatenate([deficit, on.distance[sunk] - RESTING_MARGIN])
                grad = np.vstack([grad, on.gradient(sunk)])
                rows = np.concatenate([rows, resting[sunk]])
        return deficit, grad, rows

    def _nearest_both(self, positions: np.ndarray, first: np.ndarray, first_mask: np.ndarray,
                      second: np.ndarray, second_mask: np.ndarray) -> NearestBodies:
        """One `Environment.nearest` query of the spheres `first` (exclusion rows
        `first_mask`) followed by `second`: per sphere the same distance, nearest body and
        gradient as two queries (every (sphere, body) pair gets the same elementwise
        arithmetic whatever else is asked, and a pair the query's bounds skip is never a
        sphere's nearest), for one call's overhead instead of two (it runs every iteration)."""
        assert self.spheres is not None
        rows = np.concatenate([first, second])
        return self.env.nearest(positions[rows], self.spheres.radius[rows],
                                np.vstack([first_mask, second_mask]))

    def _far_bounds(self, excluded: np.ndarray, positions: np.ndarray
                    ) -> tuple[_FarBounds, np.ndarray]:
        """The `_FarBounds` of a mask, and how far each sphere has moved since it was last
        queried (its bound is `far - step`)."""
        state = self._far.get(id(excluded))
        if state is None or state.excluded is not excluded or len(state.far) != len(positions):
            if len(self._far) >= 64:
                self._far.clear()
            state = _FarBounds(excluded, positions.copy(), np.full(len(positions), -np.inf))
            self._far[id(excluded)] = state
        moved = positions - state.points
        return state, np.sqrt(np.einsum("ij,ij->i", moved, moved))

    def _query(self, state: _FarBounds, excluded: np.ndarray, positions: np.ndarray,
               ask: np.ndarray) -> NearestBodies:
        """The nearest-body query of the spheres `ask`, recorded in their bounds."""
        assert self.spheres is not None
        found = self.env.nearest(positions[ask], self.spheres.radius[ask], excluded[ask])
        state.far[ask] = found.distance
        state.points[ask] = positions[ask]
        return found

    def _resting(self, problem: PoseProblem) -> tuple[np.ndarray, np.ndarray]:
        """The spheres that may rest on a contact's body (no margin, no sinking in), and the
        query mask that keeps only those bodies for them (cached while solving)."""
        if self._setup is not None and self._setup.problem is problem:
            assert self._setup.resting is not None
            return self._setup.resting
        return self._resting_for(problem)

    def _resting_for(self, problem: PoseProblem) -> tuple[np.ndarray, np.ndarray]:
        assert self.spheres is not None
        key = tuple(self._contact_list(problem))
        if key not in self._resting_cache:
            resting = resting_bodies(self.robot, self.spheres, list(key), self._around_cache)
            rows = np.array([k for k, bodies in enumerate(resting) if bodies], dtype=np.intp)
            names = set(self.env.distance_names)
            mask = self.env.exclusion_mask(len(rows), exclude_per_point=[
                names - resting[k] for k in rows])
            mask.setflags(write=False)
            self._resting_cache[key] = (rows, mask)
        return self._resting_cache[key]

    def _excluded(self, problem: PoseProblem) -> np.ndarray:
        """The collision exclusion mask of `problem` (cached while it is being solved)."""
        assert self.spheres is not None
        if self._setup is not None and self._setup.problem is problem:
            assert self._setup.excluded is not None
            return self._setup.excluded
        return self._exclusion_mask(problem)

    def _exclusion_mask(self, problem: PoseProblem) -> np.ndarray:
        """The mask of `_exclusions(problem)`, kept per set of contacts: it depends on the
        contacts' (frame, kind, body) only, and the path checks ask for it at every blend
        step of a move (building it takes longer than the distance query)."""
        assert self.spheres is not None
        key = tuple((c.frame, c.kind, c.surface.body) for c in problem.contacts)
        mask = self._mask_cache.get(key)
        if mask is None:
            mask = self.env.exclusion_mask(len(self.spheres.radius),
                                           exclude_per_point=self._exclusions(problem))
            mask.setflags(write=False)  # shared by every problem with these contacts
            self._mask_cache[key] = mask
        return mask

    def _collisions(self, problem: PoseProblem, margin: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Spheres closer than `margin` to a body they are not meant to touch."""
        assert self.spheres is not None
        return self._near(problem, sphere_positions(self.robot, self.spheres), margin)

    @staticmethod
    def _contact_list(problem: PoseProblem) -> list[tuple[str, str, str]]:
        return [(c.frame, c.kind, c.surface.body) for c in problem.contacts]

    def _exclusions(self, problem: PoseProblem) -> list[set[str]]:
        """Each sphere ignores, in the margin query, the bodies its link (or a neighbour) is
        in contact with: around a point contact it may touch them (`touching_bodies`), the
        rest of the link may rest on them (`resting_bodies`, checked without a margin)."""
        assert self.spheres is not None
        contacts = self._contact_list(problem)
        touching = touching_bodies(self.robot, self.spheres, contacts, self._around_cache)
        resting = resting_bodies(self.robot, self.spheres, contacts, self._around_cache)
        return [t | r for t, r in zip(touching, resting, strict=True)]

    def worst_penetration(self, problem: PoseProblem) -> tuple[float, str | None]:
        """Smallest signed distance [m] of any robot sphere to a body it must not touch.

        Only the spheres that may be the nearest are queried: a sphere last found at distance
        d and moved by s since is within [d - s, d + s] now, so none whose lower end exceeds
        the smallest upper end is, nor ties with it. The first nearest sphere and its body are
        those of querying every sphere.
        """
        if self.spheres is None:
            return float("inf"), None
        positions = sphere_positions(self.robot, self.spheres)
        if not len(positions):
            return float("inf"), None
        excluded = self._excluded(problem)
        state, step = self._far_bounds(excluded, positions)
        upper = np.where(state.far == -np.inf, np.inf, state.far + step)  # -inf: not queried
        ask = np.flatnonzero(~(state.far - step > upper.min() + BOUND_SLACK))
        resting, mask = self._resting(problem)
        na = len(ask)
        if len(resting):  # both in one query (`_nearest_both`)
            found = self._nearest_both(positions, ask, excluded[ask], resting, mask)
            state.far[ask] = found.distance[:na]  # what `_query` records
            state.points[ask] = positions[ask]
        else:
            found = self._query(state, excluded, positions, ask)
        distance = found.distance[:na]
        i = int(np.argmin(distance))
        name = self.env.distance_names[int(found.columns(np.array([i]))[0])] \
            if np.isfinite(distance[i]) else None
        best, where = float(distance[i]), f"{self.spheres.link[int(ask[i])]}/{name}"
        if len(resting):  # sinking into a body a link may rest on counts too
            on = found.distance[na:]
            j = int(np.argmin(on))
            if on[j] < best:
                body = self.env.distance_names[int(found.columns(np.array([na + j]))[0])]
                best, where = float(on[j]), f"{self.spheres.link[int(resting[j])]}/{body}"
        return best, where

    def _nominal_rotation(self, problem: PoseProblem, frame: str) -> np.ndarray:
        cache = problem.__dict__.setdefault("_nominal_rotations", {})
        if frame not in cache:
            keep = self.robot.q.copy()
            self.robot.update(problem.q_nominal)
            cache.update({f: self.robot.rotation(f) for f in problem.costs.orientation})
            self.robot.update(keep)
        return cache[frame]

    # --- the loop --------------------------------------------------------------------------

    def _contacts_hold(self, problem: PoseProblem, tolerance: float) -> bool:
        """Every contact within `tolerance` at the robot's last `update` (the last QP's pose)."""
        return max(contact_errors(self.robot, problem.contacts), default=0.0) <= tolerance

    def solve(self, problem: PoseProblem, q0: np.ndarray | None = None) -> PostureResult:
        """Iterate QPs from the nominal pose (or q0) until the step vanishes."""
        s = self.settings
        started = time.perf_counter()
        self._setup = self._prebuilt_setup(problem)
        q = (problem.q_nominal if q0 is None else q0).copy()
        q[7:] = np.clip(q[7:], self.robot.q_min, self.robot.q_max)
        forces = np.zeros((sum(len(c.force_frames) for c in problem.contacts), 3))
        failures = 0
        history: list[float] = []
        converged = False
        iterations = 0
        scale = 1.0  # trust-region factor on the step bounds
        stalled = 0
        values: list[float] = []  # the costs at each iterate, as its QP saw them
        for _ in range(s.max_iterations):
            iterations += 1
            self._scale = scale
            try:
                dq, forces = self._qp(problem, q, soft_equalities=False)
            except RuntimeError:
                failures += 1
                try:
                    dq, forces = self._soft_retry()
                except RuntimeError:
                    break  # no step exists from here: the verdict on this pose says why
            values.append(self._value)
            q = self.robot.integrate(q, dq)
            size = float(np.max(np.abs(dq)))
            if len(values) > s.cost_window and s.cost_tolerance > 0:
                recent = values[-s.cost_window - 1:]
                if max(recent) - min(recent) <= s.cost_tolerance * (1.0 + abs(values[-1])) \
                        and self._contacts_hold(problem, s.contact_tolerance):
                    # the costs at the last few iterates agree: the rest of the steps would
                    # move along a flat valley or cycle across a kink for nothing. This
                    # step is taken: its forces balance the pose it ends at
                    history.append(size)
                    converged = True
                    break
            # hinge costs switch on and off between iterations and can make the steps cycle:
            # when the step stops shrinking, shrink the trust region so the iterates settle
            stalled = stalled + 1 if history and size > 0.7 * history[-1] else 0
            if stalled >= 3:
                if scale <= MIN_TRUST_SCALE and s.stop_when_settled:
                    # cycling at the smallest trust region: the hinges switch within a step
                    # of MIN_TRUST_SCALE * step_joint, so this is as settled as they allow
                    history.append(size)
                    break
                scale = max(scale * 0.5, MIN_TRUST_SCALE)
                stalled = 0
            history.append(size)
            if size < s.tolerance:
                converged = True
                break
        self.robot.update(q)
        error = max(contact_errors(self.robot, problem.contacts), default=0.0)
        return PostureResult(q, forces, iterations, converged, error,
                             time.perf_counter() - started, failures, history)


def joint_limit_intrusion(robot: RobotModel, q: np.ndarray, margin: float) -> np.ndarray:
    """Per actuated joint: how far it is inside `margin` of its lower limit (positive) or its
    upper limit (negative), zero elsewhere: the step that takes it back out of the margin."""
    if margin <= 0:
        return np.zeros(robot.nv - 6)
    lower = robot.model.lowerPositionLimit[7:]
    upper = robot.model.upperPositionLimit[7:]
    joints = q[7:]
    return (np.maximum(lower + margin - joints, 0.0)
            - np.maximum(joints - (upper - margin), 0.0))


def pose_cost_terms(optimizer: PostureOptimizer, problem: PoseProblem, q: np.ndarray,
                    forces: np.ndarray) -> dict[str, float]:
    """The pose cost C_p at (q, f), term by term (the sum is the node cost of the graph)."""
    robot, costs = optimizer.robot, problem.costs
    robot.update(q)
    terms: dict[str, float] = {}
    for frame, weight in costs.orientation.items():
        error = pin.log3(robot.rotation(frame) @ optimizer._nominal_rotation(problem, frame).T)
        terms[f"orientation.{frame}"] = weight * float(error @ error)
    deviation = q[7:] - problem.q_nominal[7:]
    terms["nominal"] = costs.nominal * float(deviation @ deviation)
    k = 0
    for c in problem.contacts:
        count = len(c.force_frames)
        weight = costs.contact_force.get(c.name, 0.0)
        if weight > 0:
            terms[f"contact_force.{c.name}"] = weight * float(np.sum(forces[k:k + count] ** 2))
        k += count
    hinge = 0.0
    for h in costs.keep_out:
        value = robot.position(h.point)[AXES[h.axis]]
        if h.min is not None:
            hinge += h.weight * min(value - h.min, 0.0) ** 2
        if h.max is not None:
            hinge += h.weight * min(h.max - value, 0.0) ** 2
    terms["keep_out"] = hinge
    if costs.joint_margin_weight > 0:
        intrusion = joint_limit_intrusion(robot, q, costs.joint_margin)
        terms["joint_limit_margin"] = costs.joint_margin_weight * float(intrusion @ intrusion)
    if optimizer.spheres is not None and costs.collision_weight > 0:
        deficit, _, _ = optimizer._collisions(problem, costs.collision_margin)
        terms["collision"] = costs.collision_weight * float(np.sum(deficit**2))
    return terms
