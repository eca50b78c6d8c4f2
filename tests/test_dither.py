"""The balance dither's rule (verify/dither.py) and how ``underact design`` uses it (verify/design.py)."""

from __future__ import annotations

import numpy as np
import pytest

import underact as ua
from underact.derive.controllers.law import ControllerLaw
from underact.derive.model import Model
from underact.derive.numeric import mass_matrix_at
from underact.verify.bearing_limit import BalanceLoop, damping_tolerance
from underact.verify.dither import (
    ACTUATED_SAFETY,
    DITHER_BUDGET,
    DITHER_FRICTION_MARGIN,
    DITHER_MIN_PERIOD,
    DITHER_SAFETY,
    RIPPLE_FRACTION,
    balance_dither,
)

PV_RIG = {0: 0.02, 1: 0.000173}  # the vertical Pendubot's typical rig: shoulder motor, elbow bearing [N·m]


def _vertical() -> tuple[Model, ControllerLaw]:
    model = ua.load("pendubot-vertical", parameter_set="table1-j2-small")
    return model, ua.controller(model, "hybrid")


def _wave(model: Model, law: ControllerLaw, amplitude: float, period: int) -> tuple[float, float]:
    """(the passive joint's averaged bearing damping, the shoulder's) over their loop tolerances, for a wave of
    ``amplitude`` and ``period`` against twice the rig's actuated friction, computed here from the rule's
    statement: v = |(H⁻¹)_j,a| (a − f_a) P Ts / 4, damping f / v."""
    point = [np.pi / 2, 0.0]
    H_inv = np.linalg.inv(mass_matrix_at(model, point))
    f_a = DITHER_FRICTION_MARGIN * PV_RIG[0]
    loop = BalanceLoop(point, law.gains, 1e-3, 1)
    ratios = []
    for joint, f in ((1, PV_RIG[1]), (0, f_a)):
        tolerance = damping_tolerance(model, loop, joint)
        assert tolerance is not None
        v = abs(H_inv[joint, 0]) * (amplitude - f_a) * period * 1e-3 / 4
        ratios.append(f / v / tolerance[0])
    return ratios[0], ratios[1]


def _ripple(model: Model, point: list[float], amplitude: float, period: int, f_a: float) -> float:
    """The largest joint's ripple Σ_a |(H⁻¹)_ja| (a − f_a) (P Ts)² / 32 over a 0.05 rad band."""
    H_inv = np.linalg.inv(mass_matrix_at(model, point))
    spread = np.abs(H_inv[:, model.actuated]).sum(axis=1)
    return float(np.max(spread * (amplitude - f_a) * (period * 1e-3) ** 2 / 32 / 0.05))


BAND = {0: 0.05, 1: 0.05}


def test_the_rule_meets_both_criteria_with_the_longest_period_whose_ripple_is_small_within_the_budget() -> None:
    model, law = _vertical()
    choice = balance_dither(model, law, PV_RIG, 2.0, BAND)
    assert choice is not None and choice.feasible and choice.joint == "theta2"
    assert choice.period >= DITHER_MIN_PERIOD and choice.period % 2 == 0
    assert choice.amplitude <= DITHER_BUDGET * 2.0
    bearing, shoulder = _wave(model, law, choice.amplitude, choice.period)
    assert bearing <= 1 / DITHER_SAFETY * (1 + 1e-2) and shoulder <= 1 / ACTUATED_SAFETY * (1 + 1e-2)
    assert max(bearing * DITHER_SAFETY, shoulder * ACTUATED_SAFETY) == pytest.approx(1.0, rel=1e-2)  # just enough
    f_a = DITHER_FRICTION_MARGIN * PV_RIG[0]
    point = [np.pi / 2, 0.0]
    assert _ripple(model, point, choice.amplitude, choice.period, f_a) <= RIPPLE_FRACTION * (1 + 1e-2)
    assert choice.ripple == pytest.approx(_ripple(model, point, choice.amplitude, choice.period, f_a), rel=1e-2)
    # two samples longer: the amplitude the criteria need there ripples more than the bound
    longer = choice.period + 2
    need = (choice.amplitude - f_a) * choice.period / longer + f_a
    assert _ripple(model, point, need, longer, f_a) > RIPPLE_FRACTION
    # the speed and damping it reports are the passive joint's at the rig's own friction
    assert choice.damping == pytest.approx(PV_RIG[1] / choice.speed, rel=1e-12)
    assert choice.damping < choice.tolerance / DITHER_SAFETY
    assert "dithers" in choice.sentence and "theta2" in choice.sentence


def test_where_no_period_is_smooth_enough_the_rule_takes_the_least_ripple_within_the_budget() -> None:
    """The acrobot's shoulder bearing (0.245 N·m) needs a wave whose ripple no period within half of u_max keeps
    under a quarter of the band: the rule takes the shortest period the budget allows."""
    model = ua.load("acrobot")
    law = ua.controller(model, "hybrid")
    rig = {0: 0.245, 1: 0.5}
    choice = balance_dither(model, law, rig, 50.0, BAND)
    assert choice is not None and choice.feasible
    assert choice.ripple > RIPPLE_FRACTION and choice.amplitude <= DITHER_BUDGET * 50.0
    f_a = DITHER_FRICTION_MARGIN * rig[1]
    shorter = choice.period - 2
    assert (choice.amplitude - f_a) * choice.period / shorter + f_a > DITHER_BUDGET * 50.0


def test_no_dither_where_the_bearing_cannot_defeat_the_balance_and_a_clear_no_where_it_would_cost_too_much() -> None:
    furuta = ua.load("furuta")  # no unstable zero: the linear balance holds its bearing
    assert balance_dither(furuta, ua.controller(furuta, "hybrid"), {0: 1e-3, 1: 1.73e-4}, 0.1) is None
    model, law = _vertical()
    assert balance_dither(model, law, {0: 0.02}, 2.0) is None  # no bearing friction
    assert balance_dither(model, ua.controller(model, "lqr"), PV_RIG, 2.0) is None  # not a hybrid
    weak = balance_dither(model, law, PV_RIG, 0.02)  # half of 0.02 N·m cannot keep the bearing sliding
    assert weak is not None and not weak.feasible and weak.amplitude > DITHER_BUDGET * 0.02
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
