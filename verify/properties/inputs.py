"""User-supplied inputs of ``underact verify``: a Coriolis matrix and bounding functions (JSON files).

Expressions in these files are parsed by the restricted grammar of :mod:`derive.expr`,
in the model's names (parameters, coordinates, ``<q>_dot``, and ``e_<q>`` for errors).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import sympy as sp

from underact.derive.datafile import read_json
from underact.derive.errors import ModelError
from underact.derive.expr import parse_expression
from underact.derive.model import DerivedModel
from underact.verify.properties.bounds import error_symbols


def _load(path: str | Path, what: str) -> Any:
    return read_json(path, what)


def load_coriolis(path: str | Path, model: DerivedModel) -> sp.Matrix:
    """JSON ``{"C": [[expr, …], …]}`` (n × n) -> sympy Matrix."""
    data = _load(path, "Coriolis file")
    n = model.n
    names = {str(s): s for s in list(model.parameters) + model.coordinates + model.velocities}
    rows = data.get("C") if isinstance(data, dict) else None
    if not isinstance(rows, list) or len(rows) != n or any(not isinstance(r, list) or len(r) != n for r in rows):
        raise ModelError(f"expected an {n}×{n} array of expression strings", field="C", source=str(path))
    try:
        return sp.Matrix(
            [
                [
                    parse_expression(str(e) if isinstance(e, (int, float)) else e, names, field=f"C[{i}][{j}]")
                    for j, e in enumerate(r)
                ]
                for i, r in enumerate(rows)
            ]
        )
    except ModelError as err:
        raise err.with_source(str(path)) from None


def load_basis(path: str | Path, model: DerivedModel) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """JSON ``{"W1": [expr, …], "W2": [expr, …]}`` in velocities, e_<q> and parameters."""
    data = _load(path, "bounds file")
    names = {str(s): s for s in list(model.parameters) + model.velocities + error_symbols(model)}
    out = []
    for key in ("W1", "W2"):
        items = data.get(key) if isinstance(data, dict) else None
        if not isinstance(items, list) or not items:
            raise ModelError("expected a non-empty array of expression strings", field=key, source=str(path))
        try:
            out.append(
                [
                    parse_expression(str(e) if isinstance(e, (int, float)) else e, names, field=f"{key}[{i}]")
                    for i, e in enumerate(items)
                ]
            )
        except ModelError as err:
            raise err.with_source(str(path)) from None
    return out[0], out[1]
