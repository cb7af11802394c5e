"""Common base for every spec model: strict keys, finite numbers, readable schema."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field


class Spec(BaseModel):
    """A user-facing file section: unknown keys are errors (they are usually typos)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


def _not_bool(value: object) -> object:
    # YAML reads yes/no/on/off/true/false as booleans, which pydantic would take as 1.0 / 0.0
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got the boolean '{str(value).lower()}'")
    return value


# The bound comes first so that the JSON Schema carries it (minimum / exclusiveMinimum).
Finite = Annotated[float, Field(allow_inf_nan=False), BeforeValidator(_not_bool)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False), BeforeValidator(_not_bool)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False), BeforeValidator(_not_bool)]
Vec2 = tuple[Finite, Finite]
Vec3 = tuple[Finite, Finite, Finite]
PositiveVec2 = tuple[Positive, Positive]
PositiveVec3 = tuple[Positive, Positive, Positive]
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
Name = Annotated[str, Field(min_length=1, pattern=NAME_PATTERN)]
