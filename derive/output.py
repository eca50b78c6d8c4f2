"""Rendering a derived model: readable text, LaTeX, and JSON of expression strings."""

from __future__ import annotations

import json
from typing import Any

import sympy as sp

from underact.derive.errors import ModelError
from underact.derive.model import Model, RecursiveModel


def _names(xs: list[sp.Symbol]) -> list[str]:
    return [str(x) for x in xs]


def matrix_strings(M: sp.Matrix) -> list[list[str]]:
    """Nested lists of expression strings that ``sympy.parse_expr`` reads back (given the names)."""
    return [[sp.sstr(M[i, j]) for j in range(M.shape[1])] for i in range(M.shape[0])]


def _common(model: Model) -> dict[str, Any]:
    return {
        "model": model.name,
        "coordinates": _names(model.coordinates),
        "velocities": _names(model.velocities),
        "accelerations": _names(model.accelerations),
        "joint_types": [t.value for t in model.joint_types],
        "parameters": {str(k): v for k, v in model.parameters.items()},
        "parameter_sets": model.parameter_sets,
        "actuated": [str(model.coordinates[i]) for i in model.actuated],
        "passive": [str(model.coordinates[i]) for i in model.passive],
        "fully_actuated": model.fully_actuated,
        "permutation": [str(model.coordinates[i]) for i in model.permutation],
        "F": [sp.sstr(f) for f in model.F],
        "B": matrix_strings(model.B),
        "method": model.method,
    }


def to_json_dict(model: Model) -> dict[str, Any]:
    """The model as JSON-ready data: expression strings; a recursive model: its kernels instead of H, C, G."""
    if isinstance(model, RecursiveModel):
        return {**_common(model), "closed_form": None, "closed_form_cost": model.closed_form_cost,
                "kernels": [c.as_dict() for c in _kernels(model)]}  # fmt: skip
    reg = model.regressor
    return {
        **_common(model),
        "H": matrix_strings(model.H),
        "C": matrix_strings(model.C),
        "G": [sp.sstr(g) for g in model.G],
        "T": sp.sstr(model.T),
        "V": sp.sstr(model.V),
        "regressor": {"Y": matrix_strings(reg.Y), "theta": [sp.sstr(t) for t in reg.theta], "method": reg.method},
        "base_parameters": [sp.sstr(t) for t in reg.theta_base],
        "base_regressor": matrix_strings(reg.Y_base),
    }


def _kernels(model: RecursiveModel) -> list[Any]:
    """The recursive kernels ``generate`` would emit and their sizes (a fraction of a second to build)."""
    from underact.derive.codegen.functions import recursive_functions

    return list(recursive_functions(model).choices)


def to_json(model: Model) -> str:
    return json.dumps(to_json_dict(model), indent=2)


def to_text(model: Model) -> str:
    """A readable listing of the equations of motion, entry by entry (a recursive model: what computes them)."""
    lines = _heading(model)
    if isinstance(model, RecursiveModel):
        return "\n".join(lines + _recursive_text(model))
    for name, M in (("H", model.H), ("C", model.C)):
        for i in range(model.n):
            for j in range(model.n):
                if name == "H" and j < i:
                    continue
                lines.append(f"  {name}[{i + 1},{j + 1}] = {sp.sstr(M[i, j])}")
    for i in range(model.n):
        lines.append(f"  G[{i + 1}] = {sp.sstr(model.G[i])}")
    lines += _friction_lines(model)
    reg = model.regressor
    lines.append(f"base parameters ({len(reg.theta_base)} of {len(reg.theta)} parameter monomials):")
    for k, t in enumerate(reg.theta_base):
        lines.append(f"  theta_b{k + 1} = {sp.sstr(t)}")
    lines.append("nominal parameters: " + ", ".join(f"{k} = {v:g}" for k, v in model.parameters.items()))
    return "\n".join(lines)


def _recursive_text(model: RecursiveModel) -> list[str]:
    lines = [
        f"no closed form: {model.closed_form_cost}.",
        "H, C, G are computed by the recursive algorithms; the kernels `underact generate` emits:",
    ]
    for c in _kernels(model):
        lines.append(f"  {c.kernel}: {c.method} ({c.instructions[c.method]} CasADi instructions)")
    lines.append(
        "  coriolis: the Christoffel C of the CRBA's H by algorithmic differentiation; energy: ½ q'ᵀ H q' + V; "
        "regressor: every link's 10 standard parameters"
    )
    lines += _friction_lines(model)
    lines.append("nominal parameters: " + ", ".join(f"{k} = {v:g}" for k, v in model.parameters.items()))
    return lines


def _friction_lines(model: Model) -> list[str]:
    lines = [f"  F[{i + 1}] = {sp.sstr(model.F[i])}" for i in range(model.n) if model.F[i] != 0]
    return lines + [f"  B = {matrix_strings(model.B)}"]


def _heading(model: Model) -> list[str]:
    lines = [f"model {model.name}: n = {model.n} coordinates ({', '.join(_names(model.coordinates))})"]
    if model.description:
        lines.append(model.description)
    act = ", ".join(str(model.coordinates[i]) for i in model.actuated)
    pas = ", ".join(str(model.coordinates[i]) for i in model.passive)
    if model.fully_actuated:
        lines.append(f"actuated: {act} — fully actuated (no passive joint)")
    else:
        lines.append(f"actuated: {act}; passive: {pas}")
    lines.append("H(q) q'' + C(q, q') q' + G(q) + F(q') = B u")
    return lines


def to_latex(model: Model) -> str:
    """A small LaTeX document body with H, C, G, B and the base parameters (a ModelError for a recursive model)."""
    if isinstance(model, RecursiveModel):
        raise ModelError(
            f"model {model.name} has no closed form to write ({model.closed_form_cost})",
            field="--latex",
            hint="derive the closed form first: --lock joints the task does not move, or raise --closed-form-limit",
        )
    names = {s: sp.Symbol(_latex_name(str(s))) for s in model.coordinates + model.velocities}
    sub = lambda M: M.xreplace(names)  # noqa: E731
    parts = [
        f"% equations of motion of {model.name}, generated by underact",
        r"\begin{align}",
        r"H(q) &= " + sp.latex(sub(model.H)) + r" \\",
        r"C(q,\dot q) &= " + sp.latex(sub(model.C)) + r" \\",
        r"G(q) &= " + sp.latex(sub(model.G)) + r" \\",
        r"B &= " + sp.latex(model.B),
        r"\end{align}",
        r"Base parameters: \begin{align*}",
    ]
    parts += [rf"\theta_{{b{k + 1}}} &= {sp.latex(t)} \\" for k, t in enumerate(model.regressor.theta_base)]
    parts.append(r"\end{align*}")
    return "\n".join(parts) + "\n"


def _latex_name(name: str) -> str:
    base = name
    dots = ""
    if base.endswith("_dot"):
        base, dots = base[:-4], "dot"
    sym = sp.latex(sp.Symbol(base))
    return rf"\{dots}{{{sym}}}" if dots else sym
