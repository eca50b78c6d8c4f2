"""LQR at an admissible equilibrium, designed with python-control."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from underact.derive.controllers.law import (
    ControllerFamily,
    ControllerLaw,
    DiscreteLQRSettings,
    LQRSettings,
    reference_symbols,
)
from underact.derive.errors import ModelError
from underact.derive.model import Model, RecursiveModel
from underact.derive.numeric import gravity_at, linearization
from underact.derive.resolve import exact
from underact.derive.setpoint import admissible_hint
from underact.derive.spec import JointType


def lqr_gain(
    model: Model, q_eq: Sequence[float], Q: np.ndarray | None = None, R: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(K, u_eq): python-control's ``lqr`` on the linearization at (q_eq, 0)."""
    import control

    A, B, u_eq = linearization(model, q_eq)
    n2 = A.shape[0]
    Q = np.eye(n2) if Q is None else np.asarray(Q, float)
    R = np.eye(B.shape[1]) if R is None else np.asarray(R, float)
    K, _, _ = control.lqr(A, B, Q, R)
    K = np.asarray(K, float)
    poles = np.linalg.eigvals(A - B @ K)
    if np.max(poles.real) >= -1e-9:
        raise ModelError(
            f"(A, B) is not stabilizable: closed-loop eigenvalue {poles[np.argmax(poles.real)]:.3g} "
            "not in the open left half-plane",
            field="q_eq",
            value=[float(v) for v in q_eq],
            hint="check `underact verify` controllability",
        )
    return K, u_eq


def _check_equilibrium(model: Model, q_eq: Sequence[float]) -> None:
    """ModelError unless (q_eq, 0) is an equilibrium: g2(q_eq) = 0."""
    G = gravity_at(model, q_eq)
    if np.max(np.abs(G[model.passive]), initial=0.0) > 1e-9 * max(1.0, float(np.max(np.abs(G)))):
        raise ModelError(
            "LQR needs an equilibrium: g2(q_eq) ≠ 0", field="q_eq", value=list(q_eq), hint=admissible_hint(model, q_eq)
        )


def state_error(model: Model, r: Sequence[sp.Expr]) -> list[sp.Expr]:
    """x̃ = (wrap(q − r), q'), shape (2n,): revolute errors wrapped to (−π, π] by atan2(sin, cos)."""
    x_err: list[sp.Expr] = []
    for q, ref, t in zip(model.coordinates, r, model.joint_types):
        d = q - ref
        x_err.append(sp.atan2(sp.sin(d), sp.cos(d)) if t is JointType.REVOLUTE else d)
    return x_err + list(model.velocities)


def _state_feedback(
    model: Model, q_eq: Sequence[float]
) -> tuple[list[sp.Symbol], list[sp.Symbol], list[list[sp.Symbol]], sp.Matrix]:
    """(x, r, K symbols (m, 2n), u = g1(r) − K x̃) with x̃ = (wrap(q − r), q'), angles wrapped to (−π, π];
    a model without its closed form holds the constant g1(q_eq) instead of g1(r)."""
    n, m = model.n, model.m
    x = list(model.coordinates) + list(model.velocities)
    r = reference_symbols(model)
    Ks = [[sp.Symbol(f"K_{i + 1}_{j + 1}") for j in range(2 * n)] for i in range(m)]
    x_err = state_error(model, r)
    # the holding torque g1(r) at the reference: u_eq at r = q_eq, and the equilibrium's torque wherever ref moves
    if isinstance(model, RecursiveModel):  # no symbolic G: the holding torque at the design point
        holding = sp.Matrix([sp.Float(float(g), 17) for g in gravity_at(model, q_eq)])
    else:
        values = {k: exact(v) for k, v in model.parameter_values().items()}
        holding = model.G.xreplace(values).xreplace(dict(zip(model.coordinates, r)))
    u = sp.Matrix([holding[a] - sum(Ks[i][j] * x_err[j] for j in range(2 * n)) for i, a in enumerate(model.actuated)])
    return x, r, Ks, u


def lqr(
    model: Model,
    q_eq: Sequence[float],
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    u_max: float | None = None,
) -> ControllerLaw:
    """u = g1(r) − K x̃, x̃ = (wrap(q − r), q'), angles wrapped to (−π, π]; K designed at r = q_eq.

    The reference r (the firmware struct's ``ref``, default q_eq) is honoured: the law holds the
    equilibrium at r with its holding torque g1(r); K stays the gain designed at q_eq, so r
    should stay near it (and be an equilibrium: g2(r) = 0). A model without its closed form
    (:class:`~underact.derive.model.RecursiveModel`) holds g1(q_eq) whatever r: keep r = q_eq.

    Raises ModelError if (q_eq, 0) is not an equilibrium (g2(q_eq) ≠ 0) or the pair (A, B)
    is not stabilizable (python-control then fails).
    """
    _check_equilibrium(model, q_eq)
    try:
        K, _ = lqr_gain(model, q_eq, Q, R)
    except ModelError:
        raise
    except Exception as err:  # python-control raises several types for a non-stabilizable pair
        raise ModelError(
            f"LQR design failed at this equilibrium: {err}",
            field="q_eq",
            value=list(q_eq),
            hint="check `underact verify` controllability",
        ) from err
    n, m = model.n, model.m
    x, r, Ks, u = _state_feedback(model, q_eq)
    gains = {str(Ks[i][j]): float(K[i, j]) for i in range(m) for j in range(2 * n)}
    return ControllerLaw(
        name="lqr",
        family=ControllerFamily.LQR,
        model=model,
        x=x,
        r=r,
        c=[],
        k=[s for row in Ks for s in row],
        u=u,
        dc=sp.zeros(0, 1),
        gains=gains,
        c0={},
        u_max=u_max,
        settings=LQRSettings(tuple(float(v) for v in q_eq)),
        reference=tuple(float(v) for v in q_eq),
        description=f"LQR at q = {list(q_eq)} (python-control lqr, Q = {'I' if Q is None else 'given'}, R = "
        f"{'I' if R is None else 'given'})",
    )


def _discrete_margins(
    Az: np.ndarray, Bz: np.ndarray, K: np.ndarray, points: int = 4000
) -> tuple[tuple[str, float], ...]:
    """The modulus margin s_m = min over the unit circle of |1 + L(z)|, L(z) = K (zI − A)⁻¹ B (SISO), and what it
    guarantees whatever the plant's open-loop stability: gain in [1/(1 + s_m), 1/(1 − s_m)], phase ≥ 2 asin(s_m/2)."""
    if Bz.shape[1] != 1:
        return ()
    eye = np.eye(Az.shape[0])

    def return_difference(w: float) -> float:
        M = np.exp(1j * w) * eye - Az
        if np.linalg.cond(M) > 1e12:  # an open-loop pole on the unit circle (an integrator: |L| → ∞ there)
            return math.inf
        return abs(1 + complex((K @ np.linalg.solve(M, Bz))[0, 0]))

    sm = min(return_difference(w) for w in np.linspace(0.0, np.pi, points))
    gain_high = 1 / (1 - sm) if sm < 1 else math.inf
    return (
        ("modulus_margin", float(sm)),
        ("gain_low", float(1 / (1 + sm))),
        ("gain_high", float(gain_high)),
        ("phase_margin_deg_at_least", float(np.degrees(2 * np.arcsin(min(sm, 2.0) / 2)))),
    )


def dlqr(
    model: Model,
    q_eq: Sequence[float],
    Ts: float,
    delay: int = 0,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    u_max: float | None = None,
    catch: Sequence[float] | None = None,
    integral: Mapping[int, float] | None = None,
) -> ControllerLaw:
    """A discrete-time LQR for a loop sampled every ``Ts`` [s] with ``delay`` samples of input delay.

    The linearization at (q_eq, 0) is discretized with a zero-order hold (python-control ``c2d``) and,
    for a delay d ≥ 1, augmented with the d commands still on their way, z = (x̃, w_1 … w_d), w_1 the
    command of the last sample, w_d the one applied now: x̃_{k+1} = A_d x̃_k + B_d w_d, w_1' = u_k,
    w_j' = w_{j−1}. ``control.dlqr`` on that model gives u = g1(r) − K_x x̃ − K_w (w − u_eq); the
    law's controller state c is the delay line w (m·d entries), and c_next = c + dt·(shifted − c)/Ts, i.e.
    exactly the shifted line when stepped at its design rate dt = Ts (the firmware API's case). The
    closed loop of the augmented model is asymptotically stable: every eigenvalue of A_z − B_z K lies
    inside the unit circle (its spectral radius is in the settings, with the SISO margins).

    Q: (2n) state weights [diag, per state]; the delay line is weighted 1e-6; R: (m, m).
    catch: (2n) the largest |x̃| per state [rad, m, rad/s, m/s] the controller must catch without saturating;
    with ``u_max``, R is scaled by the smallest factor ρ ≥ 1 (to 1 %) for which max |K_x x̃| over the corners
    of that box is ≤ u_max (a larger R asks for less torque); ρ is in the description.
    integral: {coordinate index: weight}: integral action on those coordinates' errors, ζ_{k+1} = ζ_k + Ts·x̃_i
    (controller states ``integral_<q>`` after the delay line, weighted so in Q), u −= K_ζ ζ: it removes the
    steady offset a constant disturbance (Coulomb friction, a torque bias) leaves.
    """
    _check_equilibrium(model, q_eq)
    A, B, u_eq = linearization(model, q_eq)
    n2, m = A.shape[0], B.shape[1]
    integrated = sorted((integral or {}).items())
    Az, Bz = _augmented(A, B, Ts, delay, integrated)
    Qz = _weights(n2, m, delay, Q, integrated)
    R0 = np.eye(m) if R is None else np.asarray(R, float)
    rho = _catch_scale(Az, Bz, Qz, R0, q_eq, catch, u_max) if catch is not None and u_max is not None else 1.0
    K, S = _riccati(Az, Bz, Qz, rho * R0, q_eq)
    radius = float(np.max(np.abs(np.linalg.eigvals(Az - Bz @ K))))
    if not radius < 1:
        raise ModelError(
            f"the discrete LQR closed loop is not stable (spectral radius {radius:.6f}) with R × {rho:.3g}",
            field="r_weight",
            hint="weights this extreme are beyond the Riccati solver: a smaller catch box or a larger u_max",
        )
    settings = DiscreteLQRSettings(
        tuple(float(v) for v in q_eq),
        Ts,
        delay,
        radius,
        _discrete_margins(Az, Bz, K),
        rho,
        tuple(tuple(float(v) for v in row) for row in S[:n2, :n2]),
        tuple(index for index, _ in integrated),
    )
    return _discrete_law(model, q_eq, K, u_eq, settings, u_max)


def _augmented(
    A: np.ndarray, B: np.ndarray, Ts: float, delay: int, integrated: list[tuple[int, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """The ZOH discretization of (A, B) at Ts with its delay line of ``delay`` commands and the integrators of
    the ``integrated`` coordinates: z = (x̃, w_1 … w_d, ζ)."""
    import control

    n2, m = A.shape[0], B.shape[1]
    sysd = control.c2d(control.ss(A, B, np.eye(n2), np.zeros((n2, m))), Ts, method="zoh")
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    nz = n2 + m * delay
    Az, Bz = np.zeros((nz, nz)), np.zeros((nz, m))
    Az[:n2, :n2] = Ad
    if delay:
        Az[:n2, n2 + m * (delay - 1) :] = Bd  # the oldest command is the one applied
        Bz[n2 : n2 + m] = np.eye(m)
        for j in range(1, delay):
            Az[n2 + m * j : n2 + m * (j + 1), n2 + m * (j - 1) : n2 + m * j] = np.eye(m)
    else:
        Bz = Bd
    if integrated:
        base = nz
        Az = np.pad(Az, ((0, len(integrated)), (0, len(integrated))))
        Bz = np.pad(Bz, ((0, len(integrated)), (0, 0)))
        for j, (index, _) in enumerate(integrated):
            Az[base + j, index] = Ts
            Az[base + j, base + j] = 1.0
    return Az, Bz


def _riccati(
    Az: np.ndarray, Bz: np.ndarray, Qz: np.ndarray, R: np.ndarray, q_eq: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """python-control's discrete LQR: the gain K and the cost-to-go S (ModelError if the pair is not stabilizable)."""
    import control

    try:
        K, S, _ = control.dlqr(Az, Bz, Qz, R)
    except Exception as err:  # python-control raises several types for a non-stabilizable pair
        raise ModelError(
            f"discrete LQR design failed at this equilibrium: {err}",
            field="q_eq",
            value=list(q_eq),
            hint="check `underact verify` controllability and the sample rate",
        ) from err
    return np.asarray(K, float), np.asarray(S, float)


RHO_CAP = 1e6  # the largest factor on R the catch search tries


def _least_catch_peak(
    Az: np.ndarray, Bz: np.ndarray, Qz: np.ndarray, R0: np.ndarray, q_eq: Sequence[float], catch: Sequence[float]
) -> float:
    """max |K_x x̃| over the catch box's corners at the largest R the search tries (R0 × the last power of 4 below
    RHO_CAP, times 2): the least peak any R the search can reach gives (a larger R asks for less torque)."""
    rho = 2.0
    while rho * 4 <= RHO_CAP:
        rho *= 4
    return _catch_peak(Az, Bz, Qz, R0, q_eq, catch)(rho)


def _catch_peak(
    Az: np.ndarray, Bz: np.ndarray, Qz: np.ndarray, R0: np.ndarray, q_eq: Sequence[float], catch: Sequence[float]
) -> Callable[[float], float]:
    """ρ -> max |K_x x̃| over the catch box's corners for the DLQR with R = ρ R0."""
    n2 = len(catch)
    corners = np.array(np.meshgrid(*[[-c, c] for c in catch])).reshape(n2, -1)
    return lambda rho: float(np.max(np.abs(_riccati(Az, Bz, Qz, rho * R0, q_eq)[0][:, :n2] @ corners)))


def catchable_scale(
    model: Model,
    q_eq: Sequence[float],
    Ts: float,
    delay: int,
    Q: np.ndarray | None,
    R: np.ndarray | None,
    u_max: float,
    catch: Sequence[float],
    integral: Mapping[int, float] | None = None,
) -> float:
    """The largest s for which :func:`dlqr` can catch the box s × ``catch`` inside ``u_max`` (the peak over the
    corners is linear in the box's scale): u_max / the least peak. Below 1 the box itself is refused."""
    A, B, _ = linearization(model, q_eq)
    integrated = sorted((integral or {}).items())
    Az, Bz = _augmented(A, B, Ts, delay, integrated)
    Qz = _weights(A.shape[0], B.shape[1], delay, Q, integrated)
    R0 = np.eye(B.shape[1]) if R is None else np.asarray(R, float)
    return u_max / _least_catch_peak(Az, Bz, Qz, R0, q_eq, catch)


def _weights(n2: int, m: int, delay: int, Q: np.ndarray | None, integrated: Sequence[tuple[int, float]]) -> np.ndarray:
    """Qz of the augmented model: the state weights, 1e-6 on the delay line, the integrators' weights."""
    return np.diag(
        np.concatenate(
            [
                np.diag(np.eye(n2) if Q is None else np.asarray(Q, float)),
                np.full(m * delay, 1e-6),
                [float(weight) for _, weight in integrated],
            ]
        )
    )


def _catch_scale(
    Az: np.ndarray,
    Bz: np.ndarray,
    Qz: np.ndarray,
    R0: np.ndarray,
    q_eq: Sequence[float],
    catch: Sequence[float],
    u_max: float,
) -> float:
    """The least ρ ≥ 1 (to 1 %) for which R = ρ R0 keeps max |K_x x̃| over the corners of the catch box ≤ u_max."""
    peak = _catch_peak(Az, Bz, Qz, R0, q_eq, catch)

    if peak(1.0) <= u_max:
        return 1.0
    low, high = 1.0, 2.0
    while peak(high) > u_max:
        if high * 4 > RHO_CAP:
            raise ModelError(
                f"no R keeps the catch inside the torque limit u_max = {u_max:g}: the least peak |K x̃| "
                f"over the box is {peak(high):.3g} (R × {high:.3g}; the unstable modes need it)",
                field="catch",
                value=list(catch),
                hint="a smaller catch box or a larger u_max",
            )
        low, high = high, high * 4
    while high / low > 1.01:
        mid = math.sqrt(low * high)
        low, high = (mid, high) if peak(mid) > u_max else (low, mid)
    return high


def _discrete_law(
    model: Model,
    q_eq: Sequence[float],
    K: np.ndarray,
    u_eq: np.ndarray,
    settings: DiscreteLQRSettings,
    u_max: float | None,
) -> ControllerLaw:
    """The law u = g1(r) − K_x x̃ − K_w (w − u_eq) − K_ζ ζ with its delay line w and integrators ζ as state."""
    Ts, delay = settings.Ts, settings.delay
    integrated = list(settings.integral)
    n2, m = 2 * model.n, K.shape[0]
    x, r, Ks, u_x = _state_feedback(model, q_eq)
    gains = {str(Ks[i][j]): float(K[i, j]) for i in range(m) for j in range(n2)}
    w = [sp.Symbol(f"w_{j + 1}_{i + 1}") for j in range(delay) for i in range(m)]  # command j samples ago, input i
    Kw = [[sp.Symbol(f"Kw_{i + 1}_{j + 1}") for j in range(m * delay)] for i in range(m)]
    gains.update({str(Kw[i][j]): float(K[i, n2 + j]) for i in range(m) for j in range(m * delay)})
    u = sp.Matrix([u_x[i] - sum(Kw[i][j] * (w[j] - float(u_eq[j % m])) for j in range(m * delay)) for i in range(m)])
    zeta = [sp.Symbol(f"integral_{model.coordinates[index]}") for index in integrated]
    Kz: list[list[sp.Symbol]] = []
    if zeta:
        Kz = [[sp.Symbol(f"Kz_{i + 1}_{j + 1}") for j in range(len(zeta))] for i in range(m)]
        gains.update({str(Kz[i][j]): float(K[i, n2 + m * delay + j]) for i in range(m) for j in range(len(zeta))})
        u = sp.Matrix([u[i] - sum(Kz[i][j] * zeta[j] for j in range(len(zeta))) for i in range(m)])
    shifted = list(u) + w[: m * (delay - 1)]  # the line records the whole command
    rates = [(new - old) / exact(Ts) for new, old in zip(shifted, w)]
    x_err = state_error(model, r)
    rates += [x_err[index] for index in integrated]
    dc = sp.Matrix(rates) if rates else sp.zeros(0, 1)
    return ControllerLaw(
        name="dlqr",
        family=ControllerFamily.DLQR,
        model=model,
        x=x,
        r=r,
        c=w + zeta,
        k=[s for row in Ks + Kw + Kz for s in row],
        u=u,
        dc=dc,
        gains=gains,
        c0={**{str(s): float(u_eq[j % m]) for j, s in enumerate(w)}, **{str(z): 0.0 for z in zeta}},
        u_max=u_max,
        settings=settings,
        reference=tuple(float(v) for v in q_eq),
        description=(
            f"discrete LQR at q = {list(q_eq)} for Ts = {Ts:g} s and {delay} sample(s) of delay (python-control "
            f"c2d + dlqr, R × {settings.r_scale:.3g}; closed-loop spectral radius {settings.spectral_radius:.4f})"
        ),
    )
