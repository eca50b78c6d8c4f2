"""The discrete-time LQR designed at the sample rate with the input delay in its model (issue 13, item 2, part)."""

from __future__ import annotations

import math
from pathlib import Path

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
