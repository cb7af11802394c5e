"""Load balance: shift the CoM target until the feet's centre of pressure is the planned one.

The QP places the centre of mass where its model says it is; the real one can sit a few
centimetres away (joint compliance, model errors, a hip or hand still leaning on
something). The foot force/torque sensors see it: in a static stance the centre of pressure
of the feet lies under the centre of mass. While the feet carry the body, the horizontal
error between the planned centre of pressure (the static torques' force distribution over
the sole corners) and the measured one (each foot's force and centre of pressure) is
integrated into an offset of the CoM target, so the body moves until its load is where the
plan puts it: over the stance foot's middle, not its edge, before the other foot swings. The
offset is bounded by `limit` and held while the feet carry less than `min_load` of the
weight (a hip or hands still take part of it: the feet's centre of pressure then says little
about the centre of mass).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from contactplan.model.robot import RobotModel
from contactplan.spec.task import LoadBalanceSpec

PressureCentres = Mapping[str, tuple[float, np.ndarray]]  # foot -> (upward force, world point)
SolePlacements = Mapping[str, tuple[np.ndarray, np.ndarray]]  # foot -> (position, rotation)


def sole_corner_offsets(robot: RobotModel) -> dict[str, dict[str, np.ndarray]]:
    """Each foot's sole corners in its sole frame (rigid: read once, at the neutral)."""
    assert robot.spec is not None
    model = RobotModel(robot.urdf_path, robot.spec)  # own data: the caller's stays as it is
    model.update(model.neutral())
    out = {}
    for name, foot in robot.spec.feet.items():
        sole = model.placement(foot.sole)
        out[name] = {c: sole.actInv(model.placement(c)).translation.copy()
                     for c in foot.corners}
    return out


def planned_pressure_centres(feet: list[str], corner_forces: Mapping[str, np.ndarray],
                             corner_offsets: Mapping[str, Mapping[str, np.ndarray]],
                             soles: SolePlacements) -> PressureCentres:
    """Each of `feet`'s planned upward force and centre of pressure (world): the planned
    force on its sole corners (`corner_forces`, world vectors by corner frame), placed on
    the sole where `soles` has it."""
    out = {}
    for foot in feet:
        offsets = corner_offsets[foot]
        up = np.clip([corner_forces[c][2] if c in corner_forces else 0.0 for c in offsets],
                     0.0, None)
        total = float(up.sum())
        if total <= 0.0:
            continue
        local = up @ np.array(list(offsets.values())) / total
        position, turn = soles[foot]
        out[foot] = (total, position + turn @ local)
    return out


def centre_of_pressure(feet: PressureCentres) -> np.ndarray | None:
    """Force-weighted mean (x, y) of the feet's centres of pressure; None when they carry
    nothing."""
    total = sum(max(force, 0.0) for force, _ in feet.values())
    if total <= 0.0:
        return None
    return sum(max(force, 0.0) * np.asarray(point, dtype=float)[:2]
               for force, point in feet.values()) / total


class LoadBalance:
    """Integral feedback of the feet's centre-of-pressure error on the CoM target."""

    def __init__(self, spec: LoadBalanceSpec, weight: float, dt: float) -> None:
        self.spec = spec
        self.weight = weight
        self.dt = dt
        self.offset = np.zeros(3)  # added to the CoM target [m, world]
        self.error = np.zeros(2)  # last planned minus measured centre of pressure [m]

    def update(self, planned: PressureCentres, measured: PressureCentres) -> np.ndarray:
        """One tick. `planned`: each supporting foot's planned upward force and centre of
        pressure, solved at the QP's configuration (which the offset has moved);
        `measured`: the same from the sensors (feet that carry nothing may be missing).
        Returns the target offset."""
        have_feet = {k: v for k, v in measured.items() if k in planned}
        loaded = sum(max(force, 0.0) for force, _ in have_feet.values())
        want = centre_of_pressure(planned)
        have = centre_of_pressure(have_feet)
        if want is None or have is None or loaded < self.spec.min_load * self.weight:
            self.error = np.zeros(2)
            return self.offset
        # the planned distribution is solved at the QP's configuration, whose centre of mass
        # already carries the offset: the plan's own centre of pressure is that minus it
        self.error = want - self.offset[:2] - have
        moved = self.offset.copy()
        moved[:2] += self.spec.gain * self.error * self.dt
        size = float(np.linalg.norm(moved[:2]))
        if size > self.spec.limit:
            moved[:2] *= self.spec.limit / size
        self.offset = moved
        return self.offset
