"""The discrete-time LQR designed at the sample rate with the input delay in its model (issue 13, item 2, part)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers import derived
from underact.derive.controllers.law import ControllerFamily, DiscreteLQRSettings
from underact.derive.controllers.lqr import dlqr
from underact.verify.campaign.loop import build_library
from underact.verify.campaign.run import run_batch
from underact.verify.campaign.spec import campaign_setup


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_design_is_stable_with_its_delay_line_and_margins(delay: int) -> None:
    model = derived("acrobot")
    law = dlqr(model, [math.pi, 0.0], 1e-3, delay)
    assert law.family is ControllerFamily.DLQR and isinstance(law.settings, DiscreteLQRSettings)
    assert len(law.c) == model.m * delay and len(law.gain_vector()) == model.m * (2 * model.n + delay)
    assert law.settings.spectral_radius < 1  # the augmented closed loop, delay included
    margins = dict(law.settings.margins)
    assert margins["modulus_margin"] > 0.5 and margins["phase_margin_deg_at_least"] > 29


def _campaign(tmp_path: Path, kind: str, delay: int) -> float:
    text = (
        'extends = "acrobot-lqr-campaign"\nname = "delay"\n[controller]\n'
        f'type = "{kind}"\n'
        + (f"Ts = 0.001\ndelay_steps = {delay}\n" if kind == "dlqr" else "")
        + f"[campaign]\nsamples = 20\nseed = 1\ndelay_steps = {delay}\n"
        "initial_state = { theta1 = [3.0915926535897933, 3.1915926535897932], theta2 = [-0.05, 0.05] }\n"
        "success = { band = { theta1 = 0.05, theta2 = 0.1 }, within = 4.0, hold = 1.0 }\n"
    )
    path = tmp_path / f"{kind}.toml"
    path.write_text(text)
    setup = campaign_setup(str(path))
    outcomes = run_batch(build_library(setup, tmp_path / kind), setup.config, list(range(setup.table.samples)))
    return sum(o.success for o in outcomes) / len(outcomes)


@pytest.mark.slow
def test_a_100_ms_delay_breaks_the_continuous_lqr_and_not_the_delay_aware_one(tmp_path: Path) -> None:
    """Measured in the generated C: nominal acrobot, 100 samples of delay at 1 kHz, 20 initial states."""
    assert _campaign(tmp_path, "lqr", 100) <= 0.1
    assert _campaign(tmp_path, "dlqr", 100) >= 0.9


def test_r_is_raised_just_enough_to_keep_the_catch_inside_the_torque_limit() -> None:
    model = derived("acrobot")
    box = [0.05, 0.05, 0.2, 0.2]
    corners = np.array(np.meshgrid(*[[-c, c] for c in box])).reshape(4, -1)
    free = dlqr(model, [math.pi, 0.0], 1e-3, 1)
    peak_free = float(np.max(np.abs(np.array(free.gain_vector()[:4]) @ corners)))
    u_max = 0.97 * peak_free  # just below what the unweighted design asks
    law = dlqr(model, [math.pi, 0.0], 1e-3, 1, u_max=u_max, catch=box)
    assert isinstance(law.settings, DiscreteLQRSettings) and law.settings.r_scale > 1
    peak = float(np.max(np.abs(np.array(law.gain_vector()[:4]) @ corners)))
    assert peak <= u_max and law.settings.spectral_radius < 1
    less = dlqr(model, [math.pi, 0.0], 1e-3, 1, R=np.eye(1) * law.settings.r_scale / 1.05)
    assert float(np.max(np.abs(np.array(less.gain_vector()[:4]) @ corners))) > u_max  # ρ is (nearly) the least


def test_an_infeasible_catch_box_is_reported_with_the_least_peak() -> None:
    from underact.derive.errors import ModelError

    with pytest.raises(ModelError, match=r"the least peak \|K x̃\| over the box is 4\d\.\d"):
        dlqr(derived("acrobot"), [math.pi, 0.0], 1e-3, 1, u_max=20.0, catch=[0.05, 0.05, 0.2, 0.2])
