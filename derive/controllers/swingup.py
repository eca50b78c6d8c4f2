"""Swing-up laws: the paper's bang-bang (4.4), Åström–Furuta energy control, Spong's PFL.

All act through the coupling of the passive joint (index p) with the actuated one: the
passive row h21 q1'' + h22 q2'' + … = 0 makes an actuated acceleration change the passive
link's energy by about −h21 q1'' q2', so accelerating the actuated joint against the sign
of h21 q2' pumps energy in.
"""

from __future__ import annotations

import sympy as sp

from underact.derive.controllers.law import ControllerFamily, ControllerLaw, reference_symbols
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel


def one_passive(model: DerivedModel, what: str) -> tuple[int, int]:
    """(actuated, passive) indices; ModelError unless the model has exactly one of each."""
    if model.m != 1 or len(model.passive) != 1:
        raise ModelError(
            f"{what} is defined for one actuated and one passive joint",
            field="model",
            value=model.name,
            hint=f"this model has {model.m} actuated and {len(model.passive)} passive joints",
        )
    return model.actuated[0], model.passive[0]


def single_passive(model: DerivedModel, what: str) -> tuple[list[int], int]:
    """(actuated indices, the passive index); ModelError unless the model has exactly one passive joint."""
    if len(model.passive) != 1:
        raise ModelError(
            f"{what} is defined for one passive joint",
            field="model",
            value=model.name,
            hint=f"this model has {len(model.passive)} passive joints",
        )
    return list(model.actuated), model.passive[0]


def collocated_torques(H: sp.Matrix, nvec: sp.Matrix, actuated: list[int], p: int, v: list[sp.Expr]) -> list[sp.Expr]:
    """The torques that give the actuated joints the accelerations v (collocated PFL, m actuated, one passive):
    τ_i = Σ_j (h_{a_i a_j} − h_{a_i p} h_{p a_j} / h_pp) v_j + n_{a_i} − h_{a_i p} n_p / h_pp
    (for m = 1 the expression of :func:`collocated_torque`)."""
    if len(actuated) == 1:
        return [collocated_torque(H, nvec, actuated[0], p, v[0])]
    return [
        sum(((H[a, b] - H[a, p] * H[p, b] / H[p, p]) * vb for b, vb in zip(actuated, v)), sp.Integer(0))
        + nvec[a]
        - H[a, p] / H[p, p] * nvec[p]
        for a in actuated
    ]


def collocated_torque(H: sp.Matrix, nvec: sp.Matrix, a: int, p: int, v: sp.Expr) -> sp.Expr:
    """The torque that gives the actuated joint the acceleration v (collocated PFL): the passive row
    h_pa q_a'' + h_pp q_p'' + n_p = 0 eliminates q_p'', τ = (h_aa − h_ap h_pa / h_pp) v + n_a − h_ap n_p / h_pp."""
    return (H[a, a] - H[a, p] * H[p, a] / H[p, p]) * v + nvec[a] - H[a, p] / H[p, p] * nvec[p]


def _pump_direction(model: DerivedModel) -> sp.Expr:
    a, p = one_passive(model, "swing-up")
    return model.H[p, a] * model.velocities[p]


def bang_bang(model: DerivedModel, c1: float = 0.05, c2: float = 0.05) -> ControllerLaw:
    """(4.4): u = +c1 or −c2. The paper gives no switching instants; the rule here is
    state-based: u = +c1 while h21(q)·q2' < 0, else −c2 (each phase pumps passive energy)."""
    x = list(model.coordinates) + list(model.velocities)
    c1s, c2s = sp.symbols("c1_swing c2_swing")
    values = {k: sp.Float(v) for k, v in model.parameter_values().items()}
    s = _pump_direction(model).xreplace(values)
    u = sp.Piecewise((c1s, s < 0), (-c2s, True))
    return ControllerLaw(
        name="bangbang",
        family=ControllerFamily.BANG_BANG,
        model=model,
        x=x,
        r=reference_symbols(model),
        c=[],
        k=[c1s, c2s],
        u=sp.Matrix([u]),
        dc=sp.zeros(0, 1),
        gains={"c1_swing": c1, "c2_swing": c2},
        c0={},
        outputs={"pump": s},
        description="bang-bang swing-up (4.4): +c1 while h21·q2' < 0, else −c2",
        surfaces=[s],
    )


def passive_energy(model: DerivedModel, upright: dict[str, float]) -> sp.Expr:
    """E = ½ h22 q2'² + V(q) − V(upright): 0 for the passive link at rest upright."""
    _, p = one_passive(model, "energy swing-up")
    up = {q: sp.Float(upright[str(q)]) for q in model.coordinates}
    return model.H[p, p] * model.velocities[p] ** 2 / 2 + model.V - model.V.xreplace(up)


def energy_swingup(
    model: DerivedModel, upright: dict[str, float], k_energy: float = 1.0, u_max: float = 0.1
) -> ControllerLaw:
    """Åström–Furuta energy control: u = sat_umax(−k_E (E_ref − E) sgn(h21 q2')), E_ref = 0 (upright)."""
    x = list(model.coordinates) + list(model.velocities)
    kE = sp.Symbol("k_energy")
    values = {k: sp.Float(v) for k, v in model.parameter_values().items()}
    E = passive_energy(model, upright).xreplace(values)
    u = -kE * (0 - E) * sp.sign(_pump_direction(model).xreplace(values))
    return ControllerLaw(
        name="energy",
        family=ControllerFamily.ENERGY,
        model=model,
        x=x,
        r=reference_symbols(model),
        c=[],
        k=[kE],
        u=sp.Matrix([u]),
        dc=sp.zeros(0, 1),
        gains={"k_energy": k_energy},
        c0={},
        u_max=u_max,
        outputs={"energy": E},
        description=f"Åström–Furuta energy swing-up, |u| ≤ {u_max:g}; E = ½ h22 q2'² + V − V(upright)",
        surfaces=[_pump_direction(model).xreplace(values)],
    )


def spong_pfl(
    model: DerivedModel, target: float, kp: float = 50.0, kd: float = 10.0, alpha: float = 0.0
) -> ControllerLaw:
    """Spong's collocated partial feedback linearization swing-up.

    The actuated joint follows q1'' = v = kp (r − q1) − kd q1' with r = target + α·atan(q2')
    (α ≠ 0 is Spong's acrobot rule, α = 0 the Pendubot's); the torque that produces it is
    τ = (h11 − h12 h22⁻¹ h21) v + n1 − h12 h22⁻¹ n2, n = C q' + G + F.
    """
    a, p = one_passive(model, "Spong's PFL")
    x = list(model.coordinates) + list(model.velocities)
    kps, kds, al, tg = sp.symbols("kp kd alpha q_target")
    q, qd = model.coordinates, model.velocities
    nvec = model.C * sp.Matrix(qd) + model.G + model.F
    H = model.H
    v = kps * (tg + al * sp.atan(qd[p]) - q[a]) - kds * qd[a]
    tau = collocated_torque(H, nvec, a, p, v)
    values = {k: sp.Float(val) for k, val in model.parameter_values().items()}
    return ControllerLaw(
        name="pfl",
        family=ControllerFamily.PFL,
        model=model,
        x=x,
        r=reference_symbols(model),
        c=[],
        k=[kps, kds, al, tg],
        u=sp.Matrix([tau.xreplace(values)]),
        dc=sp.zeros(0, 1),
        gains={"kp": kp, "kd": kd, "alpha": alpha, "q_target": target},
        c0={},
        outputs={"v": v},
        description="Spong collocated PFL: q1'' = kp(r − q1) − kd q1', r = target + α atan(q2')",
    )
