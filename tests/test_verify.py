"""underact verify: every built-in model passes what it must and fails what it must; defects are caught.

Expected verdicts come from analysis, not from the code's output:
- horizontal Pendubot: G ≡ 0, so at rest A = [[0, I], [0, 0]] and [A − 0·I, B] has rank 3 < 4:
  the linearization is uncontrollable at every set point (mode λ = 0), although every set
  point is admissible (g2 ≡ 0);
- vertical Pendubot: g2 = m2 c2 g cos(θ1 + θ2), so (π/2, 0) and (−π/2, 0) are admissible
  and the paper's (π/4, 0) is not;
- Furuta: h12 = m L0 l1 cos θ2 vanishes at θ2 = ±π/2.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import sympy as sp

from helpers import derived
from underact.derive import EnergyModel, Parameter, derive_model
from underact.derive.spec import Coordinate
from underact.verify.properties.bounds import error_symbols
from underact.verify.properties.checks import CHECKS, Context, run_checks

TWO_DOF = ["pendubot", "pendubot-vertical", "furuta", "furuta-rigid", "acrobot", "cartpole"]


def results(model, only=None, **kw):  # type: ignore[no-untyped-def]
    kw.setdefault("samples", 20_000)
    return {r.name: r for r in run_checks(Context(model, **kw), only=only)}


@pytest.fixture(scope="module")
def builtin_results():  # type: ignore[no-untyped-def]
    """Every check but the sliding-mode certificate (its own test below) on the 2-DOF built-ins."""
    names = [n for n, _ in CHECKS if n != "asmc_bounds"]
    return {name: results(derived(name), samples=100_000, only=names) for name in TWO_DOF}


@pytest.mark.parametrize("name", TWO_DOF)
def test_structural_properties_pass(builtin_results, name: str) -> None:  # type: ignore[no-untyped-def]
    r = builtin_results[name]
    for check in ("symmetry", "positive_definite", "skew_symmetry", "energy_balance", "regressor", "underactuation"):
        assert r[check].status == "pass", (check, r[check].detail)
    assert r["symmetry"].method.startswith("exact")
    assert r["skew_symmetry"].method.startswith("exact")


@pytest.mark.parametrize("name", TWO_DOF)
def test_eigenvalue_bounds_hold_on_samples(builtin_results, name: str, rng: np.random.Generator) -> None:  # type: ignore[no-untyped-def]
    data = builtin_results[name]["positive_definite"].data
    model = derived(name)
    values = model.parameter_values()
    f = sp.lambdify(model.coordinates, model.H.xreplace(values), "numpy")
    lam = np.array(
        [np.linalg.eigvalsh(np.array(f(*rng.uniform(-math.pi, math.pi, model.n)), float)) for _ in range(5000)]
    )
    assert data["Q1"] > 0
    assert lam[:, 0].min() >= data["Q1"]
    assert lam[:, -1].max() <= data["Q2"]
    # tight: the certified bounds are within 0.2 % of the extremes found
    assert data["Q1"] >= 0.998 * data["lambda_min"]
    assert data["Q2"] <= 1.002 * data["lambda_max"]


@pytest.mark.slow
@pytest.mark.parametrize("name", TWO_DOF)
def test_uncertainty_certificates_not_beaten(builtin_results, name: str) -> None:  # type: ignore[no-untyped-def]
    r = builtin_results[name]["uncertainty_bounds"]
    assert r.status == "pass", r.detail
    for group in ("W1phi1", "W2phi2"):
        for label in ("nominal", "box_0.2"):
            sub = r.data[group][label]
            assert sub["samples"] == 100_000
            assert sub["worst_ratio"] <= 1.0 + 1e-9
            assert sub["worst_ratio"] > 0.2  # the search really probed the bound


def test_horizontal_pendubot_uncontrollable_at_rest(builtin_results) -> None:  # type: ignore[no-untyped-def]
    r = builtin_results["pendubot"]
    assert r["set_point"].status == "pass" and "every configuration" in r["set_point"].detail
    c = r["controllability"]
    assert c.status == "warn" and "UNCONTROLLABLE" in c.detail and "no linear feedback" in c.detail
    (pt,) = c.data["points"]
    assert pt["rank"] == 2 and pt["controllable"] is False
    assert [complex(z) for z in pt["uncontrollable_eigenvalues"]] == [0j]


@pytest.mark.slow
def test_vertical_pendubot_set_points(builtin_results) -> None:  # type: ignore[no-untyped-def]
    r = builtin_results["pendubot-vertical"]["set_point"]
    points = {p["name"]: p["admissible"] for p in r.data["points"]}
    assert points == {"upright": True, "hanging": True, "paper": False}
    assert r.status == "warn"
    c = builtin_results["pendubot-vertical"]["controllability"]
    assert all(p["controllable"] for p in c.data["points"]) and len(c.data["points"]) == 2
    explicit = results(
        derived("pendubot-vertical"),
        set_points={"given": {"theta1": math.pi / 4, "theta2": 0.0}},
        explicit_set_point=True,
        only=["set_point"],  # the check asserted (the sliding-mode certificate alone takes 15 s)
    )
    assert explicit["set_point"].status == "fail"
    on_curve = results(
        derived("pendubot-vertical"),
        set_points={"given": {"theta1": 0.3, "theta2": math.pi / 2 - 0.3}},
        explicit_set_point=True,
        only=["set_point"],
    )
    assert on_curve["set_point"].status == "pass"


def test_furuta_coupling_singular_at_right_angles(builtin_results) -> None:  # type: ignore[no-untyped-def]
    zeros = sorted(builtin_results["furuta"]["underactuation"].data["h12_zeros"])
    assert np.allclose(zeros, [-math.pi / 2, math.pi / 2], atol=1e-9)


# ---- injected defects ------------------------------------------------------------------


def test_non_christoffel_C_with_same_Cqdot_fails_skew() -> None:
    m = derived("pendubot")
    t1d, t2d = m.velocities
    a = sp.Symbol("m2") * sp.Symbol("l1")
    S = sp.Matrix([[a * t2d, -a * t1d], [0, 0]])  # S q' = 0
    assert sp.expand(S * sp.Matrix(m.velocities)) == sp.zeros(2, 1)
    r = results(m, coriolis=m.C + S, only=["skew_symmetry"])["skew_symmetry"]
    assert r.status == "fail" and r.data["same_C_qdot"] is True
    assert "(1,1)" in r.detail


def test_asymmetric_H_fails_symmetry() -> None:
    m = derived("pendubot")
    H = sp.Matrix(m.H)  # a mutable copy: the model's own matrices are immutable
    H[0, 1] += sp.Symbol("m2") * sp.Symbol("l1") ** 2
    r = results(dataclasses.replace(m, H=H), only=["symmetry"])["symmetry"]
    assert r.status == "fail" and "(1,2)" in r.detail


def test_sign_error_in_G_fails_energy_balance() -> None:
    m = derived("pendubot-vertical")
    G = sp.Matrix(m.G)
    G[1] = -G[1]
    r = results(dataclasses.replace(m, G=G), only=["energy_balance"])["energy_balance"]
    assert r.status == "fail" and "dE/dt" in r.detail


def test_indefinite_inertia_fails_positive_definite() -> None:
    bad = EnergyModel(
        name="indefinite",
        coordinates=[Coordinate("q1"), Coordinate("q2")],
        kinetic="(a*q1_dot^2 + 2*b*cos(q2)*q1_dot*q2_dot + c*q2_dot^2)/2",
        potential="0",
        actuated=["q1"],
        parameters=[Parameter("a", 1.0), Parameter("b", 2.0), Parameter("c", 1.0)],
    )
    r = results(derive_model(bad), only=["positive_definite"])["positive_definite"]
    assert r.status == "fail" and "not positive definite" in r.detail
    assert (
        abs(abs(r.data["q_at_lambda_min"]["q2"]) % math.pi) < 1e-3
        or abs(abs(r.data["q_at_lambda_min"]["q2"]) - math.pi) < 1e-3
    )


def test_basis_missing_a_term_fails_with_counterexample() -> None:
    m = derived("pendubot")
    e = error_symbols(m)
    v2 = sum(v**2 for v in m.velocities)
    W1 = [v2, sp.Integer(1)]  # no e² term: C K e in row 1 cannot be bounded
    W2 = [v2, e[0] ** 2, sp.Integer(1)]
    r = results(m, basis=(W1, W2), only=["uncertainty_bounds"])["uncertainty_bounds"]
    assert r.status == "fail" and "cannot bound term" in r.detail
    family = r.data["W1phi1"]["nominal"]["counterexample"]["family"]
    ratios = [f["ratio_to_sum_of_basis"] for f in family]
    assert ratios[-1] > 100 * ratios[0]  # grows without bound along the family


# ---- command line ----------------------------------------------------------------------


@pytest.mark.slow
def test_cli_verify_json_and_exit_codes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from helpers import run

    r = run("verify", "furuta", "--json", "--samples", "5000", cache=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["model"] == "furuta"
    names = [c["name"] for c in data["checks"]]
    assert names == [
        "symmetry",
        "positive_definite",
        "skew_symmetry",
        "energy_balance",
        "regressor",
        "underactuation",
        "set_point",
        "controllability",
        "uncertainty_bounds",
        "asmc_bounds",
    ]
    for c in data["checks"]:
        assert set(c) >= {"name", "status", "method", "detail", "seconds"} and c["status"] in ("pass", "fail", "warn")
    bad = run(
        "verify",
        "pendubot-vertical",
        "--set-point",
        "theta1=0.785398,theta2=0",
        "--only",
        "set_point,controllability",
        cache=tmp_path,
    )
    assert bad.returncode == 1 and "NOT admissible" in bad.stdout


@pytest.mark.slow
def test_cli_printed_furuta_D_fails_naming_entry(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from helpers import ROOT, run

    r = run(
        "verify",
        "furuta",
        "--coriolis",
        str(ROOT / "tests" / "data" / "furuta_printed_D.json"),
        "--only",
        "skew_symmetry",
        cache=tmp_path,
    )
    assert r.returncode == 1
    assert "entry (1,1)" in r.stdout and "m1 - m2" in r.stdout


@pytest.mark.slow
def test_structural_bound_certifies_six_link_chain(rng: np.random.Generator) -> None:
    """nlink6: branch and bound cannot converge in 5-D; the chain's structural bound certifies P1."""
    from underact.derive.models import nlink

    model = derive_model(nlink(6))
    r = results(model, samples=2000, only=["positive_definite"])["positive_definite"]
    assert r.status == "pass" and r.method.startswith("structural")
    Q1 = r.data["Q1"]
    values = model.parameter_values()
    f = sp.lambdify(model.coordinates, model.H.xreplace(values), "numpy")
    lam = min(np.linalg.eigvalsh(np.array(f(*rng.uniform(-math.pi, math.pi, 6)), float))[0] for _ in range(2000))
    assert 0 < Q1 <= lam


def test_structural_bound_refuses_a_modified_H() -> None:
    from underact.verify.properties.definiteness import chain_lower_bound

    model = derived("acrobot")
    assert chain_lower_bound(model) is not None
    assert chain_lower_bound(dataclasses.replace(model, H=model.H * sp.Rational(1, 2))) is None
    assert chain_lower_bound(derived("furuta")) is None  # an energy model has no chain structure


@pytest.mark.slow
def test_verify_certifies_the_sliding_mode_law_over_its_design_box() -> None:
    """The Furuta design states ±10 % on I0, m2, J1: certified (σ* below the law's 0.5), the acrobot's ±10 % on its
    masses and inertias: certified (below 0.7). The vertical Pendubot's
    default design over ±20 % of every parameter is not, and the fraction of the box the check reports as
    certifying does certify."""
    from underact.derive.controllers.request import ControllerRequest, requested_laws
    from underact.verify.properties.asmc_bounds import certify_asmc
    from underact.verify.properties.checks import BISECTION_CELLS

    asmc = {name: results(derived(name), only=["asmc_bounds"]) for name in TWO_DOF}
    furuta = asmc["furuta"]["asmc_bounds"]
    cert = furuta.data["certificate"]
    assert furuta.status == "pass" and cert["valid"], furuta.detail
    assert cert["box"] == {"I0": 0.1, "m2": 0.1, "J1": 0.1} and cert["sigma_star"] <= cert["law_sigma_star"] == 0.5
    acrobot = asmc["acrobot"]["asmc_bounds"].data["certificate"]  # its profile: ±10 % on the masses and inertias
    assert asmc["acrobot"]["asmc_bounds"].status == "pass" and acrobot["valid"]
    assert acrobot["box"] == {"m1": 0.1, "m2": 0.1, "I1": 0.1, "I2": 0.1}
    assert acrobot["sigma_star"] <= acrobot["law_sigma_star"] == 0.7
    vertical = asmc["pendubot-vertical"]["asmc_bounds"]
    assert vertical.status == "warn" and "NOT valid" in vertical.detail
    fraction = vertical.data["valid_fraction"]
    assert 0 < fraction < 1
    model = derived("pendubot-vertical")
    law = requested_laws(model, ControllerRequest("asmc"))[0]
    box = {str(p): 0.2 * fraction for p in model.parameter_symbols}
    assert certify_asmc(law, box, max_cells=BISECTION_CELLS).valid
    assert not certify_asmc(law, {k: 2 * v for k, v in box.items()}, max_cells=BISECTION_CELLS).valid
    for name in TWO_DOF:  # a model without a law to certify, or with friction, is a warning, never a failure
        assert asmc[name]["asmc_bounds"].status in ("pass", "warn")


def test_the_sliding_mode_certificate_is_for_the_set_point_given() -> None:
    """`verify --set-point S` certifies the sliding-mode law balancing at S, not at the design's own point."""
    r = results(
        derived("furuta"),
        set_points={"given": {"theta1": 0.7, "theta2": 0.0}},
        explicit_set_point=True,
        only=["asmc_bounds"],
    )["asmc_bounds"]
    assert "'theta1': 0.7" in r.detail and r.status == "pass", r.detail
