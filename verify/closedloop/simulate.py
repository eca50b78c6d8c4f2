"""Closed-loop simulation: a converged continuous-time mode and a firmware-rate (ZOH) mode.

Continuous: scipy's stiff adaptive solvers (Radau by default) on y = (x, c), with the
supervisor's mode switches located as solver events; a convergence check reruns at a
tolerance ``convergence_factor`` times tighter and reports how far the trajectory moved.
ZOH: the controller is evaluated every Ts (its state advanced by an Euler step, clamped),
the plant integrated with fixed-step RK4 substeps in between — what firmware does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import scipy.integrate

from underact.derive.controllers.law import ControllerLaw
from underact.derive.controllers.supervisor import BALANCE, SWING, Supervisor
from underact.derive.errors import SimulationError
from underact.derive.numeric import PlantFunctions, Vector, scalar_function

MAX_FRICTION_EVENTS = 20_000  # stick/slip transitions before a run is called chattering
DIVERGED_SPEED = 1e3  # [rad/s or m/s]: a continuous run stops here and reports where it diverged


class CompiledLaw:
    """A ControllerLaw evaluated numerically for fixed gains and set point."""

    def __init__(self, law: ControllerLaw, set_point: Vector, gains: dict[str, float] | None = None) -> None:
        self.law = law
        args = list(law.x) + list(law.r) + list(law.c) + list(law.k)
        self._u = scalar_function(args, list(law.u))
        self._dc = scalar_function(args, list(law.dc)) if law.c else None
        self._out = scalar_function(args, list(law.outputs.values())) if law.outputs else None
        self._surf = scalar_function(args, list(law.surfaces)) if law.surfaces else None
        self.output_names = list(law.outputs)
        self.fixed = list(map(float, set_point))
        self.k = law.gain_vector(gains)
        self.nc = len(law.c)
        self.u_max = law.u_max
        self.clamps = law.clamps

    def torque(self, x: Vector, c: Vector) -> np.ndarray:
        u = np.array(self._u(*x, *self.fixed, *c, *self.k), dtype=float)
        if self.u_max is not None:
            u = np.clip(u, -self.u_max, self.u_max)
        return u

    def state_rate(self, x: Vector, c: Vector, continuous: bool = False) -> np.ndarray:
        """c'; a clamped state does not move further out (in continuous time, states whose
        law saturates its use of them run on smoothly instead, see Clamp.saturating_use)."""
        if not self._dc:
            return np.zeros(0)
        dc = np.array(self._dc(*x, *self.fixed, *c, *self.k), dtype=float)
        for cl in self.clamps:
            if continuous and cl.saturating_use:
                continue
            if cl.lo is not None and c[cl.index] <= cl.lo and dc[cl.index] < 0:
                dc[cl.index] = 0.0
            if cl.hi is not None and c[cl.index] >= cl.hi and dc[cl.index] > 0:
                dc[cl.index] = 0.0
        return dc

    def clamp(self, c: np.ndarray) -> np.ndarray:
        c = np.array(c, dtype=float)
        for cl in self.clamps:
            lo = -math.inf if cl.lo is None else cl.lo
            hi = math.inf if cl.hi is None else cl.hi
            c[cl.index] = min(max(c[cl.index], lo), hi)
        return c

    def surfaces(self, x: Vector, c: Vector) -> list[float]:
        return list(self._surf(*x, *self.fixed, *c, *self.k)) if self._surf else []

    def outputs(self, x: Vector, c: Vector) -> list[float]:
        return list(self._out(*x, *self.fixed, *c, *self.k)) if self._out else []


@dataclass
class ClosedLoop:
    """A plant, a (balancing) controller, optionally a swing-up controller and a supervisor."""

    plant: PlantFunctions
    balance: CompiledLaw
    swing: CompiledLaw | None = None
    supervisor: Supervisor | None = None

    def torque(self, x: np.ndarray, c: np.ndarray, mode: int) -> np.ndarray:
        if mode == SWING and self.swing is not None:
            return self.swing.torque(x, [])
        return self.balance.torque(x, c)

    def rhs(
        self,
        y: np.ndarray,
        mode: int,
        stuck: frozenset[int] = frozenset(),
        direction: Mapping[int, float] | None = None,
    ) -> np.ndarray:
        """(x', c') at y = (x, c); stuck: joints held by static friction; direction: Coulomb slip directions."""
        n2 = 2 * self.plant.n
        x, c = y[:n2], y[n2:]
        u = self.torque(x, c, mode)
        dc = self.balance.state_rate(x, c, continuous=True) if mode == BALANCE else np.zeros_like(c)
        return np.concatenate([self.plant.xdot(x, u, stuck, direction), dc])

    def slip_directions(self, y: np.ndarray, mode: int, stuck: frozenset[int]) -> dict[int, float]:
        """The direction each moving Coulomb joint slips in: sign q'_i, or at rest the way it is pushed (sign λ_i)."""
        n = self.plant.n
        out = {}
        for i in (int(k) for k in np.flatnonzero(self.plant.coulomb > 0)):
            if i in stuck:
                continue
            v = float(y[n + i])
            out[i] = float(np.sign(v)) if v != 0 else float(np.sign(self.holding_force(y, mode, stuck, i)))
        return out

    def holding_force(self, y: np.ndarray, mode: int, stuck: frozenset[int], joint: int) -> float:
        """The friction that holds ``joint`` at rest at y, the ``stuck`` ones held too [N·m or N]."""
        n2 = 2 * self.plant.n
        x, c = y[:n2], y[n2:]
        locked = stuck | {joint}
        _, lam = self.plant.holding_forces(x, self.torque(x, c, mode), locked)
        return float(lam[sorted(locked).index(joint)])

    def initial_mode(self, x0: Vector) -> int:
        if self.supervisor is None or self.swing is None:
            return BALANCE
        return self.supervisor.next_mode(SWING, x0[self.supervisor.passive_index])


@dataclass
class SolverConfig:
    method: str = "Radau"
    rtol: float = 1e-8
    atol: float = 1e-10
    max_step: float = 0.01
    output_dt: float = 1e-3
    convergence_factor: float = 100.0


@dataclass
class Trajectory:
    """t: (N,); x: (N, 2n); c: (N, nc); u: (N, m); mode: (N,); outputs: name -> (N,)."""

    t: np.ndarray
    x: np.ndarray
    c: np.ndarray
    u: np.ndarray
    mode: np.ndarray
    outputs: dict[str, np.ndarray]
    seconds: float
    steps: int
    switches: list[float] = field(default_factory=list)
    diverged_at: float | None = None  # runs stop when the state leaves the finite range (|q'| > DIVERGED_SPEED)


def _fill(
    loop: ClosedLoop, t: np.ndarray, Y: np.ndarray, modes: np.ndarray, seconds: float, steps: int, switches: list[float]
) -> Trajectory:
    n2 = 2 * loop.plant.n
    X = Y[:, :n2]
    C = np.array([loop.balance.clamp(c) for c in Y[:, n2:]]) if Y.shape[1] > n2 else Y[:, n2:]
    U = np.array([loop.torque(x, c, int(m)) for x, c, m in zip(X, C, modes)])
    names = loop.balance.output_names
    outs = np.array([loop.balance.outputs(x, c) for x, c in zip(X, C)]) if names else np.zeros((len(t), 0))
    return Trajectory(
        t, X, C, U, modes.astype(int), {n: outs[:, k] for k, n in enumerate(names)}, seconds, steps, switches
    )


def simulate(
    loop: ClosedLoop, x0: Vector, c0: Vector, t_final: float, cfg: SolverConfig = SolverConfig()
) -> Trajectory:
    """Continuous-time closed loop with the supervisor's switches as solver events."""
    t0 = time.perf_counter()
    y = np.concatenate([np.asarray(x0, float), np.asarray(c0, float)])
    mode = loop.initial_mode(x0)
    grid = np.arange(0.0, t_final + cfg.output_dt / 2, cfg.output_dt)
    ts, ys, ms = [], [], []
    t = 0.0
    steps = 0
    switches: list[float] = []
    sup = loop.supervisor
    stuck: frozenset[int] = frozenset()  # joints held by static friction
    friction_changes = 0
    diverged: float | None = None
    while t < t_final - 1e-12:
        if friction_changes > MAX_FRICTION_EVENTS:
            raise SimulationError(
                f"more than {MAX_FRICTION_EVENTS} stick/slip transitions by t = {t:.6g} s: the loop chatters on "
                "Coulomb friction; simulate it at the firmware rate (mode zoh) or with less friction"
            )
        law_now = loop.swing if (mode == SWING and loop.swing is not None) else loop.balance
        events, friction_events, first_friction = _events(loop, mode, stuck, law_now)
        direction = loop.slip_directions(y, mode, stuck)
        seg = grid[(grid >= t - 1e-12) & (grid <= t_final + 1e-12)]
        sol = scipy.integrate.solve_ivp(
            lambda _t, yy, mode=mode, stuck=stuck, direction=direction: loop.rhs(yy, mode, stuck, direction),
            (t, t_final),
            y,
            method=cfg.method,
            rtol=cfg.rtol,
            atol=cfg.atol,
            max_step=cfg.max_step,
            events=events or None,
            dense_output=True,
        )
        if sol.status < 0:
            raise SimulationError(
                f"integration failed at t = {sol.t[-1]:.6g}: {sol.message} (a law that switches on a surface "
                "faster than the solver can follow, e.g. an AVSC with exact sgn: try its boundary-layer variant)"
            )
        steps += int(sol.t.size)
        t_end = float(sol.t[-1])
        inside = seg[seg <= t_end + 1e-12]
        if inside.size:
            ts.append(inside)
            ys.append(sol.sol(inside).T)
            ms.append(np.full(inside.size, mode))
        y = sol.y[:, -1].copy()
        t = t_end
        if sol.status == 1 and sol.t_events[-1].size:  # the state ran away: stop, say where
            diverged = t
            break
        if sol.status == 1:  # an event: a supervisor switch, or a switching surface of the law
            fired = [k for k, te in enumerate(sol.t_events) if te.size]
            friction = [friction_events[k - first_friction] for k in fired if k >= first_friction]
            if sup is not None and loop.swing is not None and 0 in fired:
                mode = BALANCE if mode == SWING else SWING
                switches.append(t)
            else:
                y, t, stuck = _past_surface(loop, y, t, mode, stuck, direction, friction)
                friction_changes += 1 if friction else 0
            grid = grid[grid > t + 1e-12]
    if not ts:  # diverged before the first output time
        ts, ys, ms = [np.array([t])], [y[None, :]], [np.array([mode])]
    T = np.concatenate(ts)
    Y = np.vstack(ys)
    M = np.concatenate(ms)
    _, keep = np.unique(T, return_index=True)
    tr = _fill(loop, T[keep], Y[keep], M[keep], time.perf_counter() - t0, steps, switches)
    tr.diverged_at = diverged
    return tr


def _events(
    loop: ClosedLoop, mode: int, stuck: frozenset[int], law_now: CompiledLaw
) -> tuple[list[Callable[..., float]], list[tuple[int, bool]], int]:
    """The solver's terminal events for one segment, in this order: the supervisor's switch (if any), the law's
    switching surfaces, the friction events (a stuck joint breaking away, a sliding one coming to rest), and
    the runaway last. Returns them, which joint each friction event is (joint, stuck now), and where those begin."""
    n = loop.plant.n
    n2 = 2 * n
    sup = loop.supervisor
    events: list[Callable[..., float]] = []

    def runaway(_t: float, yy: np.ndarray, n: int = n) -> float:
        return float(np.max(np.abs(yy[n : 2 * n]))) - DIVERGED_SPEED

    runaway.terminal = True  # type: ignore[attr-defined]
    if sup is not None and loop.swing is not None:
        limit = sup.threshold + (sup.hysteresis if mode == BALANCE else 0.0)

        def ev(_t: float, yy: np.ndarray, limit: float = limit) -> float:
            return sup.distance(yy[sup.passive_index]) - limit

        ev.terminal = True  # type: ignore[attr-defined]
        ev.direction = 1.0 if mode == BALANCE else -1.0  # type: ignore[attr-defined]
        events.append(ev)
    friction_events: list[tuple[int, bool]] = []  # (joint, stuck now): which event is which
    for i in (int(k) for k in np.flatnonzero(loop.plant.coulomb > 0)):
        if i in stuck:
            # static friction runs out: |λ_i| reaches c_i, the joint breaks away
            def brk(_t: float, yy: np.ndarray, i: int = i, mode: int = mode, st: frozenset[int] = stuck) -> float:
                return abs(loop.holding_force(yy, mode, st, i)) - float(loop.plant.coulomb[i])

            brk.terminal = True  # type: ignore[attr-defined]
            brk.direction = 1.0  # type: ignore[attr-defined]
            events.append(brk)
        else:
            # the velocity reaches 0: the joint sticks or reverses
            def rest(_t: float, yy: np.ndarray, at: int = n + i) -> float:
                return float(yy[at])

            rest.terminal = True  # type: ignore[attr-defined]
            events.append(rest)
        friction_events.append((i, i in stuck))
    first_friction = len(events) - len(friction_events)
    events.append(runaway)  # last
    for j in range(len(law_now.law.surfaces)):
        # the law switches on this surface: stop there and restart, so that no step straddles it
        def sv(_t: float, yy: np.ndarray, j: int = j, law_now: CompiledLaw = law_now, n2: int = n2) -> float:
            return law_now.surfaces(yy[:n2], yy[n2:] if law_now.nc else [])[j]

        sv.terminal = True  # type: ignore[attr-defined]
        events.insert(first_friction, sv)
        first_friction += 1
    return events, friction_events, first_friction


def _past_surface(
    loop: ClosedLoop,
    y: np.ndarray,
    t: float,
    mode: int,
    stuck: frozenset[int],
    direction: Mapping[int, float],
    friction: list[tuple[int, bool]],
) -> tuple[np.ndarray, float, frozenset[int]]:
    """The state 1e-9 s past a switching surface (one explicit Euler step, so that the new branch applies) or a
    friction event (the joints that stick or break away updated first; a stuck joint stays at rest)."""
    n = loop.plant.n
    if friction:
        for joint, was_stuck in friction:
            y[n + joint] = 0.0
            if was_stuck:
                stuck = stuck - {joint}
            elif abs(loop.holding_force(y, mode, stuck, joint)) <= loop.plant.coulomb[joint]:
                stuck = stuck | {joint}
        # leave the surface (breakaway or reversal; a stuck joint stays)
        return y + 1e-9 * loop.rhs(y, mode, stuck, loop.slip_directions(y, mode, stuck)), t + 1e-9, stuck
    return y + 1e-9 * loop.rhs(y, mode, stuck, direction), t + 1e-9, stuck


def simulate_zoh(
    loop: ClosedLoop, x0: Vector, c0: Vector, t_final: float, Ts: float = 1e-3, substeps: int = 4
) -> Trajectory:
    """Firmware-rate loop: controller every Ts (Euler state update, clamped), plant RK4 in between."""
    t0 = time.perf_counter()
    n2 = 2 * loop.plant.n
    x = np.asarray(x0, float).copy()
    c = np.asarray(c0, float).copy()
    mode = loop.initial_mode(x0)
    N = round(t_final / Ts)
    h = Ts / substeps
    T = np.arange(N + 1) * Ts
    Y = np.zeros((N + 1, n2 + c.size))
    M = np.zeros(N + 1)
    switches: list[float] = []
    sup = loop.supervisor
    for k in range(N + 1):
        if sup is not None and loop.swing is not None:
            new = sup.next_mode(mode, x[sup.passive_index])
            if new != mode:
                switches.append(k * Ts)
                mode = new
        Y[k, :n2], Y[k, n2:], M[k] = x, c, mode
        if k == N:
            break
        u = loop.torque(x, c, mode)
        if mode == BALANCE and c.size:
            c = loop.balance.clamp(c + Ts * loop.balance.state_rate(x, c))
        try:
            with np.errstate(all="ignore"):
                for _ in range(substeps):
                    k1 = loop.plant.xdot(x, u)
                    k2 = loop.plant.xdot(x + h / 2 * k1, u)
                    k3 = loop.plant.xdot(x + h / 2 * k2, u)
                    k4 = loop.plant.xdot(x + h * k3, u)
                    x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        except (ValueError, OverflowError, ZeroDivisionError):  # math.cos(inf) inside a stage: the loop diverged
            x = np.full_like(x, np.inf)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e6 or not np.all(np.isfinite(c)):
            tr = _fill(loop, T[: k + 1], Y[: k + 1], M[: k + 1], time.perf_counter() - t0, (k + 1) * substeps, switches)
            tr.diverged_at = float((k + 1) * Ts)
            return tr
    return _fill(loop, T, Y, M, time.perf_counter() - t0, N * substeps, switches)


@dataclass
class Convergence:
    converged: bool
    max_angle_change: float  # rad, over all coordinates and times
    max_state_change: float  # relative, controller states
    tolerance: float
    reference: str


def convergence_check(coarse: Trajectory, fine: Trajectory, n: int, tolerance: float = 1e-3) -> Convergence:
    """Compare two runs on their common grid: did the trajectory move by more than ``tolerance``?"""
    T = np.intersect1d(np.round(coarse.t, 9), np.round(fine.t, 9))
    ia = np.searchsorted(np.round(coarse.t, 9), T)
    ib = np.searchsorted(np.round(fine.t, 9), T)
    dq = float(np.max(np.abs(coarse.x[ia, :n] - fine.x[ib, :n]))) if T.size else math.inf
    if coarse.c.shape[1]:
        scale = np.maximum(np.max(np.abs(fine.c), axis=0), 1e-12)
        dc = float(np.max(np.abs(coarse.c[ia] - fine.c[ib]) / scale))
    else:
        dc = 0.0
    return Convergence(
        dq <= tolerance and dc <= 10 * tolerance,
        dq,
        dc,
        tolerance,
        "rerun with tolerances divided by the convergence factor",
    )
