"""The symbolic controller-law container and the switching functions."""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeAlias

import sympy as sp

from underact.derive.model import Model

if TYPE_CHECKING:
    from underact.derive.codegen.manifest import RequestEntry
    from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis


class ControllerFamily(enum.Enum):
    """What a law computes; consumers (references, validation, plots) dispatch on it, never on a name."""

    AVSC = "avsc"  # adaptive variable structure control (2.11)–(2.16)
    LQR = "lqr"  # u = u_eq − K x̃ at an equilibrium
    BANG_BANG = "bangbang"  # the paper's swing-up (4.4)
    ENERGY = "energy"  # Åström–Furuta energy swing-up
    PFL = "pfl"  # Spong's collocated partial feedback linearization
    DLQR = "dlqr"  # u = u_eq − K z at the sample rate, z = (x̃, the commands still in the delay line)
    HYBRID = "hybrid"  # swing-up, latched catch on the cost-to-go, DLQR balance, brake (one law, mode in c)
    ASMC = "asmc"  # adaptive sliding mode on a surface from the linearization (derive.controllers.asmc)


class Switching(str, enum.Enum):
    """How sgn(s) is realized: exactly, or in a boundary layer of width ε."""

    SIGN = "sign"  # sgn(s), sgn(0) = 0 (2.13)
    SAT = "sat"  # sat(s/ε) = clip(s/ε, −1, 1)
    TANH = "tanh"  # tanh(s/ε)


def switch(s: sp.Expr, kind: Switching, eps: sp.Expr) -> sp.Expr:
    """sgn(s) or its boundary-layer substitute."""
    if kind is Switching.SIGN:
        return sp.sign(s)
    if kind is Switching.SAT:
        return sp.Max(-1, sp.Min(1, s / eps))
    return sp.tanh(s / eps)


@dataclass(frozen=True)
class Clamp:
    """Keep controller state ``index`` within [lo, hi] (None: unbounded side).

    saturating_use: the law itself only reads max(c, lo)/min(c, hi), so a continuous-time
    integrator may let the raw state run past the bound (smooth), while discrete steps clamp.
    """

    index: int
    lo: float | None
    hi: float | None
    saturating_use: bool = False


@dataclass(frozen=True)
class AVSCSettings:
    """The choices an AVSC law was built with (see :class:`~underact.derive.controllers.avsc.AVSCOptions`).

    basis: the bounding functions' form; epsilon: boundary-layer width (1 for exact sgn); deltas, sigmas: how
    many estimates δ̂ (of the actuated rows' bound) and σ̂ (the passive rows') the law's state begins with.
    """

    options: AVSCOptions
    basis: BoundingBasis
    deltas: int = 0  # the controller states δ̂_1… (first), then σ̂_1… (sigmas of them), then z
    sigmas: int = 0

    @property
    def epsilon(self) -> float:
        return self.options.epsilon if self.options.switching is not Switching.SIGN else 1.0


@dataclass(frozen=True)
class LQRSettings:
    """q_eq: the equilibrium the LQR was designed at [rad or m], shape (n,)."""

    q_eq: tuple[float, ...]


@dataclass(frozen=True)
class DiscreteLQRSettings:
    """q_eq [rad or m], shape (n,); Ts: the sample time it was designed for [s]; delay: samples between a
    command and its application; margins: of the loop broken at the plant input (SISO), or empty."""

    q_eq: tuple[float, ...]
    Ts: float
    delay: int
    spectral_radius: float
    margins: tuple[tuple[str, float], ...] = ()
    r_scale: float = 1.0  # the factor R was scaled by to keep a catch box inside the torque limit
    # S_xx: the plant-state block of the Riccati solution, (2n, 2n); x̃ᵀ S_xx x̃ is the cost-to-go from x̃ [per step]
    cost_to_go: tuple[tuple[float, ...], ...] = ()
    integral: tuple[int, ...] = ()  # coordinates with integral action (states integral_<q> after the delay line)


class EnergyShaping(str, enum.Enum):
    """Which energy the hybrid swing-up pumps, and through what (derive.controllers.hybrid)."""

    TOTAL = "total"  # Ẽ = T + V − V(q_up) of the whole chain, through the torque: −k_E Ẽ q_a'
    PASSIVE = "passive"  # Ẽ_p = ½ h_pp q_p'² + V − V(q_up), through the actuated acceleration: +k_E Ẽ_p h_pa q_p'


@dataclass(frozen=True)
class SwingUpGains:
    """k_energy [N·m·s/(rad·J)]: the energy term's gain; kp [1/s²], kd [1/s]: the PFL
    posture loop of the actuated joint; k_brake [N·m·s/rad]: the brake; speed_limit ω_max [rad/s];
    kick, kick_speed: the breakaway kick that starts a passive joint held by stiction (kick = 0: none);
    dither [N·m or N], dither_period [samples, even]: the square wave added to the balance commands that keeps a
    passive joint's bearing sliding (dither = 0: none; derive.controllers.hybrid)."""

    k_energy: float = 5.0
    kp: float = 50.0
    kd: float = 5.0
    k_brake: float = 0.1
    speed_limit: float = 30.0
    brake_energy: float = 1.0  # [J]: after a failed catch, brake until Ẽ < −brake_energy
    energy_target: float = 0.0  # [J]: Ẽ = E − E(upright at rest) − energy_target; > 0 passes over the top slowly
    energy: EnergyShaping = EnergyShaping.TOTAL
    kick: float = 0.0  # [rad/s² or m/s²]: the breakaway kick's actuated acceleration, |q_p'| < kick_speed (0: none)
    kick_speed: float = 0.0  # [rad/s or m/s]: the passive speed under which the kick acts
    dither: float = 0.0  # [N·m or N]: the balance's square-wave amplitude on each actuated command (0: none)
    dither_period: float = 0.0  # [samples]: its period, an even number ≥ 4 of controller samples


@dataclass(frozen=True)
class HybridSettings:
    """balance: the discrete LQR's settings (Ts, delay, S_xx, margins); upright: q_up [rad or m], (n,);
    rho_sat: the saturation-free level of x̃ᵀ S_xx x̃; rho_catch, rho_release: the catch and release levels;
    tight: the stiffer discrete LQR that takes over inside its own saturation-free level (None: none; its gains
    are named ``tight_K_…`` in the law, its levels ``rho_tight``, ``rho_tight_release``)."""

    balance: DiscreteLQRSettings
    upright: tuple[float, ...]
    swing: SwingUpGains
    rho_sat: float
    rho_catch: float
    rho_release: float
    tight: DiscreteLQRSettings | None = None


@dataclass(frozen=True)
class ASMCSettings:
    """q_eq [rad or m] (n,); surface: c (2n) of s = c·x̃, cB = 1; poles: the 2n − 1 eigenvalues of the motion on
    s = 0 [1/s]; sigma_star: the bound of the relative input-gain error the law was built with; pole_scale: the
    factor κ on the LQR's poles that gave ``poles``."""

    q_eq: tuple[float, ...]
    surface: tuple[float, ...]
    poles: tuple[complex, ...]
    sigma_star: float
    pole_scale: float = 1.0


@dataclass(frozen=True)
class VelocityEstimate:
    """Velocities estimated in the controller from the angles: a first-order low-pass of the finite
    differences, cutoff_hz [Hz], stepped every Ts [s] (derive.controllers.estimator)."""

    cutoff_hz: float
    Ts: float


@dataclass(frozen=True)
class StateObserver:
    """The whole state estimated in the controller from the angles and its own commands: a steady-state
    Kalman filter on the linearization at the set point (derive.controllers.estimator), stepped every Ts [s].

    Ts [s]; delay: samples between a command and its application; q_eq [rad or m] (n,) and u_eq (m,): the
    equilibrium it linearizes at; Ad (2n, 2n), Bd (2n, m): the zero-order-hold model of x̃ = (e, q') per
    sample; gain M (2n, n): x̂ = x̂⁻ + M (y − x̂⁻_q); measurement_noise [rad or m]: the angles' standard
    deviation it assumes; process_torque [N·m or N]: the standard deviation of the unmodelled generalized
    force per joint; poles: the eigenvalues of its error dynamics (I − M C) Ad, inside the unit circle."""

    Ts: float
    delay: int
    q_eq: tuple[float, ...]
    u_eq: tuple[float, ...]
    Ad: tuple[tuple[float, ...], ...]
    Bd: tuple[tuple[float, ...], ...]
    gain: tuple[tuple[float, ...], ...]
    measurement_noise: float
    process_torque: float
    poles: tuple[complex, ...]


@dataclass(frozen=True)
class NoSettings:
    """A law whose behaviour is fixed by its gains alone."""


LawSettings: TypeAlias = AVSCSettings | LQRSettings | DiscreteLQRSettings | HybridSettings | ASMCSettings | NoSettings


def default_reference(model: Model) -> tuple[float, ...]:
    """The set point a law runs to unless told otherwise: the model's first named set point, else q = 0."""
    point = next(iter(model.set_points.values()), None)
    return tuple(float(point[str(q)]) for q in model.coordinates) if point else (0.0,) * model.n


@dataclass(frozen=True)
class ControllerRequest:
    """What a command asks of a model's controllers (``--controller``, ``--set-point``, ``--setting``), recorded
    on the laws it gives so that a generated folder can be judged again from its manifest.

    controller: a name the model's profile emits (``avsc_bl``, ``lqr_hanging``) or a kind any model can ask for
    (lqr, avsc, …); set_point: a named set point of the model or ``q1=…,q2=…`` (numbers or number expressions);
    settings: keys of the family's controller table (the names a model file's ``[controllers.NAME]`` uses:
    ``r_weight``, ``gains = {k_s = …}``, …) as sorted (key, JSON value) pairs; non-empty: the law is built from
    that table (derive.controllers.tables) instead of the profile's recipe.
    """

    controller: str | None = None
    set_point: str | None = None
    settings: tuple[tuple[str, object], ...] = ()

    @property
    def empty(self) -> bool:
        return self.controller is None and self.set_point is None and not self.settings

    @property
    def table(self) -> dict[str, object]:
        """The settings as the table they extend (a fresh dict)."""
        return dict(self.settings)

    def as_dict(self) -> RequestEntry:
        out: RequestEntry = {"controller": self.controller, "set_point": self.set_point}
        if self.settings:
            out["settings"] = self.table
        return out


@dataclass
class ControllerLaw:
    """u = sat(u_raw(x, r, c, k)), c' = dc(x, r, c, k), c kept within ``clamps``.

    x: plant state symbols (q, q'), shape (2n,); r: reference symbols (set point q_d), (n,);
    c: controller state symbols, (nc,); k: gain symbols, (nk,) with ``gains`` their defaults;
    u: (m, 1) torque before saturation [N·m or N]; dc: (nc, 1); u_max: symmetric actuator
    limit (None: none); outputs: named extra expressions for logs (s1, s2, ξ, …).
    """

    name: str
    family: ControllerFamily
    model: Model
    x: list[sp.Symbol]
    r: list[sp.Symbol]
    c: list[sp.Symbol]
    k: list[sp.Symbol]
    u: sp.Matrix
    dc: sp.Matrix
    gains: dict[str, float]
    c0: dict[str, float]
    clamps: list[Clamp] = field(default_factory=list)
    u_max: float | None = None
    outputs: dict[str, sp.Expr] = field(default_factory=dict)
    description: str = ""
    surfaces: list[sp.Expr] = field(default_factory=list)  # the law switches where one changes sign
    settings: LawSettings = NoSettings()  # the law's choices, typed by family
    reference: tuple[float, ...] = ()  # default set point r [rad or m], shape (n,); () = default_reference(model)
    # set: the law reads estimated velocities (a filter) or an estimated state (an observer), not x's
    velocity_estimate: VelocityEstimate | StateObserver | None = None
    # what builds it again (None: a law of the model's profile, rebuilt by its name)
    request: ControllerRequest | None = None
    # the controller states that are adaptive estimates (δ̂, σ̂, …): what an estimates_converge claim watches
    adaptive_states: tuple[str, ...] = ()
    # controller states a comparison of two implementations starts from instead of c0 (a state away from the
    # law's kinks, e.g. the AVSC's ξ = z^((2n+1)/2n) off its root at 0, so the step's every term is exercised)
    exercised_c0: dict[str, float] = field(default_factory=dict)
    # controller states that live in a known interval [lo, hi) (a counter's phase): a comparison of two
    # implementations samples them uniformly there, so that every branch on them is exercised
    state_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.reference:
            self.reference = default_reference(self.model)

    def __repr__(self) -> str:
        limit = f", |u| ≤ {self.u_max:g}" if self.u_max is not None else ""
        return (
            f"ControllerLaw({self.name}: {self.family.value} on {self.model.name} at {list(self.reference)}, "
            f"{len(self.c)} states, {len(self.k)} gains{limit})"
        )

    @property
    def state_names(self) -> list[str]:
        return [str(s) for s in self.c]

    @property
    def gain_names(self) -> list[str]:
        return [str(s) for s in self.k]

    def gain_vector(self, overrides: dict[str, float] | None = None) -> list[float]:
        """Gains in the order of ``k``: the defaults, with ``overrides`` applied."""
        g = _override(self.gains, overrides, "gains", self.name)
        return [g[n] for n in self.gain_names]

    def initial_state(self, overrides: dict[str, float] | None = None) -> list[float]:
        """Controller state in the order of ``c``: the defaults, with ``overrides`` applied."""
        c = _override(self.c0, overrides, "controller_state", self.name)
        return [c[n] for n in self.state_names]

    def exercised_state(self) -> list[float]:
        """The controller state (nc,) comparisons of the generated C with a reference start from: ``c0`` with
        ``exercised_c0`` applied."""
        return self.initial_state(self.exercised_c0)


def _override(defaults: dict[str, float], overrides: dict[str, float] | None, what: str, law: str) -> dict[str, float]:
    from underact.derive.errors import ModelError

    out = dict(defaults)
    for key, v in (overrides or {}).items():
        if key not in out:
            raise ModelError(
                f"unknown entry of {what}",
                field=f"{what}.{key}",
                value=v,
                hint=f"{what} of {law}: {', '.join(out) or 'none'}",
            )
        out[key] = float(v)
    return out


def reference_symbols(model: Model) -> list[sp.Symbol]:
    """Set-point symbols ``<q>_d``."""
    return [sp.Symbol(f"{q}_d") for q in model.coordinates]


def norm(v: Sequence[sp.Expr]) -> sp.Expr:
    """‖v‖₂; |v| for a single entry (simpler code)."""
    if len(v) == 1:
        return sp.Abs(v[0])
    return sp.sqrt(sum((x**2 for x in v), sp.Integer(0)))
