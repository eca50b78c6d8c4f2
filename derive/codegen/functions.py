"""CasADi Functions with named inputs and outputs for a model and its controllers.

Names are prefixed with the model's C name (``pendubot_vertical_mass_matrix``) so several
models link into one firmware. Nominal parameters are folded in unless
``symbolic_parameters``; then every function takes a parameter vector ``p`` last.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import casadi as ca
import sympy as sp

from underact.derive.codegen import recursive
from underact.derive.codegen.casadi_bridge import shared, to_casadi, to_casadi_matrix
from underact.derive.codegen.cost import operation_cost
from underact.derive.codegen.expanded import ExpandedClosedForm, expand_closed_form
from underact.derive.codegen.manifest import KernelEntry
from underact.derive.controllers.law import ControllerLaw
from underact.derive.model import DerivedModel, Model, RecursiveModel
from underact.derive.resolve import Resolved, exact


def c_name(name: str) -> str:
    return name.replace("-", "_")


class Algorithm(Enum):
    """How a dynamics kernel is computed (chosen per kernel by operation count, :func:`model_functions`)."""

    CLOSED_FORM = "closed form"  # the derived H, C, G translated to CasADi (or in single angles: codegen.expanded)
    RECURSIVE = "recursive"  # RNEA / CRBA / ABA traced on the chain (derive.codegen.recursive)


@dataclass(frozen=True)
class KernelChoice:
    """The algorithm chosen for one kernel and what each candidate costs.

    instructions: candidate description -> CasADi instruction count of the kernel built with it.
    cost: candidate -> estimated cost in additions (:func:`operation_cost`); the smallest is
    chosen, ties going to the candidate offered first (the closed form).
    """

    kernel: str
    algorithm: Algorithm
    method: str
    instructions: dict[str, int]
    cost: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> KernelEntry:
        return {
            "kernel": self.kernel,
            "algorithm": "closed form" if self.algorithm is Algorithm.CLOSED_FORM else "recursive",
            "method": self.method,
            "instructions": dict(self.instructions),
            "cost": dict(self.cost),
        }


@dataclass
class FunctionSet:
    """The CasADi Functions of one model (dynamics) or one controller, and how each kernel was built."""

    prefix: str
    functions: list[ca.Function]
    choices: list[KernelChoice] = field(default_factory=list)


def _sym(names: list[str], label: str) -> tuple[ca.SX, dict[sp.Symbol, ca.SX]]:
    v = ca.SX.sym(label, len(names))
    return v, {sp.Symbol(n): v[i] for i, n in enumerate(names)}


def _dense(f: ca.Function) -> ca.Function:
    """Outputs as dense matrices (structural zeros written), so the C layout is plain column-major."""
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    called = f(*ins)
    outs = [ca.densify(o) for o in (called if isinstance(called, (list, tuple)) else [called])]
    return ca.Function(f.name(), ins, outs, f.name_in(), f.name_out())


KernelInputs = tuple[
    ca.SX, ca.SX, ca.SX, ca.SX, dict[sp.Symbol, ca.SX], dict[sp.Symbol, ca.SX], dict[sp.Symbol, sp.Expr], list[ca.SX],
    list[str],
]  # fmt: skip


def _kernel_inputs(model: Model, symbolic_parameters: bool) -> KernelInputs:
    """(q, q', q'', u, sub, sub_p, values, extra_in, extra_names): the kernels' SX inputs (n, n, n, m); sub: model
    symbol -> SX of the state and (symbolic parameters) the parameters; values: the folded parameters' exact
    values ({} when symbolic); extra_in / extra_names: the parameter vector input p, if symbolic."""
    q, sub_q = _sym([str(s) for s in model.coordinates], "q")
    qd, sub_qd = _sym([str(s) for s in model.velocities], "qd")
    qdd, sub_qdd = _sym([str(s) for s in model.accelerations], "qdd")
    u = ca.SX.sym("u", model.m)
    values: dict[sp.Symbol, sp.Expr] = {}
    if symbolic_parameters:
        p, sub_p = _sym([str(s) for s in model.parameters], "p")
        extra_in, extra_names = [p], ["p"]
    else:
        values = {k: exact(v) for k, v in model.parameter_values().items()}
        sub_p, extra_in, extra_names = {}, [], []
    return q, qd, qdd, u, {**sub_q, **sub_qd, **sub_qdd, **sub_p}, sub_p, values, extra_in, extra_names


def _expanded_choices(
    choose: _Chooser, choices: tuple[KernelChoice, KernelChoice, KernelChoice], H: ca.SX, G: ca.SX, tau: ca.SX
) -> tuple[KernelChoice, KernelChoice, KernelChoice]:
    """The mass matrix, gravity and inverse-dynamics choices with the single-angle expansion as a candidate."""
    H_choice, G_choice, tau_choice = choices
    return (
        choose.kernel("mass_matrix", {SINGLE_ANGLE.format("H"): (Algorithm.CLOSED_FORM, H)}, H_choice),
        choose.kernel("gravity", {SINGLE_ANGLE.format("G"): (Algorithm.CLOSED_FORM, G)}, G_choice),
        choose.kernel(
            "inverse_dynamics", {SINGLE_ANGLE.format("H q'' + C q' + G"): (Algorithm.CLOSED_FORM, tau)}, tau_choice
        ),
    )


def model_functions(model: Model, symbolic_parameters: bool = False) -> FunctionSet:
    """mass_matrix, coriolis, gravity, forward_dynamics, inverse_dynamics, energy, regressor, rk4_step.

    A model without its closed form (:class:`~underact.derive.model.RecursiveModel`) gets the same
    functions from the recursive algorithms alone (:func:`recursive_functions`).
    """
    if isinstance(model, RecursiveModel):
        return recursive_functions(model, symbolic_parameters)
    pre = c_name(model.name)
    n, m = model.n, model.m
    q, qd, qdd, u, sub, sub_p, values, extra_in, extra_names = _kernel_inputs(model, symbolic_parameters)

    def fold(M: sp.Matrix) -> sp.Matrix:
        return M if symbolic_parameters else M.xreplace(values)

    H = to_casadi_matrix(fold(model.H), sub)
    C = to_casadi_matrix(fold(model.C), sub)
    G = to_casadi_matrix(fold(model.G), sub)
    F = to_casadi_matrix(fold(model.F), sub)
    Y = to_casadi_matrix(fold(model.regressor.Y_base), sub)
    theta = (
        to_casadi_matrix(fold(sp.Matrix(model.regressor.theta_base)), sub)
        if model.regressor.theta_base
        else ca.SX(0, 1)
    )
    B = ca.DM([[float(v) for v in row] for row in model.B.tolist()]) if m else ca.DM(n, 0)
    E = to_casadi_matrix(fold(sp.Matrix([model.T + model.V])), sub)
    Bu = ca.mtimes(B, u)
    closed_bias = ca.mtimes(C, qd) + G
    args = [q, qd, qdd, u] + extra_in
    choose = _Chooser(args)
    H_choice = choose.kernel("mass_matrix", {"closed form H": (Algorithm.CLOSED_FORM, H)})
    G_choice = choose.kernel("gravity", {"closed form G": (Algorithm.CLOSED_FORM, G)})
    tau_choice = choose.kernel(
        "inverse_dynamics", {"closed form H q'' + C q' + G": (Algorithm.CLOSED_FORM, ca.mtimes(H, qdd) + closed_bias)}
    )
    expanded = None if symbolic_parameters else _expanded(model, values)
    expanded_bias = None
    if expanded is not None:
        expanded_H, expanded_bias = to_casadi_matrix(expanded.H, sub), to_casadi_matrix(expanded.bias, sub)
        H_choice, G_choice, tau_choice = _expanded_choices(
            choose, (H_choice, G_choice, tau_choice), expanded_H, to_casadi_matrix(expanded.G, sub),
            ca.mtimes(expanded_H, qdd) + expanded_bias,
        )  # fmt: skip
    chain = _traced_chain(model, sub_p, None if symbolic_parameters else values)
    fd_candidates: dict[str, tuple[Algorithm, ca.SX]] = {}
    if chain is not None:
        zero = ca.SX.zeros(n, 1)
        crba_H = recursive.crba(chain, q)
        rnea_bias = recursive.rnea(chain, q, qd, zero)
        H_choice = choose.kernel("mass_matrix", {"CRBA": (Algorithm.RECURSIVE, crba_H)}, H_choice)
        G_choice = choose.kernel(
            "gravity", {"RNEA(q, 0, 0)": (Algorithm.RECURSIVE, recursive.rnea(chain, q, zero, zero))}, G_choice
        )
        tau_choice = choose.kernel(
            "inverse_dynamics", {"RNEA": (Algorithm.RECURSIVE, recursive.rnea(chain, q, qd, qdd))}, tau_choice
        )
        bias_choice = choose.kernel(
            "bias",
            {
                "closed form C q' + G": (Algorithm.CLOSED_FORM, closed_bias),
                "RNEA(q, q', 0)": (Algorithm.RECURSIVE, rnea_bias),
            },
        )
        if not chain.has_mimic:  # the articulated-body recursion has no coupled joints
            fd_candidates["ABA"] = (Algorithm.RECURSIVE, recursive.aba(chain, q, qd, Bu - F))
    else:
        bias_choice = choose.kernel("bias", {"closed form C q' + G": (Algorithm.CLOSED_FORM, closed_bias)})
    if expanded_bias is not None:
        bias_choice = choose.kernel(
            "bias", {SINGLE_ANGLE.format("C q' + G"): (Algorithm.CLOSED_FORM, expanded_bias)}, bias_choice
        )
    fd_candidates.update(_solve_candidates(choose, H_choice, bias_choice, (Bu, F), expanded, sub))
    fd_choice = choose.kernel("forward_dynamics", fd_candidates)
    H, G, acc = choose.value(H_choice), choose.value(G_choice), choose.value(fd_choice)
    tau = choose.value(tau_choice) + F
    fns = _closed_form_functions(pre, (q, qd, qdd, u), (extra_in, extra_names), (H, C, G, acc, tau, E, Y, theta))
    return FunctionSet(pre, fns, [H_choice, G_choice, tau_choice, fd_choice])


def _solve_candidates(
    choose: _Chooser,
    H_choice: KernelChoice,
    bias_choice: KernelChoice,
    forces: tuple[ca.SX, ca.SX],
    expanded: Any,
    sub: Any,
) -> dict[str, tuple[Algorithm, ca.SX]]:
    """q'' from solves with the chosen H and bias: LDLᵀ root first, tip first, and (single angles known) the
    exact factors tip first; ``forces`` = (B u, F), the right side B u − bias − F."""
    Bu, F = forces
    H_best, bias_best = choose.value(H_choice), choose.value(bias_choice)
    solve_label = f"LDL^T of {H_choice.method} with {bias_choice.method}"
    algorithm = (
        Algorithm.RECURSIVE
        if Algorithm.RECURSIVE in (H_choice.algorithm, bias_choice.algorithm)
        else Algorithm.CLOSED_FORM
    )
    candidates = {solve_label: (algorithm, recursive.ldl_solve(H_best, Bu - bias_best - F))}
    candidates[solve_label.replace("LDL^T", "LDL^T tip first", 1)] = (
        algorithm,
        recursive.ldl_solve_tip_first(H_best, Bu - bias_best - F),
    )
    if expanded is not None:
        lower = [[to_casadi([e], sub)[0] for e in row] for row in expanded.lower]
        candidates[f"exact LDL^T tip first of {SINGLE_ANGLE.format('H')} with {bias_choice.method}"] = (
            algorithm,
            recursive.ldl_substitute_tip_first(lower, _pivots(expanded.pivots, sub), Bu - bias_best - F),
        )
    return candidates


def _closed_form_functions(
    pre: str,
    inputs: tuple[ca.SX, ca.SX, ca.SX, ca.SX],
    extra: tuple[list[ca.SX], list[str]],
    outputs: tuple[ca.SX, ...],
) -> list[ca.Function]:
    """The kernels as CasADi Functions (dense outputs), the RK4 step of the forward dynamics last."""
    q, qd, qdd, u = inputs
    extra_in, extra_names = extra
    H, C, G, acc, tau, E, Y, theta = outputs
    n, m = q.shape[0], u.shape[0]
    f = [
        ca.Function(f"{pre}_mass_matrix", [q] + extra_in, [H], ["q"] + extra_names, ["H"]),
        ca.Function(f"{pre}_coriolis", [q, qd] + extra_in, [C], ["q", "qd"] + extra_names, ["C"]),
        ca.Function(f"{pre}_gravity", [q] + extra_in, [G], ["q"] + extra_names, ["G"]),
        ca.Function(f"{pre}_forward_dynamics", [q, qd, u] + extra_in, [acc], ["q", "qd", "u"] + extra_names, ["qdd"]),
        ca.Function(
            f"{pre}_inverse_dynamics", [q, qd, qdd] + extra_in, [tau], ["q", "qd", "qdd"] + extra_names, ["tau"]
        ),
        ca.Function(f"{pre}_energy", [q, qd] + extra_in, [E], ["q", "qd"] + extra_names, ["E"]),
        ca.Function(
            f"{pre}_regressor", [q, qd, qdd] + extra_in, [Y, theta], ["q", "qd", "qdd"] + extra_names, ["Y", "theta"]
        ),
    ]
    fns = [_dense(fn) for fn in f]
    fns.append(_rk4_step(pre, fns[3], n, m, extra_in))
    return fns


def recursive_functions(model: RecursiveModel, symbolic_parameters: bool = False) -> FunctionSet:
    """The functions of :func:`model_functions` for a chain without its closed form, every one recursive:

    H by CRBA; G = RNEA(q, 0, 0); τ = RNEA + F; C the Christoffel matrix of the CRBA's H by CasADi's
    algorithmic differentiation (:func:`~underact.derive.codegen.recursive.christoffel`: Ḣ − 2C skew by
    construction); forward dynamics the cheapest of ABA and the LDLᵀ solves of CRBA with RNEA; energy
    ½ q'ᵀ H q' + V by forward kinematics; the regressor Y θ = τ over every link's ten standard parameters
    (:func:`~underact.derive.codegen.recursive.regressor`; not reduced to base parameters), then each
    coordinate's viscous and Coulomb coefficients.
    """
    pre = c_name(model.name)
    n, m = model.n, model.m
    q, qd, qdd, u, sub, sub_p, values, extra_in, extra_names = _kernel_inputs(model, symbolic_parameters)
    chain = recursive.trace_chain(model.source, sub_p, values)
    F = to_casadi_matrix(model.F.xreplace(values), sub)
    B = ca.DM([[float(v) for v in row] for row in model.B.tolist()]) if m else ca.DM(n, 0)
    Bu = ca.mtimes(B, u)
    zero = ca.SX.zeros(n, 1)
    choose = _Chooser([q, qd, qdd, u] + extra_in)
    H_choice = choose.kernel("mass_matrix", {"CRBA": (Algorithm.RECURSIVE, recursive.crba(chain, q))})
    G_choice = choose.kernel("gravity", {"RNEA(q, 0, 0)": (Algorithm.RECURSIVE, recursive.rnea(chain, q, zero, zero))})
    tau_choice = choose.kernel("inverse_dynamics", {"RNEA": (Algorithm.RECURSIVE, recursive.rnea(chain, q, qd, qdd))})
    bias_choice = choose.kernel("bias", {"RNEA(q, q', 0)": (Algorithm.RECURSIVE, recursive.rnea(chain, q, qd, zero))})
    H, bias = choose.value(H_choice), choose.value(bias_choice)
    fd_candidates: dict[str, tuple[Algorithm, ca.SX]] = {}
    if not chain.has_mimic:
        fd_candidates["ABA"] = (Algorithm.RECURSIVE, recursive.aba(chain, q, qd, Bu - F))
    fd_candidates["LDL^T of CRBA with RNEA(q, q', 0)"] = (Algorithm.RECURSIVE, recursive.ldl_solve(H, Bu - bias - F))
    fd_candidates["LDL^T tip first of CRBA with RNEA(q, q', 0)"] = (
        Algorithm.RECURSIVE,
        recursive.ldl_solve_tip_first(H, Bu - bias - F),
    )
    fd_choice = choose.kernel("forward_dynamics", fd_candidates)
    C = shared(recursive.christoffel(H, q, qd))
    E = 0.5 * ca.dot(qd, ca.mtimes(H, qd)) + recursive.potential(chain, q)
    Y, theta = recursive.regressor(chain, q, qd, qdd)
    # friction: τ_F = diag(q') b + diag(sgn q') c, its coefficients last in θ
    res = model.source
    Y = ca.horzcat(Y, ca.diag(qd), ca.diag(ca.sign(qd)))
    theta = ca.vertcat(
        theta,
        to_casadi_matrix(sp.Matrix(res.viscous).xreplace(values), sub),
        to_casadi_matrix(sp.Matrix(res.coulomb).xreplace(values), sub),
    )
    tau = choose.value(tau_choice) + F
    f = [
        ca.Function(f"{pre}_mass_matrix", [q] + extra_in, [H], ["q"] + extra_names, ["H"]),
        ca.Function(f"{pre}_coriolis", [q, qd] + extra_in, [C], ["q", "qd"] + extra_names, ["C"]),
        ca.Function(f"{pre}_gravity", [q] + extra_in, [choose.value(G_choice)], ["q"] + extra_names, ["G"]),
        ca.Function(
            f"{pre}_forward_dynamics",
            [q, qd, u] + extra_in,
            [choose.value(fd_choice)],
            ["q", "qd", "u"] + extra_names,
            ["qdd"],
        ),
        ca.Function(
            f"{pre}_inverse_dynamics", [q, qd, qdd] + extra_in, [tau], ["q", "qd", "qdd"] + extra_names, ["tau"]
        ),
        ca.Function(f"{pre}_energy", [q, qd] + extra_in, [E], ["q", "qd"] + extra_names, ["E"]),
        ca.Function(
            f"{pre}_regressor", [q, qd, qdd] + extra_in, [Y, theta], ["q", "qd", "qdd"] + extra_names, ["Y", "theta"]
        ),
    ]
    fns = [_dense(fn) for fn in f]
    fd = next(g for g in fns if g.name() == f"{pre}_forward_dynamics")
    fns.append(_rk4_step(pre, fd, n, m, extra_in))
    return FunctionSet(pre, fns, [H_choice, G_choice, tau_choice, fd_choice])


RK4_INLINE_INSTRUCTIONS = 1000  # forward dynamics up to this size: the RK4 step inlines its four calls


def _rk4_step(pre: str, fd: ca.Function, n: int, m: int, extra_in: list[ca.SX]) -> ca.Function:
    """``<model>_rk4_step(x, u, dt[, p]) -> x_next``: one classical RK4 step, x = (q, q') of shape (2n,).

    A small forward dynamics is inlined four times (SX: one straight-line kernel, about 30 % faster than four
    calls for a 2-DOF model); one above RK4_INLINE_INSTRUCTIONS instructions is called four times (MX), so
    that a six-joint arm's file does not carry four copies of it (306 KB -> 196 KB for a UR5-class arm).
    """
    inline = fd.n_instructions() <= RK4_INLINE_INSTRUCTIONS
    sym: Callable[..., Any] = ca.SX.sym if inline else ca.MX.sym  # SX or MX throughout
    x, u, dt = sym("x", 2 * n), sym("u", m), sym("dt")
    extra = [sym("p", e.sparsity()) for e in extra_in]  # the parameter vector, if symbolic

    def xdot(xx: Any) -> Any:
        return ca.vertcat(xx[n:], fd(xx[:n], xx[n:], u, *extra))

    k1 = xdot(x)
    k2 = xdot(x + dt / 2 * k1)
    k3 = xdot(x + dt / 2 * k2)
    k4 = xdot(x + dt * k3)
    step = ca.Function(
        f"{pre}_rk4_step",
        [x, u, dt, *extra],
        [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
        ["x", "u", "dt"] + ["p"] * len(extra),
        ["x_next"],
    )
    return _dense(step) if inline else step


SINGLE_ANGLE = "closed form {}, single angles"  # a candidate from derive.codegen.expanded


def _expanded(model: DerivedModel, values: dict[sp.Symbol, sp.Expr]) -> ExpandedClosedForm | None:
    """The model's closed form in single angles with H's exact factors (parameters folded), where it is small."""
    return expand_closed_form(
        model.H.xreplace(values), model.C.xreplace(values), model.G.xreplace(values), sp.Matrix(model.velocities)
    )


def _pivots(pivots: list[sp.Expr], sub: dict[sp.Symbol, ca.SX]) -> list[recursive.Pivot]:
    """Exact pivots for the substitution: a constant one as its reciprocal (a product in C), the others divided
    by (each is used once: the factors are already formed)."""
    return [
        recursive.Pivot(ca.SX(float(1 / d)), reciprocal=True)
        if d.is_Number
        else recursive.Pivot(to_casadi([d], sub)[0], reciprocal=False)
        for d in pivots
    ]


def _traced_chain(
    model: DerivedModel, sub_p: dict[sp.Symbol, ca.SX], values: dict[sp.Symbol, sp.Expr] | None
) -> recursive.TracedChain | None:
    """The model's chain for the recursive algorithms, or None for a model given by its energies."""
    res = model.source
    if not isinstance(res, Resolved) or res.kind != "chain":
        return None
    return recursive.trace_chain(res, sub_p, values or {})


class _Chooser:
    """Keeps each kernel's candidates and picks the cheapest by :func:`operation_cost`."""

    def __init__(self, args: list[ca.SX]) -> None:
        self.args = args
        self.values: dict[tuple[str, str], ca.SX] = {}

    def kernel(
        self, kernel: str, candidates: dict[str, tuple[Algorithm, ca.SX]], previous: KernelChoice | None = None
    ) -> KernelChoice:
        counts = dict(previous.instructions) if previous is not None else {}
        costs = dict(previous.cost) if previous is not None else {}
        algorithms = {previous.method: previous.algorithm} if previous is not None else {}
        for label, (algorithm, expr) in candidates.items():
            expr = shared(expr)
            self.values[(kernel, label)] = expr
            f = ca.Function("candidate", self.args, [expr])
            counts[label] = f.n_instructions()
            costs[label] = operation_cost(f)
            algorithms[label] = algorithm
        # the cheapest; on a tie the earlier candidate (the closed form is offered first)
        best = min(costs, key=lambda label: costs[label])
        return KernelChoice(kernel, algorithms[best], best, counts, costs)

    def value(self, choice: KernelChoice) -> ca.SX:
        return self.values[(choice.kernel, choice.method)]


def controller_function(law: ControllerLaw, symbolic_parameters: bool = False) -> ca.Function:
    """``<model>_<controller>_step(x, ref, c, k, dt) -> (u, c_next)``.

    u is saturated to ±u_max if the law has a limit; c_next = clamp(c + dt·c') (Euler, as
    a firmware loop at sample time dt does); parameters folded in (a controller's model
    knowledge is nominal by design).
    """
    model = law.model
    pre = c_name(model.name)
    x, sub_x = _sym([str(s) for s in law.x], "x")
    r, sub_r = _sym([str(s) for s in law.r], "ref")
    c, sub_c = _sym([str(s) for s in law.c], "c") if law.c else (ca.SX(0, 1), {})
    k, sub_k = _sym([str(s) for s in law.k], "k")
    dt = ca.SX.sym("dt")
    values = {s: exact(v) for s, v in model.parameter_values().items()}
    sub = {**sub_x, **sub_r, **sub_c, **sub_k}
    u = ca.vertcat(*to_casadi(list(law.u.xreplace(values)), sub))
    if law.u_max is not None:
        u = ca.fmin(ca.fmax(u, -law.u_max), law.u_max)
    if law.c:
        dc = ca.vertcat(*to_casadi(list(law.dc.xreplace(values)), sub))
        nxt = c + dt * dc
        parts = [nxt[i] for i in range(len(law.c))]
        for cl in law.clamps:
            if cl.lo is not None:
                parts[cl.index] = ca.fmax(parts[cl.index], cl.lo)
            if cl.hi is not None:
                parts[cl.index] = ca.fmin(parts[cl.index], cl.hi)
        nxt = ca.vertcat(*parts)
    else:
        nxt = ca.SX(0, 1)
    f = ca.Function(f"{pre}_{law.name}_step", [x, r, c, k, dt], [u, nxt], ["x", "ref", "c", "k", "dt"], ["u", "c_next"])
    return _dense(f)
