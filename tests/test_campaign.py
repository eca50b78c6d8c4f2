"""Monte Carlo campaigns of the generated C closed loop (issue 12)."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from pydantic import TypeAdapter

from helpers import ROOT, run
from underact.derive.errors import ModelError
from underact.verify.campaign.loop import LibraryBlob, build_library, c_sample, python_sample
from underact.verify.campaign.run import run_batch, run_campaign, wilson
from underact.verify.campaign.spec import CampaignSetup, campaign_setup, draw
from underact.verify.outputs import CampaignFile

SCENARIO = "acrobot-lqr-campaign"


@pytest.fixture(scope="module")
def setup() -> CampaignSetup:
    return campaign_setup(SCENARIO, samples=12)


@pytest.fixture(scope="module")
def blob(setup: CampaignSetup, tmp_path_factory: pytest.TempPathFactory) -> LibraryBlob:
    return build_library(setup, tmp_path_factory.mktemp("campaign"))


def test_a_c_sample_equals_the_numpy_loop(setup: CampaignSetup, blob: LibraryBlob) -> None:
    """The compiled loop (controller API, sensor model, delay, perturbed RK4 plant) and the numpy loop agree to
    rounding over the first second of three samples with the full sensor model. Later on, this oscillating loop
    amplifies rounding-level differences (about ×10 per 0.25 s), so a longer horizon compares chaos, not code."""
    config = replace(setup.config, steps=1000, noise_std=(2e-4, 2e-4, 0.0, 0.0))  # + angle noise
    short = replace(setup, config=config)
    for k in (0, 3, 7):
        sample = draw(config, k)
        assert np.all(sample.noise[:, :2] != 0) and np.all(sample.noise[:, 2:] == 0)
        c, py = c_sample(blob, config, sample), python_sample(short, sample)
        assert c.x.shape == py.x.shape == (1001, 4)
        assert np.max(np.abs(c.x - py.x)) <= 1e-9, k
        assert np.max(np.abs(c.u - py.u)) <= 1e-6, k  # u = K x: a velocity estimate's rounding times the gain
        assert c.faults == py.faults == 0


def test_draws_depend_on_seed_and_index_only(setup: CampaignSetup) -> None:
    a, b = draw(setup.config, 5), draw(setup.config, 5)
    assert np.array_equal(a.parameters, b.parameters) and np.array_equal(a.x0, b.x0)
    c = draw(setup.config, 6)
    assert not np.array_equal(a.parameters, c.parameters)
    rel = a.parameters / np.asarray(setup.config.parameters) - 1
    assert np.all(np.abs(rel) <= 0.1) and np.any(np.abs(rel) > 0.01)
    assert setup.config.x0_low[0] <= a.x0[0] <= setup.config.x0_high[0]


@pytest.mark.slow
def test_results_are_the_same_on_any_cluster(setup: CampaignSetup, blob: LibraryBlob) -> None:
    """In-process, a LocalCluster, and (in CI) the external scheduler with two workers give identical outcomes."""
    direct = run_batch(blob, setup.config, list(range(setup.table.samples)))
    local = run_campaign(setup, progress=False, blob=blob).outcomes
    assert [o.as_dict() for o in local] == [o.as_dict() for o in direct]
    address = os.environ.get("UNDERACT_DASK_SCHEDULER")
    if address:  # .ci/run starts `dask scheduler` and two `dask worker` processes on localhost
        remote = run_campaign(setup, scheduler=address, progress=False, blob=blob)
        assert remote.workers == 2 and remote.scheduler == address
        assert [o.as_dict() for o in remote.outcomes] == [o.as_dict() for o in direct]


def test_wilson_interval() -> None:
    low, high = wilson(5, 10)
    assert abs(low - 0.2366) < 1e-4 and abs(high - 0.7634) < 1e-4
    assert wilson(0, 10)[0] == 0.0 and abs(wilson(0, 10)[1] - 0.2775) < 1e-4
    assert abs(wilson(10, 10)[1] - 1.0) < 1e-12 and abs(wilson(10, 10)[0] - 0.7225) < 1e-4


@pytest.mark.slow
def test_cli_campaign_writes_its_report_and_a_sample_replays(tmp_path: Path) -> None:
    out = tmp_path / "c"
    r = run("campaign", SCENARIO, "--samples", "8", "--out", str(out), cache=tmp_path / "cache")
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "campaign.json").read_text())
    TypeAdapter(CampaignFile).validate_python(data)  # the documented format (docs/reference/files.md)
    assert data["totals"]["samples"] == 8 and len(data["samples"]) == 8
    low, high = data["totals"]["success_rate_wilson95"]
    assert 0 <= low <= data["totals"]["success_rate"] <= high <= 1
    for name in ("report.html", "settle_time.png", "worst_sample.png", "success_by_parameter.png"):
        assert (out / name).stat().st_size > 500, name
    k = data["samples"][3]
    replay = run("simulate", SCENARIO, "--sample", "3", "--out", str(tmp_path / "r"), cache=tmp_path / "cache")
    assert replay.returncode == (0 if k["success"] else 1), replay.stderr
    replayed = json.loads((tmp_path / "r" / "sample.json").read_text())
    assert replayed["parameters"] == k["parameters"] and replayed["x0"] == k["x0"]


def test_campaign_tables_are_checked(tmp_path: Path) -> None:
    base = (ROOT / "verify" / "closedloop" / "scenarios" / f"{SCENARIO}.toml").read_text()
    for old, new, match in [
        ('parameters = { "*" = 0.1 }', "parameters = { mass = 0.1 }", "campaign.parameters.mass"),
        ('parameters = { "*" = 0.1 }', 'parameters = { "*" = 1.5 }', "less than 1"),
        ("delay_steps = 1", "delay_step = 1", "did you mean 'delay_steps'"),
        ("within = 4.0", "within = 40.0", "longer than t_final"),
    ]:
        path = tmp_path / "c.toml"
        path.write_text(base.replace(old, new, 1))
        with pytest.raises(ModelError, match=match):
            campaign_setup(str(path))


def test_extends_takes_a_builtin_and_replaces_tables(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(
        f'extends = "{SCENARIO}"\nname = "mine"\n\n[campaign]\nsamples = 3\nsuccess = {{ band = {{ theta1 = 0.2 }}, '
        "within = 4.0 }\n"
    )
    s = campaign_setup(str(path))
    assert s.name == "mine" and s.table.samples == 3 and s.config.delay == 0  # the table is replaced whole
    assert s.config.band[0] == 0.2 and s.config.band[1] == float("inf")


def test_a_users_model_file_goes_through_a_campaign(tmp_path: Path) -> None:
    """A scenario next to a user's model file (named relative to it) runs like the built-in one."""
    (tmp_path / "wheel.toml").write_text((ROOT / "tests" / "data" / "corpus" / "reaction_wheel.toml").read_text())
    (tmp_path / "c.toml").write_text(
        'name = "wheel"\nmodel = "wheel.toml"\nt_final = 2.0\n'
        "set_point = { pendulum = 1.5707963267948966, wheel = 0.0 }\n"
        "initial_state = { pendulum = 1.5707963267948966, wheel = 0.0, pendulum_dot = 0.0, wheel_dot = 0.0 }\n"
        '[controller]\ntype = "lqr"\nq_weights = [10, 1, 1, 0.1]\nr_weight = 100.0\n'
        '[campaign]\nsamples = 6\nparameters = { "*" = 0.1 }\ninitial_state = { pendulum = [1.50, 1.64] }\n'
        "sensor = { quantization = { pendulum = 0.000767 }, velocity_filter_hz = 50.0 }\n"
        "success = { band = { pendulum = 0.05 }, within = 1.5, hold = 0.5 }\n"
    )
    setup = campaign_setup(str(tmp_path / "c.toml"))
    assert setup.model.name == "user-reaction-wheel" and setup.config.wrap == (True, True)
    blob = build_library(setup, tmp_path / "build")
    outcomes = run_batch(blob, setup.config, list(range(6)))
    assert [o.index for o in outcomes] == list(range(6))
    assert all(np.isfinite(o.peak_u) for o in outcomes) and sum(o.success for o in outcomes) >= 1


def test_the_controllers_velocity_estimate_equals_the_sensor_filter(tmp_path: Path) -> None:
    """An LQR with velocity_filter_hz = 50 fed true velocities (which it ignores) runs the same loop, in the
    generated C, as the plain LQR fed the campaign sensor's 50 Hz filtered velocities. The controller's
    register update c + dt·(new − c)/Ts rounds where the driver assigns, and this ringing loop amplifies that
    about ×10 per 0.25 s (1.1e-9 after 1 s), so the comparison covers 0.5 s."""
    base = (ROOT / "verify" / "closedloop" / "scenarios" / f"{SCENARIO}.toml").read_text()
    inside = base.replace('type = "lqr"', 'type = "lqr"\nvelocity_filter_hz = 50.0\nTs = 0.001').replace(
        ", velocity_filter_hz = 50.0 }", " }"
    )
    assert inside != base and "velocity_filter_hz = 50.0 }" not in inside
    (tmp_path / "inside.toml").write_text(inside)
    a = campaign_setup(str(tmp_path / "inside.toml"))
    b = campaign_setup(SCENARIO)
    assert a.law.name == "lqr_est" and not a.config.use_filter and b.config.use_filter
    ca, cb = replace(a.config, steps=500), replace(b.config, steps=500)
    la, lb = build_library(a, tmp_path / "a"), build_library(b, tmp_path / "b")
    for k in (0, 5):
        xa = c_sample(la, ca, draw(ca, k)).x
        xb = c_sample(lb, cb, draw(cb, k)).x
        assert np.max(np.abs(xa - xb)) <= 1e-9, k


RIG = """extends = "furuta-hybrid-campaign"
name = "rig"
[campaign]
samples = 4
seed = 3
parameters = { m2 = 0.2, friction_coulomb_theta1 = 0.5, motor_resistance = 0.1, motor_torque_constant = 0.1 }
sensor = { quantization = { theta1 = 0.0007669903939428206, theta2 = 0.0007669903939428206 } }
success = { band = { theta1 = 0.05, theta2 = 0.05 }, within = 6.0, hold = 2.0 }
[campaign.plant]
friction = { theta1 = { viscous = 2e-4, coulomb = 5e-4 }, theta2 = { viscous = 5e-6 } }
motor = { resistance = 4.0, torque_constant = 0.042, voltage_max = 12.0 }
"""


@pytest.mark.slow
def test_rig_friction_and_a_dc_motor_run_the_same_in_c_and_numpy(tmp_path: Path) -> None:
    """[campaign.plant]: joint friction in the plant's dynamics (parameters the campaign perturbs), a DC motor
    between the firmware's torque command and the joint. The compiled loop equals the numpy loop (0.5 s), and
    both differ from the nominal rig."""
    (tmp_path / "rig.toml").write_text(RIG)
    setup = campaign_setup(str(tmp_path / "rig.toml"))
    names = setup.config.parameter_names
    assert names[-2:] == ("motor_resistance", "motor_torque_constant")
    assert setup.config.plant_parameters == len(names) - 2
    assert "friction_coulomb_theta1" in names and setup.rig is not setup.model and sp.zeros(2, 1) == setup.model.F
    short = replace(setup, config=replace(setup.config, steps=500))
    blob = build_library(short, tmp_path / "lib")
    for k in range(2):
        sample = draw(short.config, k)
        c, py = c_sample(blob, short.config, sample), python_sample(short, sample)
        assert np.max(np.abs(c.x - py.x)) <= 1e-9, k
        assert np.max(np.abs(c.u - py.u)) <= 1e-7, k
    bare = campaign_setup("furuta-hybrid-campaign", samples=1)
    bare_short = replace(bare, config=replace(bare.config, steps=500, seed=3))
    plain = c_sample(build_library(bare_short, tmp_path / "bare"), bare_short.config, draw(bare_short.config, 0))
    assert np.max(np.abs(plain.x[-1] - c_sample(blob, short.config, draw(short.config, 0)).x[-1])) > 1e-4


def test_rig_tables_are_checked(tmp_path: Path) -> None:
    bad_joint = RIG.replace("theta2 = { viscous = 5e-6 }", "theta3 = { viscous = 5e-6 }")
    bad_key = RIG.replace("voltage_max = 12.0", "voltage_max = 12.0, inductance = 1e-3")
    no_voltage = RIG.replace(", voltage_max = 12.0", "")
    for text, words in (
        (bad_joint, ("campaign.plant.friction.theta3", "names no joint")),
        (bad_key, ("inductance",)),
        (no_voltage, ("voltage_max",)),
    ):
        (tmp_path / "bad.toml").write_text(text)
        with pytest.raises(ModelError) as err:
            campaign_setup(str(tmp_path / "bad.toml"))
        assert all(w in str(err.value) for w in words), str(err.value)


def test_settle_time_percentiles_are_printed_for_a_reader() -> None:
    from underact.verify.campaign.run import percentiles_text

    said = percentiles_text({"p5": 0.0, "p50": 0.10450000000000001, "p95": 0.23505})
    assert said == "p5 0 s, p50 0.105 s, p95 0.235 s"
    assert percentiles_text(None) == "none settled"


TOO_SOON = """extends = "furuta-hybrid-campaign"
name = "furuta-too-soon"

[campaign]
samples = 10
seed = 3
parameters = { I0 = 0.2, m2 = 0.2, J1 = 0.2 }
initial_state = { theta2 = [2.94, 3.34] }
sample_rate_hz = 1000.0
delay_steps = 1
success = { band = { theta1 = 0.05, theta2 = 0.05 }, within = 2.5, hold = 1.0 }
"""


@pytest.mark.slow
def test_the_report_states_its_conditions_and_shows_failed_samples_with_their_mode(tmp_path: Path) -> None:
    """A hybrid campaign judged too soon (upright within 2.5 s: the swing-up takes about 4): the report states the
    criterion and the conditions, plots the worst and three more failed samples (q, u, the controller's mode,
    the hold window), lists every failure readably; a replay plots; a real browser renders the page."""
    import re
    import shutil
    import subprocess

    (tmp_path / "soon.toml").write_text(TOO_SOON)
    out = tmp_path / "c"
    r = run("campaign", str(tmp_path / "soon.toml"), "--out", str(out), cache=tmp_path / "cache", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "campaign.json").read_text())
    failed = [s for s in data["samples"] if not s["success"]]
    assert len(failed) >= 4, [s["settle_time"] for s in data["samples"]]  # the premise: most settle after 2.5 s
    page = (out / "report.html").read_text()
    for said in ("Success criterion", "holds from some time ≤ 2.5 s on, for 1 s", "Conditions", "I0 ±20 %",
                 "theta2 ∈ [2.94, 3.34]", "1000 Hz, 1 sample(s) of delay", "furthest from its bands"):  # fmt: skip
        assert said in page, said
    assert "None" not in page and "nan" not in page
    # every & starts an entity: nothing was cut after escaping
    assert re.search(r"&(?![a-zA-Z]+;|#\d+;|#x[0-9a-fA-F]+;)", page) is None
    rows = page.split("<h2>Failed samples</h2>", 1)[1].count("<tr><td>")
    assert rows == len(failed)
    pictures = [p.name for p in out.glob("sample_*.png")]
    assert (out / "worst_sample.png").stat().st_size > 5000 and len(pictures) == 3, pictures
    k = failed[0]["index"]
    replay = run("simulate", str(tmp_path / "soon.toml"), "--sample", str(k), "--out", str(tmp_path / "r"),
                 cache=tmp_path / "cache", cwd=tmp_path)  # fmt: skip
    assert replay.returncode == 1, replay.stderr  # a failed sample fails again
    header = (tmp_path / "r" / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header.count("mode") == 1 and header[:2] == ["t", "theta1"], header
    assert (tmp_path / "r" / "sample.png").stat().st_size > 5000
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("no Chromium here: the page was checked as text only")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--window-size=1200,2400"]
    shot = tmp_path / "shot.png"
    subprocess.run([chromium, *flags, f"--screenshot={shot}", (out / "report.html").as_uri()],
                   capture_output=True, timeout=120, check=False)  # fmt: skip
    assert shot.stat().st_size > 20_000  # a rendered page with its figures, not a blank one
    dom = subprocess.run([chromium, *flags, "--dump-dom", (out / "report.html").as_uri()],
                         capture_output=True, text=True, timeout=120, check=False).stdout  # fmt: skip
    assert "Campaign furuta-too-soon" in dom and "Failed samples" in dom and dom.count("<img") >= 6


def test_a_library_is_compiled_once_per_process_for_the_same_sources(
    setup: CampaignSetup, blob: LibraryBlob, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """build_library again for the same setup (a tune's, design's or margins run's next campaign) reuses this
    process's compiled bytes — the folder still gets its library — while a law with one gain changed compiles."""
    from underact.verify.compiled import toolchain

    calls: list[object] = []
    real = toolchain.compile_c
    monkeypatch.setattr(toolchain, "compile_c", lambda *a, **k: (calls.append(a), real(*a, **k))[1])
    again = build_library(setup, tmp_path / "again")
    assert calls == [] and again == blob
    assert next((tmp_path / "again").glob("*.so")).read_bytes() == blob.data
    gains = dict(setup.law.gains)
    gains["K_1_1"] = gains["K_1_1"] * 1.01
    other = build_library(replace(setup, law=replace(setup.law, gains=gains)), tmp_path / "other")
    assert len(calls) == 1 and other.sha256 != blob.sha256
