"""A velocity estimate generated with the controller, so that the firmware feeds it measured angles only."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import sympy as sp

from underact.derive.controllers.law import ControllerLaw, StateObserver, VelocityEstimate
from underact.derive.controllers.lqr import _check_equilibrium, state_error
from underact.derive.errors import ModelError
from underact.derive.numeric import linearization, mass_matrix_at
from underact.derive.resolve import exact


def with_velocity_estimate(law: ControllerLaw, cutoff_hz: float, Ts: float) -> ControllerLaw:
    """``law`` with its velocities replaced by a filtered finite difference of the measured coordinates.

    Per coordinate, at each step of period Ts [s]:
    v = a·v_prev + (1 − a)·s·(q − q_prev)/Ts, a = exp(−2π·cutoff_hz·Ts), where s is 0 on the first step
    (no previous measurement: v = 0) and 1 after. The states q_prev, v_prev and s join the law's controller
    state (c_next = c + dt·c', with c' = (new − old)/Ts: exact when stepped at dt = Ts, as the firmware
    does). The law reads v wherever it read q'; the velocity half of the x it is given is not used, so the
    firmware may pass zeros there. With the same cutoff this is the campaign driver's sensor filter, moved
    into the controller.
    """
    if not (cutoff_hz > 0 and math.isfinite(cutoff_hz)) or not (Ts > 0 and math.isfinite(Ts)):
        raise ModelError(
            "a velocity estimate needs a cutoff > 0 [Hz] and a sample time > 0 [s]",
            field="velocity_filter_hz",
            value=cutoff_hz,
        )
    model = law.model
    n = model.n
    q = list(model.coordinates)
    qd = list(model.velocities)
    q_prev = [sp.Symbol(f"{s}_prev") for s in q]
    v_prev = [sp.Symbol(f"{s}_est") for s in qd]
    started = sp.Symbol("estimate_started")
    a = exact(math.exp(-2 * math.pi * cutoff_hz * Ts))
    T = exact(Ts)
    v = [a * v_prev[i] + (1 - a) * started * (q[i] - q_prev[i]) / T for i in range(n)]
    to_estimate = dict(zip(qd, v))
    u = law.u.xreplace(to_estimate)
    dc_law = law.dc.xreplace(to_estimate)
    dc_new = [(q[i] - q_prev[i]) / T for i in range(n)] + [(v[i] - v_prev[i]) / T for i in range(n)]
    dc_new.append((1 - started) / T)
    c0 = {**law.c0, **{str(s): 0.0 for s in q_prev + v_prev}, str(started): 0.0}
    return replace(
        law,
        name=f"{law.name}_est",
        velocity_estimate=VelocityEstimate(float(cutoff_hz), float(Ts)),
        c=list(law.c) + q_prev + v_prev + [started],
        u=u,
        dc=sp.Matrix(list(dc_law) + dc_new),
        c0=c0,
        outputs={k: e.xreplace(to_estimate) for k, e in law.outputs.items()},
        surfaces=[e.xreplace(to_estimate) for e in law.surfaces],
        description=(
            f"{law.description}; velocities estimated from the angles ({cutoff_hz:g} Hz low-pass, Ts = {Ts:g} s)"
        ),
    )


def observer_design(
    law: ControllerLaw, Ts: float, delay: int, measurement_noise: float, process_torque: float
) -> StateObserver:
    """The steady-state Kalman filter of :func:`with_state_observer` for ``law``'s model at its set point.

    Model per sample (zero-order hold of the linearization, python-control ``c2d``):
    x̃_{k+1} = Ad x̃_k + Bd (u_{k−d} − u_eq) + Gd w_k, y_k = x̃_q,k + v_k, with Gd the hold of [0; H⁻¹] (a
    generalized force on every joint), E[w wᵀ] = process_torque² I_n, E[v vᵀ] = measurement_noise² I_n
    (an encoder of step Δ: Δ/√12). ``control.dlqe`` solves the Riccati equation for the predicted covariance P;
    the gain that corrects the prediction with the present measurement is M = P Cᵀ (C P Cᵀ + R)⁻¹ (2n, n).
    """
    import control

    for name, value in (("measurement_noise", measurement_noise), ("process_torque", process_torque), ("Ts", Ts)):
        if not (value > 0 and math.isfinite(value)):
            raise ModelError("an observer needs a value > 0", field=f"controller.observer.{name}", value=value)
    if delay < 0:
        raise ModelError("delay_steps must be ≥ 0", field="controller.observer.delay_steps", value=delay)
    model = law.model
    n, m = model.n, model.m
    q_eq = list(law.reference)
    _check_equilibrium(model, q_eq)
    A, B, u_eq = linearization(model, q_eq)
    H = mass_matrix_at(model, q_eq)
    Gc = np.vstack([np.zeros((n, n)), np.linalg.inv(H)])
    sysd = control.c2d(control.ss(A, np.hstack([B, Gc]), np.eye(2 * n), np.zeros((2 * n, m + n))), Ts, method="zoh")
    Ad, BG = np.asarray(sysd.A), np.asarray(sysd.B)
    Bd, Gd = BG[:, :m], BG[:, m:]
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    RN = np.eye(n) * measurement_noise**2
    try:
        _, P, _ = control.dlqe(Ad, Gd, C, np.eye(n) * process_torque**2, RN)
    except Exception as err:  # python-control raises several types for an undetectable pair
        raise ModelError(
            f"the observer's Riccati equation has no solution at this set point: {err}",
            field="controller.observer",
            value=q_eq,
        ) from err
    P = np.asarray(P, float)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    poles = np.linalg.eigvals((np.eye(2 * n) - M @ C) @ Ad)

    def rows(X: np.ndarray) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(float(v) for v in row) for row in X)

    return StateObserver(
        Ts=float(Ts),
        delay=int(delay),
        q_eq=tuple(float(v) for v in q_eq),
        u_eq=tuple(float(v) for v in np.ravel(u_eq)),
        Ad=rows(Ad),
        Bd=rows(Bd),
        gain=rows(M),
        measurement_noise=float(measurement_noise),
        process_torque=float(process_torque),
        poles=tuple(complex(p) for p in poles),
    )


def with_state_observer(
    law: ControllerLaw, Ts: float, delay: int, measurement_noise: float, process_torque: float
) -> ControllerLaw:
    """``law`` fed the whole state estimated from the measured coordinates and its own past commands.

    For a balance law near its set point (the observer is linear about it). Per step of period Ts [s], with
    y = wrap(q − r) measured, x̂ the last estimate of x̃ = (wrap(q − r), q') and w_1 … w_{d+1} the last d + 1
    commands sent (after the actuator limit; w_{d+1} is the one the plant held over the last sample):

        x̂⁻ = Ad x̂ + Bd (w_{d+1} − u_eq),   x̂ ← x̂⁻ + M (y − x̂⁻_q)   (on the first step: x̂ = (y, 0)),

    the law runs on q = r + x̂_q, q' = x̂_q', and its command (limited to ±u_max) enters the line. Ad, Bd, M:
    :func:`observer_design`. The states x̂ (``<x>_hat``), the line (``u_sent_<j>_<i>``) and a started flag
    join the law's controller state (c_next = c + dt·(new − old)/Ts: exact at dt = Ts, as the firmware steps
    it); the velocity half of the x the law is given is not read. Unlike a filter of differences, the
    prediction knows the torque just applied, so the estimate does not lag the motion the law causes, and the
    encoder's steps are weighted by the noise they are (Δ/√12) instead of differentiated.
    """
    design = observer_design(law, Ts, delay, measurement_noise, process_torque)
    model = law.model
    n, m = model.n, model.m
    q, qd = list(model.coordinates), list(model.velocities)
    x_hat = [sp.Symbol(f"{s}_hat") for s in q + qd]
    line = [sp.Symbol(f"u_sent_{j + 1}_{i + 1}") for j in range(delay + 1) for i in range(m)]
    started = sp.Symbol("observer_started")
    y = state_error(model, law.r)[:n]
    held = line[m * delay :]
    Ad, Bd, M = (sp.Matrix([[exact(v) for v in row] for row in X]) for X in (design.Ad, design.Bd, design.gain))
    u_eq = sp.Matrix([exact(v) for v in design.u_eq])
    predicted = Ad * sp.Matrix(x_hat) + Bd * (sp.Matrix(held) - u_eq)
    corrected = predicted + M * (sp.Matrix(y) - predicted[:n, 0])
    first = list(y) + [sp.Integer(0)] * n
    estimate = [started * corrected[i] + (1 - started) * first[i] for i in range(2 * n)]
    to_estimate = {**{q[i]: law.r[i] + estimate[i] for i in range(n)}, **{qd[i]: estimate[n + i] for i in range(n)}}
    u = law.u.xreplace(to_estimate)
    sent = [
        sp.Max(-exact(law.u_max), sp.Min(exact(law.u_max), u[i])) if law.u_max is not None else u[i] for i in range(m)
    ]
    shifted = sent + line[: m * delay]
    T = exact(Ts)
    dc_new = (
        [(estimate[i] - x_hat[i]) / T for i in range(2 * n)]
        + [(shifted[j] - line[j]) / T for j in range(len(line))]
        + [(1 - started) / T]
    )
    c0 = {**law.c0, **{str(s): 0.0 for s in x_hat + line}, str(started): 0.0}
    slowest = max(abs(p) for p in design.poles)
    return replace(
        law,
        name=f"{law.name}_obs",
        velocity_estimate=design,
        c=list(law.c) + x_hat + line + [started],
        u=u,
        dc=sp.Matrix(list(law.dc.xreplace(to_estimate)) + dc_new),
        c0=c0,
        outputs={k: e.xreplace(to_estimate) for k, e in law.outputs.items()},
        surfaces=[e.xreplace(to_estimate) for e in law.surfaces],
        description=(
            f"{law.description}; state from a Kalman observer on the angles (Ts = {Ts:g} s, {delay} sample(s) of "
            f"delay, angle noise {measurement_noise:g}, force noise {process_torque:g}; slowest error pole "
            f"|z| = {slowest:.4f})"
        ),
    )
