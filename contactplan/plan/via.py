"""Via poses: a collision-free, balanced waypoint for a body move whose straight blend collides.

Between two planned poses the controller blends the joints (and the pelvis) straight from
one to the other. Each end is collision-free, the way between need not be: an arm swept
through a panel, a thigh dragged across a seat edge. For every body move of a
transition the planner checks the blend with the collision spheres; where it comes closer
to an obstacle than half the phase's collision margin, and closer than both its ends are
(a body resting on or leaving a surface is near it by design; obstacles, which nothing may
touch, are judged on their own: a chest leaving a bar may still not graze a roof tube), it
solves one more pose half way,
with the contacts both ends share pinned half way between where the two ends put them,
starting from (and drawn to) the blended pose, in static equilibrium like every planned pose
and with the support margin of a support pose on its feet (plan/transitions.py). The
controller then moves through it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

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


class Gap(NamedTuple):
    """Clearance of a pose or a move [m]: to any body it must not touch (the sphere model's,
    or the exact distance to an obstacle where that is smaller), and to obstacles alone
    (exact). A move is judged on both: its ends excuse closeness to what they touch (a chest
    leaving a bar starts on it), never to an obstacle they keep clear of."""

    any: float
    obstacle: float


def least(gaps: list[Gap]) -> Gap:
    """The smaller of each component (a path's clearance from its parts')."""
    return Gap(min(g.any for g in gaps), min(g.obstacle for g in gaps))


def wanted_gap(margin: float, *ends: Gap) -> Gap:
    """What a move must keep: half the collision margin, or its ends' own clearance where
    that is less, per component (a thigh resting on a seat at both ends does not make the
    move between them collide, and a start on a bar does not excuse a roof tube)."""
    half = 0.5 * margin
    return Gap(min(half, *(e.any for e in ends)), min(half, *(e.obstacle for e in ends)))


def slack(found: Gap, wanted: Gap) -> float:
    """How much clearer than wanted a move is [m], by its tighter component; < 0 collides."""
    return min(found.any - wanted.any, found.obstacle - wanted.obstacle)


def pose_gap(ctx: Context, problem: Any, q: np.ndarray) -> Gap:
    """Clearance of a pose as `blend_gaps` measures each of its samples."""
    ctx.robot.update(q)
    obstacle = ctx.exact_clearances(problem)[1].distance
    return Gap(min(ctx.optimizer.worst_penetration(problem)[0], obstacle), obstacle)


def blend_gap(ctx: Context, problem: Any, qa: np.ndarray, qb: np.ndarray) -> Gap:
    """Both clearances of the straight blend (sampled), as `pose_gap` takes them."""
    return blend_gaps(ctx, problem, qa, qb)[0]


def blend_gaps(ctx: Context, problem: Any, qa: np.ndarray, qb: np.ndarray
               ) -> tuple[Gap, str | None, Clearance]:
    """The blend's `Gap`, the pair of its `any` component, and the smallest exact clearance
    to any body on the same samples (all from one exact query per sample)."""
    worst, pair, to_obstacle = float("inf"), None, float("inf")
    exact = Clearance(float("inf"), None, None)
    for s in BLEND_SAMPLES:
        ctx.robot.update(blend(qa, qb, s))
        distance, where = ctx.optimizer.worst_penetration(problem)
        nearest, obstacle = ctx.exact_clearances(problem)
        if obstacle.distance < distance:
            distance, where = obstacle.distance, obstacle.pair
        if distance < worst:
            worst, pair = distance, where
        to_obstacle = min(to_obstacle, obstacle.distance)
        if nearest.distance < exact.distance:
            exact = nearest
    return Gap(worst, to_obstacle), pair, exact


def path_clearances(ctx: Context, problem: Any, path: list[np.ndarray]
                    ) -> tuple[Gap, Clearance]:
    """Along the blends joining the configurations of `path` in turn (the way the executor
    goes through via poses): their `Gap`, and the smallest exact clearance
    (`model/exact_collision.py`) to any body, the inner points included, the ends not (each
    end is a judged pose): what the sphere model approximates, on the same samples."""
    legs = [blend_gaps(ctx, problem, qa, qb) for qa, qb in zip(path, path[1:], strict=False)]
    worst = min((exact for _, _, exact in legs), key=lambda c: c.distance)
    for q in path[1:-1]:
        ctx.robot.update(q)
        found = ctx.exact_clearance(problem)
        if found.distance < worst.distance:
            worst = found
    return least([gap for gap, _, _ in legs]), worst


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
    found_gap, pair, exact = blend_gaps(ctx, clearance_problem, qa, qb)
    # what the move is judged against, as the path check judges it (plan/paths.py): half the
    # margin, or its ends' own clearance if smaller (a chest leaving a bar starts on it; a
    # stop that backs the body away from it only makes the move lurch), to any body and to
    # obstacles each (the chest on the bar does not excuse the torso grazing a roof tube)
    wanted = wanted_gap(margin, pose_gap(ctx, clearance_problem, qa),
                        pose_gap(ctx, clearance_problem, qb))
    entry: dict[str, Any] = {"move": label, "blend_clearance": found_gap.any,
                             "blend_obstacle_clearance": found_gap.obstacle,
                             "blend_pair": pair, "pose": None, "poses": [],
                             "exact_clearance": exact.distance, "exact_pair": exact.pair}
    straight = slack(found_gap, wanted)
    if straight >= 0.0:
        return entry
    found, _ = _refine(ctx, problem, clearance_problem, qa, qb, straight, 0.0, 1.0,
                       wanted, REFINE_DEPTH, label)
    entry["pose"] = next(r for at, r in found if at == 0.5)
    entry["poses"] = [{"at": at, "pose": r} for at, r in found]
    # the way the executor goes: through the feasible via poses, in order (the straight
    # blend's exact clearance stands when there are none)
    vias = [np.asarray(r["q"]) for _, r in sorted(found, key=lambda x: x[0]) if r["feasible"]]
    if vias:
        through, exact = path_clearances(ctx, clearance_problem, [qa, *vias, qb])
        entry["via_clearance"] = through.any
        entry["exact_clearance"], entry["exact_pair"] = exact.distance, exact.pair
    return entry


def _refine(ctx: Context, problem: Any, clearance_problem: Any, qa: np.ndarray, qb: np.ndarray,
            straight: float, s0: float, s1: float, wanted: Gap, depth: int, label: str
            ) -> tuple[list[tuple[float, dict[str, Any]]], float]:
    """Via poses of the move qa -> qb (the part s0..s1 of the whole move), in order, and the
    `slack` of the path through them (`straight`: the straight blend's): one half way, then,
    where a half still collides, one half way along that half (down to `depth`). A via pose
    is judged by the whole path it starts (its halves refined first: a thigh lifted over an
    edge needs a waypoint on each side), and kept only if that path is clearer than the
    straight blend by at least MIN_GAIN (the body stops at every via pose)."""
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
        return [(at, record)], straight
    q_mid = result.q
    first = slack(blend_gap(ctx, clearance_problem, qa, q_mid), wanted)
    second = slack(blend_gap(ctx, clearance_problem, q_mid, qb), wanted)

    def half(q0: np.ndarray, q1: np.ndarray, plain: float, h0: float, h1: float
             ) -> tuple[list[tuple[float, dict[str, Any]]], float]:
        """One half's feasible via poses and its slack (the plain blend's if it needs none)."""
        if depth <= 1 or plain >= 0.0:
            return [], plain
        found, through = _refine(ctx, problem, clearance_problem, q0, q1, plain, h0, h1,
                                 wanted, depth - 1, label)
        kept = [x for x in found if x[1]["feasible"]]
        return (kept, through) if kept else ([], plain)

    before, first = half(qa, q_mid, first, s0, at)
    after, second = half(q_mid, qb, second, at, s1)
    path = min(first, second)
    if path < straight + MIN_GAIN:
        record["feasible"] = False
        record["violations"] = record["violations"] + [
            f"collision: moving through this pose is not clearer than the straight blend by"
            f" {MIN_GAIN} m (clearance missing: {max(0.0, -path):.3f} m through it,"
            f" {max(0.0, -straight):.3f} m straight)"]
        return [(at, record)], straight
    return before + [(at, record)] + after, path
