"""Load balance: shift the CoM target until the feet share the load as the plan says.

The QP places the centre of mass where its model says it is; the real one can sit a few
centimetres away (joint compliance, model errors, a hip or hand still leaning on
something). The foot force/torque sensors see it: in a static stance the centre of pressure
of the feet's vertical forces lies under the centre of mass. While two or more feet carry
the body, the horizontal error between the planned centre of pressure (the static torques'
force distribution) and the measured one is integrated into an offset of the CoM and pelvis
targets, so the body moves until the load is where it should be: a foot about to swing is
then unloaded for real, not only in the model. With fewer than two loaded feet the split
says nothing and the offset is held; it is bounded by `limit`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from contactplan.spec.task import LoadBalanceSpec


def centre_of_pressure(forces: Mapping[str, float], positions: Mapping[str, np.ndarray]
                       ) -> np.ndarray | None:
    """Force-weighted mean of the feet's positions (x, y); None when they carry nothing."""
    total = sum(max(f, 0.0) for f in forces.values())
    if total <= 0.0:
        return None
    return sum(max(forces[k], 0.0) * np.asarray(positions[k], dtype=float)[:2]
               for k in forces) / total


class LoadBalance:
    """Integral feedback of the feet's centre-of-pressure error on the CoM target."""

    def __init__(self, spec: LoadBalanceSpec, weight: float, dt: float) -> None:
        self.spec = spec
        self.weight = weight
        self.dt = dt
        self.offset = np.zeros(3)  # added to the CoM and pelvis targets [m, world]
        self.error = np.zeros(2)  # last planned minus measured centre of pressure [m]

    def update(self, planned: Mapping[str, float], measured: Mapping[str, float],
               positions: Mapping[str, np.ndarray]) -> np.ndarray:
        """One tick. `planned`, `measured`: upward force on each supporting foot [N];
        `positions`: each foot's sole position [m, world]. Returns the target offset."""
        feet = [k for k in planned if k in measured and k in positions]
        loaded = sum(max(measured[k], 0.0) for k in feet)
        if len(feet) < 2 or loaded < self.spec.min_load * self.weight:
            self.error = np.zeros(2)
            return self.offset
        want = centre_of_pressure({k: planned[k] for k in feet}, positions)
        have = centre_of_pressure({k: measured[k] for k in feet}, positions)
        if want is None or have is None:
            self.error = np.zeros(2)
            return self.offset
        self.error = want - have
        step = np.zeros(3)
        step[:2] = self.spec.gain * self.error * self.dt
        moved = self.offset + step
        size = float(np.linalg.norm(moved[:2]))
        if size > self.spec.limit:
            moved[:2] *= self.spec.limit / size
        self.offset = moved
        return self.offset
