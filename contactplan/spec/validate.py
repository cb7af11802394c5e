"""Turn pydantic validation errors into problems that point into the user's file."""

from __future__ import annotations

import types
import typing
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from contactplan.spec.base import NAME_PATTERN
from contactplan.spec.errors import Problem, SpecError, closest
from contactplan.spec.yaml_source import Loc, YamlSource

M = TypeVar("M", bound=BaseModel)


def _field_names(model: type[BaseModel]) -> list[str]:
    return [info.alias or name for name, info in model.model_fields.items()]


def _unwrap(tp: Any) -> list[Any]:
    """The concrete types a (possibly Annotated/Optional/Union) annotation may hold."""
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        return _unwrap(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType):
        return [t for arg in typing.get_args(tp) for t in _unwrap(arg)]
    return [tp]


def _models_at(model: type[BaseModel], loc: Loc) -> list[type[BaseModel]]:
    """The models that may sit at `loc` inside `model` (to list the valid keys there)."""
    current: list[Any] = [model]
    for part in loc:
        following: list[Any] = []
        for tp in current:
            origin = typing.get_origin(tp)
            if isinstance(tp, type) and issubclass(tp, BaseModel):
                by_alias = {info.alias or name: info for name, info in tp.model_fields.items()}
                info = by_alias.get(str(part))
                if info is not None:
                    following.extend(_unwrap(info.annotation))
            elif origin in (list, tuple) and isinstance(part, int):
                following.extend(t for arg in typing.get_args(tp) for t in _unwrap(arg))
            elif origin is dict:
                following.extend(_unwrap(typing.get_args(tp)[1]))
        current = [t for t in following if t is not Ellipsis]
    return [t for t in current if isinstance(t, type) and issubclass(t, BaseModel)]


def _clean_loc(loc: tuple[Any, ...], data: Any) -> Loc:
    """Drop pydantic's union/tag markers so the path is the one the user wrote."""
    cleaned: list[str | int] = []
    node = data
    for i, part in enumerate(loc):
        following = loc[i + 1] if i + 1 < len(loc) else None
        if (isinstance(node, dict) and part in node and following in node
                and not isinstance(node[part], dict | list)):
            # a discriminator tag that is also a key of the mapping ('swing' of a swing
            # motion): the error is about the sibling key that follows, not inside it
            continue
        if isinstance(node, dict) and part in node:
            cleaned.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            cleaned.append(part)
            node = node[part]
        elif isinstance(node, dict | list):
            # a tag or a union member name: skip it unless it is the missing/extra key itself
            if following is None:
                cleaned.append(part)
            continue
        else:
            cleaned.append(part)
            node = None
    return tuple(cleaned)


def _message(error: dict[str, Any]) -> str:
    kind = error["type"]
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        return "unknown field"
    if kind == "string_pattern_mismatch" and error.get("ctx", {}).get("pattern") == NAME_PATTERN:
        return "not a valid name (letters, digits and '_', not starting with a digit)"
    message = str(error["msg"])
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    return message


def validate_source(model: type[M], source: YamlSource) -> M:
    """Validate a YAML source against a model, or raise a `SpecError` with file positions."""
    if not isinstance(source.data, dict):
        raise SpecError([source.problem((), "the file must hold a mapping of fields")])
    try:
        return model.model_validate(source.data)
    except ValidationError as exc:
        raise SpecError(problems_from(exc, model, source)) from None


def problems_from(
    exc: ValidationError, model: type[BaseModel], source: YamlSource
) -> list[Problem]:
    """One problem per pydantic error, de-duplicated by field path."""
    problems: list[Problem] = []
    seen: set[tuple[Loc, str]] = set()
    for error in exc.errors():
        loc = _clean_loc(tuple(error["loc"]), source.data)
        message = _message(error)
        if (loc, message) in seen:
            continue
        seen.add((loc, message))
        suggestion = None
        if error["type"] == "extra_forbidden" and loc:
            names = [n for m in _models_at(model, loc[:-1]) for n in _field_names(m)]
            suggestion = closest(str(loc[-1]), names)
            if names and not suggestion:
                message += f"; valid fields here: {', '.join(sorted(set(names)))}"
        problems.append(source.problem(loc, message, suggestion))
    return problems
