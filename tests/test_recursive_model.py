"""The recursive model (no closed form): every kernel, the set point, the LQR and the checks agree with the closed
form where both exist, and the checks can fail.

A RecursiveModel is what a 7-joint spatial arm gets (its closed form would take hours); here it is built for
models whose closed form is small too, so that the two paths judge each other.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from helpers import ROOT, SEED, public_robot
from underact.derive.codegen import recursive
from underact.derive.codegen.functions import model_functions
from underact.derive.controllers.lqr import lqr
from underact.derive.controllers.request import ControllerRequest, requested_laws
from underact.derive.errors import ModelError
from underact.derive.lagrange import derive_model, recursive_model
from underact.derive.model import DerivedModel, RecursiveModel, require_closed_form
from underact.derive.models import get, load
from underact.derive.output import to_json_dict, to_latex, to_text
from underact.derive.resolve import exact
from underact.derive.setpoint import nearest_admissible
from underact.verify.properties.checks import Context, run_checks
from underact.verify.status import Status

CORPUS = ROOT / "tests" / "data" / "corpus"
CHAINS = {
    "acrobot": lambda: get("acrobot"),
    "pendubot-vertical": lambda: get("pendubot-vertical"),
    "nlink4": lambda: get("nlink", links=4),
    "arm3.toml": lambda: load(str(ROOT / "tests" / "data" / "robots" / "arm3.toml")),
    "cart_pendulum.toml": lambda: load(str(CORPUS / "cart_pendulum.toml")),  # a prismatic joint
    "telescope.toml": lambda: load(str(CORPUS / "telescope.toml")),
    "rotary_pendulum.urdf": lambda: load(str(CORPUS / "rotary_pendulum.urdf"), passive=["pivot"]),  # spatial axes
}


def _pair(name: str) -> tuple[DerivedModel, RecursiveModel]:
    spec = CHAINS[name]()
    return derive_model(spec), recursive_model(spec)


def _functions(model: DerivedModel | RecursiveModel) -> dict[str, ca.Function]:
    pre = model.name.replace("-", "_") + "_"
    return {f.name().removeprefix(pre): f for f in model_functions(model).functions}


@pytest.mark.parametrize("name", list(CHAINS))
def test_every_recursive_kernel_equals_the_closed_forms(name: str) -> None:
    closed, rec = _pair(name)
    assert isinstance(rec, RecursiveModel) and rec.coordinates == closed.coordinates
    a, b = _functions(closed), _functions(rec)
    assert set(a) == set(b)
    rng = np.random.default_rng(SEED)
    n, m = closed.n, closed.m
    worst: dict[str, float] = {}
    for _ in range(200):
        q, qd, qdd = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-5, 5, n)
        u, x = rng.uniform(-1, 1, m), np.concatenate([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)])
        calls = {
            "mass_matrix": (q,),
            "coriolis": (q, qd),
            "gravity": (q,),
            "forward_dynamics": (q, qd, u),
            "inverse_dynamics": (q, qd, qdd),
            "energy": (q, qd),
            "rk4_step": (x, u, 1e-3),
        }
        for kernel, args in calls.items():
            want, got = np.array(a[kernel](*args)), np.array(b[kernel](*args))
            err = float(np.max(np.abs(got - want), initial=0.0) / max(1.0, float(np.max(np.abs(want), initial=0.0))))
            worst[kernel] = max(worst.get(kernel, 0.0), err)
        # the regressors differ (base against standard parameters) but both reproduce τ
        Y, theta = b["regressor"](q, qd, qdd)
        tau = np.array(a["inverse_dynamics"](q, qd, qdd)).ravel()
        err = float(np.max(np.abs(np.array(Y) @ np.array(theta).ravel() - tau)) / max(1.0, float(np.max(np.abs(tau)))))
        worst["regressor"] = max(worst.get("regressor", 0.0), err)
    assert max(worst.values()) <= 1e-12, worst


def test_symbolic_parameters_and_parameter_sets_reach_the_recursive_kernels() -> None:
    closed, rec = _pair("pendubot-vertical")
    other = next((s for s in rec.parameter_sets if s != rec.parameter_set), None)
    assert other is not None, "the vertical Pendubot names a second parameter set"
    folded = _functions(rec.with_parameter_set(other))
    sym = {
        f.name().removeprefix("pendubot_vertical_"): f for f in model_functions(rec, symbolic_parameters=True).functions
    }
    p = [rec.parameter_values(other)[s] for s in rec.parameters]
    q = np.array([0.4, -1.1])
    assert np.allclose(np.array(sym["mass_matrix"](q, p)), np.array(folded["mass_matrix"](q)), rtol=1e-14, atol=0)
    closed_other = _functions(closed.with_parameter_set(other))
    for kernel in ("mass_matrix", "gravity"):
        assert np.allclose(np.array(folded[kernel](q)), np.array(closed_other[kernel](q)), rtol=1e-13, atol=1e-15)
    assert not np.allclose(np.array(folded["mass_matrix"](q)), np.array(_functions(rec)["mass_matrix"](q)), rtol=1e-6)


def test_the_christoffel_matrix_is_skew_by_construction_and_matches_newton_euler() -> None:
    _, rec = _pair("rotary_pendulum.urdf")
    chain = recursive.trace_chain(rec.source, {}, {k: exact(v) for k, v in rec.parameter_values().items()})
    q, qd = ca.SX.sym("q", rec.n), ca.SX.sym("qd", rec.n)
    H = recursive.crba(chain, q)
    C = recursive.christoffel(H, q, qd)
    N = ca.reshape(ca.jtimes(ca.vec(H), q, qd), rec.n, rec.n) - 2 * C
    zero = ca.SX.zeros(rec.n, 1)
    velocity = recursive.rnea(chain, q, qd, zero) - recursive.rnea(chain, q, zero, zero)
    f = ca.Function("f", [q, qd], [N + N.T, ca.mtimes(C, qd) - velocity])
    rng = np.random.default_rng(SEED)
    for _ in range(50):
        skew, diff = (np.array(v) for v in f(rng.uniform(-3, 3, rec.n), rng.uniform(-3, 3, rec.n)))
        assert np.max(np.abs(skew)) <= 1e-13 and np.max(np.abs(diff)) <= 1e-12


def test_set_point_and_lqr_equal_the_closed_forms() -> None:
    closed, rec = _pair("arm3.toml")
    guess = {str(c): v for c, v in zip(closed.coordinates, (1.2, -0.4, 0.3))}
    a, b = nearest_admissible(closed, guess), nearest_admissible(rec, guess)
    assert np.allclose(list(a.point.values()), list(b.point.values()), atol=1e-10, rtol=0)
    assert np.allclose(a.holding_torque, b.holding_torque, atol=1e-10) and a.unstable_modes == b.unstable_modes
    point = list(a.point.values())
    la, lb = lqr(closed, point), lqr(rec, point)
    ka, kb = np.array(list(la.gains.values())), np.array(list(lb.gains.values()))
    assert np.allclose(ka, kb, rtol=1e-7, atol=1e-9)

    # at rest on its reference r = q the recursive LQR holds g1(q_eq), a constant (documented), where the
    # closed-form LQR holds g1(r)
    def at_rest(law, where):  # type: ignore[no-untyped-def]
        sub = {**dict(zip(law.x[: len(where)], where)), **dict.fromkeys(law.x[len(where) :], 0.0)}
        sub.update({**dict(zip(law.r, where)), **{k: law.gains[str(k)] for k in law.k}})
        return np.array([float(e) for e in law.u.xreplace(sub)])

    assert np.allclose(at_rest(lb, point), b.holding_torque, atol=1e-9)
    moved = [v + 0.2 for v in point]
    assert np.allclose(at_rest(lb, moved), b.holding_torque, atol=1e-9)
    assert not np.allclose(at_rest(la, moved), a.holding_torque, atol=1e-3)


def test_laws_built_from_the_closed_form_are_refused_with_the_fix() -> None:
    _, rec = _pair("acrobot")
    with pytest.raises(ModelError, match=r"controller avsc is built from the model's closed form.*--controller lqr"):
        requested_laws(rec, ControllerRequest("avsc", None))
    with pytest.raises(ModelError, match=r"simulate needs the closed form.*--closed-form-limit"):
        require_closed_form(rec, "simulate")
    with pytest.raises(ModelError, match="no closed form to write"):
        to_latex(rec)


def test_the_listing_says_what_computes_the_dynamics() -> None:
    _, rec = _pair("arm3.toml")
    text = to_text(rec)
    assert "no closed form" in text and "mass_matrix: CRBA" in text and "H[1,1]" not in text
    data = to_json_dict(rec)
    assert data["closed_form"] is None and data["method"] == "recursive"
    assert {k["kernel"] for k in data["kernels"]} == {"mass_matrix", "gravity", "inverse_dynamics", "forward_dynamics"}
    json.dumps(data)


def test_the_sampled_checks_pass_on_a_sound_model_and_skip_what_needs_the_closed_form() -> None:
    _, rec = _pair("arm3.toml")
    results = {r.name: r for r in run_checks(Context(rec, samples=500))}
    for name in ("symmetry", "skew_symmetry", "energy_balance", "regressor"):
        assert results[name].status is Status.PASS, results[name].detail
    pd = results["positive_definite"]
    assert pd.status is Status.PASS and 0 < pd.data["Q1"] <= pd.data["lambda_min_sampled"], pd.detail
    assert pd.data["Q2"] >= pd.data["lambda_max_sampled"], pd.detail
    for name in ("uncertainty_bounds", "asmc_bounds"):
        assert results[name].status is Status.WARN and results[name].method == "skipped"


def test_the_energy_check_fails_when_the_potential_is_wrong(monkeypatch: pytest.MonkeyPatch) -> None:
    _, rec = _pair("arm3.toml")
    real = recursive.potential
    monkeypatch.setattr(recursive, "potential", lambda chain, q: 1.5 * real(chain, q))
    results = {r.name: r for r in run_checks(Context(rec, samples=200), only=["energy_balance", "skew_symmetry"])}
    assert results["energy_balance"].status is Status.FAIL, results["energy_balance"].detail
    assert results["skew_symmetry"].status is Status.PASS


def test_the_skew_check_fails_when_the_coriolis_matrix_is_wrong(monkeypatch: pytest.MonkeyPatch) -> None:
    _, rec = _pair("arm3.toml")
    real = recursive.christoffel
    monkeypatch.setattr(recursive, "christoffel", lambda H, q, qd: real(H, q, qd) + 0.01 * ca.mtimes(qd, qd.T))
    results = {r.name: r for r in run_checks(Context(rec, samples=200), only=["skew_symmetry"])}
    assert results["skew_symmetry"].status is Status.FAIL, results["skew_symmetry"].detail


def test_a_seven_joint_arm_is_recursive_in_seconds_and_its_kernels_are_pinocchios() -> None:
    pin = pytest.importorskip("pinocchio")
    import time

    from underact.derive.cli import derive_spec
    from underact.derive.urdf_model import load_urdf

    path = public_robot("xarm_description/urdf/xarm7.urdf")
    t0 = time.perf_counter()
    model = derive_spec(load_urdf(path, passive=["joint4"]), use_cache=False)
    fs = _functions(model)
    assert isinstance(model, RecursiveModel) and time.perf_counter() - t0 < 30.0
    pm = pin.buildModelFromUrdf(str(path))
    pd = pm.createData()
    rng = np.random.default_rng(SEED)
    for _ in range(100):
        q = np.array(
            [rng.uniform(max(lo, -3), min(hi, 3)) for lo, hi in zip(pm.lowerPositionLimit, pm.upperPositionLimit)]
        )
        qd, u = rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 6)
        tau = np.array(model.B.tolist(), float) @ u - np.array(
            [float(f) for f in model.F.xreplace(dict(zip(model.velocities, qd)))]
        )
        want = pin.aba(pm, pd, q, qd, tau)
        got = np.array(fs["forward_dynamics"](q, qd, u)).ravel()
        assert np.max(np.abs(got - want)) <= 1e-12 * max(1.0, float(np.max(np.abs(want))))


@pytest.mark.slow
def test_the_pipeline_benchmark_measures_a_command_in_its_own_process(tmp_path: Path) -> None:
    import os

    from underact.verify.pipeline_bench import _timed

    fig, out = _timed(["models"], dict(os.environ))
    assert fig.returncode == 0 and "pendubot" in out and fig.seconds > 0 and 20 < fig.peak_mib < 4096, fig
    bad, _ = _timed(["derive", str(tmp_path / "missing.urdf")], dict(os.environ))
    assert bad.returncode == 2 and not bad.met and "missing.urdf" in bad.last_line, bad


@pytest.mark.parametrize(
    "path, lock, certified",
    [
        ("iiwa14_no_collision.urdf", {}, True),
        ("panda.urdf", {"panda_finger_joint1": 0.02}, True),  # a tree: the hand on the wrist
        ("panda.urdf", {}, False),  # the fingers' mimic pair: coordinates are not joints, no structural bound
    ],
)
def test_the_structural_bounds_enclose_every_sampled_eigenvalue(
    path: str, lock: dict[str, float], certified: bool
) -> None:
    from underact.verify.properties.definiteness import structural_bounds

    rec = recursive_model(load(str(ROOT / "tests" / "data" / "robots" / "public" / path), None, [], lock))  # H: no B
    H = _functions(rec)["mass_matrix"]
    bounds = structural_bounds(rec, lambda q: np.array(H(q), float))
    assert (bounds is not None) is certified
    if bounds is None:
        return
    rng = np.random.default_rng(SEED)
    lam = np.array([np.linalg.eigvalsh(np.array(H(rng.uniform(-np.pi, np.pi, rec.n)))) for _ in range(2000)])
    assert 0 < bounds[0] <= lam[:, 0].min() and lam[:, -1].max() <= bounds[1], (bounds, lam.min(), lam.max())
    # a mass matrix that is not the chain's is never certified
    assert structural_bounds(rec, lambda q: 0.5 * np.array(H(q), float)) is None
