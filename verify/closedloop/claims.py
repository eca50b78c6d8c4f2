"""Measuring the paper's claims on a simulated trajectory: each claim gives a value, pass/fail."""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.derive.errors import ModelError
from underact.verify.status import Status

if TYPE_CHECKING:  # scipy's integrators load only where a simulation runs
    from underact.verify.closedloop.schema import ClaimTable
    from underact.verify.closedloop.simulate import Trajectory
    from underact.verify.outputs import ClaimEntry


class ClaimKind(enum.StrEnum):
    """What a claim measures (``kind`` in a scenario's ``[[claims]]``)."""

    SETTLES = "settles"  # enters a band around a target within a time and stays
    CONVERGES = "converges"  # stays in a band over the final window
    ESTIMATES_CONVERGE = "estimates_converge"  # the adaptive estimates stop moving
    PEAK = "peak"  # a signal's maximum equals a value


DEFAULT_HOLD = 1.0  # [s] a settles claim passes only if the signal then stays in its band this long


@dataclass
class Verdict:
    """A claim, what was measured and its status (PASS or FAIL)."""

    claim: str
    kind: ClaimKind
    measured: dict[str, Any]
    status: Status
    converged: bool
    why: str = ""

    def as_dict(self) -> ClaimEntry:
        return {
            "claim": self.claim,
            "kind": self.kind,
            "measured": self.measured,
            "status": self.status,
            "converged": self.converged,
            "why": self.why,
        }


def _signal(tr: Trajectory, names: list[str], claim: ClaimTable) -> np.ndarray:
    name = claim.coordinate or claim.signal
    if name in names:
        y = tr.x[:, names.index(name)]
    elif name in tr.outputs:
        y = tr.outputs[name]
    else:
        raise ModelError(
            "claim names an unknown signal",
            field="coordinate",
            value=name,
            hint=f"signals: {', '.join(list(names) + list(tr.outputs))}",
        )
    return y


def _error(y: np.ndarray, target: float, wrap: bool) -> np.ndarray:
    d = y - target
    return np.arctan2(np.sin(d), np.cos(d)) if wrap else d


def checked_claim(claim: Mapping[str, Any] | ClaimTable) -> ClaimTable:
    """A ``[[claims]]`` entry as its schema's object (verify.closedloop.schema.ClaimTable), checked if given
    as parsed data."""
    from underact.verify.closedloop.schema import ClaimTable

    if isinstance(claim, ClaimTable):
        return claim
    from underact.derive.schema import validate

    return validate(ClaimTable, claim, "claim")


def measure(
    claim: Mapping[str, Any] | ClaimTable,
    tr: Trajectory,
    state_names: list[str],
    estimate_names: list[str],
    converged: bool,
) -> Verdict:
    """Evaluate one claim (kinds: settles, converges, estimates_converge, peak); its keys are its table's."""
    c = checked_claim(claim)
    kind, text, t = c.kind, c.text or c.kind.value, tr.t
    if kind in (ClaimKind.SETTLES, ClaimKind.CONVERGES):
        assert c.target is not None and c.band is not None  # the schema requires them
        e = np.abs(_error(_signal(tr, state_names, c), c.target, c.wrap))
    if kind is ClaimKind.SETTLES:
        assert c.within is not None
        outside = np.nonzero(e > c.band)[0]
        settle = 0.0 if outside.size == 0 else (math.inf if outside[-1] == t.size - 1 else float(t[outside[-1] + 1]))
        hold = c.hold if c.hold is not None else DEFAULT_HOLD
        held = float(t[-1]) - settle  # inside the band from settle to the end of the run
        ok = settle <= c.within and held >= hold
        m: dict[str, Any] = {
            "settling_time_s": settle,
            "final_error": float(e[-1]),
            "band": c.band,
            "within_s": c.within,
            "held_s": held if math.isfinite(held) else 0.0,
            "hold_s": hold,
        }
        if c.wrap:
            m["final_value_unwrapped"] = float(_signal(tr, state_names, c)[-1])
        return Verdict(text, kind, m, Status.PASS if ok else Status.FAIL, converged)
    if kind is ClaimKind.CONVERGES:
        w = t >= t[-1] - (c.window if c.window is not None else 2.0)
        m = {"final_error": float(e[-1]), "max_error_final_window": float(e[w].max()), "band": c.band}
        ok = m["max_error_final_window"] <= m["band"]
        return Verdict(text, kind, m, Status.PASS if ok else Status.FAIL, converged)
    if kind is ClaimKind.ESTIMATES_CONVERGE:
        assert c.rel_change is not None
        window = c.window if c.window is not None else 4.0
        i0 = int(np.searchsorted(t, t[-1] - window))
        rel: dict[str, float] = {}
        for k, name in enumerate(estimate_names):
            series = tr.c[:, k]
            scale = max(abs(series[-1]), 1e-12)
            rel[name] = float(abs(series[-1] - series[i0]) / scale)
        worst = max(rel, key=lambda s: rel[s]) if rel else ""
        ok = all(v <= c.rel_change for v in rel.values())
        m = {"relative_change_last_window": rel, "window_s": window, "worst": worst, "threshold": c.rel_change}
        return Verdict(text, kind, m, Status.PASS if ok else Status.FAIL, converged)
    if kind is ClaimKind.PEAK:
        assert c.value is not None and c.rel_tol is not None
        y = _signal(tr, state_names, c)
        k = int(np.argmax(y))
        ok = abs(y[k] - c.value) <= c.rel_tol * abs(c.value)
        m = {
            "max": float(y[k]),
            "at_s": float(t[k]),
            "initial": float(y[0]),
            "final": float(y[-1]),
            "expected": c.value,
            "rel_tol": c.rel_tol,
        }
        return Verdict(text, kind, m, Status.PASS if ok else Status.FAIL, converged)
    raise AssertionError(kind)


def agree(a: Verdict, b: Verdict, abs_tol: float = 1e-3, rel_tol: float = 0.02) -> bool:
    """Did a claim's measurement survive the convergence rerun (same status, numbers within tolerance)?"""
    if a.status != b.status:
        return False
    for k, va in a.measured.items():
        vb = b.measured.get(k)
        if isinstance(va, dict) or isinstance(vb, dict):
            continue
        if isinstance(va, (int, float)) and isinstance(vb, (int, float)):
            if math.isinf(va) or math.isinf(vb):
                if va != vb:
                    return False
                continue
            if abs(va - vb) > max(abs_tol, rel_tol * max(abs(va), abs(vb))):
                return False
    return True
