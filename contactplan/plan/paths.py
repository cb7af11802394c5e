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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactplan.plan.candidates import CandidateDescriptor
from contactplan.plan.evaluate import Context, build_problem
from contactplan.plan.posture import PoseProblem
from contactplan.plan.via import blend_clearance

PATH_COLLISION_WEIGHT = 1e6  # per m^2 of clearance missing along a move (cf. w1 = 1e4)
MAX_SEARCHES = 60  # best-sequence searches at most; the last one's sequence is used


@dataclass
class PathChecker:
    """Penalty of moving from a candidate (through its support pose) to the next one."""

    ctx: Context
    descriptors: dict[str, CandidateDescriptor]
    supports: dict[str, dict[str, Any]]
    checked: dict[tuple[str, str], float] = field(default_factory=dict)
    clearances: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)
    searches: int = 0
    _problems: dict[str, PoseProblem] = field(default_factory=dict)
    _first_leg: dict[str, float] = field(default_factory=dict)

    def _problem(self, record_id: str) -> PoseProblem:
        if record_id not in self._problems:
            self._problems[record_id] = build_problem(self.ctx, self.descriptors[record_id], {})
        return self._problems[record_id]

    def _touching(self, a: str, b: str) -> PoseProblem:
        """The clearance problem of a move: the contacts of both ends may touch."""
        pa, pb = self._problem(a), self._problem(b)
        return dataclasses.replace(pb, candidate_id=f"{a}>{b}", contacts=pa.contacts + pb.contacts)

    def _at(self, problem: PoseProblem, q: np.ndarray) -> float:
        """Clearance of a pose as `blend_clearance` measures it along a move."""
        self.ctx.robot.update(q)
        return min(self.ctx.optimizer.worst_penetration(problem)[0],
                   self.ctx.exact_clearances(problem)[1].distance)

    def clearance(self, a: dict[str, Any], b: dict[str, Any]) -> tuple[float, float]:
        """Smallest sphere-model clearance along a -> (support of a) -> b, and the smaller
        clearance of its two ends (what the move is judged against: a thigh resting on a
        seat at both ends does not make the way between them collide)."""
        key = (a["id"], b["id"])
        if key in self.clearances:
            return self.clearances[key]
        problem = self._touching(a["id"], b["id"])
        qa, qb = np.asarray(a["q"]), np.asarray(b["q"])
        ends = min(self._at(problem, qa), self._at(problem, qb))
        support = self.supports.get(a["id"])
        if support is not None and support["feasible"]:
            qs = np.asarray(support["q"])
            if a["id"] not in self._first_leg:
                self._first_leg[a["id"]] = blend_clearance(
                    self.ctx, self._touching(a["id"], a["id"]), qa, qs)[0]
            found = min(self._first_leg[a["id"]],
                        blend_clearance(self.ctx, problem, qs, qb)[0])
        else:
            found = blend_clearance(self.ctx, problem, qa, qb)[0]
        self.clearances[key] = (found, ends)
        return found, ends

    def penalty(self, a: dict[str, Any], b: dict[str, Any]) -> float:
        """PATH_COLLISION_WEIGHT x (missing clearance)^2. The clearance wanted is half the
        phase's collision margin (the via-pose threshold; none without a collision cost),
        or the ends' own clearance if that is smaller."""
        key = (a["id"], b["id"])
        if key not in self.checked:
            costs = self._problem(b["id"]).costs
            wanted = 0.5 * costs.collision_margin if costs.collision_weight > 0 else 0.0
            found, ends = self.clearance(a, b)
            missing = max(0.0, min(wanted, ends) - found)
            self.checked[key] = PATH_COLLISION_WEIGHT * missing**2
        return self.checked[key]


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
        for k, i, j in new:
            penalties[(k, i, j)] = checker.penalty(layers[k][i], layers[k + 1][j])
    return result, MAX_SEARCHES
