"""JSON Schemas of the user's file kinds, generated from the pydantic models."""

from __future__ import annotations

from typing import Any

from contactplan.spec.environment import EnvironmentSpec
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import TaskSpec

MODELS = {"task": TaskSpec, "robot": RobotSpec, "environment": EnvironmentSpec}


def json_schema(kind: str = "task") -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a task, robot or environment file."""
    model = MODELS[kind]
    document = model.model_json_schema(by_alias=True, mode="validation")
    document["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    document["$id"] = f"https://contactplan.dev/schema/{kind}.json"
    return document
