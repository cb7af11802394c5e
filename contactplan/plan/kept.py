"""Kept feet: a planar contact that stays on through a transition cannot slide between poses.

The connectivity cost (Eq. 3) only discourages moving contact points between consecutive
poses. For a foot that the transition neither lifts nor rotates, any displacement is a slide
of a loaded sole, which the execution never commands (it keeps the foot where it is; point
contacts such as a chest on a bar do slide with the body). A sequence that relies on a foot
slide would execute body poses planned for another foot location, so such pose pairs are not
connected in the graph.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from contactplan.spec.task import (
    ReleaseMotion,
    RotateFootMotion,
    SwingMotion,
    TaskSpec,
    TransitionSpec,
)


def transition_between(task: TaskSpec, k: int) -> TransitionSpec | None:
    """The task's transition from phase k to phase k + 1, if it declares one."""
    name = task.phases[k].name
    return next((t for t in task.transitions if t.from_ == name), None)


def kept_contacts(task: TaskSpec, k: int) -> list[str]:
    """Planar contacts present in phases k and k + 1 that the transition leaves in place."""
    transition = transition_between(task, k)
    moved: set[str] = set()
    for motion in transition.motions if transition is not None else []:
        if isinstance(motion, SwingMotion):
            moved.add(motion.swing)
        elif isinstance(motion, ReleaseMotion):
            moved.add(motion.release)
        elif isinstance(motion, RotateFootMotion):
            moved.add(motion.rotate_foot)
    after = {c.point for c in task.phases[k + 1].contacts}
    return [c.point for c in task.phases[k].contacts
            if c.kind == "planar" and c.point in after and c.point not in moved]


def kept_corners(record: dict[str, Any], kept: list[str]) -> NDArray[np.float64]:
    """(P, 3) sole corner locations of the kept feet in a candidate record (plan.json
    contacts): the corners see a yaw about any point of the sole, which the sole frame alone
    would miss."""
    points = [c["target"] for c in record["contacts"] if c["contact"] in kept]
    return np.asarray(points, dtype=float).reshape(len(points), 3)


def disconnect_slides(cost: NDArray[np.float64], points_a: NDArray[np.float64],
                      points_b: NDArray[np.float64], tolerance: float) -> NDArray[np.float64]:
    """Set cost[i, j] = +inf where any kept corner moves more than `tolerance` from pose i
    (points_a[i], shape (P, 3)) to pose j (points_b[j]); P = 0 leaves the costs as they are."""
    if points_a.shape[1] == 0:
        return cost
    moved = np.linalg.norm(points_a[:, None, :, :] - points_b[None, :, :, :], axis=-1)
    out = cost.copy()
    out[(moved > tolerance).any(axis=-1)] = np.inf
    return out
