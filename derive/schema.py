"""Declared schemas of the files users give, checked with pydantic: the shared pieces.

Each input kind declares its schema once (:mod:`verify.closedloop.schema` for scenarios,
:mod:`verify.properties.inputs` for Coriolis and bounds files) from these: ``Table``
(unknown keys refused, no type coercion, immutable), value types with their ranges, and
:func:`model_error`, which turns pydantic's first violation into the project's ModelError
naming the field, the value and the fix (an unknown key gets the nearest valid one).
"""

from __future__ import annotations

import difflib
import re
import typing
from collections.abc import Mapping
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from underact.derive.errors import ModelError

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[^\x00-\x1f\x7f]*$")]
FILE_NAME = r"^[A-Za-z0-9]+([._-][A-Za-z0-9]+)*$"
FileName = Annotated[str, Field(min_length=1, max_length=100, pattern=FILE_NAME)]
"""A name that becomes part of a file or folder name (a scenario's ``campaign-<name>``): letters and digits, words
joined by single ``.``, ``_`` or ``-`` — no separators, no ``..``, nothing hidden."""
Text = Annotated[str, Field(max_length=2000, pattern=r"^[^\x00-\x1f\x7f]*$")]

T = TypeVar("T", bound=BaseModel)
UNKNOWN_KEY = (
    "unknown_key"  # a validator's PydanticCustomError: context {"key", "allowed"} (keys that depend on a value)
)


class Table(BaseModel):
    """A table of a user's file: unknown keys refused, values not coerced (``"2"`` is no number), frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The tables an annotation holds (a table, an optional one, a union of them, a list or map of them)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for arg in typing.get_args(annotation):
        found += [m for m in _models_in(arg) if m not in found]
    return found


def _tags(model: type[BaseModel]) -> tuple[Any, ...]:
    """The values of a union member's ``type`` (its discriminator), if it is a Literal."""
    field = model.model_fields.get("type")
    return typing.get_args(field.annotation) if field is not None else ()


def _walk(schema: type[BaseModel], loc: tuple[int | str, ...]) -> tuple[str, list[str]]:
    """``loc`` as the user's path (``controller.r_weight``: without pydantic's validator steps and union tags),
    and the keys the schema allows at the table holding its last key."""
    tables: list[type[BaseModel]] = [schema]
    shown = ""
    for k, part in enumerate(loc):
        if isinstance(part, int):
            shown += f"[{part}]"
            continue
        if part in ("function-after", "function-before", "function-wrap") or str(part).startswith("literal["):
            continue
        chosen = [t for t in tables if part in _tags(t)] if len(tables) > 1 else []
        if chosen:  # a discriminated union's tag: the member it picks
            tables = chosen
            continue
        shown += f".{part}" if shown else str(part)
        if k == len(loc) - 1:
            break
        inner: list[type[BaseModel]] = []
        for table in tables:
            field = table.model_fields.get(str(part))
            if field is not None:
                inner += _models_in(field.annotation)
        tables = inner
    allowed = [key for table in tables[:1] for key in table.model_fields]
    return shown, allowed


def model_error(err: ValidationError, schema: type[BaseModel], source: str) -> ModelError:
    """The first violation as a ModelError naming the field; an unknown key gets the nearest valid one."""
    first = err.errors(include_url=False)[0]
    loc = tuple(first["loc"])
    where, allowed = _walk(schema, loc)
    where = where or "(top level)"
    value = first.get("input")
    shown = value if isinstance(value, (int, float, str, bool)) and len(repr(value)) < 80 else None
    if first["type"] in ("extra_forbidden", UNKNOWN_KEY):
        context = first.get("ctx") or {}
        if first["type"] == UNKNOWN_KEY:
            loc, allowed = (*loc, context["key"]), list(context["allowed"])
            where = _walk(schema, loc)[0]
        near = difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        return ModelError("unknown key", field=where, source=source, hint=hint + f"allowed here: {', '.join(allowed)}")
    if first["type"] in ("union_tag_invalid", "union_tag_not_found"):  # a table whose ``type`` picks its schema
        context = first.get("ctx") or {}
        key = f"{where}.{str(context.get('discriminator', 'type')).strip(chr(39))}"
        if first["type"] == "union_tag_not_found":
            return ModelError("required key is missing", field=key, source=source)
        return ModelError(
            f"Input should be {context.get('expected_tags', '')}", field=key, value=context.get("tag"), source=source
        )
    if first["type"] == "missing":
        return ModelError("required key is missing", field=where, source=source)
    if first["type"] == "string_pattern_mismatch" and (first.get("ctx") or {}).get("pattern") == FILE_NAME:
        tidy = "-".join(re.findall(r"[A-Za-z0-9]+", str(value))) or "my-scenario"
        return ModelError(
            "this name becomes part of a file or folder name, so it is letters and digits joined by single . _ or -",
            field=where,
            value=shown,
            source=source,
            hint=f"e.g. {tidy[:100]!r}",
        )
    message = str(first["msg"]).removeprefix("Value error, ")
    return ModelError(message, field=where, value=shown, source=source)


def validate(schema: type[T], data: Any, source: str) -> T:
    """``data`` checked against ``schema``; the first violation raises a ModelError naming ``source``."""
    if not isinstance(data, Mapping):
        raise ModelError(f"expected a table of keys, got {type(data).__name__}", source=source)
    try:
        return schema.model_validate(dict(data))
    except ValidationError as err:
        raise model_error(err, schema, source) from None
