"""Operator inputs: timed offsets of a foot, hand, point or the base target, applied live.

The paper's operator adjusted the lifting foot from the knee cameras and could move the hip
by hand. Here the same adjustments come from a file (`--inputs FILE`):

    inputs:
      - {time: 12.0, target: swing_foot, offset: [0.02, 0.0, 0.0], ramp: 1.0}
      - {time: 30.0, target: base, offset: [0.0, -0.01, 0.0]}

Each offset [m, world frame] ramps in linearly over `ramp` seconds from `time` and stays.
`target` is a foot, hand or point of robot.yaml, or `base` for the pelvis (and CoM) target.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import Field

from contactplan.control.qp import Reference
from contactplan.model.robot import RobotModel
from contactplan.spec.base import NonNegative, Spec, Vec3
from contactplan.spec.errors import SpecError
from contactplan.spec.validate import validate_source
from contactplan.spec.yaml_source import load_yaml


class InputSpec(Spec):
    time: NonNegative = Field(description="when the offset starts [s of simulated time]")
    target: str = Field(description="foot, hand or point of robot.yaml, or 'base'")
    offset: Vec3 = Field(description="world-frame offset of the target [m]")
    ramp: NonNegative = Field(0.5, description="time over which the offset ramps in [s]")


class InputsFileSpec(Spec):
    inputs: list[InputSpec] = Field(default_factory=list)


@dataclass
class OperatorInputs:
    """Timed offsets; `apply` adds the ones active at time t to a reference."""

    inputs: list[InputSpec]

    @classmethod
    def load(cls, path: Path, robot: RobotModel) -> OperatorInputs:
        source = load_yaml(path)
        spec = validate_source(InputsFileSpec, source)
        assert robot.spec is not None
        valid = set(robot.spec.points) | set(robot.spec.feet) | set(robot.spec.hands) | {"base"}
        problems = [source.problem(("inputs", i, "target"), f"unknown target '{item.target}'")
                    for i, item in enumerate(spec.inputs) if item.target not in valid]
        if problems:
            raise SpecError(problems)
        return cls(sorted(spec.inputs, key=lambda item: item.time))

    def active(self, t: float) -> list[tuple[InputSpec, float]]:
        """(input, ramp fraction) of every input started by time t."""
        out = []
        for item in self.inputs:
            if t >= item.time:
                fraction = 1.0 if item.ramp == 0 else min((t - item.time) / item.ramp, 1.0)
                out.append((item, fraction))
        return out

    def apply(self, t: float, reference: Reference, robot: RobotModel) -> None:
        for item, fraction in self.active(t):
            offset = fraction * np.asarray(item.offset)
            if item.target == "base":
                reference.pelvis = reference.pelvis + offset
                reference.com = reference.com + offset
                continue
            frame = robot.frame_of(item.target)
            point = reference.points.get(frame)
            if point is not None:
                point.position = point.position + offset


