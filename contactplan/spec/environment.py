"""The environment file: primitive shapes with poses and friction, and regions on surfaces.

A *surface* is a face of a box, named `<body>.<face>` with face in top, bottom, front, back,
left, right (+z, -z, +x, -x, +y, -y of the box), or `ground.top` for the ground plane. A
location on a surface is (u, v) in metres from the face centre, along the face axes
documented in `docs/task-spec.md`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from contactplan.spec.base import (
    Finite,
    Name,
    Positive,
    PositiveVec2,
    PositiveVec3,
    Spec,
    Vec2,
    Vec3,
)

FACES = ("top", "bottom", "front", "back", "left", "right")


class BodySpec(Spec):
    """A rigid, fixed primitive of the environment."""

    name: Name = Field(description="body name; a box's faces are the surfaces `<name>.<face>`")
    shape: Literal["box", "cylinder", "sphere"] = Field(description="primitive shape")
    size: PositiveVec3 | None = Field(None, description="box full extents [m] (x, y, z)")
    radius: Positive | None = Field(None, description="cylinder or sphere radius [m]")
    length: Positive | None = Field(None, description="cylinder length along its z axis [m]")
    position: Vec3 = Field(description="centre of the primitive in the world [m]")
    rpy: Vec3 = Field((0.0, 0.0, 0.0), description="roll, pitch, yaw of the primitive [rad]")
    friction: Positive = Field(0.8, description="Coulomb friction coefficient [-]")
    obstacle: bool = Field(False, description="an object to avoid (never a contact surface)")
    color: tuple[Finite, Finite, Finite, Finite] = Field(
        (0.6, 0.6, 0.6, 1.0), description="red, green, blue, alpha in [0, 1], for pictures"
    )

    @model_validator(mode="after")
    def _dimensions_match_shape(self) -> BodySpec:
        need = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",)}
        for field in need[self.shape]:
            if getattr(self, field) is None:
                raise ValueError(f"a {self.shape} needs '{field}'")
        return self


class GroundSpec(Spec):
    """The infinite horizontal ground plane."""

    height: Finite = Field(0.0, description="height of the plane [m]")
    friction: Positive = Field(0.8, description="Coulomb friction coefficient [-]")


class RegionSpec(Spec):
    """A rectangle on a surface, in surface coordinates (u, v)."""

    surface: str = Field(description="surface `<body>.<face>` or `ground.top`")
    center: Vec2 = Field((0.0, 0.0), description="rectangle centre (u, v) on the surface [m]")
    size: PositiveVec2 = Field(description="rectangle extents (u, v) [m]")


class EnvironmentSpec(Spec):
    """Everything the robot can touch or must avoid."""

    name: Name = Field(description="environment name")
    ground: GroundSpec | None = Field(GroundSpec(), description="the ground plane; null: none")
    bodies: list[BodySpec] = Field(default_factory=list, description="fixed primitives")
    regions: dict[Name, RegionSpec] = Field(
        default_factory=dict, description="named rectangles on surfaces, for contact sampling"
    )
