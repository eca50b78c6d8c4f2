"""Controller laws against hand-computed values at fixed states, for each instance and option."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from helpers import derived
from underact.derive.controllers import AVSCOptions, K5Term, SigmaLaw, Switching, designed_avsc
from underact.derive.controllers.avsc import BoundingBasis
from underact.derive.controllers.law import AVSCSettings, ControllerFamily, LQRSettings
from underact.derive.controllers.lqr import lqr
from underact.derive.controllers.supervisor import BALANCE, SWING, Supervisor
from underact.derive.controllers.swingup import bang_bang, energy_swingup, spong_pfl
from underact.derive.iosys import model_iosys
from underact.derive.numeric import PlantFunctions
from underact.verify.closedloop.simulate import CompiledLaw

X = [0.3, -0.2, 0.5, -0.4]  # θ1, θ2, θ1', θ2'
REF = [math.pi / 4, 0.0]
C = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]  # δ^1..3, σ^1..3, z
PAPER = {"k1": 0.3, "k2": 20.0, "k3": 1.3, "k4": 70.0, "k5": 1.0, "Ga": (0.1, 1.0, 0.01), "Gb": (1.0, 1.0, 1.0)}


def hand_avsc(x, ref, c, g, *, k5_term="sgn", sigma_law="s2", switching="sign", eps=1.0, n=1, leakage=0.0):  # type: ignore[no-untyped-def]
    """(3.9)–(3.17) written out with floats, independently of derive's expressions."""
    t1, t2, w1, w2 = x
    e1, e2 = t1 - ref[0], t2 - ref[1]
    s1, s2 = w1 + g["k1"] * e1, w2 + g["k2"] * e2
    if switching == "sign":
        sg = (s1 > 0) - (s1 < 0)
    elif switching == "sat":
        sg = max(-1.0, min(1.0, s1 / eps))
    else:
        sg = math.tanh(s1 / eps)
    Q1 = [w1**2 + w2**2, e1**2 + e2**2, 1.0]
    Q2 = [w1**2 + w2**2, e1**2, 1.0]
    d, s, z = c[:3], c[3:6], c[6]
    xi = max(z, 0.0) ** ((2 * n + 1) / (2 * n))
    last = g["k5"] * sg * abs(s2) if k5_term == "sgn" else g["k5"] * s2
    u = -g["k3"] * s1 - sg * sum(di * qi for di, qi in zip(d, Q1)) - sg * abs(s2) * xi - last
    drive = abs(s2) if sigma_law == "s2" else abs(s1)
    dd = [G * abs(s1) * q - leakage * di for G, q, di in zip(g["Ga"], Q1, d)]
    ds = [G * drive * q - leakage * si for G, q, si in zip(g["Gb"], Q2, s)]
    dz = -(2 * n) / (2 * n + 1) * (g["k4"] * s2**2 + abs(s2) * sum(si * q for si, q in zip(s, Q2)))
    return u, dd + ds + [dz]


@pytest.mark.parametrize(
    "options, hand",
    [
        (AVSCOptions(), {}),
        (AVSCOptions(sigma_law=SigmaLaw.S1), {"sigma_law": "s1"}),
        (AVSCOptions(k5_term=K5Term.S2), {"k5_term": "s2"}),
        (AVSCOptions(switching=Switching.SAT, epsilon=0.5), {"switching": "sat", "eps": 0.5}),
        (AVSCOptions(switching=Switching.TANH, epsilon=0.2), {"switching": "tanh", "eps": 0.2}),
        (AVSCOptions(n_root=2), {"n": 2}),
        (AVSCOptions(leakage=0.05), {"leakage": 0.05}),
    ],
    ids=["paper", "sigma-s1", "k5-s2", "sat", "tanh", "n2", "leakage"],
)
def test_avsc_pendubot_matches_hand_computation(options: AVSCOptions, hand: dict) -> None:  # type: ignore[type-arg]
    law = CompiledLaw(designed_avsc(derived("pendubot"), options), REF)
    u_ref, dc_ref = hand_avsc(X, REF, C, PAPER, **hand)
    assert law.torque(X, C)[0] == pytest.approx(u_ref, rel=1e-12, abs=1e-15)
    assert law.state_rate(X, C) == pytest.approx(dc_ref, rel=1e-12, abs=1e-15)


def test_avsc_furuta_instance_uses_minus_k5_s2() -> None:
    model = derived("furuta")
    law = CompiledLaw(designed_avsc(model), [0.4, 0.0])
    g = {"k1": 1.0, "k2": 0.5, "k3": 10.0, "k4": 1.0, "k5": 1.0, "Ga": (0.01,) * 3, "Gb": (0.01,) * 3}
    u_ref, dc_ref = hand_avsc(X, [0.4, 0.0], C, g, k5_term="s2")
    assert law.torque(X, C)[0] == pytest.approx(u_ref, rel=1e-12)
    assert law.state_rate(X, C) == pytest.approx(dc_ref, rel=1e-12)


def test_actuator_saturation_and_projection() -> None:
    law = CompiledLaw(designed_avsc(derived("pendubot"), AVSCOptions(u_max=0.01, projection_max=0.25)), REF)
    u_ref, _ = hand_avsc(X, REF, C, PAPER)
    assert abs(u_ref) > 0.01 and law.torque(X, C)[0] == pytest.approx(math.copysign(0.01, u_ref))
    clamped = law.clamp(np.array(C) + 1.0)
    assert np.all(clamped[:6] == 0.25) and clamped[6] == pytest.approx(1.7)
    assert law.clamp(np.array([-1.0] * 7))[6] == 0.0


def test_z_law_is_xi_law_exactly() -> None:
    """z = ξ^(2n/(2n+1)): z' = (2n/(2n+1)) ξ^(−1/(2n+1)) ξ' with ξ' from (2.12)."""
    law = CompiledLaw(designed_avsc(derived("pendubot"), AVSCOptions(n_root=2)), REF)
    _, dc = hand_avsc(X, REF, C, PAPER, n=2)
    z = C[6]
    xi = z ** (5 / 4)
    t1, t2, w1, w2 = X
    s2 = w2 + PAPER["k2"] * (t2 - REF[1])
    Q2 = [w1**2 + w2**2, (t1 - REF[0]) ** 2, 1.0]
    xi_dot = xi ** (1 / 5) * (-PAPER["k4"] * s2**2 - abs(s2) * sum(s * q for s, q in zip(C[3:6], Q2)))
    assert law.state_rate(X, C)[6] == pytest.approx((4 / 5) * xi ** (-1 / 5) * xi_dot, rel=1e-12)
    assert dc[6] == pytest.approx(law.state_rate(X, C)[6], rel=1e-12)


def test_lqr_gains_equal_python_control_on_the_iosys() -> None:
    model = derived("furuta")
    law = lqr(model, [0.4, 0.0], np.diag([1, 1, 0.1, 0.1]), np.eye(1) * 2.0)
    sys = model_iosys(model)
    lin = control.linearize(sys, [0.4, 0.0, 0.0, 0.0], [0.0])
    K, _, _ = control.lqr(lin.A, lin.B, np.diag([1, 1, 0.1, 0.1]), np.eye(1) * 2.0)
    ours = np.array(law.gain_vector()).reshape(K.shape)
    assert np.allclose(ours, K, rtol=1e-5, atol=1e-8)
    # the law: u = −K x̃ with wrapped angles
    cl = CompiledLaw(law, [0.4, 0.0])
    x = [0.4 + 2 * math.pi + 0.01, -0.02, 0.1, 0.2]
    xt = np.array([0.01, -0.02, 0.1, 0.2])
    assert cl.torque(x, [])[0] == pytest.approx(float(-(K @ xt)[0]), rel=1e-9)


def test_lqr_refuses_a_non_equilibrium() -> None:
    from underact.derive.errors import ModelError

    with pytest.raises(ModelError, match="equilibrium"):
        lqr(derived("pendubot-vertical"), [math.pi / 4, 0.0])


def test_bang_bang_rule() -> None:
    model = derived("furuta")
    law = CompiledLaw(bang_bang(model, 0.03, 0.02), [0.0, 0.0])
    h21 = 0.022 * 0.16 * 0.08  # m2 L0 l1 cos θ2 at θ2 = 0.3 (times cos below)
    assert h21 > 0
    assert law.torque([0.0, 0.3, 0.0, -1.0], [])[0] == 0.03  # h21·θ2' < 0
    assert law.torque([0.0, 0.3, 0.0, 1.0], [])[0] == -0.02
    assert law.torque([0.0, 2.0, 0.0, 1.0], [])[0] == 0.03  # cos θ2 < 0 flips the sign of h21


def test_spong_pfl_imposes_the_actuated_acceleration(rng: np.random.Generator) -> None:
    for name, target, alpha in (("acrobot", 0.0, 1.0), ("pendubot-vertical", math.pi / 2, 0.0)):
        model = derived(name)
        law = CompiledLaw(spong_pfl(model, target, kp=30.0, kd=6.0, alpha=alpha), [0.0, 0.0])
        plant = PlantFunctions(model)
        a, p = model.actuated[0], model.passive[0]
        for _ in range(20):
            x = rng.uniform(-2, 2, 4)
            u = law.torque(x, [])
            qdd = plant.accelerations(x, u)
            v = 30.0 * (target + alpha * math.atan(x[2 + p]) - x[a]) - 6.0 * x[2 + a]
            assert qdd[a] == pytest.approx(v, rel=1e-9, abs=1e-9)


def test_energy_swingup_sign_pumps_energy() -> None:
    model = derived("furuta")
    law = energy_swingup(model, {"theta1": 0.0, "theta2": 0.0}, 1.0, 0.05)
    cl = CompiledLaw(law, [0.0, 0.0])
    x = [0.0, 3.0, 0.0, 0.5]  # near hanging (E < 0), θ2' > 0, cos θ2 < 0 → h21 θ2' < 0
    assert cl.torque(x, [])[0] > 0  # the same direction bang-bang takes (+c1)


def test_supervisor_with_hysteresis() -> None:
    s = Supervisor(passive_index=1, upright=0.0, threshold=0.8, hysteresis=0.1)
    assert s.next_mode(SWING, 0.79) == BALANCE
    assert s.next_mode(SWING, 0.85) == SWING
    assert s.next_mode(BALANCE, 0.85) == BALANCE
    assert s.next_mode(BALANCE, 0.95) == SWING
    assert s.next_mode(SWING, 2 * math.pi + 0.1) == BALANCE  # angles are wrapped


def test_law_settings_carry_the_options() -> None:
    """Consumers (reference, validation, V of (2.17)) read the options from settings, not from the description text."""
    law = designed_avsc(
        derived("pendubot"), AVSCOptions(n_root=2, k5_term=K5Term.S2, switching=Switching.TANH, epsilon=0.3)
    )
    assert law.family is ControllerFamily.AVSC
    assert law.settings == AVSCSettings(
        AVSCOptions(n_root=2, k5_term=K5Term.S2, switching=Switching.TANH, epsilon=0.3), BoundingBasis.PAPER, 3, 3
    )
    assert law.settings.epsilon == 0.3
    # the adaptive estimates are named by the law, not guessed from its states' names
    assert law.adaptive_states == tuple(law.state_names[:6]) and law.state_names[6] == "z"
    lq = lqr(derived("furuta"), [0.4, 0.0])
    assert lq.adaptive_states == ()
    assert lq.family is ControllerFamily.LQR and lq.settings == LQRSettings((0.4, 0.0)) and lq.reference == (0.4, 0.0)
