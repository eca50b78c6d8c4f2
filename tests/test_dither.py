"""The balance dither's rule (verify/dither.py) and how ``underact design`` uses it (verify/design.py)."""

from __future__ import annotations

import numpy as np
import pytest

import underact as ua
from underact.derive.numeric import mass_matrix_at
from underact.verify.bearing_limit import BalanceLoop, damping_tolerance
from underact.verify.dither import (
    ACTUATED_SAFETY,
    DITHER_BUDGET,
    DITHER_FRICTION_MARGIN,
    DITHER_MIN_PERIOD,
    DITHER_SAFETY,
    balance_dither,
)

PV_RIG = {0: 0.02, 1: 0.000173}  # the vertical Pendubot's typical rig: shoulder motor, elbow bearing [N·m]


def _vertical() -> tuple[ua.Model, ua.controller]:  # type: ignore[valid-type]
    model = ua.load("pendubot-vertical", parameter_set="table1-j2-small")
    return model, ua.controller(model, "hybrid")


def _wave(model: ua.Model, law: object, amplitude: float, period: int) -> tuple[float, float]:  # type: ignore[valid-type]
    """(the passive joint's averaged bearing damping, the shoulder's) over their loop tolerances, for a wave of
    ``amplitude`` and ``period`` against twice the rig's actuated friction, computed here from the rule's
    statement: v = |(H⁻¹)_j,a| (a − f_a) P Ts / 4, damping f / v."""
    point = [np.pi / 2, 0.0]
    H_inv = np.linalg.inv(mass_matrix_at(model, point))
    f_a = DITHER_FRICTION_MARGIN * PV_RIG[0]
    loop = BalanceLoop(point, law.gains, 1e-3, 1)  # type: ignore[attr-defined]
    ratios = []
    for joint, f in ((1, PV_RIG[1]), (0, f_a)):
        tolerance = damping_tolerance(model, loop, joint)
        assert tolerance is not None
        v = abs(H_inv[joint, 0]) * (amplitude - f_a) * period * 1e-3 / 4
        ratios.append(f / v / tolerance[0])
    return ratios[0], ratios[1]


def test_the_rule_picks_the_shortest_period_whose_wave_meets_both_criteria_within_the_budget() -> None:
    model, law = _vertical()
    choice = balance_dither(model, law, PV_RIG, 2.0)
    assert choice is not None and choice.feasible and choice.joint == "theta2"
    assert choice.period >= DITHER_MIN_PERIOD and choice.period % 2 == 0
    assert choice.amplitude <= DITHER_BUDGET * 2.0
    bearing, shoulder = _wave(model, law, choice.amplitude, choice.period)
    assert bearing <= 1 / DITHER_SAFETY * (1 + 1e-2) and shoulder <= 1 / ACTUATED_SAFETY * (1 + 1e-2)
    assert max(bearing * DITHER_SAFETY, shoulder * ACTUATED_SAFETY) == pytest.approx(1.0, rel=1e-2)  # just enough
    shorter = choice.period - 2  # the next shorter period needs more than the budget for the same criteria
    needed = max(b * s for b, s in zip(_wave(model, law, DITHER_BUDGET * 2.0, shorter), (DITHER_SAFETY, 2.0)))
    assert needed > 1.0
    # the speed and damping it reports are the passive joint's at the rig's own friction
    assert choice.damping == pytest.approx(PV_RIG[1] / choice.speed, rel=1e-12)
    assert choice.damping < choice.tolerance / DITHER_SAFETY
    assert "dithers" in choice.sentence and "theta2" in choice.sentence


def test_no_dither_where_the_bearing_cannot_defeat_the_balance_and_a_clear_no_where_it_would_cost_too_much() -> None:
    furuta = ua.load("furuta")  # no unstable zero: the linear balance holds its bearing
    assert balance_dither(furuta, ua.controller(furuta, "hybrid"), {0: 1e-3, 1: 1.73e-4}, 0.1) is None
    model, law = _vertical()
    assert balance_dither(model, law, {0: 0.02}, 2.0) is None  # no bearing friction
    assert balance_dither(model, ua.controller(model, "lqr"), PV_RIG, 2.0) is None  # not a hybrid
    weak = balance_dither(model, law, PV_RIG, 0.1)  # a quarter of 0.1 N·m cannot keep the bearing sliding
    assert weak is not None and not weak.feasible and weak.amplitude > DITHER_BUDGET * 0.1
    assert "does not dither" in weak.sentence


@pytest.mark.slow
def test_design_starts_a_bearing_bound_hybrid_with_the_rule_s_dither() -> None:
    """The design's model-scaled start for the vertical Pendubot carries the rule's dither in its gains; the
    Furuta pendulum's does not (no unstable zero)."""
    from underact.verify.design import (
        choose_family,
        fitted_catch,
        scaled_swing,
        scenario_data,
        swing_scales,
        typical_rig,
        with_dither,
    )

    heard: list[str] = []
    for name, parameter_set, u_max in (("pendubot-vertical", "table1-j2-small", 2.0), ("furuta", None, 0.1)):
        model = ua.load(name, parameter_set=parameter_set)
        point = model.point(model.profile.hybrid.set_point)  # type: ignore[union-attr]
        rig = typical_rig(model, u_max)
        family, _, rest = choose_family(model, point, u_max, 1e-3, 1)
        swing = scaled_swing(swing_scales(model, point, rest), u_max, "total")
        data = fitted_catch(model, scenario_data(model, name, family, point, rest, u_max, rig, swing))
        dithered = with_dither(model, data, heard.append)
        gains = dithered["controller"]["gains"]
        if name == "furuta":
            assert dithered == data and "dither" not in gains
        else:
            assert (
                gains["dither"] > 0 and gains["dither_period"] % 2 == 0 and "dither" not in data["controller"]["gains"]
            )
    assert len(heard) == 1 and "dithers" in heard[0]
