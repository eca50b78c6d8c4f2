"""``underact tune``: the hybrid settings search (verify/campaign/tune.py).

Judged by re-running what it claims: a candidate's tuning result is the campaign of its
settings on the tuning seed, the validation is the written file's own campaign, and the
file is a scenario the other commands take.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from pydantic import TypeAdapter

from helpers import run
from underact.derive.errors import ModelError, OutputRefused
from underact.verify.campaign.run import run_campaign
from underact.verify.campaign.spec import campaign_setup, campaign_setup_data
from underact.verify.campaign.tune import (
    HEADER,
    TUNING_SEED_OFFSETS,
    tune,
    tuning_seeds,
    write_search,
    write_tuned,
)
from underact.verify.closedloop.scenario import load_scenario
from underact.verify.outputs import TuneSearchFile

pytestmark = pytest.mark.slow

SCHEDULER = os.environ.get("UNDERACT_DASK_SCHEDULER")  # CI's scheduler; a LocalCluster otherwise

SHORT = """extends = "acrobot-hybrid-campaign"
t_final = 9.0

[campaign]
samples = 8
seed = 5
parameters = { m1 = 0.2, m2 = 0.2, I1 = 0.2, I2 = 0.2 }
initial_state = { theta1 = [-0.2, 0.2], theta2 = [-0.2, 0.2] }
sample_rate_hz = 1000.0
delay_steps = 1
success = { band = { theta1 = 0.05, theta2 = 0.1 }, within = 7.0, hold = 1.0 }
"""


@pytest.fixture(scope="module")
def searched(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, dict[str, object], Path]:
    folder = tmp_path_factory.mktemp("tune")
    scenario = folder / "short.toml"
    scenario.write_text(SHORT)
    report, tuned = tune(str(scenario), candidates=2, samples=4, keep=2, validate_samples=6, scheduler=SCHEDULER)
    out = write_tuned(report, tuned, str(scenario), folder / "sub" / "short-tuned.toml")
    return scenario, report, tuned, out


def test_the_incumbents_tuning_figure_is_its_campaign_on_the_tuning_seed(searched: tuple) -> None:
    scenario, report, _, _ = searched
    incumbent = report.candidates[0]
    assert incumbent.incumbent
    seed, successes, samples = incumbent.runs[0]
    data, source = load_scenario(str(scenario))
    assert seed == 5 + TUNING_SEED_OFFSETS[0] and samples == 4
    again = run_campaign(campaign_setup_data(data, source, samples=4, seed=seed), scheduler=SCHEDULER, progress=False)
    assert again.successes == successes


def test_the_written_file_is_a_scenario_with_the_winners_settings_and_its_validation(searched: tuple) -> None:
    _, report, _, out = searched
    text = out.read_text()
    assert text.splitlines()[0].startswith(HEADER)
    setup = campaign_setup(str(out), samples=6)
    controller = setup.data["controller"]
    for name, value in report.best.settings.items():
        node = controller
        for key in name.split("."):
            node = node[key]
        assert node == pytest.approx(value, rel=1e-12), name
    rerun = run_campaign(setup, scheduler=SCHEDULER, progress=False)
    assert rerun.successes == report.validation_best["successes"] and report.validation_best["samples"] == 6
    assert f"this file {rerun.successes}/6" in text


def test_a_second_round_tunes_on_new_seeds(searched: tuple) -> None:
    scenario, report, _, out = searched
    assert report.seeds == (5 + TUNING_SEED_OFFSETS[0], 5 + TUNING_SEED_OFFSETS[1])
    assert tuning_seeds(str(scenario), 5) == report.seeds  # a file tune did not write: the campaign's seed
    assert tuning_seeds(str(out), 5) == (report.seeds[1] + 1, report.seeds[1] + 2)  # its own: the seeds after


def test_it_refuses_to_replace_a_file_it_did_not_write(searched: tuple, tmp_path: Path) -> None:
    _, report, tuned, out = searched
    foreign = tmp_path / "mine.toml"
    foreign.write_text("# my notes\n")
    with pytest.raises(OutputRefused, match="not written by underact tune"):
        write_tuned(report, tuned, str(out), foreign)
    assert foreign.read_text() == "# my notes\n"
    write_tuned(report, tuned, str(out), out)  # its own file: replaced
    notes = tmp_path / "mine.json"
    notes.write_text('{"my": "data"}')
    with pytest.raises(OutputRefused, match="not written by underact tune"):
        write_search(report, notes)
    assert notes.read_text() == '{"my": "data"}'
    write_search(report, tmp_path / "search.json")
    write_search(report, tmp_path / "search.json")  # its own: replaced
    TypeAdapter(TuneSearchFile).validate_json((tmp_path / "search.json").read_bytes())  # the documented format
    # the command refuses before it spends minutes on campaigns
    (tmp_path / "fresh.json").write_text("[]")  # a JSON beside a new scenario name that is not a search
    for name, named in (("mine.toml", "mine.toml"), ("fresh.toml", "fresh.json")):
        result = run("tune", "acrobot-hybrid-campaign", "--out", str(tmp_path / name), cwd=tmp_path, timeout=60)
        assert result.returncode != 0 and "Traceback" not in result.stderr and named in result.stderr
    assert (tmp_path / "fresh.json").read_text() == "[]" and not (tmp_path / "fresh.toml").exists()


def test_only_a_hybrid_controller_is_tuned_and_the_cli_says_so(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="tune searches a hybrid"):
        tune("furuta-avsc-campaign", candidates=1, samples=1, keep=1, scheduler=SCHEDULER)
    result = run("tune", "furuta-avsc-campaign", "--candidates", "1", "--samples", "1", cwd=tmp_path)
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "tune searches a hybrid" in result.stderr


def test_sliding_mode_knobs_follow_how_the_surface_is_given() -> None:
    """An asmc table that lists its sliding poles is searched on those poles (×⅓…×3, still negative) instead of
    Q, R and κ; one whose poles are chosen for a box's corners is searched on the gains only."""
    from underact.verify.campaign.tune import default_knobs

    listed = campaign_setup("acrobot-asmc-campaign", samples=2)
    knobs, current, tables = default_knobs(listed)
    names = {k.name for k in knobs}
    assert {"sliding_poles.0", "sliding_poles.1", "sliding_poles.2"} <= names
    assert not any(n.startswith(("q_weights", "r_weight", "pole_scale")) for n in names)
    assert tables == {"sliding_poles": [-3.0, -3.0, -3.0]} and current["sliding_poles.0"] == -3.0
    for k in knobs:
        if k.name.startswith("sliding_poles"):
            assert k.low == -9.0 and k.high == -1.0 and not k.log and k.value(0.0) < k.value(1.0) < 0
    corners = campaign_setup("pendubot-vertical-asmc-campaign", samples=2)
    knobs, current, tables = default_knobs(corners)
    assert all(k.name.startswith("gains.") for k in knobs) and tables == {}


def test_a_candidates_catch_box_is_fitted_to_what_its_r_can_catch() -> None:
    """Drawn as tune draws them, some Furuta candidates' boxes are too large for their R (the design would refuse
    them); fitted, every one is caught inside u_max, and no more shrunk than needed (3 % more is refused)."""
    import numpy as np
    from scipy.stats import qmc

    from underact.derive.controllers.lqr import dlqr
    from underact.derive.profile import state_box, state_weights
    from underact.verify.campaign.tune import default_knobs, fitted_to_catch
    from underact.verify.closedloop.scenario import hybrid_design

    setup = campaign_setup("furuta-hybrid-campaign", 10)
    design = hybrid_design(setup.model, setup.data["controller"])
    knobs, _, _ = default_knobs(setup)
    point = [float(v) for v in setup.law.reference]
    Q = state_weights(setup.model, design.q_weights, "q")

    def caught(settings: dict[str, float], grow: float = 1.0) -> bool:
        box = state_box(setup.model, {k[6:]: grow * v for k, v in settings.items() if k.startswith("catch.")}, "c")
        R = np.eye(1) * settings["r_weight"]
        try:
            dlqr(setup.model, point, design.Ts, design.delay_steps, Q, R, design.u_max, box)
        except ModelError:
            return False
        return True

    rows = qmc.LatinHypercube(d=len(knobs), seed=3).random(24)
    drawn = [{k.name: k.value(float(u)) for k, u in zip(knobs, row)} for row in rows]
    refused = [s for s in drawn if not caught(s)]
    assert refused, "the premise: some drawn boxes are too large for their R"
    for settings in drawn:
        fitted = fitted_to_catch(setup, settings)
        assert caught(fitted), fitted
        assert {k: v for k, v in fitted.items() if not k.startswith("catch.")} == {
            k: v for k, v in settings.items() if not k.startswith("catch.")
        }
        if settings in refused:
            assert not caught(fitted, 1.03), fitted  # shrunk to the edge, not beyond
        else:
            assert fitted == settings


def test_a_dithering_design_is_searched_on_its_amplitude_and_on_even_periods() -> None:
    """The vertical Pendubot's design dithers: its knobs hold the amplitude ×½…×2 and the period ×½…×2, every
    drawn period an even number of samples within that range (the law refuses an odd one)."""
    from underact.verify.campaign.tune import default_knobs

    setup = campaign_setup("pendubot-vertical-typical-rig-campaign", samples=2)
    knobs, current, _ = default_knobs(setup)
    by_name = {k.name: k for k in knobs}
    amplitude, period = current["gains.dither"], current["gains.dither_period"]
    assert amplitude > 0 and period >= 4 and period % 2 == 0
    assert by_name["gains.dither"].low == amplitude / 2 and by_name["gains.dither"].high == 2 * amplitude
    knob = by_name["gains.dither_period"]
    drawn = [knob.value(u / 100) for u in range(101)]
    assert all(v % 2 == 0 and period / 2 - 1 <= v <= 2 * period for v in drawn)
    assert min(drawn) < period < max(drawn)
    furuta = campaign_setup("furuta-hybrid-campaign", samples=2)  # no dither: no dither knobs
    assert not any("dither" in k.name for k in default_knobs(furuta)[0])
