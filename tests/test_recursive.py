"""The recursive code-generation path (RNEA, CRBA, ABA traced in CasADi SX) against the closed form,
the independent numpy reference and a 40-digit reference; the per-kernel choice by operation count."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from helpers import ROOT, SEED, random_chain_urdf
from underact.derive import derive_model
from underact.derive.codegen import recursive
from underact.derive.codegen.casadi_bridge import shared, times_reciprocal
from underact.derive.codegen.functions import Algorithm, model_functions, operation_cost
from underact.derive.model import DerivedModel
from underact.derive.models import load, nlink
from underact.derive.resolve import Resolved, exact
from underact.derive.urdf_model import load_urdf
from underact.verify.reference.dynamics import ReferenceDynamics, reference_for
from underact.verify.reference.precise import forward_dynamics_error, judge_forward_dynamics


def _traced(model: DerivedModel, values: dict[sp.Symbol, float]) -> tuple[ca.Function, ca.Function, ca.Function]:
    """RNEA(q, q', q''), CRBA(q) and ABA(q, q', τ) of ``model`` at parameter ``values``, as CasADi Functions."""
    assert isinstance(model.source, Resolved)
    chain = recursive.trace_chain(model.source, {}, {k: exact(v) for k, v in values.items()})
    n = model.n
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    return (
        ca.Function("rnea", [q, qd, qdd], [recursive.rnea(chain, q, qd, qdd)]),
        ca.Function("crba", [q], [recursive.crba(chain, q)]),
        ca.Function("aba", [q, qd, qdd], [recursive.aba(chain, q, qd, qdd)]),
    )


def _at(M: sp.Matrix, symbols: list[sp.Symbol], x: np.ndarray) -> np.ndarray:
    """M at ``symbols`` = x, evaluated to 30 digits (the exact rationals of decimal URDF origins overflow a float)."""
    at = {s: sp.Float(float(v), 30) for s, v in zip(symbols, x)}
    return np.array(M.evalf(30, subs=at).tolist(), float)


def _chains(tmp: Path) -> list[DerivedModel]:
    models = [derive_model(load(name)) for name in ("pendubot", "acrobot", str(ROOT / "tests/data/robots/arm3.toml"))]
    models.append(derive_model(nlink(5)))
    for seed in range(3):  # spatial: rotated frames, continuous and prismatic joints
        path = tmp / f"chain{seed}.urdf"
        path.write_text(random_chain_urdf(SEED + 100 + seed, 3, planar=False))
        models.append(derive_model(load_urdf(path, passive=["j1"])))
    return models


@pytest.mark.slow
def test_recursive_algorithms_equal_the_closed_form_and_the_reference(tmp_path: Path) -> None:
    rng = np.random.default_rng(SEED)
    for model in _chains(tmp_path):
        values = model.parameter_values()
        rnea, crba, aba = _traced(model, values)
        n = model.n
        coords = list(model.coordinates) + list(model.velocities) + list(model.accelerations)
        tau_expr = (
            model.H * sp.Matrix(model.accelerations) + model.C * sp.Matrix(model.velocities) + model.G
        ).xreplace(values)
        H_expr = model.H.xreplace(values)
        ref = ReferenceDynamics(reference_for(model))
        for _ in range(10):
            q, qd, qdd = rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
            tau = rnea(q, qd, qdd).full().ravel()
            H = crba(q).full()
            scale_tau = 1 + np.max(np.abs(tau))
            np.testing.assert_allclose(
                tau, _at(tau_expr, coords, np.concatenate([q, qd, qdd])).ravel(), rtol=0, atol=1e-12 * scale_tau
            )
            np.testing.assert_allclose(tau, ref.ref.rnea(q, qd, qdd), rtol=0, atol=1e-12 * scale_tau)
            np.testing.assert_allclose(H, _at(H_expr, coords, q), rtol=0, atol=1e-13 * (1 + np.max(np.abs(H))))
            np.testing.assert_allclose(H, H.T, rtol=0, atol=0)  # symmetric by construction
            # ABA solves what RNEA states: RNEA(q, q', ABA(q, q', τ)) = τ
            acc = aba(q, qd, qdd).full().ravel()
            np.testing.assert_allclose(
                rnea(q, qd, acc).full().ravel(), qdd, rtol=0, atol=1e-10 * (1 + np.max(np.abs(acc)))
            )


def test_symbolic_parameters_take_the_recursive_path_at_any_parameter_vector() -> None:
    """Generated with a parameter vector p, each chosen kernel equals the closed form at a perturbed p."""
    model = derive_model(nlink(4))
    fs = model_functions(model, symbolic_parameters=True)
    assert any(c.algorithm is Algorithm.RECURSIVE for c in fs.choices)  # RNEA is chosen for inverse dynamics
    funcs = {f.name(): f for f in fs.functions}
    rng = np.random.default_rng(SEED)
    base = model.parameter_values()
    p = {k: v * rng.uniform(0.7, 1.3) for k, v in base.items()}
    pv = np.array([p[k] for k in model.parameters])
    n = model.n
    H = sp.lambdify(model.coordinates, model.H.xreplace(p), "numpy")
    bias = sp.lambdify(
        list(model.coordinates) + list(model.velocities),
        (model.C * sp.Matrix(model.velocities) + model.G + model.F).xreplace(p),
        "numpy",
    )
    B = np.array(model.B.tolist(), float)
    for _ in range(10):
        q, qd, qdd, u = rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, model.m)
        Hq, b = np.array(H(*q), float), np.ravel(bias(*q, *qd))
        tau = funcs["nlink4_inverse_dynamics"](q, qd, qdd, pv).full().ravel()
        np.testing.assert_allclose(tau, Hq @ qdd + b, rtol=1e-12, atol=1e-12)
        acc = funcs["nlink4_forward_dynamics"](q, qd, u, pv).full().ravel()
        np.testing.assert_allclose(acc, np.linalg.solve(Hq, B @ u - b), rtol=1e-10, atol=1e-10)


def test_each_kernel_is_its_cheapest_candidate() -> None:
    for model in (derive_model(load("pendubot")), derive_model(nlink(6))):
        fs = model_functions(model)
        by_name = {f.name(): f for f in fs.functions}
        for choice in fs.choices:
            assert choice.cost[choice.method] == min(choice.cost.values()), choice
            assert len(choice.cost) >= 2, choice  # a chain always offers a recursive candidate
            assert operation_cost(by_name[f"{fs.prefix}_{choice.kernel}"]) >= choice.cost[choice.method] >= 0
            # the emitted kernel is the chosen candidate (its count differs by the densified output only)
            emitted = by_name[f"{fs.prefix}_{choice.kernel}"].n_instructions()
            assert abs(emitted - choice.instructions[choice.method]) <= model.n * model.n + 4 * model.n, choice
    six = {c.kernel: c for c in model_functions(derive_model(nlink(6))).choices}
    # O(n) Newton–Euler beats the closed form's O(n³) sums at six links
    assert six["inverse_dynamics"].algorithm is Algorithm.RECURSIVE
    assert (
        six["inverse_dynamics"].instructions["RNEA"] * 2
        < six["inverse_dynamics"].instructions["closed form H q'' + C q' + G"]
    )


def test_an_energy_model_keeps_the_closed_form() -> None:
    fs = model_functions(derive_model(load("furuta")))
    assert all(c.algorithm is Algorithm.CLOSED_FORM for c in fs.choices)
    # no recursive candidate at all (no chain to trace); the forward dynamics chooses between two traced LDLᵀ
    # orders and the tip-first one factored exactly (derive.codegen.expanded)
    assert all(all("closed form" in label for label in c.instructions) for c in fs.choices)
    fd = next(c for c in fs.choices if c.kernel == "forward_dynamics")
    assert len(fd.instructions) == 3 and sum("tip first" in label for label in fd.instructions) == 2
    assert sum(label.startswith("exact") for label in fd.instructions) == 1


def _forward_dynamics_error(links: int, samples: int) -> float:
    """Largest relative error of the generated forward dynamics (double) against 40 digits."""
    model = derive_model(nlink(links))
    fd = next(f for f in model_functions(model).functions if f.name().endswith("forward_dynamics"))
    return forward_dynamics_error(model, lambda q, qd, u: fd(q, qd, u).full(), samples, SEED)


@pytest.mark.slow
def test_forward_dynamics_of_eight_links_is_accurate_to_1e_13_on_all_states() -> None:
    assert _forward_dynamics_error(8, 40) <= 1e-13


@pytest.mark.slow
def test_forward_dynamics_of_ten_links_is_accurate_to_1e_12_on_all_states() -> None:
    assert _forward_dynamics_error(10, 40) <= 1e-12


@pytest.mark.slow
def test_the_backward_error_judges_every_state_and_catches_an_unstable_solve() -> None:
    """Seven links: the generated LDLᵀ forward dynamics is backward stable at 40 digits on every state, the
    same H and right-hand side solved by CasADi's unpivoted QR (what the kernels used before) are not."""
    model = derive_model(nlink(7))
    fs = {f.name().removeprefix("nlink7_"): f for f in model_functions(model).functions}
    ours = judge_forward_dynamics(model, lambda q, qd, u: fs["forward_dynamics"](q, qd, u).full(), 40, SEED)
    assert ours.passed and ours.max_backward_error <= ours.bound / 10, ours
    assert ours.worst_condition > 100  # the nearly folded states are in the sample
    n = model.n
    q, qd, u = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("u", model.m)
    H = fs["mass_matrix"](q)
    rhs = ca.mtimes(ca.DM(np.array(model.B.tolist(), float)), u) + ca.mtimes(H, fs["forward_dynamics"](q, qd, 0))
    Hs, r = ca.SX.sym("H", n, n), ca.SX.sym("r", n)
    qr_solve = ca.Function("qr_solve", [Hs, r], [ca.solve(Hs, r)])
    qr = ca.Function("qr_fd", [q, qd, u], [qr_solve(H, rhs)])
    theirs = judge_forward_dynamics(model, lambda a, b, c: qr(a, b, c).full(), 40, SEED)
    assert not theirs.passed, theirs


def test_the_tip_first_ldl_solves_like_the_root_first_one() -> None:
    """Both LDLᵀ orders solve H x = b on seeded positive definite matrices up to condition 1e8 with a backward
    error of a few units of rounding; on the Pendubot the tip-first order is chosen and divides once (the tip's
    diagonal entry is a constant: its pivot's reciprocal is a number)."""
    rng = np.random.default_rng(SEED)
    Hs, bs = ca.SX.sym("H", 4, 4), ca.SX.sym("b", 4)
    solvers = {
        name: ca.Function(name, [Hs, bs], [f(Hs, bs)])
        for name, f in (("root", recursive.ldl_solve), ("tip", recursive.ldl_solve_tip_first))
    }
    for k in range(40):
        Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        H = Q @ np.diag(np.geomspace(1.0, 10.0 ** (8 * k / 39), 4)) @ Q.T
        H = (H + H.T) / 2
        b = rng.normal(size=4)
        for name, f in solvers.items():
            x = np.asarray(f(H, b)).ravel()
            backward = np.linalg.norm(H @ x - b) / (np.linalg.norm(H, 2) * np.linalg.norm(x) + np.linalg.norm(b))
            assert backward <= 20 * np.finfo(float).eps, (name, k, backward)
    fs = model_functions(derive_model(load("pendubot")))
    fd = next(f for f in fs.functions if f.name() == "pendubot_forward_dynamics")
    choice = next(c for c in fs.choices if c.kernel == "forward_dynamics")
    assert "LDL^T tip first" in choice.method  # traced, or factored exactly (derive.codegen.expanded)
    divisions = [fd.instruction_id(k) for k in range(fd.n_instructions())].count(ca.OP_DIV)
    assert divisions == 1


def _operations(f: ca.Function) -> list[int]:
    return [f.instruction_id(k) for k in range(f.n_instructions())]


def test_the_ldl_solve_divides_once_per_pivot() -> None:
    """A symbolic n × n H: n reciprocals, every other use a multiplication (CasADi's own simplification would
    turn each z · (1/D) back into z / D: n(n+1)/2 divisions), and the same solution."""
    n = 5
    Hs, bs = ca.SX.sym("H", n, n), ca.SX.sym("b", n)
    f = ca.Function("ldl", [Hs, bs], [shared(recursive.ldl_solve(Hs, bs))])
    ops = _operations(f)
    assert ops.count(ca.OP_DIV) + ops.count(ca.OP_INV) == n
    rng = np.random.default_rng(SEED)
    A = rng.normal(size=(n, n))
    H = A @ A.T + n * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(np.asarray(f(H, b)).ravel(), np.linalg.solve(H, b), rtol=1e-12)


def test_a_reciprocal_keeps_its_products_and_still_folds_zeros_and_cancellations() -> None:
    x = ca.SX.sym("x", 3)
    r = 1 / x[2]
    z = times_reciprocal(ca.vertcat(x[0], 0, 1, x[2]), r)
    assert z[1].is_zero() and ca.is_equal(z[2], r) and z[3].is_one()  # 0 · r, 1 · r, d · (1/d)
    assert z[0].op() == ca.OP_MUL  # not x0 / x2
    assert times_reciprocal(x[0], ca.SX(0.5)).op() == ca.OP_MUL  # a number: an ordinary product


@pytest.mark.parametrize("links", [4, 8])
def test_the_articulated_body_algorithm_costs_fewer_operations_than_before(links: int) -> None:
    """The factored transforms and one-triangle inertias: nlink 8's ABA traced in 864 CasADi instructions before
    (issue 28; Pinocchio's traced in CasADi: 664; now 628), nlink 4's in 327 (now 252); the same q'' as RNEA's
    inverse."""
    model = derive_model(nlink(links))
    values = {k: float(v) for k, v in model.parameter_values().items()}
    rnea, _, aba = _traced(model, values)
    n = model.n
    q, qd, tau = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("t", n)
    f = ca.Function("aba", [q, qd, tau], [shared(aba(q, qd, tau))])
    budget = {4: 260, 8: 640}[links]
    assert f.n_instructions() <= budget
    rng = np.random.default_rng(SEED)
    for _ in range(5):
        x, v, a = rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)
        np.testing.assert_allclose(np.asarray(f(x, v, rnea(x, v, a))).ravel(), a, rtol=1e-10, atol=1e-10)
