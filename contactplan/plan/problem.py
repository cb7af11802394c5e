"""One pose-optimization problem: a phase's contacts made concrete for one sample.

The planner turns a phase of the task file, one sampled location per region and one nominal
pose into a `PoseProblem`: world targets, surface frames and force bounds for every contact,
and the weights of every cost term. The optimizer then needs no task-file knowledge.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contactplan.model.environment import Environment, Surface
from contactplan.model.robot import RobotModel
from contactplan.spec.task import CostsSpec, HingeCostSpec, PhaseSpec


@dataclass
class ContactTarget:
    """A contact of the mode, with where it must be and how hard it may push."""

    name: str  # the task's point or foot name
    kind: str  # "point" or "planar"
    frame: str  # URDF frame constrained to the surface (the sole for a planar contact)
    force_frames: list[str]  # where point forces act (the corners for a planar contact)
    surface: Surface
    position: np.ndarray | None  # world target of `frame`; None: anywhere on the surface
    yaw: float | None  # planar: sole x axis angle from the surface u axis; None: free
    mu: float
    force_min: float
    force_max: float
    anchor: str = ""  # URDF frame that `position` fixes (default: `frame`)

    def __post_init__(self) -> None:
        if not self.anchor:
            self.anchor = self.frame

    @property
    def yaw_direction(self) -> np.ndarray:
        assert self.yaw is not None
        return np.cos(self.yaw) * self.surface.u_axis + np.sin(self.yaw) * self.surface.v_axis


@dataclass
class CostWeights:
    """Pose cost C_p terms, resolved to URDF frames."""

    orientation: dict[str, float] = field(default_factory=dict)  # frame -> weight
    nominal: float = 1.0
    contact_force: dict[str, float] = field(default_factory=dict)  # contact name -> weight
    keep_out: list[HingeCostSpec] = field(default_factory=list)  # points as URDF frames
    collision_weight: float = 0.0
    collision_margin: float = 0.01
    joint_margin: float = 0.0  # [rad] distance from a joint limit where the hinge starts
    joint_margin_weight: float = 0.0


@dataclass
class PoseProblem:
    """Everything one pose optimization needs."""

    phase: str
    candidate_id: str
    contacts: list[ContactTarget]
    q_nominal: np.ndarray
    costs: CostWeights
    sample: list[float] = field(default_factory=list)  # the sampled (u, v) values, for the log


def resolve_costs(robot: RobotModel, costs: CostsSpec, factors: dict[str, float]) -> CostWeights:
    """Cost weights by URDF frame, multiplied by torque-limit policy factors."""
    def factor(path: str) -> float:
        return factors.get(path, 1.0)

    orientation = {
        robot.frame_of(name): w * factor(f"orientation.{name}")
        for name, w in costs.orientation.items()
    }
    keep_out = [h.model_copy(update={"point": robot.frame_of(h.point)}) for h in costs.keep_out]
    contact_force = {n: w * factor(f"contact_force.{n}") for n, w in costs.contact_force.items()}
    collision = costs.collision
    return CostWeights(
        orientation=orientation,
        nominal=costs.nominal * factor("nominal"),
        contact_force=contact_force,
        keep_out=keep_out,
        collision_weight=collision.weight if collision else 0.0,
        collision_margin=collision.margin if collision else 0.0,
        joint_margin=costs.joint_limit_margin.margin if costs.joint_limit_margin else 0.0,
        joint_margin_weight=costs.joint_limit_margin.weight if costs.joint_limit_margin else 0.0,
    )


def contact_targets(robot: RobotModel, env: Environment, phase: PhaseSpec,
                    locations: dict[int, np.ndarray]) -> list[ContactTarget]:
    """Concrete contacts of a phase; `locations[k]` is the sampled (u, v) of contact k."""
    assert robot.spec is not None
    targets = []
    for k, contact in enumerate(phase.contacts):
        surface = env.surface(contact.surface)
        uv = locations.get(k)
        if uv is None and contact.at is not None:
            uv = np.asarray(contact.at, dtype=float)
        if contact.kind == "planar":
            foot = robot.spec.feet[contact.point]
            frame, force_frames = foot.sole, list(foot.corners)
        else:
            frame = robot.frame_of(contact.point)
            force_frames = [frame]
        targets.append(
            ContactTarget(
                name=contact.point,
                kind=contact.kind,
                frame=frame,
                force_frames=force_frames,
                surface=surface,
                position=None if uv is None else surface.point(uv),
                yaw=contact.yaw,
                mu=contact.mu if contact.mu is not None else surface.friction,
                force_min=contact.force_min,
                force_max=contact.force_max,
                anchor=robot.frame_of(contact.anchor) if contact.anchor else "",
            )
        )
    return targets
