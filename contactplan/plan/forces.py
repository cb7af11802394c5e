"""Contact force distribution at a fixed pose, as linear programs.

At a static pose the contact forces are not unique: equilibrium fixes only the six base rows,
``G f = g_base``, and the joints take whatever is left, ``tau = g_joints - A_tau f``. Which
distribution the torque check uses matters a lot (an arbitrary optimizer output can need 20x
the torque of the best one), so the planner asks for the distribution that minimises the
worst torque-to-limit ratio. Friction is the paper's *box* (a pyramid, not a cone) so the
whole problem is an LP, solved by HiGHS through :func:`scipy.optimize.linprog`:

    0 <= f_min <= f.n <= f_max,   |f.t1| <= mu f.n,   |f.t2| <= mu f.n

Forces are solved in each contact's local frame ``l = (f.n, f.t1, f.t2)`` so the normal box
is a plain variable bound; world forces are ``f = R^T l``. HiGHS satisfies rows to its
feasibility tolerance (~1e-7), so the returned forces are projected onto the boxes exactly
(a move of that tolerance's size) and the equilibrium residual is reported *after* that.

Conventions: ``m = 3 n`` stacked world-frame point forces, contact i in ``f[3i:3i+3]``; the
force is the one the environment applies to the robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeResult, linprog

from contactplan.plan import highs_lp

__all__ = [
    "BORDERLINE_SHARE",
    "ContactBoxes",
    "FeasibilityResult",
    "ForceSolution",
    "feasible",
    "min_torque_ratio",
    "tangent_basis",
]

FloatArray = NDArray[np.float64]
Status = Literal["optimal", "infeasible", "error"]

_FRAME_TOL = 1e-6
# These LPs are small and dense: HiGHS presolve cost more than it saved (8 -> 5 ms measured
# for 30 contacts and 30 joints), and the simplex handles them directly.
_HIGHS_OPTIONS = {"presolve": False}
# A stance the exact LP finds infeasible is taken as balanced when the closest distribution
# misses equilibrium by at most this share of the accepted base residual
# (`planner.equilibrium_tolerance`): a hair, left by the pose solver's tolerances, with room
# to spare for an independent recomputation of the residual.
BORDERLINE_SHARE = 0.1
# Second pass keeps the worst ratio within this factor of the first pass's optimum.
_RATIO_SLACK_REL = 1e-6
_RATIO_SLACK_ABS = 1e-9


def tangent_basis(normal: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Deterministic tangents for unit normals ``(n, 3)``: t1 is world x projected on the plane.

    The box is not rotation invariant, so the tangent choice is part of the model: aligning
    t1 with world x (world y when the normal is close to x) makes it predictable and gives
    the usual ``t1 = x, t2 = y`` on flat ground. ``(t1, t2, n)`` is right-handed.
    """
    n = np.atleast_2d(np.asarray(normal, dtype=float))
    axis = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = axis - np.sum(axis * n, axis=1, keepdims=True) * n
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


@dataclass(frozen=True)
class ContactBoxes:
    """Per-contact surface frames and box limits, as ``(n, 3)`` / ``(n,)`` arrays.

    Scalars broadcast to all contacts. ``f_max`` may be ``inf``. Frames must be orthonormal:
    the box is stated on ``f.n, f.t1, f.t2`` and the local-frame solve relies on it.
    """

    normal: FloatArray
    tangent1: FloatArray
    tangent2: FloatArray
    mu: FloatArray
    f_max: FloatArray
    f_min: FloatArray = field(default_factory=lambda: np.zeros(1))

    def __post_init__(self) -> None:
        normal = np.atleast_2d(np.asarray(self.normal, dtype=float))
        count = normal.shape[0]
        t1 = np.atleast_2d(np.asarray(self.tangent1, dtype=float))
        t2 = np.atleast_2d(np.asarray(self.tangent2, dtype=float))
        if normal.shape != (count, 3) or t1.shape != (count, 3) or t2.shape != (count, 3):
            raise ValueError(f"frames must be (n, 3), got {normal.shape}, {t1.shape}, {t2.shape}")
        mu, f_max, f_min = (
            np.broadcast_to(np.asarray(v, dtype=float), (count,)).copy()
            for v in (self.mu, self.f_max, self.f_min)
        )
        frames = np.stack([normal, t1, t2], axis=1)
        gram = np.einsum("nij,nkj->nik", frames, frames)
        if count and np.max(np.abs(gram - np.eye(3))) > _FRAME_TOL:
            raise ValueError("contact frames (normal, tangent1, tangent2) must be orthonormal")
        if np.any(~np.isfinite(mu)) or np.any(mu < 0):
            raise ValueError(f"mu must be finite and >= 0, got {mu}")
        if np.any(~np.isfinite(f_min)) or np.any(f_min < 0) or np.any(np.isnan(f_max)):
            raise ValueError("f_min must be finite and >= 0, f_max not NaN")
        if np.any(f_max < f_min):
            raise ValueError(f"f_max must be >= f_min, got {f_max} < {f_min}")
        for name, value in (
            ("normal", normal),
            ("tangent1", t1),
            ("tangent2", t2),
            ("mu", mu),
            ("f_max", f_max),
            ("f_min", f_min),
        ):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_normals(
        cls, normal: ArrayLike, mu: ArrayLike, f_max: ArrayLike, f_min: ArrayLike = 0.0
    ) -> ContactBoxes:
        """Boxes with :func:`tangent_basis` tangents; normals are normalised here."""
        n = np.atleast_2d(np.asarray(normal, dtype=float))
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
        t1, t2 = tangent_basis(n)
        return cls(n, t1, t2, np.asarray(mu), np.asarray(f_max), np.asarray(f_min))

    @property
    def count(self) -> int:
        return int(self.normal.shape[0])

    @property
    def frames(self) -> FloatArray:
        """Rotation per contact, ``(n, 3, 3)``, rows ``n, t1, t2``: ``l_i = R_i f_i``."""
        return np.stack([self.normal, self.tangent1, self.tangent2], axis=1)


@dataclass(frozen=True)
class ForceSolution:
    """Best force distribution: world forces ``(n, 3)``, joint torques and their worst ratio.

    ``residual`` is the L1 norm of ``G f - g_base`` of the returned forces. When ``status``
    is ``"infeasible"`` the forces are the least-residual distribution within the boxes (for
    diagnostics) and ``ratio`` is that distribution's ratio. After the refinement pass the
    ratio may exceed the LP optimum by its ``1e-6`` relative slack.
    """

    forces: FloatArray
    torques: FloatArray
    ratio: float
    residual: float
    status: Status
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "optimal"


@dataclass(frozen=True)
class FeasibilityResult:
    """Whether the boxes admit equilibrium; ``residual`` = least L1 norm of ``G f - g_base``."""

    feasible: bool
    residual: float
    forces: FloatArray
    status: Status
    message: str = ""


@dataclass(frozen=True)
class _LocalProblem:
    """Equilibrium, torque map and box rows in the local-force variables ``l`` (length m)."""

    g_eq: FloatArray  # (6, m)
    b_eq: FloatArray  # (6,)
    friction: FloatArray  # (4n, m), friction rows  <= 0
    normal_bounds: list[tuple[float | None, float | None]]  # bounds of l, length m
    frames: FloatArray  # (n, 3, 3)
    boxes: ContactBoxes


def _local_problem(g_mat: ArrayLike, g_base: ArrayLike, boxes: ContactBoxes) -> _LocalProblem:
    n = boxes.count
    m = 3 * n
    g_arr = np.asarray(g_mat, dtype=float)
    b = np.asarray(g_base, dtype=float).reshape(-1)
    if g_arr.shape != (6, m) or b.shape != (6,):
        raise ValueError(f"G must be (6, {m}) and g_base (6,), got {g_arr.shape} and {b.shape}")
    frames = boxes.frames
    g_eq = _to_local(g_arr, frames)
    # Rows per contact: +-l_t1 - mu l_n <= 0, +-l_t2 - mu l_n <= 0.
    pattern = np.zeros((n, 4, 3))
    pattern[:, :, 0] = -boxes.mu[:, None]
    pattern[:, :, 1] = [1.0, -1.0, 0.0, 0.0]
    pattern[:, :, 2] = [0.0, 0.0, 1.0, -1.0]
    friction = np.zeros((n, 4, n, 3))
    idx = np.arange(n)
    friction[idx, :, idx, :] = pattern
    bounds: list[tuple[float | None, float | None]] = []
    for lo, hi in zip(boxes.f_min.tolist(), boxes.f_max.tolist(), strict=True):
        bounds += [(lo, hi if np.isfinite(hi) else None), (None, None), (None, None)]
    return _LocalProblem(g_eq, b, friction.reshape(4 * n, m), bounds, frames, boxes)


def _to_local(mat: FloatArray, frames: FloatArray) -> FloatArray:
    """Columns acting on world forces -> columns acting on local forces (``f_i = R_i^T l_i``)."""
    rows, n = mat.shape[0], frames.shape[0]
    return np.einsum("kia,iba->kib", mat.reshape(rows, n, 3), frames).reshape(rows, 3 * n)


def _clip_local(local: FloatArray, problem: _LocalProblem) -> FloatArray:
    """Local forces clipped into their boxes exactly (stacked, ``(m,)``)."""
    boxes = problem.boxes
    lf = local.reshape(-1, 3).copy()
    lf[:, 0] = np.clip(lf[:, 0], boxes.f_min, boxes.f_max)
    limit = (boxes.mu * lf[:, 0])[:, None]
    lf[:, 1:] = np.clip(lf[:, 1:], -limit, limit)
    return lf.reshape(-1)


def _project_to_world(local: FloatArray, problem: _LocalProblem) -> FloatArray:
    """Clip local forces into their boxes exactly, then rotate to world, ``(n, 3)``."""
    lf = _clip_local(local, problem).reshape(-1, 3)
    return np.einsum("iba,ib->ia", problem.frames, lf)


def _residual(g_mat: ArrayLike, g_base: ArrayLike, forces: FloatArray) -> float:
    return float(np.sum(np.abs(np.asarray(g_mat) @ forces.reshape(-1) - np.asarray(g_base))))


def feasible(
    G: ArrayLike,
    g_base: ArrayLike,
    contacts: ContactBoxes,
    tol: float = 1e-6,
) -> FeasibilityResult:
    """Can the boxes hold the robot at all? LP with equilibrium slacks, min their L1 norm.

    Joint torques are ignored here on purpose: this answers "is the stance possible", and the
    residual (in N and N m, summed) says how far from possible it is. Feasible means the
    residual is at most ``tol * (1 + |g_base|_1)``.
    """
    problem = _local_problem(G, g_base, contacts)
    local, message = _closest_local(problem)
    if local is None:
        return FeasibilityResult(
            False, float("inf"), np.zeros((contacts.count, 3)), "error", message
        )
    forces = _project_to_world(local, problem)
    residual = _residual(G, g_base, forces)
    ok = residual <= tol * (1.0 + float(np.sum(np.abs(problem.b_eq))))
    return FeasibilityResult(
        ok, residual, forces, "optimal" if ok else "infeasible", message
    )


def _lp(c: FloatArray, a_ub: FloatArray, b_ub: FloatArray, a_eq: FloatArray, b_eq: FloatArray,
        bounds: list[tuple[float | None, float | None]]) -> OptimizeResult:
    """One HiGHS LP (`highs_lp.solve`, dual simplex), solved again by HiGHS's interior-point
    method when the simplex ends neither optimal nor infeasible: on a degenerate stance
    (every normal force of a contact at its bound, a hair from balance) the simplex has
    stopped with model status "Unknown" where the interior point method decides (14 planned
    poses of the reference task were called unbalanced so; presolve did not help)."""
    res = highs_lp.solve(c, a_ub, b_ub, a_eq, b_eq, bounds, presolve=_HIGHS_OPTIONS["presolve"])
    if res.status not in (0, 2):
        res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds,
                      method="highs-ipm")
    return res


def _closest_local(problem: _LocalProblem) -> tuple[FloatArray | None, str]:
    """Local forces in the boxes nearest equilibrium (least L1 slack on the six base rows),
    and the solver's message; None when the LP fails."""
    m = problem.g_eq.shape[1]
    # Variables: l (m), s_plus (6), s_minus (6);  G_l l + s+ - s- = g_base.
    a_eq = np.hstack([problem.g_eq, np.eye(6), -np.eye(6)])
    a_ub = np.hstack([problem.friction, np.zeros((problem.friction.shape[0], 12))])
    c = np.concatenate([np.zeros(m), np.ones(12)])
    bounds = problem.normal_bounds + [(0.0, None)] * 12
    res = linprog(
        c,
        A_ub=a_ub if a_ub.size else None,
        b_ub=np.zeros(a_ub.shape[0]) if a_ub.size else None,
        A_eq=a_eq,
        b_eq=problem.b_eq,
        bounds=bounds,
        method="highs",
        options=_HIGHS_OPTIONS,
    )
    if res.status != 0 or res.x is None:
        return None, str(res.message)
    return res.x[:m], str(res.message)


def min_torque_ratio(
    G: ArrayLike,
    g_base: ArrayLike,
    A_tau: ArrayLike,
    g_joints: ArrayLike,
    effort: ArrayLike,
    contacts: ContactBoxes,
    refine: bool = True,
    equilibrium_slack: float = 0.0,
) -> ForceSolution:
    """Forces in the boxes balancing the base that minimise ``max_j |tau_j| / effort_j``.

    LP over ``(l, t)``: min t s.t. equilibrium, boxes and ``-t <= tau_j / effort_j <= t``
    with ``tau = g_joints - A_tau f``. The optimum is usually not unique (only the worst
    joint is pinned), so with ``refine`` a second LP keeps ``t <= t* (1 + 1e-6)`` and
    minimises the local L1 force norm ``sum(f.n + |f.t1| + |f.t2|)``: no internal squeezing
    between contacts and no gratuitous friction, which is what a controller should be fed.
    ``effort`` may contain ``inf`` (an unlimited joint never sets the ratio).

    A pose optimized with its forces at their floors is often balanced only to within the
    solver's tolerances, and the exact LP then reports it infeasible by a hair. With
    ``equilibrium_slack`` > 0, a stance whose closest distribution in the boxes misses
    equilibrium by at most that residual (N and N m, summed) is solved for the wrench that
    distribution does balance instead: status ``optimal``, the residual reported.
    """
    problem = _local_problem(G, g_base, contacts)
    m = problem.g_eq.shape[1]
    a_tau = np.asarray(A_tau, dtype=float)
    g_j = np.asarray(g_joints, dtype=float).reshape(-1)
    eff = np.asarray(effort, dtype=float).reshape(-1)
    nj = g_j.shape[0]
    if a_tau.shape != (nj, m) or eff.shape != (nj,):
        raise ValueError(
            f"A_tau must be ({nj}, {m}) and effort ({nj},), got {a_tau.shape}, {eff.shape}"
        )
    if np.any(np.isnan(eff)) or np.any(eff <= 0):
        raise ValueError("effort limits must be > 0")
    scale = 1.0 / eff
    a_loc = _to_local(a_tau, problem.frames) * scale[:, None]  # tau_j / e_j = g'_j - a_loc l
    g_scaled = g_j * scale
    n_fric = problem.friction.shape[0]
    # Variables: l (m), t.   -a_loc l - t <= -g',   a_loc l - t <= g',   friction <= 0.
    ones = np.ones((nj, 1))
    a_ub = np.vstack(
        [
            np.hstack([-a_loc, -ones]),
            np.hstack([a_loc, -ones]),
            np.hstack([problem.friction, np.zeros((n_fric, 1))]),
        ]
    )
    b_ub = np.concatenate([-g_scaled, g_scaled, np.zeros(n_fric)])
    a_eq = np.hstack([problem.g_eq, np.zeros((6, 1))])
    c = np.zeros(m + 1)
    c[-1] = 1.0
    bounds = problem.normal_bounds + [(0.0, None)]
    # linprog(c, A_ub, b_ub, A_eq, b_eq, bounds, method="highs", options=_HIGHS_OPTIONS),
    # without its per-call overhead (highs_lp.py)
    b_eq = problem.b_eq
    res = _lp(c, a_ub, b_ub, a_eq, b_eq, bounds)
    if res.status == 2:
        closest, _ = _closest_local(problem)
        if closest is None:
            return _solution(np.zeros((contacts.count, 3)), G, g_base, a_tau, g_j, eff,
                             "infeasible", str(res.message))
        forces = _project_to_world(closest, problem)
        if _residual(G, g_base, forces) > equilibrium_slack:
            return _solution(forces, G, g_base, a_tau, g_j, eff, "infeasible",
                             str(res.message))
        # infeasible by less than the slack: balance what the closest distribution balances
        b_eq = problem.g_eq @ _clip_local(closest, problem)
        res = _lp(c, a_ub, b_ub, a_eq, b_eq, bounds)
        if res.status != 0 or res.x is None:
            return _solution(forces, G, g_base, a_tau, g_j, eff, "infeasible",
                             str(res.message))
    if res.status != 0 or res.x is None:
        return ForceSolution(
            np.zeros((contacts.count, 3)),
            np.full(nj, np.nan),
            float("inf"),
            float("inf"),
            "error",
            str(res.message),
        )
    local = res.x[:m]
    message = str(res.message)
    if refine:
        t_cap = res.x[-1] * (1.0 + _RATIO_SLACK_REL) + _RATIO_SLACK_ABS
        refined = _min_l1(problem, a_ub, b_ub, a_eq, b_eq, t_cap)
        if refined is not None:
            local = refined
        else:
            message += " (refinement failed; first-pass forces kept)"
    forces = _project_to_world(local, problem)
    return _solution(forces, G, g_base, a_tau, g_j, eff, "optimal", message)


def _min_l1(
    problem: _LocalProblem, a_ub: FloatArray, b_ub: FloatArray, a_eq: FloatArray,
    b_eq: FloatArray, t_cap: float
) -> FloatArray | None:
    """Second pass: least local L1 force norm with the worst ratio capped at ``t_cap``."""
    m = problem.g_eq.shape[1]
    n = m // 3
    # Variables: l (m), t, u (2n) with u >= |l_t|.  Objective: sum l_n + sum u.
    tangential = np.zeros((n, 2, m))
    idx = np.arange(n)
    tangential[idx, 0, 3 * idx + 1] = 1.0
    tangential[idx, 1, 3 * idx + 2] = 1.0
    tangential = tangential.reshape(2 * n, m)
    eye = np.eye(2 * n)
    a_abs = np.vstack(
        [
            np.hstack([tangential, np.zeros((2 * n, 1)), -eye]),
            np.hstack([-tangential, np.zeros((2 * n, 1)), -eye]),
        ]
    )
    a_ub2 = np.vstack([np.hstack([a_ub, np.zeros((a_ub.shape[0], 2 * n))]), a_abs])
    b_ub2 = np.concatenate([b_ub, np.zeros(4 * n)])
    a_eq2 = np.hstack([a_eq, np.zeros((6, 2 * n))])
    c = np.zeros(m + 1 + 2 * n)
    c[0:m:3] = 1.0
    c[m + 1 :] = 1.0
    bounds = problem.normal_bounds + [(0.0, t_cap)] + [(0.0, None)] * (2 * n)
    res = _lp(c, a_ub2, b_ub2, a_eq2, b_eq, bounds)
    return res.x[:m] if res.status == 0 and res.x is not None else None


def _solution(
    forces: FloatArray,
    G: ArrayLike,
    g_base: ArrayLike,
    a_tau: FloatArray,
    g_joints: FloatArray,
    effort: FloatArray,
    status: Status,
    message: str,
) -> ForceSolution:
    torques = g_joints - a_tau @ forces.reshape(-1)
    ratio = float(np.max(np.abs(torques) / effort)) if torques.size else 0.0
    return ForceSolution(forces, torques, ratio, _residual(G, g_base, forces), status, message)
