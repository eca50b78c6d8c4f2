"""The hybrid controller: swing-up, latched catch on the LQR's cost-to-go, DLQR balance, brake (issue 13)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import SEED, derived, run
from underact.derive import derive_model
from underact.derive.controllers.hybrid import HybridMode, hybrid, saturation_level
from underact.derive.controllers.law import (
    ControllerFamily,
    ControllerLaw,
    EnergyShaping,
    HybridSettings,
    SwingUpGains,
)
from underact.derive.controllers.lqr import dlqr
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.models.nlink import nlink
from underact.derive.profile import HybridDesign
from underact.verify.campaign.loop import build_library, c_sample, python_sample
from underact.verify.campaign.run import run_batch
from underact.verify.campaign.spec import campaign_setup, draw
from underact.verify.closedloop.scenario import build_controller
from underact.verify.closedloop.simulate import CompiledLaw
from underact.verify.reference.controllers import law_reference
from underact.verify.reference.dynamics import ReferenceDynamics, reference_for

UPRIGHT = {"acrobot": [math.pi, 0.0], "furuta": [0.4, 0.0], "pendubot-vertical": [math.pi / 2, 0.0]}


def _profile_law(name: str) -> ControllerLaw:
    model = derived(name)
    design = model.profile.hybrid
    assert design is not None
    return design.law(model)


def _inputs(model: DerivedModel, law: ControllerLaw, rng: np.random.Generator, N: int = 300) -> tuple:  # type: ignore[type-arg]
    """States near and far from upright, slow and fast, with every previous mode; r = the law's set point."""
    n = model.n
    up = np.array(law.reference)
    near = np.hstack([up + rng.normal(0, 0.05, (N // 3, n)), rng.normal(0, 0.3, (N // 3, n))])
    far = np.hstack([rng.uniform(-np.pi, np.pi, (N // 3, n)), rng.uniform(-3, 3, (N // 3, n))])
    fast = np.hstack([rng.uniform(-np.pi, np.pi, (N - 2 * (N // 3), n)), rng.uniform(-60, 60, (N - 2 * (N // 3), n))])
    x = np.vstack([near, far, fast])
    r = np.tile(up, (N, 1))
    c = np.tile(np.array(law.initial_state(), float), (N, 1)) + rng.normal(0, 0.01, (N, len(law.c)))
    c[:, 0] = rng.integers(0, len(HybridMode), N)  # the previous mode
    if law.velocity_estimate is not None:  # previous angles near the present ones, filtered velocities, started
        base = len(law.c) - 2 * n - 1
        c[:, base : base + n] = x[:, :n] - 1e-3 * x[:, n:]
        c[:, base + n : base + 2 * n] = x[:, n:]
        c[:, -1] = 1.0
    return x, r, c


def _compare(model: DerivedModel, law: ControllerLaw, seed: int = SEED) -> np.ndarray:
    """The family reference (numpy, from the settings) against the symbolic law; returns the modes it ran."""
    rng = np.random.default_rng(seed)
    x, r, c = _inputs(model, law, rng)
    gains = dict(zip(law.gain_names, law.gain_vector()))
    dt = law.velocity_estimate.Ts if law.velocity_estimate is not None else 1e-3
    u_ref, c_ref = law_reference(law, reference_for(model)).step(x, r, c, gains, dt)
    compiled = CompiledLaw(law, r[0])
    for k in range(x.shape[0]):
        np.testing.assert_allclose(u_ref[k], compiled.torque(x[k], c[k]), rtol=1e-9, atol=1e-12)
        want = compiled.clamp(c[k] + dt * compiled.state_rate(x[k], c[k]))
        np.testing.assert_allclose(c_ref[k], want, rtol=1e-9, atol=1e-9)
    return c_ref[:, 0]


@pytest.mark.parametrize("name", ["acrobot", "furuta"])
def test_the_reference_equals_the_symbolic_law_in_every_mode(name: str) -> None:
    model = derived(name)
    law = _profile_law(name)
    assert law.family is ControllerFamily.HYBRID and law.velocity_estimate is not None
    modes = _compare(model, law)
    tight = law.settings.tight is not None  # type: ignore[union-attr]
    assert tight is (name == "furuta")  # the Furuta design balances with a stiffer loop once caught
    assert set(np.unique(modes)) == {0.0, 1.0, 2.0} | ({3.0} if tight else set())  # every mode was exercised
    plain = hybrid(model, UPRIGHT[name], 1e-3, 5.0, 2, swing=SwingUpGains(energy=EnergyShaping.PASSIVE))
    assert plain.velocity_estimate is None and len(plain.c) == 3  # mode + a delay line of two
    _compare(model, plain, SEED + 1)
    integrating = hybrid(model, UPRIGHT[name], 1e-3, 5.0, 1, integral={0: 2.0})
    assert integrating.state_names == ["mode", "w_1_1", "integral_theta1"]
    _compare(model, integrating, SEED + 2)  # the integrator runs while balancing and is reset otherwise


@pytest.mark.parametrize("delay, integral", [(0, None), (2, None), (1, {0: 3.0, 1: 1.0})])
def test_the_dlqr_reference_equals_the_symbolic_law(delay: int, integral: dict[int, float] | None) -> None:
    model = derived("acrobot")
    law = dlqr(model, UPRIGHT["acrobot"], 1e-3, delay, u_max=30.0, integral=integral)
    assert law.settings.spectral_radius < 1  # type: ignore[union-attr]
    rng = np.random.default_rng(SEED)
    x = np.hstack([rng.uniform(-np.pi, np.pi, (50, 2)), rng.uniform(-2, 2, (50, 2))])
    r = np.tile(np.array(law.reference), (50, 1))
    c = rng.normal(0, 1, (50, len(law.c)))
    u_ref, c_ref = law_reference(law, reference_for(model)).step(
        x, r, c, dict(zip(law.gain_names, law.gain_vector())), 1e-3
    )
    compiled = CompiledLaw(law, r[0])
    for k in range(50):
        np.testing.assert_allclose(u_ref[k], compiled.torque(x[k], c[k]), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(c_ref[k], c[k] + 1e-3 * compiled.state_rate(x[k], c[k]), rtol=1e-10, atol=1e-10)


def test_the_catch_is_latched_with_hysteresis_and_a_failed_catch_brakes() -> None:
    """Along a ray x̃ = s·d the cost is s²·dᵀSd: below ρ_catch → BALANCE from any mode; between ρ_catch and
    ρ_release the previous mode decides (BALANCE stays, SWING stays); beyond ρ_release a BALANCE ends in BRAKE."""
    model = derived("acrobot")
    law = hybrid(model, UPRIGHT["acrobot"], 1e-3, 50.0, 0, catch_factor=0.5, hysteresis=4.0)
    settings = law.settings
    assert isinstance(settings, HybridSettings)
    S = np.array(settings.balance.cost_to_go)
    d = np.array([0.01, -0.01, 0.0, 0.0])
    unit = float(d @ S @ d)
    ref = law_reference(law, reference_for(model))
    gains = dict(zip(law.gain_names, law.gain_vector()))

    def mode_after(level: float, previous: HybridMode) -> int:
        x = np.array(UPRIGHT["acrobot"] + [0.0, 0.0]) + math.sqrt(level / unit) * d
        _, c = ref.step(x[None], np.array([UPRIGHT["acrobot"]]), np.array([[float(previous)]]), gains, 1e-3)
        return int(c[0, 0])

    inside, between, beyond = 0.5 * settings.rho_catch, 2 * settings.rho_catch, 1.5 * settings.rho_release
    assert settings.rho_release == pytest.approx(4 * settings.rho_catch)
    assert all(mode_after(inside, m) == HybridMode.BALANCE for m in HybridMode)
    assert mode_after(between, HybridMode.BALANCE) == HybridMode.BALANCE
    assert mode_after(between, HybridMode.SWING) == HybridMode.SWING
    assert mode_after(beyond, HybridMode.BALANCE) == HybridMode.BRAKE
    assert mode_after(beyond, HybridMode.SWING) == HybridMode.SWING


def test_the_tight_loop_takes_over_inside_its_level_and_is_latched() -> None:
    """With a tight design, along a ray x̃ = s·d: below ρ_tight a balancing state goes to BALANCE_TIGHT from
    any mode; between ρ_tight and ρ_tight_release TIGHT stays TIGHT and BALANCE stays BALANCE; beyond the
    release (still inside the catch) TIGHT returns to BALANCE; the tight command is the stiffer DLQR's."""
    model = derived("furuta")
    law = _profile_law("furuta")
    settings = law.settings
    assert isinstance(settings, HybridSettings) and settings.tight is not None
    S_t = np.array(settings.tight.cost_to_go)
    d = np.array([0.01, 0.002, 0.0, 0.0])
    unit = float(d @ S_t @ d)
    ref = law_reference(law, reference_for(model))
    gains = dict(zip(law.gain_names, law.gain_vector()))
    rho_t, rho_tr = gains["rho_tight"], gains["rho_tight_release"]
    assert rho_tr == pytest.approx(model.profile.hybrid.hysteresis * rho_t)  # type: ignore[union-attr]  # the design's hysteresis
    up = np.array(UPRIGHT["furuta"])
    n = model.n

    def step(level: float, previous: HybridMode) -> tuple[float, int]:
        x = np.concatenate([up, np.zeros(n)]) + math.sqrt(level / unit) * d
        c = np.array([law.initial_state()], float)
        c[0, 0] = float(previous)
        base = len(law.c) - 2 * n - 1  # the velocity estimate: previous angles = present, started
        c[0, base : base + n] = x[:n]
        c[0, -1] = 1.0
        u, c_next = ref.step(x[None], up[None], c, gains, 1e-3)
        return float(u[0, 0]), int(c_next[0, 0])

    S = np.array(settings.balance.cost_to_go)
    assert float(d @ S @ d) * (1.5 * rho_tr / unit) < settings.rho_catch  # the ray stays inside the catch
    assert all(step(0.5 * rho_t, m)[1] == HybridMode.BALANCE_TIGHT for m in HybridMode)
    assert step(2 * rho_t, HybridMode.BALANCE_TIGHT)[1] == HybridMode.BALANCE_TIGHT
    assert step(2 * rho_t, HybridMode.BALANCE)[1] == HybridMode.BALANCE
    assert step(1.5 * rho_tr, HybridMode.BALANCE_TIGHT)[1] == HybridMode.BALANCE
    # the tight loop pushes the arm harder for the same error
    assert abs(step(2 * rho_t, HybridMode.BALANCE_TIGHT)[0]) > abs(step(2 * rho_t, HybridMode.BALANCE)[0])


@pytest.mark.parametrize("links", [2, 3])
def test_the_dither_is_a_square_wave_on_the_balance_commands_and_its_phase_counts_samples(links: int) -> None:
    """While balancing, u = the undithered law's + dither·d_a for phases 0…P/2 − 1 and − dither·d_a for P/2…P − 1,
    with d_a = sgn((H⁻¹)_pa) at the set point, so every actuated joint's wave pushes the passive joint the same way;
    the phase steps 0, 1, …, P − 1, 0 in every mode; swinging and braking get no dither. The reference agrees on
    every phase and mode; an odd or too short period is refused."""
    model = derived("acrobot") if links == 2 else derive_model(nlink(3, passive=[2]))
    up = UPRIGHT["acrobot"] if links == 2 else [0.0, 0.0, 0.0]
    period, amplitude = 6, 0.3
    plain = hybrid(model, up, 1e-3, 50.0, 1)
    law = hybrid(model, up, 1e-3, 50.0, 1, swing=SwingUpGains(dither=amplitude, dither_period=period))
    assert law.state_names == [*plain.state_names, "dither_phase"] and law.c0["dither_phase"] == 0.0
    n, m, p = model.n, model.m, model.passive[0]
    H_inv = np.linalg.inv(np.asarray(reference_for(model).mass_matrix(np.array([up]))).reshape(n, n))
    d = np.sign(H_inv[p, model.actuated])
    assert np.all(d * H_inv[p, model.actuated] > 0)  # the waves add up on the passive joint
    r = np.array(up)
    dithered, undithered = CompiledLaw(law, r), CompiledLaw(plain, r)
    rng = np.random.default_rng(SEED)
    near = np.concatenate([r + rng.normal(0, 1e-3, n), rng.normal(0, 1e-3, n)])
    far = np.concatenate([r + 2.0, np.full(n, 0.5)])
    w = list(rng.normal(0, 0.01, len(plain.c) - 1))
    for phase in range(period):
        for mode, x in ((HybridMode.BALANCE, near), (HybridMode.SWING, far)):
            c = np.array([float(mode), *w, float(phase)])
            du = dithered.torque(x, c) - undithered.torque(x, c[:-1])
            sign = (1.0 if phase < period // 2 else -1.0) if mode is HybridMode.BALANCE else 0.0
            np.testing.assert_allclose(du, sign * amplitude * d, rtol=1e-12, atol=1e-12)
            nxt = c + 1e-3 * dithered.state_rate(x, c)
            assert nxt[-1] == pytest.approx((phase + 1) % period, abs=1e-9)
    x, rr, c = _inputs(model, law, rng)
    c[:, -1] = rng.integers(0, period, x.shape[0])
    gains = dict(zip(law.gain_names, law.gain_vector()))
    u_ref, c_ref = law_reference(law, reference_for(model)).step(x, rr, c, gains, 1e-3)
    for k in range(x.shape[0]):
        np.testing.assert_allclose(u_ref[k], dithered.torque(x[k], c[k]), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(c_ref[k], c[k] + 1e-3 * dithered.state_rate(x[k], c[k]), rtol=1e-9, atol=1e-9)
    assert m == links - 1
    for bad in (5, 2):
        with pytest.raises(ModelError, match="even number of samples"):
            hybrid(model, up, 1e-3, 50.0, 1, swing=SwingUpGains(dither=amplitude, dither_period=bad))


def test_the_catch_level_keeps_the_lqr_inside_the_torque_limit() -> None:
    """ρ_sat = u_max²/(K S⁻¹ Kᵀ): |K x̃| ≤ u_max on the whole ellipsoid, with equality at its extreme point."""
    model = derived("furuta")
    law = _profile_law("furuta")
    settings = law.settings
    assert isinstance(settings, HybridSettings) and law.u_max is not None
    S = np.array(settings.balance.cost_to_go)
    K = np.array([law.gains[f"K_1_{j + 1}"] for j in range(4)])
    assert settings.rho_sat == pytest.approx(saturation_level(K[None], S, law.u_max), rel=1e-12)
    rng = np.random.default_rng(SEED)
    L = np.linalg.cholesky(np.linalg.inv(S))
    directions = rng.normal(size=(4, 2000))
    points = L @ (directions / np.linalg.norm(directions, axis=0)) * math.sqrt(settings.rho_sat)  # on the boundary
    np.testing.assert_allclose(np.einsum("in,ij,jn->n", points, S, points), settings.rho_sat, rtol=1e-9)
    assert np.max(np.abs(K @ points)) <= law.u_max * (1 + 1e-9)
    extreme = np.linalg.solve(S, K) * math.sqrt(settings.rho_sat / float(K @ np.linalg.solve(S, K)))
    assert abs(float(K @ extreme)) == pytest.approx(law.u_max, rel=1e-9)
    assert model.profile.hybrid is not None and settings.rho_catch == pytest.approx(
        model.profile.hybrid.catch_factor * settings.rho_sat
    )


@pytest.mark.parametrize("energy", list(EnergyShaping))
def test_the_energy_term_pumps_below_the_target_and_drains_above(energy: EnergyShaping) -> None:
    """The energy stop: TOTAL adds −k_E Ẽ q_a' to the torque, whose power is −k_E Ẽ q_a'² (no friction);
    PASSIVE adds k_E Ẽ h_pa q_p' to the actuated acceleration, whose effect on the passive energy,
    −h_pa q_p' Δv, is −k_E Ẽ (h_pa q_p')². Either way the sign is that of −Ẽ."""
    name = "acrobot"
    model = derived(name)
    law = hybrid(
        model, UPRIGHT[name], 1e-3, 1e6, 0, swing=SwingUpGains(energy=energy, k_energy=2.0), catch_factor=1e-12
    )
    with_term = CompiledLaw(law, UPRIGHT[name])
    without = CompiledLaw(law, UPRIGHT[name], gains={"k_energy": 0.0})
    dyn = ReferenceDynamics(reference_for(model))
    a, p = model.actuated[0], model.passive[0]
    rng = np.random.default_rng(SEED)
    signs = set()
    for _ in range(200):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.uniform(-4, 4, 2)])
        c = [float(HybridMode.SWING)]
        if with_term.outputs(x, c)[0] != HybridMode.SWING:
            continue
        E = with_term.outputs(x, c)[2]
        du = float(with_term.torque(x, c)[0] - without.torque(x, c)[0])
        if energy is EnergyShaping.TOTAL:
            power = du * x[2 + a]
            np.testing.assert_allclose(power, -2.0 * E * x[2 + a] ** 2, rtol=1e-9, atol=1e-12)
        else:
            H = dyn.ref.mass_matrix(x[:2])
            dv = du / (H[a, a] - H[a, p] * H[p, a] / H[p, p])  # the torque that produced it, through the PFL
            power = -H[p, a] * x[2 + p] * dv
            np.testing.assert_allclose(power, -2.0 * E * (H[p, a] * x[2 + p]) ** 2, rtol=1e-8, atol=1e-12)
        assert power * E <= 1e-12
        signs.add(np.sign(E))
    assert signs == {-1.0, 1.0}  # states below and above the target were both seen


def test_a_scenario_s_parameter_set_reaches_the_law(tmp_path: Path) -> None:
    """The bug the issue names: laws read the model's default set while the plant used the scenario's.
    The hybrid's energy is evaluated with the set the scenario chose (Pendubot: J2 ten times smaller)."""
    model = derived("pendubot-vertical")
    small = model.with_parameter_set("table1-j2-small")
    design = HybridDesign(u_max=2.0, q_weights=(1.0,) * 4, velocity_filter_hz=None)  # the law reads x's velocities
    law_small, law_default = design.law(small), design.law(model)
    # a scenario's table reaches the same model: the profile's design (for table1-j2-small) there, a generic one
    # with Table 1's J2
    spec = {"type": "hybrid", "u_max": 2.0}
    profiled = build_controller(small, spec, UPRIGHT["pendubot-vertical"])
    generic = build_controller(model, spec, UPRIGHT["pendubot-vertical"])
    assert profiled.settings.swing.k_energy == 472.2 and generic.settings.swing.k_energy == SwingUpGains().k_energy
    x = np.array([0.3, -1.0, 2.0, -3.0])
    for law, m in ((law_small, small), (law_default, model)):
        E = CompiledLaw(law, UPRIGHT["pendubot-vertical"]).outputs(x, [0.0] * len(law.c))[2]
        want = ReferenceDynamics(reference_for(m)).energy(x[:2], x[2:]) - ReferenceDynamics(reference_for(m)).energy(
            np.array(UPRIGHT["pendubot-vertical"]), np.zeros(2)
        )
        assert pytest.approx(float(want), rel=1e-10) == E
    assert law_small.gains["K_1_1"] != law_default.gains["K_1_1"]


def test_hybrid_tables_are_checked(tmp_path: Path) -> None:
    model = derived("cartpole")  # one actuated, one passive joint, no hybrid design in its profile
    with pytest.raises(ModelError, match="u_max") as err:
        build_controller(model, {"type": "hybrid"}, [0.0, 0.0])
    assert "controller.u_max" in str(err.value)
    with pytest.raises(ModelError, match="unknown swing-up gain") as err:
        build_controller(derived("acrobot"), {"type": "hybrid", "gains": {"k_engery": 1.0}}, UPRIGHT["acrobot"])
    assert "controller.gains.k_engery" in str(err.value) and "k_energy" in str(err.value)
    with pytest.raises(ModelError, match="one passive joint"):  # two actuated joints are fine, two passive not
        hybrid(derive_model(nlink(3, passive=[2, 3])), [0.0, 0.0, 0.0], 1e-3, 1.0)


@pytest.mark.slow
def test_the_compiled_hybrid_loop_equals_the_numpy_loop(tmp_path: Path) -> None:
    """Half a second of the Furuta swing-up (sensor model, delay, perturbed plant) in the generated C and in numpy."""
    setup = campaign_setup("furuta-hybrid-campaign", samples=3)
    short = replace(setup, config=replace(setup.config, steps=500))
    blob = build_library(short, tmp_path / "lib")
    for k in range(3):
        sample = draw(short.config, k)
        c, py = c_sample(blob, short.config, sample), python_sample(short, sample)
        assert np.max(np.abs(c.x - py.x)) <= 1e-9, k
        assert np.max(np.abs(c.u - py.u)) <= 1e-7, k


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario, within",
    [("furuta-hybrid-campaign", 6.0), ("acrobot-hybrid-campaign", 15.0), ("pendubot-vertical-hybrid-campaign", 15.0)],
)
def test_builtin_hybrid_campaigns_succeed_on_99_percent(scenario: str, within: float, tmp_path: Path) -> None:
    """1000 samples in the generated C (±20 % masses and inertias, 8192-count encoders, 50 Hz velocity filter,
    1 kHz, one sample of delay): at least 99 % inside the bands from t ≤ within for 2 s."""
    setup = campaign_setup(scenario)
    assert setup.table.samples == 1000 and setup.config.within == within
    outcomes = run_batch(build_library(setup, tmp_path / "lib"), setup.config, list(range(setup.table.samples)))
    assert sum(o.success for o in outcomes) / len(outcomes) >= 0.99
    assert not any(o.diverged or o.faults for o in outcomes)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["furuta-typical-rig-campaign", "furuta-typical-rig-coulomb2-campaign"])
def test_the_furuta_design_holds_on_the_typical_rig_and_at_twice_its_friction(scenario: str, tmp_path: Path) -> None:
    """The issue's targets on seeds no design stage saw (21, 22), 1000 samples in the generated C: the pendulum
    upright within 6 s in ≥ 99 % on the typical rig (±20 % masses and inertias, ±10 % lengths, arm Coulomb 1 % of
    the torque limit, pendulum bearing 0.1 %, moving starts) and with the arm's Coulomb friction doubled."""
    setup = campaign_setup(scenario)
    assert setup.table.samples == 1000 and setup.config.within == 6.0
    outcomes = run_batch(build_library(setup, tmp_path / "lib"), setup.config, list(range(setup.table.samples)))
    assert sum(o.success for o in outcomes) / len(outcomes) >= 0.99
    assert not any(o.diverged or o.faults for o in outcomes)


@pytest.mark.slow
def test_the_stiffer_loop_holds_the_arm_against_friction_the_design_does_not_know(tmp_path: Path) -> None:
    """furuta-hybrid-friction-campaign (arm Coulomb 0.5 mN·m, viscous 2e-4 N·m·s/rad in the plant only): the
    first 200 of its samples in the generated C balance in ≥ 99 %, arm and pendulum in their bands (the soft catch
    loop alone: 0 %; docs/campaigns.md has the 1000-sample figure)."""
    setup = campaign_setup("furuta-hybrid-friction-campaign", samples=200)
    blob = build_library(setup, tmp_path / "lib")
    outcomes = run_batch(blob, setup.config, list(range(200)))
    assert sum(o.success for o in outcomes) / len(outcomes) >= 0.99
    assert not any(o.diverged or o.faults for o in outcomes)


def test_the_campaign_prints_the_balance_loop_margins() -> None:
    from underact.verify.commands.campaign import _margins

    text = _margins(_profile_law("furuta"))
    assert "spectral radius 0.99" in text and "modulus margin" in text and "phase ≥" in text
    assert _margins(dlqr(derived("acrobot"), UPRIGHT["acrobot"], 1e-3, 1)).startswith("discrete LQR at Ts = 0.001 s")
    assert _margins(build_controller(derived("acrobot"), {"type": "lqr"}, UPRIGHT["acrobot"])) == ""


@pytest.mark.slow
def test_a_design_for_one_parameter_set_is_emitted_only_with_it(tmp_path: Path) -> None:
    """The vertical Pendubot's hybrid is designed for table1-j2-small (with Table 1's J2 no R keeps its catch
    inside 2 N·m): its default C leaves it out, --parameter-set brings it in, asking for it otherwise says how."""
    default = run("generate", "pendubot-vertical", "--out", str(tmp_path / "default"))
    assert default.returncode == 0, default.stderr
    assert "hybrid_step" not in (tmp_path / "default" / "pendubot_vertical_controllers.h").read_text()
    small = run("generate", "pendubot-vertical", "--parameter-set", "table1-j2-small", "--out", str(tmp_path / "small"))
    assert small.returncode == 0, small.stderr
    header = (tmp_path / "small" / "pendubot_vertical_controllers.h").read_text()
    assert "pendubot_vertical_hybrid_step" in header
    assert "(0.0001785)" in (tmp_path / "small" / "pendubot_vertical_params.h").read_text()
    asked = run("generate", "pendubot-vertical", "--controller", "hybrid", "--out", str(tmp_path / "asked"))
    assert asked.returncode != 0 and "Traceback" not in asked.stderr
    assert "--parameter-set table1-j2-small" in asked.stderr
    unknown = run("generate", "pendubot-vertical", "--parameter-set", "nope", "--out", str(tmp_path / "nope"))
    assert unknown.returncode != 0 and "unknown parameter set" in unknown.stderr and "table1-j2-small" in unknown.stderr
