"""Where the body goes once only the feet carry it: relative to where the feet really are.

The plan places the body in the world frame next to feet whose planned places the real
robot misses by centimetres (a foot lands short, a loaded foot slides). While contacts on the
environment carry part of the robot (a hip on a seat, a chest on a bar) the body's planned
world place stays right: those contacts are where the plan has them. Once the feet alone
carry it, balance is decided by the feet alone, and the body keeps its planned place relative
to them: it moves by the feet's displacement from the plan, each foot weighted by its planned
share of the normal force. For vertical forces this is exact: the CoM over the feet is the
force-weighted mean of their positions, so the shifted body keeps the planned distribution.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np


class ForcePoints(Protocol):
    """A planned contact: its force points as plan.json records them."""

    points: list[dict[str, Any]]


def feet_only(contacts: Mapping[str, object], feet: set[str]) -> bool:
    """True when every contact of a pose is a foot (nothing else holds the body)."""
    return bool(contacts) and set(contacts) <= feet


def normal_force_shares(contacts: Mapping[str, ForcePoints]) -> dict[str, float]:
    """Each contact's share of the pose's total normal force (its points' forces on their
    surface normals); equal shares when the plan's forces are all zero."""
    totals = {}
    for name, contact in contacts.items():
        totals[name] = sum(max(float(np.dot(p["force"], p["normal"])), 0.0)
                           for p in contact.points)
    whole = sum(totals.values())
    if whole <= 0.0:
        return {name: 1.0 / len(totals) for name in totals}
    return {name: value / whole for name, value in totals.items()}


def foot_anchor_shift(shares: Mapping[str, float], planned: Mapping[str, np.ndarray],
                      measured: Mapping[str, np.ndarray]) -> np.ndarray:
    """Force-weighted displacement of the feet from their planned places [m, world].

    A foot without a measurement (still in the air) counts as where the plan puts it: the
    swing lands it there.
    """
    shift = np.zeros(3)
    for foot, share in shares.items():
        if foot in measured and foot in planned:
            shift += share * (np.asarray(measured[foot]) - np.asarray(planned[foot]))
    return shift
