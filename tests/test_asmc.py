"""The adaptive sliding-mode balance law on a surface from the linearization, and its certificate (issue 13)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from helpers import SEED, derived
from underact.derive.controllers.asmc import ackermann_surface, asmc, corner_poles, sliding_poles
from underact.derive.controllers.estimator import with_state_observer, with_velocity_estimate
from underact.derive.controllers.law import ASMCSettings, ControllerFamily
from underact.derive.errors import ModelError
from underact.derive.numeric import linearization
from underact.verify.campaign.loop import build_library, c_sample, errors
from underact.verify.campaign.run import run_batch
from underact.verify.campaign.spec import campaign_setup, draw
from underact.verify.closedloop.simulate import CompiledLaw
from underact.verify.properties.asmc_bounds import certify_asmc
from underact.verify.reference.controllers import law_reference
from underact.verify.reference.dynamics import reference_for

POINTS = {"furuta": [0.4, 0.0], "acrobot": [math.pi, 0.0]}


@pytest.mark.parametrize("name", ["furuta", "acrobot"])
def test_the_motion_on_the_surface_has_the_chosen_stable_poles(name: str) -> None:
    """With the equivalent control, x̃' = (I − B c / cB) A x̃ on s = 0: eigenvalues = the 2n − 1 sliding poles
    (stable, from the LQR) and 0 (the direction across the surface)."""
    model = derived(name)
    law = asmc(model, POINTS[name])
    settings = law.settings
    assert isinstance(settings, ASMCSettings) and law.family is ControllerFamily.ASMC
    A, B, _ = linearization(model, POINTS[name])
    c = np.array(settings.surface)
    assert float(c @ B[:, 0]) == pytest.approx(1.0, rel=1e-9)
    sliding = np.linalg.eigvals((np.eye(4) - np.outer(B[:, 0], c)) @ A)
    want = sorted([*settings.poles, 0j], key=lambda p: (p.real, p.imag))
    got = sorted(sliding, key=lambda p: (p.real, p.imag))
    np.testing.assert_allclose(got, want, atol=1e-6 * max(1.0, max(abs(p) for p in want)))
    assert all(p.real < 0 for p in settings.poles)
    # the same formula places other poles too
    poles = [-1.0, -2.0, -3.0]
    c2 = ackermann_surface(A, B, poles)
    other = np.linalg.eigvals((np.eye(4) - np.outer(B[:, 0], c2)) @ A)
    np.testing.assert_allclose(sorted(other.real), [-3.0, -2.0, -1.0, 0.0], atol=1e-6)
    assert len(sliding_poles(np.array([-1.0, -5.0, -2 + 1j, -2 - 1j]))) == 3


@pytest.mark.parametrize("estimate", ["none", "filter", pytest.param("observer", marks=pytest.mark.slow)])
def test_the_reference_equals_the_symbolic_law(estimate: str) -> None:
    model = derived("furuta")
    law = asmc(model, POINTS["furuta"], np.diag([1, 10, 0.1, 0.1]), np.eye(1) * 1000.0, u_max=0.1)
    if estimate == "filter":
        law = with_velocity_estimate(law, 50.0, 1e-3)
    if estimate == "observer":
        law = with_state_observer(law, 1e-3, 2, 2.2e-4, 0.01)
    rng = np.random.default_rng(SEED)
    N = 100
    x = np.hstack([np.array(POINTS["furuta"]) + rng.normal(0, 0.2, (N, 2)), rng.normal(0, 1.0, (N, 2))])
    r = np.tile(POINTS["furuta"], (N, 1))
    c = np.abs(rng.normal(0, 0.1, (N, len(law.c))))
    if estimate == "filter":
        c[:, 3:5] = x[:, :2] - 1e-3 * x[:, 2:]
        c[:, -1] = 1.0
    if estimate == "observer":  # estimates near the state, commands in the line of both signs, some first steps
        assert len(law.c) == 3 + 4 + 3 + 1
        c[:, 3:7] = x - np.hstack([r, np.zeros((N, 2))]) + rng.normal(0, 0.01, (N, 4))
        c[:, 7:10] = rng.uniform(-0.15, 0.15, (N, 3))
        c[:, -1] = (rng.uniform(size=N) < 0.8).astype(float)
    gains = dict(zip(law.gain_names, law.gain_vector()))
    u_ref, c_ref = law_reference(law, reference_for(model)).step(x, r, c, gains, 1e-3)
    compiled = CompiledLaw(law, r[0])
    for k in range(N):
        np.testing.assert_allclose(u_ref[k], compiled.torque(x[k], c[k]), rtol=1e-9, atol=1e-12)
        want = compiled.clamp(c[k] + 1e-3 * compiled.state_rate(x[k], c[k]))
        np.testing.assert_allclose(c_ref[k], want, rtol=1e-9, atol=1e-12)


CERTIFIED = {
    # model: (Q, R, pole scale κ, parameter box, certificate cells and splits)
    "furuta": (np.diag([1, 10, 0.1, 0.1]), np.eye(1) * 1000.0, 1.0, {"I0": 0.1, "m2": 0.1, "J1": 0.1}, (3, 2)),
    "acrobot": (np.eye(4), np.eye(1), 0.3, {"m1": 0.2, "m2": 0.2, "I1": 0.2, "I2": 0.2}, (6, 4)),
}


@pytest.mark.parametrize("name", list(CERTIFIED))
@pytest.mark.slow
def test_the_certificate_holds_on_sampled_plants_and_states(name: str) -> None:
    """|α| ≤ δ*_1 + δ*_2 q'ᵀq' and |β| ≤ σ* for random parameters in the box and states in the region, computed
    from the independent reference dynamics (not from the expressions the certificate enclosed); and the
    certificate is not vacuous: the sampled β reaches a good part of the bound."""
    Q, R, kappa, box, (cells, splits) = CERTIFIED[name]
    model = derived(name)
    law = asmc(model, POINTS[name], Q, R, sigma_star=0.9, pole_scale=kappa)
    cert = certify_asmc(law, box, angle_error=0.3, cells=cells, splits=splits)
    assert cert.valid and cert.sigma_star < 0.9 and cert.box == box
    c = np.array(law.settings.surface)  # type: ignore[union-attr]
    nominal = {str(k): v for k, v in model.parameter_values().items()}
    e_u = np.eye(2)[model.actuated[0]]
    rng = np.random.default_rng(SEED)

    def a_b(values: dict[str, float], q: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
        m = replace(model, parameter_sets={**model.parameter_sets, "x": values}, active_set="x")
        ref = reference_for(m)
        H = ref.mass_matrix(q)
        bias = ref.rnea(q, qd, np.zeros(2))
        return float(c[:2] @ qd - c[2:] @ np.linalg.solve(H, bias)), float(c[2:] @ np.linalg.solve(H, e_u))

    worst_alpha = worst_beta = 0.0
    for _ in range(300):
        values = {k: v * (1 + box[k] * rng.uniform(-1, 1)) if k in box else v for k, v in nominal.items()}
        q = np.array(POINTS[name]) + rng.uniform(-0.3, 0.3, 2)
        qd = rng.normal(0, 3.0, 2)
        a_t, b_t = a_b(values, q, qd)
        a_n, b_n = a_b(nominal, q, qd)
        worst_alpha = max(worst_alpha, abs(a_t - a_n) / (cert.delta_star[0] + cert.delta_star[1] * float(qd @ qd)))
        worst_beta = max(worst_beta, abs(b_t / b_n - 1) / cert.sigma_star)
    assert worst_alpha <= 1.0 and worst_beta <= 1.0
    assert worst_beta > 0.3


def test_slower_sliding_poles_make_the_input_gain_robust_enough_to_certify() -> None:
    """pole_scale κ multiplies the LQR's sliding poles (the motion on s = 0 has exactly κ·p_i). On the acrobot
    the LQR's own poles make b = c_v H⁻¹B a small difference of large terms: ±20 % on the masses and inertias
    certifies nothing at κ = 1 and σ* < 1 at κ = 0.3. The perturbation form is what makes κ = 0.3 certify."""
    model = derived("acrobot")
    box = CERTIFIED["acrobot"][3]
    fast = asmc(model, POINTS["acrobot"], sigma_star=0.9)
    slow = asmc(model, POINTS["acrobot"], sigma_star=0.9, pole_scale=0.3)
    np.testing.assert_allclose(slow.settings.poles, 0.3 * np.array(fast.settings.poles), rtol=1e-9)  # type: ignore[union-attr]
    A, B, _ = linearization(model, POINTS["acrobot"])
    c = np.array(slow.settings.surface)  # type: ignore[union-attr]
    sliding = np.linalg.eigvals((np.eye(4) - np.outer(B[:, 0], c)) @ A)
    want = sorted([*slow.settings.poles, 0j], key=lambda p: p.real)  # type: ignore[union-attr]
    np.testing.assert_allclose(sorted(sliding, key=lambda p: p.real), want, atol=1e-6)
    assert not certify_asmc(fast, box).valid
    cert = certify_asmc(slow, box)
    assert cert.valid and cert.sigma_star < 0.7
    with pytest.raises(ModelError, match="pole_scale"):
        asmc(model, POINTS["acrobot"], pole_scale=1.5)


@pytest.mark.slow
def test_the_builtin_campaign_balances_inside_its_certified_box(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """1000 samples in the generated C with parameter errors inside the certified ±10 % box: ≥ 99 % settle, and
    the trajectories stay inside the state region the certificate covers (angle errors ≤ 0.3 rad)."""
    setup = campaign_setup("furuta-asmc-campaign")
    cert = certify_asmc(setup.law, {"I0": 0.1, "m2": 0.1, "J1": 0.1})
    assert cert.valid and setup.law.gains["sigma_star"] >= cert.sigma_star
    blob = build_library(setup, tmp_path / "lib")
    outcomes = run_batch(blob, setup.config, list(range(setup.table.samples)))
    assert sum(o.success for o in outcomes) / len(outcomes) >= 0.99
    for k in range(20):
        trace = c_sample(blob, setup.config, draw(setup.config, k))
        assert float(np.max(errors(setup.config, trace.x))) <= cert.angle_error


@pytest.mark.slow
def test_the_command_line_asks_for_the_sliding_mode_law_by_kind(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """--controller asmc: the Furuta profile's certified design (σ* = 0.5), defaults for a newcomer's model
    file at its own set point, and a requested set point moves the equilibrium the surface is built at."""
    from helpers import ROOT, run
    from underact.derive import derive_model
    from underact.derive.controllers.request import ControllerRequest, requested_laws
    from underact.derive.models import load

    (law,) = requested_laws(derived("furuta"), ControllerRequest("asmc"))
    assert law.family is ControllerFamily.ASMC and law.gains["sigma_star"] == 0.5 and law.u_max == 0.1
    assert law.reference == (0.4, 0.0)
    user = derive_model(load(str(ROOT / "tests" / "data" / "corpus" / "acrobot.toml")))
    (own,) = requested_laws(user, ControllerRequest("asmc"))
    first = next(iter(user.set_points.values()))
    assert own.family is ControllerFamily.ASMC and own.reference == tuple(first[str(q)] for q in user.coordinates)
    (moved,) = requested_laws(derived("furuta"), ControllerRequest("asmc", "theta1=0.1,theta2=0"))
    assert moved.reference == (0.1, 0.0) and moved.gains["sigma_star"] == 0.5
    r = run("simulate", "furuta", "--controller", "asmc", "--t-final", "3", cache=tmp_path)
    assert r.returncode == 0 and "[PASS] theta2 settles" in r.stdout, r.stdout[-2000:] + r.stderr


def test_a_batch_of_boxes_encloses_as_each_box_alone() -> None:
    """The certificate encloses all cells in one walk of the expression (arrays as interval ends): the same
    intervals as enclosing each cell alone (to the ulp by which numpy's and math's cos may differ, far inside the
    outward rounding), and both contain the sampled values of the expression."""
    from underact.verify.properties.interval import Interval, enclose

    x, y = sp.symbols("x y")
    f = sp.cos(x) ** 2 * y - sp.sin(x + 2 * y) / (2 + sp.cos(y)) + sp.sqrt(1 + y**2) * x**3
    rng = np.random.default_rng(SEED)
    lo = rng.uniform(-4, 4, (50, 2))
    hi = lo + rng.uniform(0, 3, (50, 2))
    batch = enclose(f, {x: Interval(lo[:, 0], hi[:, 0]), y: Interval(lo[:, 1], hi[:, 1])})
    g = sp.lambdify((x, y), f, "numpy")
    for k in range(50):
        alone = enclose(
            f, {x: Interval(float(lo[k, 0]), float(hi[k, 0])), y: Interval(float(lo[k, 1]), float(hi[k, 1]))}
        )
        assert np.allclose([batch.lo[k], batch.hi[k]], [alone.lo, alone.hi], rtol=1e-14, atol=0)
        values = g(rng.uniform(lo[k, 0], hi[k, 0], 200), rng.uniform(lo[k, 1], hi[k, 1], 200))
        assert np.all(alone.lo <= values) and np.all(values <= alone.hi)
        assert np.all(batch.lo[k] <= values) and np.all(values <= batch.hi[k])


def test_the_slow_acrobot_surface_is_certified_but_its_static_line_hugs_the_balance_curve() -> None:
    """tests/data/scenarios/acrobot-asmc-slow-surface.toml (README: why the acrobot's sliding-mode law fails): its
    certificate over the campaign's box is valid, but slowing the poles turns the surface's static line
    (c_q·e = 0, zero velocities) towards the curve where gravity on the passive joint vanishes: along it the
    torque that pulls the sliding motion back to the top is a third of the LQR surface's (independent reference
    dynamics), and the measured trajectories hover 0.3–0.9 rad from the top."""
    from helpers import ROOT

    setup = campaign_setup(str(ROOT / "tests" / "data" / "scenarios" / "acrobot-asmc-slow-surface.toml"))
    cert = certify_asmc(setup.law, {"m1": 0.2, "m2": 0.2, "I1": 0.2, "I2": 0.2})
    assert cert.valid and cert.sigma_star <= setup.law.gains["sigma_star"]
    ref = reference_for(setup.model)
    top = np.array(POINTS["acrobot"])

    def pull(c: np.ndarray) -> float:
        """max over the static line within 0.4 rad of |passive gravity| / |actuated gravity|."""
        ratios = []
        for e1 in np.linspace(-0.4, 0.4, 40):
            g = ref.rnea(top + np.array([e1, -c[0] / c[1] * e1]), np.zeros(2), np.zeros(2))
            ratios.append(abs(g[0] / g[1]))
        return max(ratios)

    slow = pull(np.array(setup.law.settings.surface))  # type: ignore[union-attr]
    lqr = pull(np.array(asmc(setup.model, POINTS["acrobot"]).settings.surface))  # type: ignore[union-attr]
    assert slow < lqr / 3


def test_sliding_poles_given_directly_are_placed_and_checked() -> None:
    model = derived("acrobot")
    law = asmc(model, POINTS["acrobot"], poles=[-3.0, -2.0, -1.5])
    A, B, _ = linearization(model, POINTS["acrobot"])
    c = np.array(law.settings.surface)  # type: ignore[union-attr]
    sliding = np.linalg.eigvals((np.eye(4) - np.outer(B[:, 0], c)) @ A)
    np.testing.assert_allclose(sorted(sliding.real), [-3.0, -2.0, -1.5, 0.0], atol=1e-6)
    for bad in ([-3.0, -2.0], [-3.0, -2.0, 0.5], [-3.0, -2.0, math.nan]):
        with pytest.raises(ModelError) as err:
            asmc(model, POINTS["acrobot"], poles=bad)
        assert err.value.field == "controller.sliding_poles"


def _slowest_corner_pole(model, c: np.ndarray, box: dict[str, float]) -> float:  # type: ignore[no-untyped-def]
    """The largest real part of the motion on s = c·x̃ = 0 (equivalent control) over the corners of ``box``,
    each plant linearized from the independent reference dynamics by central differences."""
    nominal = {str(k): v for k, v in model.parameter_values().items()}
    top = np.array(POINTS["acrobot"])
    worst = -math.inf
    for signs in itertools.product((-1.0, 1.0), repeat=len(box)):
        values = dict(nominal)
        for s, key in zip(signs, box):
            values[key] = nominal[key] * (1 + s * box[key])
        ref = reference_for(replace(model, parameter_sets={**model.parameter_sets, "x": values}, active_set="x"))
        H = ref.mass_matrix(top)
        h = 1e-6
        dG = np.column_stack(
            [
                (ref.rnea(top + h * e, np.zeros(2), np.zeros(2)) - ref.rnea(top - h * e, np.zeros(2), np.zeros(2)))
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(H, dG), np.zeros((2, 2))]])
        B = np.concatenate([np.zeros(2), np.linalg.solve(H, np.eye(2)[model.actuated[0]])])
        motion = np.linalg.eigvals((np.eye(4) - np.outer(B, c) / (c @ B)) @ A)
        motion = motion[np.argsort(np.abs(motion))][1:]  # drop the 0 across the surface
        worst = max(worst, float(np.max(motion.real)))
    return worst


@pytest.mark.slow
def test_the_acrobot_profile_poles_keep_the_sliding_motion_fast_at_the_parameter_corners() -> None:
    """README, the acrobot's sliding-mode results: on the LQR-derived surface `underact tune` found, the motion on
    s = 0 slows to about −0.7 /s at a corner of ±10 % on the masses and inertias (light first link, heavy second:
    where its campaign failures were); the profile's poles (−3, −3, −3) keep every corner faster than −1.2 /s."""
    model = derived("acrobot")
    box = {"m1": 0.1, "m2": 0.1, "I1": 0.1, "I2": 0.1}
    (profile_law,) = model.profile.sliding_mode.build(model, model.profile)
    tuned = asmc(
        model, POINTS["acrobot"], np.diag([0.04235, 0.2307, 2.446, 1.771]), np.eye(1) * 4.062, pole_scale=0.9202
    )
    assert min(p.real for p in tuned.settings.poles) < -2.0  # type: ignore[union-attr]  # nominally fast
    slow_tuned = _slowest_corner_pole(model, np.array(tuned.settings.surface), box)  # type: ignore[union-attr]
    slow_profile = _slowest_corner_pole(model, np.array(profile_law.settings.surface), box)  # type: ignore[union-attr]
    assert -0.8 < slow_tuned < -0.5
    assert slow_profile < -1.2


def test_corner_poles_are_judged_at_every_corner_as_the_reference_dynamics_judge_them() -> None:
    """corner_poles on the acrobot (±10 % masses and inertias): the reported slowest corner pole equals the one
    computed from the independent reference dynamics for its surface; the input-gain spread is within the limit;
    a tighter limit gives slower corners (the trade-off), and the chosen tuple beats the profile's rounded one."""
    model = derived("acrobot")
    box = {"m1": 0.1, "m2": 0.1, "I1": 0.1, "I2": 0.1}
    chosen = corner_poles(model, POINTS["acrobot"], box, spread_limit=0.5)
    assert chosen.corners == 16 and len(chosen.poles) == 3 and chosen.input_gain_spread <= 0.5
    law = asmc(model, POINTS["acrobot"], poles=list(chosen.poles))
    c = np.array(law.settings.surface)  # type: ignore[union-attr]
    assert _slowest_corner_pole(model, c, box) == pytest.approx(chosen.slowest, abs=1e-5)
    tighter = corner_poles(model, POINTS["acrobot"], box, spread_limit=0.4)
    assert tighter.input_gain_spread <= 0.4 and tighter.slowest > chosen.slowest
    profile = asmc(model, POINTS["acrobot"], poles=[-3.0, -3.0, -3.0])
    assert chosen.slowest <= _slowest_corner_pole(model, np.array(profile.settings.surface), box) + 1e-9  # type: ignore[union-attr]


@pytest.mark.slow
def test_corner_pole_requests_are_checked(tmp_path: Path) -> None:
    model = derived("acrobot")
    for box, limit, field in (
        ({"m3": 0.1}, 0.5, "controller.sliding_poles.box.m3"),
        ({"m1": 1.5}, 0.5, "controller.sliding_poles.box.m1"),
        ({"m1": 0.5, "m2": 0.5, "I1": 0.5, "I2": 0.5}, 0.05, "controller.sliding_poles.spread_limit"),
    ):
        with pytest.raises(ModelError) as err:
            corner_poles(model, POINTS["acrobot"], box, spread_limit=limit)
        assert err.value.field == field
    from helpers import ROOT

    text = (ROOT / "verify" / "closedloop" / "scenarios" / "acrobot-asmc-campaign.toml").read_text()
    table = "sliding_poles = { box = { m1 = 0.1, m2 = 0.1, I1 = 0.1, I2 = 0.1 }, spread_limit = 0.5 }"
    corners = text.replace("sliding_poles = [-3.0, -3.0, -3.0]", table)
    assert corners != text
    (tmp_path / "corners.toml").write_text(corners)
    law = campaign_setup(str(tmp_path / "corners.toml")).law
    assert "16 corners" in law.description and "slowest corner pole -1.39" in law.description
    (tmp_path / "bad.toml").write_text(corners.replace("I2 = 0.1 }", "I2 = 1.5 }"))
    with pytest.raises(ModelError) as err:
        campaign_setup(str(tmp_path / "bad.toml"))
    assert "sliding_poles" in str(err.value) and "bad.toml" in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["acrobot-asmc-campaign", "pendubot-vertical-asmc-campaign"])
def test_the_builtin_sliding_mode_campaigns_balance_inside_their_certified_box(scenario: str) -> None:
    """README's table: each built-in sliding-mode campaign's law is certified over the campaign's own parameter
    box (σ* below the law's), and on 200 of its samples (the README's figures are 1000: 100 %) it balances at
    least 98 %."""
    from underact.verify.campaign.run import run_campaign

    setup = campaign_setup(scenario, samples=200)
    box = {n: r for n, r in zip(setup.config.parameter_names, setup.config.relative) if r > 0}
    assert set(box) <= {str(p) for p in setup.model.parameter_symbols} and box
    cert = certify_asmc(setup.law, box)
    assert cert.valid and cert.sigma_star <= setup.law.gains["sigma_star"]
    assert run_campaign(setup, progress=False).success_rate >= 0.98


@pytest.mark.slow
def test_a_campaign_of_a_sliding_mode_law_the_certificate_cannot_cover_still_reports(tmp_path: Path) -> None:
    """A newcomer's model file with joint friction (tests/data/corpus/acrobot.toml), an asmc with corner poles and
    an observer: the campaign runs and writes its report; the certificate says why it does not apply (friction)
    instead of failing the command after the campaign."""
    from helpers import ROOT, run

    (tmp_path / "acrobot.toml").write_text((ROOT / "tests" / "data" / "corpus" / "acrobot.toml").read_text())
    (tmp_path / "asmc.toml").write_text(
        """name = "my-acrobot-asmc"
model = "acrobot.toml"
t_final = 2.0
set_point = { shoulder = 1.5707963267948966, elbow = 0.0 }
initial_state = { shoulder = 1.60, elbow = 0.02, shoulder_dot = 0.0, elbow_dot = 0.0 }

[controller]
type = "asmc"
sliding_poles = { box = { m1 = 0.1, m2 = 0.1 }, spread_limit = 0.5 }
u_max = 50.0
observer = { measurement_noise = 2.214e-4, process_torque = 1.0, delay_steps = 1 }

[campaign]
samples = 4
seed = 1
parameters = { m1 = 0.1, m2 = 0.1 }
sample_rate_hz = 1000.0
delay_steps = 1
success = { band = { shoulder = 0.05, elbow = 0.05 }, within = 1.5, hold = 0.5 }
"""
    )
    result = run("campaign", "asmc.toml", "--out", "out", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "no certificate for this law" in result.stdout and "friction" in result.stdout
    assert (tmp_path / "out" / "campaign.json").is_file() and not (tmp_path / "out" / "certificate.json").exists()
