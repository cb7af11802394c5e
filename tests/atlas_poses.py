"""The Atlas model and simple poses for controller tests (no planning, no emulator)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from contactplan.model.robot import RobotModel
from contactplan.spec.robot import RobotSpec

URDF = Path(__file__).resolve().parents[1] / "robots" / "atlas" / "atlas.urdf"


def atlas_legs_bent(hip: float, knee: float, ankle: float
                    ) -> tuple[RobotModel, RobotSpec, np.ndarray]:
    """Atlas at the neutral base with both legs' hip pitch, knee and ankle pitch set: a
    crouch (-0.4, 0.8, -0.4) or a seated leg (-1.56, 2.15, -0.55); the model updated there."""
    spec = RobotSpec.model_validate(yaml.safe_load((URDF.parent / "robot.yaml").read_text()))
    robot = RobotModel(URDF, spec)
    q = robot.neutral()
    for side in ("l", "r"):
        for joint, value in (("hpy", hip), ("kny", knee), ("aky", ankle)):
            q[7 + robot.joint_index(f"{side}_leg_{joint}")] = value
    robot.update(q)
    return robot, spec, q
