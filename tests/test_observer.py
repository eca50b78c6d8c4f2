"""The Kalman observer generated with a controller (derive.controllers.estimator.with_state_observer)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest

from helpers import ROOT, derived
from underact.derive.controllers.estimator import observer_design, with_state_observer, with_velocity_estimate
from underact.derive.controllers.law import StateObserver
from underact.derive.errors import ModelError
from underact.derive.numeric import PlantFunctions, linearization
from underact.verify.campaign.spec import campaign_setup
from underact.verify.closedloop.simulate import CompiledLaw

SEED = 20261218
ENCODER = 2 * math.pi / 8192  # [rad] per count
TOP = [math.pi, 0.0]


def _acrobot_law():  # type: ignore[no-untyped-def]
    model = derived("acrobot")
    (law,) = model.profile.sliding_mode.build(model, model.profile)
    return model, law


@pytest.mark.slow
def test_the_observer_gain_is_python_controls_kalman_filter_in_current_form() -> None:
    """M corrects the prediction with the present measurement: Ad M equals control.dlqe's predictor gain L for
    the same model and covariances, and the error dynamics (I − M C) Ad are stable."""
    model, law = _acrobot_law()
    design = law.velocity_estimate
    assert isinstance(design, StateObserver) and design.delay == 1 and design.q_eq == tuple(TOP)
    Ad, Bd, M = (np.array(X) for X in (design.Ad, design.Bd, design.gain))
    assert Ad.shape == (4, 4) and Bd.shape == (4, 1) and M.shape == (4, 2)
    H = PlantFunctions(model).mass_matrix(TOP)
    C = np.hstack([np.eye(2), np.zeros((2, 2))])
    force = np.vstack([np.zeros((2, 2)), np.linalg.inv(H)])  # a generalized force on every joint
    A = linearization(model, TOP)[0]
    Gd = np.asarray(control.c2d(control.ss(A, force, np.eye(4), 0), 1e-3).B)
    L, _, E = control.dlqe(Ad, Gd, C, np.eye(2) * design.process_torque**2, np.eye(2) * design.measurement_noise**2)
    np.testing.assert_allclose(Ad @ M, np.asarray(L), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sorted(np.abs(design.poles)), sorted(np.abs(E)), rtol=1e-9)
    assert max(abs(p) for p in design.poles) < 1


def _closed_loop(law, model, seconds: float, quantized: bool = True):  # type: ignore[no-untyped-def]
    """The firmware's loop at 1 kHz on the nominal plant (RK4, 4 steps per sample), one sample of delay, an
    8192-count encoder: (true states (N, 4), the measured angles (N, 2), the controller states (N, nc))."""
    plant = PlantFunctions(model)
    compiled = CompiledLaw(law, TOP)
    Ts, h = 1e-3, 0.25e-3
    x = np.array([math.pi + 0.04, -0.03, 0.0, 0.0])
    c = np.array(law.initial_state(), float)
    pending = np.zeros(1)
    X, Y, Cs = [], [], []
    for _ in range(round(seconds / Ts)):
        q = ENCODER * np.floor(x[:2] / ENCODER + 0.5) if quantized else x[:2].copy()
        measured = np.concatenate([q, np.zeros(2)])  # the law reads angles only
        u = compiled.torque(measured, c)
        c = compiled.clamp(c + Ts * compiled.state_rate(measured, c))
        X.append(x.copy())
        Y.append(q)
        Cs.append(c.copy())
        applied, pending = pending, u
        for _ in range(4):
            k1 = plant.xdot(x, applied)
            k2 = plant.xdot(x + h / 2 * k1, applied)
            k3 = plant.xdot(x + h / 2 * k2, applied)
            k4 = plant.xdot(x + h * k3, applied)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(X), np.array(Y), np.array(Cs)


@pytest.mark.slow
def test_the_observer_tracks_the_velocities_far_better_than_filtered_differences() -> None:
    """On the acrobot balanced by its sliding-mode law, with an 8192-count encoder, 1 kHz and one sample of delay:
    the observer's velocity estimate (the law's own states) is within a few percent of the true velocities, and
    its RMS error is less than a quarter of what 50 Hz-filtered differences of the same measured angles give;
    the loop settles within 0.02 rad."""
    model, law = _acrobot_law()
    X, Y, Cs = _closed_loop(law, model, 3.0)
    names = law.state_names
    v_hat = Cs[:, [names.index("theta1_dot_hat"), names.index("theta2_dot_hat")]]
    e_hat = Cs[:, [names.index("theta1_hat"), names.index("theta2_hat")]]
    a = math.exp(-2 * math.pi * 50.0 * 1e-3)
    v_filter = np.zeros_like(v_hat)
    for k in range(1, len(Y)):
        v_filter[k] = a * v_filter[k - 1] + (1 - a) * (Y[k] - Y[k - 1]) / 1e-3
    skip = 20  # the first steps: both estimates start from rest
    observer_rms = np.sqrt(np.mean((v_hat[skip:] - X[skip:, 2:]) ** 2))
    filter_rms = np.sqrt(np.mean((v_filter[skip:] - X[skip:, 2:]) ** 2))
    speed_rms = np.sqrt(np.mean(X[skip:, 2:] ** 2))
    assert observer_rms < filter_rms / 4, (observer_rms, filter_rms)
    assert observer_rms < 0.1 * speed_rms
    np.testing.assert_allclose(e_hat[skip:] + TOP, X[skip:, :2], atol=ENCODER)
    assert np.max(np.abs(X[-1, :2] - TOP)) < 0.02


@pytest.mark.slow
def test_with_exact_angles_the_estimate_converges_to_the_state() -> None:
    """Exact angles (no encoder): the estimate's error decays to what the linear model misses, far below an
    encoder count and 0.01 rad/s, within a second."""
    model = derived("acrobot")
    profile_design = model.profile.sliding_mode  # the profile's law, without its observer
    design = replace(profile_design, table=profile_design.table.model_copy(update={"observer": None}))
    (inner,) = design.build(model, model.profile)
    observed = with_state_observer(inner, 1e-3, 1, 2.214e-4, 1.0)
    X, _, Cs = _closed_loop(observed, model, 1.5, quantized=False)
    names = observed.state_names
    hat = Cs[:, [names.index(s) for s in ("theta1_hat", "theta2_hat", "theta1_dot_hat", "theta2_dot_hat")]]
    late = slice(1000, None)
    assert np.max(np.abs(hat[late, :2] + TOP - X[late, :2])) < ENCODER / 10
    assert np.max(np.abs(hat[late, 2:] - X[late, 2:])) < 0.01


@pytest.mark.slow
def test_observer_settings_are_checked() -> None:
    _, law = _acrobot_law()
    for kwargs, field in (
        ({"measurement_noise": 0.0}, "controller.observer.measurement_noise"),
        ({"process_torque": math.inf}, "controller.observer.process_torque"),
        ({"delay": -1}, "controller.observer.delay_steps"),
    ):
        args = {"Ts": 1e-3, "delay": 1, "measurement_noise": 2e-4, "process_torque": 1.0, **kwargs}
        with pytest.raises(ModelError) as err:
            observer_design(law, **args)  # type: ignore[arg-type]
        assert err.value.field == field


SCENARIO = ROOT / "verify" / "closedloop" / "scenarios" / "acrobot-asmc-campaign.toml"


def test_a_controller_estimates_one_way(tmp_path: Path) -> None:
    """A [controller] with both velocity_filter_hz and an observer is refused, naming the table and the fix; a
    bad observer value is refused by the schema, naming the field."""
    text = SCENARIO.read_text()
    both = text.replace("Ts = 0.001\n", "Ts = 0.001\nvelocity_filter_hz = 50.0\n", 1)
    assert both != text
    (tmp_path / "both.toml").write_text(both)
    with pytest.raises(ModelError) as err:
        campaign_setup(str(tmp_path / "both.toml"))
    assert err.value.field == "controller.observer" and "velocity_filter_hz" in (err.value.hint or "")
    bad = text.replace("process_torque = 1.0", "process_torque = -1.0")
    assert bad != text
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ModelError) as err:
        campaign_setup(str(tmp_path / "bad.toml"))
    assert "process_torque" in str(err.value) and "bad.toml" in str(err.value)


@pytest.mark.slow
def test_the_observer_makes_the_acrobot_sliding_mode_law_balance(tmp_path: Path) -> None:
    """The built-in acrobot-asmc-campaign (certified ±10 % box, encoders, delay) on 200 samples: with the
    observer the design balances at least 98 %; the same design fed 50 Hz-filtered differences balances at most
    10 % (measured: 200/200 and 0/200)."""
    from underact.verify.campaign.run import run_campaign

    observed = campaign_setup(str(SCENARIO), samples=200)
    text = SCENARIO.read_text()
    observer_line = "observer = { measurement_noise = 2.214e-4, process_torque = 1.0, delay_steps = 1 }"
    filtered_text = text.replace(observer_line, "velocity_filter_hz = 50.0")
    assert filtered_text != text
    (tmp_path / "filtered.toml").write_text(filtered_text)
    filtered = campaign_setup(str(tmp_path / "filtered.toml"), samples=200)
    assert isinstance(observed.law.velocity_estimate, StateObserver)
    assert filtered.law.velocity_estimate is not None and not isinstance(filtered.law.velocity_estimate, StateObserver)
    assert run_campaign(observed, progress=False).success_rate >= 0.98
    assert run_campaign(filtered, progress=False).success_rate <= 0.10


def test_the_filter_wrapper_is_unchanged_by_the_observer() -> None:
    """Both wrappers on one law: the filter's states are q_prev, v_est, started; the observer's x̂, the line, started."""
    model = derived("acrobot")
    from underact.derive.controllers.asmc import asmc

    inner = asmc(model, TOP)
    f = with_velocity_estimate(inner, 50.0, 1e-3)
    o = with_state_observer(inner, 1e-3, 2, 2e-4, 1.0)
    assert f.state_names[3:] == ["theta1_prev", "theta2_prev", "theta1_dot_est", "theta2_dot_est", "estimate_started"]
    assert o.state_names[3:] == [
        "theta1_hat", "theta2_hat", "theta1_dot_hat", "theta2_dot_hat",
        "u_sent_1_1", "u_sent_2_1", "u_sent_3_1", "observer_started",
    ]  # fmt: skip
    assert o.initial_state() == [0.0] * len(o.c)


def test_an_observer_s_state_estimates_are_not_adaptive_estimates() -> None:
    """estimates_converge watches the law's adaptive estimates (δ̂, σ̂), never an observer's x̂."""
    from helpers import derived
    from underact.derive.controllers.estimator import with_state_observer
    from underact.derive.controllers.lqr import lqr

    law = with_state_observer(lqr(derived("acrobot"), [3.141592653589793, 0.0]), 1e-3, 0, 1e-4, 1e-2)
    assert any(s.endswith("_hat") for s in law.state_names) and law.adaptive_states == ()
