"""Via poses: a collision-free, balanced waypoint for a body move whose straight blend collides.

Between two planned poses the controller blends the joints (and the pelvis) straight from
one to the other. Each end is collision-free, the way between need not be: an arm swept
through a panel, a thigh dragged across a seat edge. For every body move of a
transition the planner checks the blend with the collision spheres; where it comes closer
to an obstacle than half the phase's collision margin, and closer than both its ends are
(a body resting on or leaving a surface is near it by design), it solves one more pose half way,
with the contacts both ends share pinned half way between where the two ends put them,
starting from (and drawn to) the blended pose, in static equilibrium like every planned pose
and with the support margin of a support pose on its feet (plan/transitions.py). The
controller then moves through it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from contactplan.model.exact_collision import Clearance
from contactplan.plan.candidates import CandidateDescriptor
from contactplan.plan.evaluate import Context, build_problem, judge
from contactplan.plan.transitions import pinned_contacts, pose_record, with_margin

BLEND_SAMPLES = tuple(k / 8 for k in range(1, 8))  # where along a move a blend is checked
REFINE_DEPTH = 2  # a half that still collides gets its own via pose (up to 3 per move)
MIN_GAIN = 0.005  # m a via pose must add to the clearance to be worth stopping at


def blend(qa: np.ndarray, qb: np.ndarray, s: float) -> np.ndarray:
    """The configuration a share s of the way from qa to qb, as the controller blends it:
    base position and joints linearly, base orientation by slerp."""
    q = (1.0 - s) * qa + s * qb
    quat_a = pin.Quaternion(qa[6], *qa[3:6])
    quat_b = pin.Quaternion(qb[6], *qb[3:6])
    quat = quat_a.slerp(s, quat_b)
    q[3:7] = [quat.x, quat.y, quat.z, quat.w]
    return q


def pose_clearance(ctx: Context, problem: Any, q: np.ndarray) -> float:
    """Clearance of a pose as `blend_clearance` measures each of its samples: the sphere
    model's, or the exact distance to an obstacle where that is smaller."""
    ctx.robot.update(q)
    return min(ctx.optimizer.worst_penetration(problem)[0],
               ctx.exact_clearances(problem)[1].distance)


def blend_clearance(ctx: Context, problem: Any, qa: np.ndarray, qb: np.ndarray
                    ) -> tuple[float, str | None]:
    """Smallest distance to the environment along the straight blend (sampled): the sphere
    model's (`worst_penetration`), or the exact distance to an obstacle where that is smaller
    (a roof tube between the spheres of a torso's edge)."""
    worst, pair, _ = blend_clearances(ctx, problem, qa, qb)
    return worst, pair


def blend_clearances(ctx: Context, problem: Any, qa: np.ndarray, qb: np.ndarray
                     ) -> tuple[float, str | None, Clearance]:
    """`blend_clearance`, and the smallest exact clearance to any body on the same samples
    (both come from one exact query per sample)."""
    worst, pair = float("inf"), None
    exact = Clearance(float("inf"), None, None)
    for s in BLEND_SAMPLES:
        ctx.robot.update(blend(qa, qb, s))
        distance, where = ctx.optimizer.worst_penetration(problem)
        nearest, obstacle = ctx.exact_clearances(problem)
        if obstacle.distance < distance:
            distance, where = obstacle.distance, obstacle.pair
        if distance < worst:
            worst, pair = distance, where
        if nearest.distance < exact.distance:
            exact = nearest
    return worst, pair, exact


def exact_path_clearance(ctx: Context, problem: Any, path: list[np.ndarray]) -> Clearance:
    """Smallest exact clearance (`model/exact_collision.py`) along the blends joining the
    configurations of `path` in turn, its inner points included, the ends not (each end is a
    judged pose): what the sphere model approximates, measured on the same samples."""
    worst = Clearance(float("inf"), None, None)
    for k, (qa, qb) in enumerate(zip(path, path[1:], strict=False)):
        shares = (0.0, *BLEND_SAMPLES) if k > 0 else BLEND_SAMPLES
        for s in shares:
            ctx.robot.update(blend(qa, qb, s))
            found = ctx.exact_clearance(problem)
            if found.distance < worst.distance:
                worst = found
    return worst


def via_pose(ctx: Context, keep: CandidateDescriptor, other: CandidateDescriptor,
             qa: np.ndarray, qb: np.ndarray, shared: list[str], label: str) -> dict[str, Any]:
    """Check the move qa -> qb; when its blend collides, solve a via pose half way.

    `keep`: a candidate of the phase whose contacts named in `shared` (the ones both ends
    hold) the via pose keeps; `other`: the candidate of the other end, whose contacts are not
    collisions either (a contact being made or left touches its surface near that end).
    Returns a record with the blend's clearance and, when one was needed, the via pose (a plan
    record, possibly infeasible with its reasons).
    """
    problem = build_problem(ctx, keep, {})
    touching = problem.contacts + build_problem(ctx, other, {}).contacts
    # the shared contacts as the task gives them: each (sub-)move pins them between its ends
    problem = dataclasses.replace(problem, contacts=[c for c in problem.contacts
                                                     if c.name in shared],
                                  candidate_id=f"{problem.candidate_id}/{label}")
    clearance_problem = dataclasses.replace(problem, contacts=touching)
    margin = problem.costs.collision_margin if problem.costs.collision_weight > 0 else 0.0
    clearance, pair, exact = blend_clearances(ctx, clearance_problem, qa, qb)
    # what the move is judged against, as the path check judges it (plan/paths.py): half the
    # margin, or its ends' own clearance if smaller (a chest leaving a bar starts on it; a
    # stop that backs the body away from it only makes the move lurch)
    wanted = min(0.5 * margin, pose_clearance(ctx, clearance_problem, qa),
                 pose_clearance(ctx, clearance_problem, qb))
    entry: dict[str, Any] = {"move": label, "blend_clearance": clearance, "blend_pair": pair,
                             "pose": None, "poses": [], "exact_clearance": exact.distance,
                             "exact_pair": exact.pair}
    if clearance >= wanted:
        return entry
    found, _ = _refine(ctx, problem, clearance_problem, qa, qb, clearance, 0.0, 1.0,
                       wanted, REFINE_DEPTH, label)
    entry["pose"] = next(r for at, r in found if at == 0.5)
    entry["poses"] = [{"at": at, "pose": r} for at, r in found]
    feasible = [r for _, r in found if r["feasible"]]
    if feasible:
        entry["via_clearance"] = min(r["_clearance"] for r in feasible)
    for _, r in found:
        r.pop("_clearance", None)
    # the way the executor goes: through the feasible via poses, in order (the straight
    # blend's exact clearance stands when there are none)
    vias = [np.asarray(r["q"]) for _, r in sorted(found, key=lambda x: x[0]) if r["feasible"]]
    if vias:
        exact = exact_path_clearance(ctx, clearance_problem, [qa, *vias, qb])
        entry["exact_clearance"], entry["exact_pair"] = exact.distance, exact.pair
    return entry


def _refine(ctx: Context, problem: Any, clearance_problem: Any, qa: np.ndarray, qb: np.ndarray,
            clearance: float, s0: float, s1: float, enough: float, depth: int, label: str
            ) -> tuple[list[tuple[float, dict[str, Any]]], float]:
    """Via poses of the move qa -> qb (the part s0..s1 of the whole move), in order, and the
    clearance of the path through them: one half way, then, where a half still collides, one
    half way along that half (down to `depth`). A via pose is judged by the whole path it
    starts (its halves refined first: a thigh lifted over an edge needs a waypoint on each
    side), and kept only if that path is clearer than the straight blend by at least
    MIN_GAIN (the body stops at every via pose). Records carry `_clearance`, the clearance
    of the path through them."""
    middle = blend(qa, qb, 0.5)
    at = 0.5 * (s0 + s1)
    pinned = pinned_contacts(ctx, problem.contacts, [qa, qb])
    # a stop on the way keeps the support margin a support pose keeps (its feet loaded at
    # every corner, the centre of mass inside, not on the edge): a via pose is where the
    # body pauses, often on fewer contacts than the phases around it; on the edge when the
    # margin cannot be kept
    sub = dataclasses.replace(problem, contacts=with_margin(ctx, pinned), q_nominal=middle,
                              candidate_id=f"{problem.candidate_id}@{at:g}")
    result = ctx.optimizer.solve(sub, q0=middle)
    verdict = judge(ctx, sub, result.q)
    held = not verdict["violations"]
    if not held:
        sub = dataclasses.replace(sub, contacts=pinned)
        result = ctx.optimizer.solve(sub, q0=result.q)
        verdict = judge(ctx, sub, result.q)
    record = pose_record(ctx, sub, result.q, verdict,
                         {"between": label, "at": at, "margin": held})
    if not record["feasible"]:
        return [(at, record)], clearance
    q_mid = result.q
    first, _ = blend_clearance(ctx, clearance_problem, qa, q_mid)
    second, _ = blend_clearance(ctx, clearance_problem, q_mid, qb)

    def half(q0: np.ndarray, q1: np.ndarray, straight: float, h0: float, h1: float
             ) -> tuple[list[tuple[float, dict[str, Any]]], float]:
        """One half's feasible via poses and its clearance (straight if it needs none)."""
        if depth <= 1 or straight >= enough:
            return [], straight
        found, through = _refine(ctx, problem, clearance_problem, q0, q1, straight, h0, h1,
                                 enough, depth - 1, label)
        kept = [x for x in found if x[1]["feasible"]]
        return (kept, through) if kept else ([], straight)

    before, first = half(qa, q_mid, first, s0, at)
    after, second = half(q_mid, qb, second, at, s1)
    path = min(first, second)
    record["_clearance"] = path
    if path < clearance + MIN_GAIN:
        record["feasible"] = False
        record["violations"] = record["violations"] + [
            f"collision: moving through this pose is not clearer ({path:.3f} m)"
            f" than the straight blend ({clearance:.3f} m) by {MIN_GAIN} m"]
        return [(at, record)], clearance
    return before + [(at, record)] + after, path
