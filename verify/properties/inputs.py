"""User-supplied inputs of ``underact verify``: a Coriolis matrix and bounding functions (JSON files).

Expressions in these files are parsed by the restricted grammar of :mod:`derive.expr`,
in the model's names (parameters, coordinates, ``<q>_dot``, and ``e_<q>`` for errors).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import sympy as sp
from pydantic import Field

from underact.derive.datafile import read_json
from underact.derive.errors import ModelError
from underact.derive.expr import parse_expression
from underact.derive.model import DerivedModel
from underact.derive.schema import Table, Text, validate
from underact.verify.properties.bounds import error_symbols

MAX_BASIS = 64  # bounding functions per group


Entry = Annotated[str | int | float, Field(union_mode="left_to_right")]


class CoriolisFile(Table):
    """``{"C": [[expr, …], …]}``: an n × n matrix of expressions (or numbers) in the model's names."""

    C: Annotated[list[Annotated[list[Entry], Field(max_length=64)]], Field(max_length=64)]
    comment: Text = ""  # JSON has no comments: a note for the reader


class BoundsFile(Table):
    """``{"W1": [expr, …], "W2": [expr, …]}``: bounding functions in velocities, e_<q> and parameters."""

    W1: Annotated[list[Entry], Field(min_length=1, max_length=MAX_BASIS)]
    W2: Annotated[list[Entry], Field(min_length=1, max_length=MAX_BASIS)]
    comment: Text = ""  # JSON has no comments: a note for the reader


def _expression(e: str | int | float, names: dict[str, sp.Symbol], field: str) -> sp.Expr:
    if isinstance(e, float) and not math.isfinite(e):
        raise ModelError("value must be finite", field=field, value=e)
    return parse_expression(str(e) if isinstance(e, (int, float)) else e, names, field=field)


def load_coriolis(path: str | Path, model: DerivedModel) -> sp.Matrix:
    """JSON ``{"C": [[expr, …], …]}`` (n × n) -> sympy Matrix."""
    data = validate(CoriolisFile, read_json(path, "Coriolis file"), str(path))
    n = model.n
    names = {str(s): s for s in list(model.parameters) + model.coordinates + model.velocities}
    rows = data.C
    if len(rows) != n or any(len(r) != n for r in rows):
        raise ModelError(f"expected an {n}×{n} array of expression strings", field="C", source=str(path))
    try:
        return sp.Matrix([[_expression(e, names, f"C[{i}][{j}]") for j, e in enumerate(r)] for i, r in enumerate(rows)])
    except ModelError as err:
        raise err.with_source(str(path)) from None


def load_basis(path: str | Path, model: DerivedModel) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """JSON ``{"W1": [expr, …], "W2": [expr, …]}`` in velocities, e_<q> and parameters."""
    data = validate(BoundsFile, read_json(path, "bounds file"), str(path))
    names = {str(s): s for s in list(model.parameters) + model.velocities + error_symbols(model)}
    try:
        return (
            [_expression(e, names, f"W1[{i}]") for i, e in enumerate(data.W1)],
            [_expression(e, names, f"W2[{i}]") for i, e in enumerate(data.W2)],
        )
    except ModelError as err:
        raise err.with_source(str(path)) from None
