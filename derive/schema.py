"""Declared schemas of the files users give, checked with pydantic: the shared pieces.

Each input kind declares its schema once (:mod:`verify.closedloop.schema` for scenarios,
:mod:`verify.properties.inputs` for Coriolis and bounds files) from these: ``Table``
(unknown keys refused, no type coercion, immutable), value types with their ranges, and
:func:`model_error`, which turns pydantic's first violation into the project's ModelError
naming the field, the value and the fix (an unknown key gets the nearest valid one).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from underact.derive.errors import ModelError

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[^\x00-\x1f\x7f]*$")]
Text = Annotated[str, Field(max_length=2000, pattern=r"^[^\x00-\x1f\x7f]*$")]

T = TypeVar("T", bound=BaseModel)
UNKNOWN_KEY = (
    "unknown_key"  # a validator's PydanticCustomError: context {"key", "allowed"} (keys that depend on a value)
)


class Table(BaseModel):
    """A table of a user's file: unknown keys refused, values not coerced (``"2"`` is no number), frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _where(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("function-after", "function-before", "function-wrap") or str(part).startswith("literal["):
            continue
        else:
            out += f".{part}" if out else str(part)
    return out


def _fields_at(schema: type[BaseModel], loc: tuple[int | str, ...]) -> list[str]:
    """The keys the schema allows at the table that holds ``loc``'s last key."""
    table: Any = schema
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = table.model_fields.get(part) if isinstance(table, type) and issubclass(table, BaseModel) else None
        if field is None:
            return []
        inner = field.annotation
        for candidate in getattr(inner, "__args__", ()) or (inner,):
            if isinstance(candidate, type) and issubclass(candidate, BaseModel):
                inner = candidate
                break
            for sub in getattr(candidate, "__args__", ()):
                if isinstance(sub, type) and issubclass(sub, BaseModel):
                    inner = sub
        table = inner
    return list(table.model_fields) if isinstance(table, type) and issubclass(table, BaseModel) else []


def model_error(err: ValidationError, schema: type[BaseModel], source: str) -> ModelError:
    """The first violation as a ModelError naming the field; an unknown key gets the nearest valid one."""
    first = err.errors(include_url=False)[0]
    loc = tuple(first["loc"])
    where = _where(loc) or "(top level)"
    value = first.get("input")
    shown = value if isinstance(value, (int, float, str, bool)) and len(repr(value)) < 80 else None
    if first["type"] in ("extra_forbidden", UNKNOWN_KEY):
        context = first.get("ctx") or {}
        if first["type"] == UNKNOWN_KEY:
            loc, allowed = (*loc, context["key"]), list(context["allowed"])
            where = _where(loc)
        else:
            allowed = _fields_at(schema, loc)
        near = difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        return ModelError("unknown key", field=where, source=source, hint=hint + f"allowed here: {', '.join(allowed)}")
    if first["type"] == "missing":
        return ModelError("required key is missing", field=where, source=source)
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
