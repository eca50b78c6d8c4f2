"""A velocity estimate generated with the controller, so that the firmware feeds it measured angles only."""

from __future__ import annotations

import math
from dataclasses import replace

import sympy as sp

from underact.derive.controllers.law import ControllerLaw, VelocityEstimate
from underact.derive.errors import ModelError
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
