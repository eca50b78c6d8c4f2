"""The closed form in single angles and H's exact tip-first LDLᵀ factors (derive.codegen.expanded): equal to the
other candidates and to 40 digits, cheaper where the chooser takes them, offered only within their bounds."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from helpers import ROOT, SEED, random_chain_urdf
from underact.derive import derive_model
from underact.derive.codegen import expanded
from underact.derive.codegen.cost import expression_cost
from underact.derive.codegen.functions import model_functions
from underact.derive.model import DerivedModel
from underact.derive.models import load, nlink
from underact.derive.resolve import exact
from underact.derive.urdf_model import load_urdf
from underact.verify.reference.precise import judge_forward_dynamics, precise_states

_LIBM = (ca.OP_SIN, ca.OP_COS)


def _kernels(model: DerivedModel) -> dict[str, ca.Function]:
    fs = model_functions(model)
    return {f.name().removeprefix(f"{fs.prefix}_"): f for f in fs.functions}


def _fd_method(model: DerivedModel) -> str:
    return next(c.method for c in model_functions(model).choices if c.kernel == "forward_dynamics")


def _folded(model: DerivedModel) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    values = {k: exact(v) for k, v in model.parameter_values().items()}
    return model.H.xreplace(values), model.C.xreplace(values), model.G.xreplace(values)


def _models(tmp: Path) -> list[DerivedModel]:
    """Built-ins, a newcomer's TOML and URDF files, and a seeded spatial chain with decimal joint rotations."""
    models = [derive_model(load(name)) for name in ("pendubot", "furuta", "acrobot", "cartpole")]
    models.append(derive_model(nlink(3)))
    # a URDF names no actuators: the passive joints the corpus gives them (tests/test_corpus.py)
    for name, passive in (("acrobot.toml", None), ("three_link.toml", None), ("rotary_pendulum.urdf", ["pivot"]),
                          ("planar_urdf_arm.urdf", ["wrist"])):  # fmt: skip
        models.append(derive_model(load(str(ROOT / "tests/data/corpus" / name), passive=passive)))
    path = tmp / "spatial3.urdf"
    path.write_text(random_chain_urdf(SEED + 7, 3, planar=False))
    models.append(derive_model(load_urdf(path, passive=["j1"])))
    return models


@pytest.mark.slow
def test_every_candidate_solves_the_same_dynamics(tmp_path: Path) -> None:
    """On each model the single-angle H and bias equal the closed form's (relative 1e-12), and the generated forward
    and inverse dynamics (whichever candidates won) solve its H q'' = B u − b − F at seeded states."""
    rng = np.random.default_rng(SEED)
    for model in _models(tmp_path):
        H, C, G = _folded(model)
        single = expanded.expand_closed_form(H, C, G, sp.Matrix(model.velocities))
        assert single is not None, model.name  # every one of these is within the bounds
        symbols = [*model.coordinates, *model.velocities]
        closed_H = sp.lambdify(model.coordinates, H, "numpy")
        closed_bias = sp.lambdify(symbols, C * sp.Matrix(model.velocities) + G, "numpy")
        single_H = sp.lambdify(model.coordinates, single.H, "numpy")
        single_bias = sp.lambdify(symbols, single.bias, "numpy")
        k = _kernels(model)
        fd = k["forward_dynamics"]
        constants = [
            abs(fd.instruction_constant(i)) for i in range(fd.n_instructions()) if fd.instruction_id(i) == ca.OP_CONST
        ]
        assert all(c == 0 or 1e-30 <= c <= 1e30 for c in constants), model.name  # a float build keeps every one
        B = np.array(model.B.tolist(), float)
        for _ in range(20):
            q, qd = rng.uniform(-3, 3, model.n), rng.uniform(-2, 2, model.n)
            u = rng.uniform(-1, 1, model.m)
            Hq, b = np.array(closed_H(*q), float), np.ravel(closed_bias(*q, *qd))
            np.testing.assert_allclose(np.array(single_H(*q), float), Hq, rtol=1e-12, atol=1e-12 * np.abs(Hq).max())
            np.testing.assert_allclose(np.ravel(single_bias(*q, *qd)), b, rtol=1e-12, atol=1e-12 * (1 + abs(b).max()))
            acc = np.ravel(k["forward_dynamics"](q, qd, u).full())
            rhs = B @ u - b - _friction(model, qd)
            np.testing.assert_allclose(acc, np.linalg.solve(Hq, rhs), rtol=1e-10, atol=1e-10 * abs(acc).max())
            tau = np.ravel(k["inverse_dynamics"](q, qd, acc).full())
            np.testing.assert_allclose(tau, B @ u, rtol=1e-10, atol=1e-10 * (1 + abs(tau).max()))


def _friction(model: DerivedModel, qd: np.ndarray) -> np.ndarray:
    """The model's friction torque F(q') [N·m or N] at q' (zero for a model without friction)."""
    values = {k: exact(v) for k, v in model.parameter_values().items()}
    F = sp.lambdify(model.velocities, model.F.xreplace(values), "numpy")
    return np.array(F(*qd), float).reshape(-1)


def test_the_pendubot_factors_exactly_into_short_polynomials() -> None:
    """The first pivot H11 − H12²/H22 has no term in cos θ2 (they cancel exactly) and the tip's pivot is a number:
    the forward dynamics divides once, calls sin and cos of θ2 once each and costs less than the traced solve."""
    model = derive_model(load("pendubot"))
    H = _folded(model)[0]
    lower, pivots = expanded.tip_first_factors(H) or ([], [])
    theta2 = model.coordinates[1]
    tip, root = pivots
    assert tip.is_Number and tip == H[1, 1]
    poly = sp.Poly(sp.expand(root), sp.cos(theta2))
    assert poly.degree() == 2 and poly.coeff_monomial(sp.cos(theta2)) == 0
    assert sp.simplify(root - (H[0, 0] - H[0, 1] ** 2 / H[1, 1])) == 0
    assert sp.expand(lower[1][0] - H[1, 0] / H[1, 1]) == 0
    choice = next(c for c in model_functions(model).choices if c.kernel == "forward_dynamics")
    assert choice.method.startswith("exact LDL^T tip first")
    traced = next(label for label in choice.cost if label.startswith("LDL^T tip first"))
    assert choice.cost[choice.method] < choice.cost[traced]
    fd = _kernels(model)["forward_dynamics"]
    ops = [fd.instruction_id(k) for k in range(fd.n_instructions())]
    assert ops.count(ca.OP_DIV) == 1
    assert ops.count(ca.OP_SIN) == 1 and ops.count(ca.OP_COS) == 1


def test_the_furuta_pendulum_calls_one_sine_and_one_cosine() -> None:
    """Its canonical H carries cos 2θ2 beside the bias's sin θ2 and cos θ2: in single angles the forward dynamics,
    inverse dynamics and H call no third trigonometric function."""
    k = _kernels(derive_model(load("furuta")))
    for name in ("forward_dynamics", "inverse_dynamics", "mass_matrix"):
        ops = [k[name].instruction_id(i) for i in range(k[name].n_instructions())]
        assert sum(op in _LIBM for op in ops) <= 2, name


def test_the_exact_factors_are_backward_stable_on_ill_conditioned_states(tmp_path: Path) -> None:
    """A newcomer's three-link file with its masses moved to the link tips and almost no rotational inertia (H
    nearly singular where the arm folds) and nlink 3: the exact factors are chosen (multipliers that are ratios
    of polynomials) and, judged at 40 digits on every state, backward stable."""
    text = (ROOT / "tests/data/corpus/three_link.toml").read_text()
    assert text.count('"l/2"') == 3 and "value = 0.002," in text
    path = tmp_path / "three_link_tip_masses.toml"
    path.write_text(text.replace('"l/2"', '"l"').replace("value = 0.002,", "value = 1e-7,"))
    for model in (derive_model(load(str(path))), derive_model(nlink(3))):
        assert _fd_method(model).startswith("exact LDL^T"), model.name
        fd = _kernels(model)["forward_dynamics"]
        judged = judge_forward_dynamics(model, lambda q, qd, u, fd=fd: fd(q, qd, u).full(), 40, SEED)
        assert judged.passed and judged.max_backward_error <= judged.bound / 10, (model.name, judged)
    assert judged.max_rel_error <= 1e-13, judged  # nlink 3: well conditioned, accurate to 1e-13
    tip_masses = derive_model(load(str(path)))
    H = sp.lambdify(tip_masses.coordinates, _folded(tip_masses)[0], "numpy")
    q, _, _ = precise_states(tip_masses, 40, SEED)  # the states judged above
    assert max(np.linalg.cond(np.array(H(*x), float)) for x in q) > 100  # nlink 3: below 8


def test_compact_never_costs_more_than_the_expanded_form() -> None:
    x, y, s = sp.symbols("x y s")
    e = sp.Rational(-44, 78125) * x * y * s - sp.Rational(22, 78125) * y**2 * s
    c = expanded.compact(e)
    assert sp.expand(c - e) == 0
    assert expression_cost(c) < expression_cost(e)
    f = sp.Rational(3, 7) + sp.Rational(5, 11) * x**2  # a pivot: nothing to pull out, the sum stays as it is
    assert expression_cost(expanded.compact(f)) <= expression_cost(f)
    g = sp.sign(x) * y + sp.sign(x) * s  # not a polynomial: Horner is skipped, the others remain
    assert sp.expand(expanded.compact(g) - g) == 0


def test_bounds_keep_the_candidate_out_of_large_models(monkeypatch: pytest.MonkeyPatch) -> None:
    """Four joints: not offered (the exact factors take seconds there and lose to the recursive kernels); past
    the term budget: not offered; a coefficient outside QQ: not offered. The kernels are still generated."""
    four = derive_model(nlink(4))
    assert expanded.expand_closed_form(*_folded(four), sp.Matrix(four.velocities)) is None
    assert all("single angles" not in label for c in model_functions(four).choices for label in c.cost)
    pendubot = derive_model(load("pendubot"))
    monkeypatch.setattr(expanded, "EXPAND_MAX_TERMS", 1)
    assert expanded.expand_closed_form(*_folded(pendubot), sp.Matrix(pendubot.velocities)) is None
    assert _fd_method(pendubot).startswith("LDL^T tip first of closed form H with")
    monkeypatch.undo()
    q = sp.Symbol("q")
    assert expanded.tip_first_factors(sp.Matrix([[sp.sqrt(2) + sp.cos(q), 0], [0, 1]])) is None
    # a pivot's coefficient past float's range (the field's integer-sized coefficients once reached 1e51)
    assert expanded.tip_first_factors(sp.Matrix([[10**40 + sp.cos(q), 0], [0, 1]])) is None
    assert expanded.tip_first_factors(sp.Matrix([[3 + sp.cos(q), 1], [1, 2]])) is not None
    assert expanded.tip_first_factors(sp.Matrix([[2, 1], [1, 3]])) is None  # constant: the traced solve folds it


_Q = sp.Symbol("q")


@pytest.mark.parametrize(
    "extra",
    [
        sp.sqrt(_Q**2 + 1),
        sp.exp(_Q),
        sp.tanh(_Q),
        sp.Abs(_Q),
        sp.pi * sp.cos(_Q),
        sp.sqrt(sp.cos(_Q)),
        sp.Piecewise((1, _Q > 0), (2, True)),
    ],
    ids=str,
)
def test_a_model_outside_the_algebra_is_left_to_the_other_candidates(extra: sp.Expr) -> None:
    """An energy model's H or G may hold what is no polynomial in sines and cosines over QQ: the candidate is
    not offered (None), nothing raises, and an expression that is one still factors."""
    q, p = _Q, sp.Symbol("p")
    H = sp.Matrix([[3 + extra, 1], [1, 2 + sp.cos(p)]])
    velocities = sp.Matrix(sp.symbols("v1 v2"))
    assert expanded.expand_closed_form(H, sp.zeros(2, 2), sp.Matrix([extra, 0]), velocities) is None
    plain = sp.Matrix([[3 + 1 / (q**2 + 1), 1], [1, 2 + sp.cos(p)]])
    assert expanded.expand_closed_form(plain, sp.zeros(2, 2), sp.Matrix([sp.sin(q), 0]), velocities) is not None
