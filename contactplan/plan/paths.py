"""Collision cost of the way between two poses, for the pose-sequence search.

Every planned pose is collision-free, but the controller moves between them by blending the
joints, and two clear poses can have a blend that sweeps a thigh through a seat edge or a
torso through a roof tube. The connectivity cost alone (Eq. 3) does not see that, so the
best sequence by Eq. 4 may be one the robot cannot follow. Checking every edge's blend is
expensive (candidates^2 per transition), and nearly all edges are never on the best path,
so the check is lazy, as in lazy PRM: find the best sequence, check the moves it uses
(a -> support pose -> b), add a penalty on the edges that collide, search again, until the
best sequence only uses checked edges. With non-negative penalties that sequence is the
optimum of the penalised graph, found after checking only the edges it had to.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactplan.plan import evaluate as _evaluate
from contactplan.plan.candidates import CandidateDescriptor
from contactplan.plan.evaluate import Context, build_problem
from contactplan.plan.planfile import SWING_REACH_TOLERANCE
from contactplan.plan.posture import PoseProblem
from contactplan.plan.swings import swing_reach, unit_quaternion
from contactplan.plan.via import (
    BLEND_SAMPLES,
    Gap,
    blend,
    blend_gap,
    least,
    pose_gap,
    slack,
    wanted_gap,
)
from contactplan.spec.task import SwingMotion

PATH_COLLISION_WEIGHT = 1e6  # per m^2 of clearance missing along a move (cf. w1 = 1e4)
MAX_SEARCHES = 60  # best-sequence searches at most; the last one's sequence is used

# one configuration to measure: (a, b, q), the clearance of q with a's and b's contacts allowed
Sample = tuple[CandidateDescriptor, CandidateDescriptor, np.ndarray]


def touching_problem(ctx: Context, a: CandidateDescriptor, b: CandidateDescriptor,
                     problems: dict[CandidateDescriptor, PoseProblem] | None = None
                     ) -> PoseProblem:
    """The clearance problem of a move from a to b: the contacts of both ends may touch.
    `problems` caches each descriptor's problem."""
    problems = {} if problems is None else problems
    for d in (a, b):
        if d not in problems:
            problems[d] = build_problem(ctx, d, {})
    pa, pb = problems[a], problems[b]
    return dataclasses.replace(pb, candidate_id=f"{pa.candidate_id}>{pb.candidate_id}",
                               contacts=pa.contacts + pb.contacts)


_WORKER_PROBLEMS: dict[CandidateDescriptor, PoseProblem] = {}  # a worker's problems
_WORKER_TOUCHING: dict[tuple[CandidateDescriptor, CandidateDescriptor], PoseProblem] = {}


def _clearance_in_worker(sample: Sample) -> Gap:
    """Process-pool entry: one configuration's clearance, with the worker's models."""
    ctx = _evaluate._CONTEXT
    assert ctx is not None, "the pool initializer did not set the models"
    a, b, q = sample
    if (a, b) not in _WORKER_TOUCHING:
        _WORKER_TOUCHING[(a, b)] = touching_problem(ctx, a, b, _WORKER_PROBLEMS)
    return pose_gap(ctx, _WORKER_TOUCHING[(a, b)], q)


@dataclass
class PathChecker:
    """Penalty of moving from a candidate (through its support pose) to the next one."""

    ctx: Context
    descriptors: dict[str, CandidateDescriptor]
    supports: dict[str, dict[str, Any]]
    pool: Executor | None = None  # measures the moves of a search in parallel (`prefetch`)
    workers: int = 1
    checked: dict[tuple[str, str], float] = field(default_factory=dict)
    clearances: dict[tuple[str, str], tuple[Gap, Gap]] = field(default_factory=dict)
    searches: int = 0
    reaches: dict[tuple[str, str], float] = field(default_factory=dict)  # worst swing miss [m]
    _problems: dict[str, PoseProblem] = field(default_factory=dict)
    _first_leg: dict[str, Gap] = field(default_factory=dict)
    _ends: dict[tuple[Any, ...], Gap] = field(default_factory=dict)  # `_end`, by `_end_key`

    def _problem(self, record_id: str) -> PoseProblem:
        if record_id not in self._problems:
            self._problems[record_id] = build_problem(self.ctx, self.descriptors[record_id], {})
        return self._problems[record_id]

    def _touching(self, a: str, b: str) -> PoseProblem:
        """The clearance problem of a move: the contacts of both ends may touch."""
        pa, pb = self._problem(a), self._problem(b)
        return dataclasses.replace(pb, candidate_id=f"{a}>{b}", contacts=pa.contacts + pb.contacts)

    def _at(self, problem: PoseProblem, q: np.ndarray) -> Gap:
        """Clearance of a pose as `blend_gap` measures it along a move."""
        return pose_gap(self.ctx, problem, q)

    @staticmethod
    def _end_key(problem: PoseProblem, record_id: str) -> tuple[Any, ...]:
        """What the clearance of a move's end depends on: the pose, and the contacts allowed
        as (frame, kind, body) (`pose_gap` asks nothing else of the problem), the same
        for every move between the same two phases."""
        return (record_id, *((c.frame, c.kind, c.surface.body) for c in problem.contacts))

    def _end(self, problem: PoseProblem, record: dict[str, Any]) -> Gap:
        """`_at` of a move's end, kept: each pose ends many moves."""
        key = self._end_key(problem, record["id"])
        if key not in self._ends:
            self._ends[key] = self._at(problem, np.asarray(record["q"]))
        return self._ends[key]

    def prefetch(self, moves: list[tuple[dict[str, Any], dict[str, Any]]]) -> None:
        """Measure the moves (a, b) not measured yet over the pool, as `clearance` would.

        Every configuration a move's clearance looks at (its two ends, each blend sample) is
        independent of the others and its clearance a function of the configuration and the
        contacts alone, so they are measured in parallel and folded in `clearance`'s order:
        the clearances are `clearance`'s to the bit. Without a pool this does nothing.
        """
        if self.pool is None:
            return
        samples: list[Sample] = []

        def add(a: str, b: str, qs: list[np.ndarray]) -> list[int]:
            start = len(samples)
            samples.extend((self.descriptors[a], self.descriptors[b], q) for q in qs)
            return list(range(start, len(samples)))

        first: dict[str, list[int]] = {}
        end_rows: dict[tuple[Any, ...], int] = {}
        plan: list[tuple[tuple[str, str], list[tuple[Any, ...]], list[int], bool]] = []
        for a, b in moves:
            key = (a["id"], b["id"])
            if key in self.clearances or any(key == p[0] for p in plan):
                continue
            qa, qb = np.asarray(a["q"]), np.asarray(b["q"])
            touching = self._touching(*key)
            ends = [self._end_key(touching, a["id"]), self._end_key(touching, b["id"])]
            for end, q in zip(ends, (qa, qb), strict=True):
                if end not in self._ends and end not in end_rows:
                    end_rows[end] = add(*key, [q])[0]
            support = self.supports.get(a["id"])
            staged = support is not None and support["feasible"]
            if staged:
                qs = np.asarray(support["q"])
                if a["id"] not in self._first_leg and a["id"] not in first:
                    first[a["id"]] = add(a["id"], a["id"],
                                         [blend(qa, qs, s) for s in BLEND_SAMPLES])
                leg = add(*key, [blend(qs, qb, s) for s in BLEND_SAMPLES])
            else:
                leg = add(*key, [blend(qa, qb, s) for s in BLEND_SAMPLES])
            plan.append((key, ends, leg, staged))
        if not samples:
            return
        chunk = max(1, math.ceil(len(samples) / (4 * max(self.workers, 1))))
        values = list(self.pool.map(_clearance_in_worker, samples, chunksize=chunk))
        for a_id, rows in first.items():
            self._first_leg[a_id] = least([values[i] for i in rows])
        for end, row in end_rows.items():
            self._ends[end] = values[row]
        for key, ends, leg, staged in plan:
            found = least([values[i] for i in leg])
            if staged:
                found = least([self._first_leg[key[0]], found])
            self.clearances[key] = (found, least([self._ends[ends[0]], self._ends[ends[1]]]))

    def clearance(self, a: dict[str, Any], b: dict[str, Any]) -> tuple[Gap, Gap]:
        """Smallest clearance along a -> (support of a) -> b, and the smaller clearance of
        its two ends (what the move is judged against: a thigh resting on a seat at both ends
        does not make the way between them collide), each a `Gap`."""
        key = (a["id"], b["id"])
        if key in self.clearances:
            return self.clearances[key]
        problem = self._touching(a["id"], b["id"])
        qa, qb = np.asarray(a["q"]), np.asarray(b["q"])
        ends = least([self._end(problem, a), self._end(problem, b)])
        support = self.supports.get(a["id"])
        if support is not None and support["feasible"]:
            qs = np.asarray(support["q"])
            if a["id"] not in self._first_leg:
                self._first_leg[a["id"]] = blend_gap(
                    self.ctx, self._touching(a["id"], a["id"]), qa, qs)
            found = least([self._first_leg[a["id"]], blend_gap(self.ctx, problem, qs, qb)])
        else:
            found = blend_gap(self.ctx, problem, qa, qb)
        self.clearances[key] = (found, ends)
        return found, ends

    def penalty(self, a: dict[str, Any], b: dict[str, Any]) -> float:
        """PATH_COLLISION_WEIGHT x (missing clearance)^2. The clearance wanted is half the
        phase's collision margin (the via-pose threshold; none without a collision cost),
        or the ends' own clearance if that is smaller, to any body and to obstacles each
        (`plan/via.py::wanted_gap`)."""
        key = (a["id"], b["id"])
        if key not in self.checked:
            costs = self._problem(b["id"]).costs
            margin = costs.collision_margin if costs.collision_weight > 0 else 0.0
            found, ends = self.clearance(a, b)
            missing = max(0.0, -slack(found, wanted_gap(margin, ends)))
            self.checked[key] = PATH_COLLISION_WEIGHT * missing**2
            weight = self.ctx.loaded.task.connectivity.swing_reach_weight
            if weight > 0:
                miss = max(0.0, self.swing_miss(a, b) - SWING_REACH_TOLERANCE)
                self.checked[key] += weight * miss**2
        return self.checked[key]

    def swing_miss(self, a: dict[str, Any], b: dict[str, Any]) -> float:
        """The largest distance [m] by which a swing of the transition from a's phase misses
        its arc from a (its support pose when feasible) to b (`plan/swings.py`); 0 without
        swings."""
        key = (a["id"], b["id"])
        if key not in self.reaches:
            task = self.ctx.loaded.task
            phase = task.phases[self.descriptors[a["id"]].phase].name
            spec = next((t for t in task.transitions if t.from_ == phase), None)
            motions = [m for m in spec.motions if isinstance(m, SwingMotion)] if spec else []
            support = self.supports.get(a["id"])
            start = support["q"] if support is not None and support["feasible"] else a["q"]
            here, there = self._problem(a["id"]), self._problem(b["id"])
            worst = 0.0
            for motion in motions:
                end = next((c for c in there.contacts if c.name == motion.swing), None)
                if end is None:
                    continue
                begin = next((c for c in here.contacts if c.name == motion.swing), None)
                found = swing_reach(self.ctx.robot, motion, begin, end, unit_quaternion(start),
                                    unit_quaternion(b["q"]))
                worst = max(worst, found.error)
            self.reaches[key] = worst
        return self.reaches[key]


def lazy_best_sequence(search: Callable[[dict[tuple[int, int, int], float]],
                                        tuple[list[tuple[int, int]], Any]],
                       layers: list[list[dict[str, Any]]], checker: PathChecker
                       ) -> tuple[Any, int]:
    """Search, check the moves of the result, penalise, repeat (see the module docstring).

    `search(penalties)` returns the best sequence as (layer, index) pairs and whatever the
    caller wants back, with `penalties[(k, i, j)]` added to the edge from node i of layer k
    to node j of layer k + 1. Returns the last search's result and the number of searches.
    """
    penalties: dict[tuple[int, int, int], float] = {}
    result: Any = None
    for searches in range(1, MAX_SEARCHES + 1):
        path, result = search(penalties)
        new = [(k, i, j) for (k, i), (_, j) in zip(path, path[1:], strict=False)
               if (k, i, j) not in penalties]
        if not new:
            return result, searches
        prefetch = getattr(checker, "prefetch", None)  # measure the new moves in parallel
        if prefetch is not None:
            prefetch([(layers[k][i], layers[k + 1][j]) for k, i, j in new])
        for k, i, j in new:
            penalties[(k, i, j)] = checker.penalty(layers[k][i], layers[k + 1][j])
    return result, MAX_SEARCHES
