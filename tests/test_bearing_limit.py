"""The bearing damping no linear balance law holds (verify/bearing_limit.py), checked against the linear algebra it
rests on and against campaigns of the generated C."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import underact as ua
from underact.derive.numeric import linearization
from underact.verify.bearing_limit import _passive_column, balance_tolerances, bearing_limits

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "data" / "corpus"


def _damped(
    model: ua.Model, point: list[float], joint: int, c: float, parameter_set: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(A(c), B): the linearization with bearing damping c on ``joint``, built here from H and the input map."""
    A, B, _ = linearization(model, point, parameter_set)
    b_p = _passive_column(model, point, joint, parameter_set)
    return A - c * np.outer(b_p, np.eye(2 * model.n)[model.n + joint]), B


def _pbh(A: np.ndarray, B: np.ndarray, s: float) -> float:
    return float(np.linalg.svd(np.hstack([A - s * np.eye(A.shape[0]), B]), compute_uv=False)[-1])


@pytest.mark.parametrize("source", ["acrobot", str(CORPUS / "acrobot.toml")])
def test_the_acrobot_has_a_bearing_damping_no_linear_law_holds(source: str) -> None:
    """At c* the pole meets the zero: z is an eigenvalue of A(c*) and (A(c*), B) loses rank there (PBH), while 5 %
    either side it does not — the crossing is a point, and the zero is the shoulder-held motion's."""
    model = ua.load(source)
    point = model.point("upright")
    (limit,) = bearing_limits(model, point, {0: 0.245})
    assert limit.damping is not None and 0.5 < limit.damping < 10
    A, B = _damped(model, point, 0, limit.damping)
    assert np.min(np.abs(np.linalg.eigvals(A) - limit.zero)) < 1e-6 * limit.zero
    assert _pbh(A, B, limit.zero) < 1e-9
    for factor in (0.95, 1.05):
        A_off, _ = _damped(model, point, 0, factor * limit.damping)
        assert _pbh(A_off, B, limit.zero) > 1e-4
    # the zero is the elbow's motion with the shoulder held: H_12 q2'' = −∂G_1/∂q2 q2 (a second-order check)
    H = np.linalg.inv(np.vstack([_passive_column(model, point, j, None)[model.n :] for j in range(2)]).T)
    dG = -(H @ A[model.n :, : model.n])  # A's lower-left block is −H⁻¹ ∂G/∂q
    assert limit.zero == pytest.approx(math.sqrt(-dG[0, 1] / H[0, 1]), rel=1e-6)
    assert limit.speed == pytest.approx(4 * 0.245 / (math.pi * limit.damping), rel=1e-12)


@pytest.mark.parametrize("name", ["rotary_pendulum.toml", "cart_pendulum.toml", "reaction_wheel.toml"])
def test_models_whose_passive_joint_is_not_held_by_a_zero_have_no_limit(name: str) -> None:
    model = ua.load(str(CORPUS / name))
    assert bearing_limits(model, model.point("upright"), {}) == []


def test_the_urdf_acrobot_has_the_same_limit_as_its_model_file() -> None:
    """Drake's Acrobot.urdf, unedited, and the built-in share Spong's geometry: the same zero to 1e-3."""
    urdf = ua.load(str(ROOT / "tests" / "data" / "robots" / "public" / "Acrobot.urdf"), passive=["shoulder"])
    (u,) = bearing_limits(urdf, [math.pi, 0.0], {})
    (b,) = bearing_limits(ua.load("acrobot"), [math.pi, 0.0], {})
    assert u.zero == pytest.approx(b.zero, rel=2e-3)
    assert u.speed is None  # no Coulomb friction given, no speed


@pytest.mark.slow
def test_the_predicted_limit_cycle_is_what_the_generated_c_does() -> None:
    """The built-in acrobot's hybrid without its dither, in its campaign with the typical rig's bearing on the
    shoulder (0.245 N·m): the describing function says its balance holds bearing damping to ~1 N·m·s/rad only, so
    it ends in a limit cycle of about ±0.13 rad, wider than the 0.05 rad band. Measured on 16 samples: most fail,
    their final shoulder errors within a factor 3 of the estimate; without the bearing friction the same samples
    end in the band. With the design's dither (the law is then periodic, not LTI) every one ends in it too."""
    from underact.verify.campaign.run import run_campaign
    from underact.verify.campaign.spec import campaign_setup_data
    from underact.verify.closedloop.scenario import load_scenario

    model = ua.load("acrobot")
    law = ua.controller(model, "hybrid")
    (tolerance,) = balance_tolerances(model, law, {0: 0.245})["balance"]
    assert tolerance.amplitude is not None and tolerance.amplitude > 0.05
    data, source = load_scenario("acrobot-hybrid-campaign")
    assert law.gains["dither"] > 0
    finals = {}
    for f, dither in ((0.0, 0.0), (0.245, 0.0), (0.245, law.gains["dither"])):
        controller = {**data["controller"], "gains": {"dither": dither}}
        plant = {"friction": {"theta1": {"coulomb": f}}}
        table = {**data, "controller": controller, "campaign": {**data["campaign"], "plant": plant}}
        result = run_campaign(campaign_setup_data(table, source, samples=16, seed=7001), progress=False)
        finals[f, dither] = np.array([abs(o.final_error[0]) for o in result.outcomes])
    linear = finals[0.245, 0.0]
    assert np.median(finals[0.0, 0.0]) < 0.05
    assert np.mean(linear > 0.05) >= 0.5
    assert tolerance.amplitude / 3 < np.median(linear[linear > 0.05]) < 3 * tolerance.amplitude
    assert np.max(finals[0.245, law.gains["dither"]]) < 0.05  # measured: 0.007–0.012 rad, the wave's own ripple


def _stable_poles(rng: np.random.Generator, count: int) -> list[complex]:
    """Seeded random left-half-plane poles, a complex pair among them half of the time."""
    poles: list[complex] = [complex(-math.exp(rng.uniform(math.log(0.3), math.log(60)))) for _ in range(count)]
    if rng.random() < 0.5:
        poles[0] = complex(poles[0].real, math.exp(rng.uniform(math.log(0.1), math.log(40))))
        poles[1] = poles[0].conjugate()
    return poles


@pytest.mark.parametrize(
    ("source", "parameter_set", "set_point"),
    [
        ("acrobot", None, "upright"),
        ("pendubot-vertical", "table1-j2-small", "upright"),
        (str(CORPUS / "acrobot.toml"), None, "upright"),
    ],
)
def test_every_linear_law_that_holds_the_free_chain_diverges_with_the_bearing_stuck(
    source: str, parameter_set: str | None, set_point: str
) -> None:
    """The module's statement, on seeded random laws: 40 static state feedbacks (pole placement) and 40
    observer-based output feedbacks (angles measured, a full-order observer), each holding the frictionless
    chain, all have a real closed-loop pole above the unstable zero z once the passive joint is held still."""
    import scipy.signal

    from underact.verify.bearing_limit import locked_linearization

    model = ua.load(source, parameter_set=parameter_set) if parameter_set else ua.load(source)
    point = model.point(set_point)
    (p,) = model.passive
    (limit,) = bearing_limits(model, point, {}, parameter_set)
    A, B, _ = linearization(model, point, parameter_set)
    A_L, B_L = locked_linearization(model, point, p, parameter_set)
    n = model.n
    rest = [i for i in range(n) if i != p]
    keep = rest + [n + i for i in rest]
    C = np.eye(2 * n)[:n]  # the angles
    rng = np.random.default_rng(26)
    for _ in range(40):
        K = scipy.signal.place_poles(A, B, _stable_poles(rng, 2 * n)).gain_matrix
        assert np.max(np.linalg.eigvals(A - B @ K).real) < 0
        locked = np.linalg.eigvals(A_L - B_L @ K[:, keep])
        assert np.max(locked[np.abs(locked.imag) < 1e-9].real) > limit.zero * (1 - 1e-6)
        L = scipy.signal.place_poles(A.T, C.T, _stable_poles(rng, 2 * n)).gain_matrix.T
        # plant x, observer x̂' = A x̂ + B u + L (C x − C x̂), u = −K x̂: free, then with joint p held (x = x_L)
        free = np.block([[A, -B @ K], [L @ C, A - B @ K - L @ C]])
        assert np.max(np.linalg.eigvals(free).real) < 0
        E = np.eye(2 * n)[:, keep]  # the held chain's state inside the free one's (q_p offset, q_p' = 0)
        held = np.block([[A_L, -B_L @ K], [L @ C @ E, A - B @ K - L @ C]])
        eig = np.linalg.eigvals(held)
        assert np.max(eig[np.abs(eig.imag) < 1e-9].real) > limit.zero * (1 - 1e-6)


@pytest.mark.parametrize(
    ("source", "parameter_set", "coulomb"),
    [("acrobot", None, 0.245), ("pendubot-vertical", "table1-j2-small", 0.000173)],
)
def test_the_built_in_balance_diverges_with_the_bearing_stuck(
    source: str, parameter_set: str | None, coulomb: float
) -> None:
    """The hybrid's discrete, delayed balance loop with its passive joint held: locked_rate is the large-damping
    limit of the damped loop (c = 1e7, to 1e-3 /s), and it exceeds the unstable zero, as the statement says."""
    from underact.derive.controllers.lqr import _augmented
    from underact.verify.bearing_limit import BalanceLoop, locked_rate

    model = ua.load(source, parameter_set=parameter_set) if parameter_set else ua.load(source)
    law = ua.controller(model, "hybrid")
    balance = law.settings.balance
    (p,) = model.passive
    (tolerance,) = balance_tolerances(model, law, {p: coulomb}, parameter_set)["balance"]
    loop = BalanceLoop(balance.q_eq, law.gains, balance.Ts, balance.delay)
    rate = locked_rate(model, loop, p, parameter_set)
    assert tolerance.locked_rate == rate
    (limit,) = bearing_limits(model, list(balance.q_eq), {}, parameter_set)
    assert rate > limit.zero
    A, B = _damped(model, list(balance.q_eq), p, 1e7, parameter_set)
    Az, Bz = _augmented(A, B, balance.Ts, balance.delay, [])
    K = loop.gain_matrix(model.n, 1)
    damped_rate = math.log(np.max(np.abs(np.linalg.eigvals(Az - Bz @ K)))) / balance.Ts
    assert damped_rate == pytest.approx(rate, abs=1e-3)
