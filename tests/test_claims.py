"""Claims judge what a rig would: a settles claim needs the signal to stay in its band (issue 12, item 5)."""

from __future__ import annotations

import numpy as np

from underact.verify.closedloop.claims import measure
from underact.verify.closedloop.simulate import Trajectory
from underact.verify.status import Status


def _spinning(t_final: float = 3.0, dt: float = 1e-3) -> Trajectory:
    """A pendulum in its third revolution at a constant 2.2 turns/s: it passes the upright at t = t_final."""
    t = np.arange(0, t_final + dt / 2, dt)
    q = 2 * np.pi * 2.2 * (t - t_final)  # 0 (upright, wrapped) exactly at the end
    x = np.column_stack([q, np.full_like(t, 2 * np.pi * 2.2)])
    return Trajectory(t, x, np.zeros((t.size, 0)), np.zeros((t.size, 1)), np.zeros(t.size), {}, 0.0, t.size)


CLAIM = {"kind": "settles", "coordinate": "q", "target": 0.0, "band": 0.05, "within": 3.0, "wrap": True}


def test_a_pendulum_passing_upright_at_the_end_does_not_settle() -> None:
    v = measure(CLAIM, _spinning(), ["q", "q_dot"], [], True)
    assert v.status is Status.FAIL
    assert v.measured["held_s"] < 0.01 and v.measured["hold_s"] == 1.0
    v0 = measure({**CLAIM, "hold": 0.0}, _spinning(), ["q", "q_dot"], [], True)
    assert v0.status is Status.PASS  # without a hold the claim is fooled, which is why hold defaults to 1 s


def test_a_signal_that_stays_in_band_settles() -> None:
    t = np.arange(0, 5.0005, 1e-3)
    q = 0.5 * np.exp(-3 * t)
    tr = Trajectory(t, np.column_stack([q, -1.5 * q]), np.zeros((t.size, 0)), np.zeros((t.size, 1)),
                    np.zeros(t.size), {}, 0.0, t.size)  # fmt: skip
    v = measure({**CLAIM, "within": 3.0}, tr, ["q", "q_dot"], [], True)
    assert v.status is Status.PASS and abs(v.measured["settling_time_s"] - np.log(10) / 3) < 2e-3
