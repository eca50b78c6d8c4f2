"""Doc comments for the generated kernels' declarations: inputs and outputs with shapes, layout and units.

CasADi writes bare prototypes; :func:`document_header` puts a comment before each one that
says what the arrays mean, how they are laid out and how the kernel is called.
"""

from __future__ import annotations

import re

import casadi as ca

from underact.derive.codegen.ctext import comment_text
from underact.derive.codegen.functions import KernelChoice
from underact.derive.controllers.law import ControllerLaw
from underact.derive.model import Model, RecursiveModel
from underact.derive.spec import JointType


def _per_joint(model: Model, revolute: str, prismatic: str) -> str:
    kinds = set(model.joint_types)
    if kinds == {JointType.REVOLUTE}:
        return revolute
    if kinds == {JointType.PRISMATIC}:
        return prismatic
    return f"{revolute} for revolute, {prismatic} for prismatic joints"


def _meanings(model: Model, law: ControllerLaw | None) -> dict[str, str]:
    coords = ", ".join(str(q) for q in model.coordinates)
    actuated = ", ".join(str(model.coordinates[i]) for i in model.actuated)
    out = {
        "q": f"joint positions ({coords}) [{_per_joint(model, 'rad', 'm')}]",
        "qd": f"joint velocities, same order [{_per_joint(model, 'rad/s', 'm/s')}]",
        "qdd": f"joint accelerations, same order [{_per_joint(model, 'rad/s^2', 'm/s^2')}]",
        "u": f"actuator inputs of {actuated} [{_per_joint(model, 'N*m', 'N')}]",
        "p": "model parameters (" + ", ".join(str(s) for s in model.parameter_symbols) + ") [SI units, see _params.h]",
        "H": f"mass matrix H(q) [{_per_joint(model, 'kg*m^2', 'kg')}]",
        "C": "Coriolis matrix C(q, q') from Christoffel symbols (H' - 2C skew); C q' is the velocity torque",
        "G": f"gravity vector dV/dq [{_per_joint(model, 'N*m', 'N')}]",
        "qdd_out": "accelerations q'' = H^-1 (B u - C q' - G - F)",
        "tau": f"joint torques H q'' + C q' + G + F [{_per_joint(model, 'N*m', 'N')}]",
        "E": "total energy T + V [J]",
        "Y": "base regressor Y_b(q, q', q''): Y_b theta_b = tau",
        "theta": "base parameters theta_b (nominal values)",
        **(
            {
                "Y": "regressor Y(q, q', q''): Y theta = tau; columns: each link's 10 standard parameters, then "
                "each coordinate's viscous and Coulomb friction",
                "theta": "per link: m, m*c (3), inertia about the joint frame (xx, xy, xz, yy, yz, zz); then the "
                "viscous and the Coulomb coefficients (nominal values)",
            }
            if isinstance(model, RecursiveModel)
            else {}
        ),
        "x": f"state (q, q') = ({coords}, their velocities)",
        "x_next": "state after one classical RK4 step of length dt with u held",
        "dt": "time step [s]",
        "ref": f"set point q_d ({coords})",
        "c_next": "controller state after dt: Euler step c + dt c', clamped",
    }
    if law is not None:
        out["c"] = "controller state (" + (", ".join(law.state_names) or "none") + ")"
        out["k"] = "gains (" + ", ".join(law.gain_names) + ")"
        out["u_out"] = f"actuator inputs of {actuated}" + (
            f", saturated to +-{law.u_max:g}" if law.u_max is not None else ""
        )
    return out


def _shape(rows: int, cols: int) -> str:
    return f"[{rows}]" if cols == 1 else f"[{rows}x{cols}]"


def kernel_comment(
    f: ca.Function, model: Model, law: ControllerLaw | None = None, choice: KernelChoice | None = None
) -> str:
    """The doc comment of kernel ``f``: what it computes (and by which algorithm, ``choice``), each
    argument, the calling convention."""
    meaning = _meanings(model, law)
    name = f.name()
    lines = [f"/* {name}: {comment_text(law.description) if law is not None else _what(name)}"]
    if choice is not None:
        others = ", ".join(f"{k} {v}" for k, v in choice.cost.items() if k != choice.method)
        lines.append(
            f" *   computed by: {comment_text(choice.method)} "
            f"({choice.instructions[choice.method]} CasADi instructions, cost {choice.cost[choice.method]}"
            + (f"; not chosen, cost: {comment_text(others)}" if others else "")
            + ")"
        )
    for i in range(f.n_in()):
        r, c = f.size_in(i)
        lines.append(f" *   arg[{i}] in  {f.name_in(i)}{_shape(r, c)}: {comment_text(meaning.get(f.name_in(i), ''))}")
    for j in range(f.n_out()):
        r, c = f.size_out(j)
        key = f.name_out(j)
        text = meaning.get(f"{key}_out", meaning.get(key, ""))
        layout = f"; column-major, entry (i, j) at [i + {r}*j]" if c > 1 else ""
        lines.append(f" *   res[{j}] out {key}{_shape(r, c)}: {comment_text(text)}{layout}")
    lines += [
        f" * Call: {name}(arg, res, iw, w, 0) with arg/res arrays of {name}_SZ_ARG/_SZ_RES pointers, iw of",
        f" * {name}_SZ_IW ints and w of {name}_SZ_W reals (caller-owned, no malloc). Returns 0. */",
    ]
    return "\n".join(lines)


def _what(name: str) -> str:
    for suffix, text in (
        ("_mass_matrix", "the mass matrix"),
        ("_coriolis", "the Coriolis matrix"),
        ("_gravity", "the gravity vector"),
        ("_forward_dynamics", "forward dynamics"),
        ("_inverse_dynamics", "inverse dynamics"),
        ("_energy", "total energy"),
        ("_regressor", "linear-in-parameters regressor"),
        ("_rk4_step", "one RK4 step of the plant"),
    ):
        if name.endswith(suffix):
            return text
    return name


def document_header(text: str, comments: dict[str, str]) -> str:
    """Insert ``comments[name]`` before the prototype ``int name(const casadi_real** arg, …``."""

    def put(m: re.Match[str]) -> str:
        return comments[m.group(1)] + "\n" + m.group(0) if m.group(1) in comments else m.group(0)

    return re.sub(r"^int (\w+)\(const casadi_real\*\* arg", put, text, flags=re.M)
