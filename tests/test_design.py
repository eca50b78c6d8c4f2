"""``underact design`` (verify.design): whether a set point can be held, the family, the typical rig, and the
whole path (tuning, selection and acceptance on disjoint seeds, the C, the report) on a newcomer's model file."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydantic import TypeAdapter

import underact as ua
from underact.derive.errors import ModelError
from underact.verify.design import (
    DesignFile,
    Family,
    SearchSizes,
    choose_family,
    design,
    design_budget,
    feasibility,
    rest_state,
    typical_rig,
)

ROOT = Path(__file__).parent.parent
CORPUS = ROOT / "tests" / "data" / "corpus"


def test_an_uncontrollable_set_point_gets_that_answer_with_its_rank(tmp_path: Path) -> None:
    """The horizontal Pendubot: gravity does not act in its plane, so its linearization at rest has rank 2 of 4."""
    model = ua.load("pendubot")
    report = design(model, "paper", tmp_path / "d", model_source="pendubot", u_max=1.0)
    assert report.feasibility.rank == 2 and report.feasibility.states == 4
    assert report.verdict.startswith("cannot be held: the linearization at the set point is not controllable")
    assert report.family is None and report.files == []


def test_too_little_torque_is_named_with_the_holding_torque() -> None:
    model = ua.load(CORPUS / "three_link.toml")
    point = list(model.point("bent"))
    needed = abs(feasibility(model, point, 1e9).holding_torque[0])
    assert needed > 0.1
    f = feasibility(model, point, 0.5 * needed)
    assert f.reason is not None and f"{needed:.4g}" in f.reason
    assert feasibility(model, point, 2 * needed).reason is None


def test_the_rest_state_is_where_the_passive_joint_hangs() -> None:
    """The acrobot file's shoulder is passive: with the elbow at the upright's 0, it hangs at −π/2 (mod 2π) —
    the minimum of the potential energy, where gravity on it vanishes."""
    model = ua.load(CORPUS / "acrobot.toml")
    up = list(model.point("upright"))
    rest = rest_state(model, up)
    assert rest[1] == up[1]
    assert math.isclose(math.cos(rest[0] - up[0]), -1.0, abs_tol=1e-6)  # half a turn from the upright


@pytest.mark.parametrize(
    "source", ["acrobot.toml", "reaction_wheel.toml", "rotary_pendulum.toml", "cart_pendulum.toml"]
)
def test_an_upright_far_from_rest_gets_the_hybrid_and_a_rest_point_the_dlqr(source: str) -> None:
    model = ua.load(CORPUS / source)
    up = list(model.point("upright"))
    family, why, rest = choose_family(model, up, 5.0, 1e-3, 1)
    assert family is Family.HYBRID and "outside the DLQR's saturation-free level" in why
    # at the rest state itself the balance law needs no swing-up
    family, why, at = choose_family(model, rest, 5.0, 1e-3, 1)
    assert family is Family.DLQR and "inside" in why and np.allclose(at, rest, atol=1e-6)


def test_the_typical_rig_perturbs_by_unit_and_models_the_sensors_and_friction() -> None:
    model = ua.load(CORPUS / "acrobot.toml")
    rig = typical_rig(model, 4.0)
    units = model.parameter_units
    for name, rel in rig["parameters"].items():
        assert rel == {"kg": 0.2, "kg*m^2": 0.2, "m": 0.1}[units[name]]
    assert "g" not in rig["parameters"]  # gravity is exact
    assert set(rig["parameters"]) == {n for n, u in units.items() if u != "m/s^2"}
    assert all(math.isclose(v, 2 * math.pi / 8192) for v in rig["sensor"]["quantization"].values())
    friction = {joint: f["coulomb"] for joint, f in rig["plant"]["friction"].items()}
    # the motor: 1 % of the limit; the shoulder's bearing: 1 % of its peak gravity torque, the arm stretched out
    # horizontally, (m1 lc1 + m2 (l1 + lc2)) g = 19.62 N·m
    assert friction == {"elbow": 0.04, "shoulder": 0.196}
    assert rig["sample_rate_hz"] == 1000.0 and rig["delay_steps"] == 1


def test_a_design_without_a_torque_limit_is_refused_naming_the_option(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="torque limit") as err:
        design(ua.load(CORPUS / "acrobot.toml"), "upright", tmp_path, model_source=str(CORPUS / "acrobot.toml"))
    assert err.value.field == "--u-max"


@pytest.mark.slow
def test_the_command_designs_a_model_file_end_to_end(tmp_path: Path) -> None:
    """A reaction-wheel pendulum's hanging rest point (DLQR, no swing-up), through the command: tuning,
    selection, acceptance and the held-out check on disjoint seeds, the robustness margins, the validated C, the
    report and design.json."""
    source = CORPUS / "reaction_wheel.toml"
    base = ua.load(source)
    rest = rest_state(base, list(base.point("upright")))
    hanging = "\n".join(f"{q} = {v!r}" for q, v in zip(base.coordinates, rest))
    model_file = tmp_path / "wheel.toml"
    text = source.read_text().replace(
        "[set_points.upright]", f"[set_points.hanging]\n{hanging}\n\n[set_points.upright]"
    )
    model_file.write_text(text)
    out = tmp_path / "design"
    cmd = [sys.executable, "-m", "underact.verify.cli", "design", str(model_file), "--set-point", "hanging",
           "--u-max", "0.5", "--candidates", "2", "--samples", "20", "--acceptance-samples", "100",
           "--margins", "--margin-samples", "10", "--out", str(out)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=1200)
    assert done.returncode == 0, done.stderr
    report = json.loads((out / "design.json").read_text())
    TypeAdapter(DesignFile).validate_python(report)  # the documented format (docs/reference/files.md)
    assert report["family"] == "dlqr"
    # the accepted design's robustness margins: in design.json, the campaign's JSON and report, on seeds of
    # their own (the margins' fresh seeds start at the acceptance seed + 3000)
    quantities = {q["quantity"] for q in report["margins"]["quantities"]}
    assert {"delay [samples]", "coulomb friction wheel [N·m]", "parameter mp [±]"} <= quantities, quantities
    assert "margins" in json.loads((out / "campaign" / "campaign.json").read_text())
    assert "largest range" in (out / "campaign" / "report.html").read_text()
    assert "robustness margins" in done.stdout
    seeds = {*report["tuning"]["tuning_seeds"], report["rig"]["seed"], report["acceptance"]["seed"]}
    seeds.add(report["held_out"]["seed"])
    assert len(seeds) == 5  # tuning (two stages), selection, acceptance and the held-out condition: disjoint
    assert report["held_out"]["samples"] == 100 and "2%" in report["held_out"]["condition"]
    held = (out / "held-out.toml").read_text()
    assert "coulomb = 0.01" in held  # 2 % of u_max = 0.5 on the wheel
    assert report["acceptance"]["samples"] == 100
    # the progress bar's count: every stage's samples, within the bar's length
    budget = design_budget(Family.DLQR, SearchSizes(2, 20, 3, 100, 10), margin_quantities=2 * 5 + 7 + 1)
    assert 100 + 3 * 20 <= report["campaign_samples"] <= budget
    assert (out / "c" / "manifest.json").is_file() and (out / "campaign" / "report.html").is_file()
    assert any("validation passed" in n for n in report["notes"]), report["notes"]


def test_model_scaled_swing_up_gains_swing_the_rotary_pendulum_up_and_catch_it() -> None:
    """The passive-shaping gains scaled from the model (no tuning) bring the corpus's rotary pendulum from 0.05 rad
    off its bottom to its upright and the catch holds it there (no friction, exact state): the design's starting
    point works where the table's fixed defaults (k_E = 5) leave the energy unchanged."""
    from underact.verify.design import scaled_swing, swing_scales

    model = ua.load(CORPUS / "rotary_pendulum.toml")
    up = list(model.point("upright"))
    rest = rest_state(model, up)
    swing = scaled_swing(swing_scales(model, up, rest), 0.5, "passive")
    coords, vels = [str(q) for q in model.coordinates], [str(v) for v in model.velocities]
    catch = {**dict.fromkeys(coords, swing["catch_box_angle"]), **dict.fromkeys(vels, swing["catch_box_velocity"])}
    law = ua.controller(
        model, "hybrid", set_point="upright", u_max=0.5, energy="passive", gains=swing["gains"], catch=catch
    )
    x0 = [rest[0], rest[1] - 0.05, 0.0, 0.0]
    run = ua.simulate(model, law, x0=x0, t_final=6.0)
    error = np.arctan2(np.sin(run.q[-1] - np.array(up)), np.cos(run.q[-1] - np.array(up)))
    assert np.all(np.abs(error) < 0.05), error
    assert run.c[-1, 0] == 1.0  # balancing (mode 1) at the end


@pytest.mark.parametrize("kick", [False, True])
def test_the_breakaway_kick_starts_a_passive_joint_held_by_stiction(kick: bool) -> None:
    """The corpus's reaction-wheel pendulum has Coulomb friction 2 mN·m on its pendulum bearing: 4 mrad off its
    bottom, at rest, gravity (1.6 mN·m) cannot break it away and the swing-up, which pumps through q_p', commands
    nothing. With the design's breakaway kick the wheel pushes the pendulum off and the swing-up starts (the
    generated C at 1 kHz on the nominal plant, exact sensors, 4 starts; how often the untuned catch then holds
    is the campaigns' business, not this test's)."""
    from underact.verify.design import scaled_swing, swing_scales

    model = ua.load(CORPUS / "reaction_wheel.toml")
    up = list(model.point("upright"))
    rest = rest_state(model, up)
    swing = scaled_swing(swing_scales(model, up, rest), 0.5, "passive")
    gains = dict(swing["gains"]) if kick else {**swing["gains"], "kick": 0.0}
    law = ua.controller(model, "hybrid", set_point="upright", u_max=0.5, energy="passive", gains=gains)
    assert ("kick" in law.gains) is kick
    rig = {
        "campaign": {
            "samples": 4, "seed": 3, "delay_steps": 1,
            "initial_state": {"pendulum": [rest[0] + 0.003, rest[0] + 0.004], "wheel": [0.0, 0.0]},
            "success": {"band": {"pendulum": 0.05}, "within": 5.0, "hold": 1.0},
        }
    }  # fmt: skip
    result = ua.campaign(rig, law=law, t_final=6.0)
    stuck = [abs(o.final_error[0] - math.pi) < 0.005 for o in result.outcomes]
    if kick:
        assert result.successes >= 1 and not any(stuck), [o.final_error for o in result.outcomes]
    else:
        assert result.success_rate == 0.0 and all(stuck), [o.final_error for o in result.outcomes]


@pytest.mark.slow
def test_the_kick_in_the_generated_c_matches_the_numpy_reference(tmp_path: Path) -> None:
    """``generate --controller hybrid --setting gains.kick=…`` on a model file, then ``validate``: the hybrid step
    with the breakaway kick agrees with its independent numpy reference (RNEA gravity, its own sign and fade)."""
    folder = tmp_path / "c"
    settings = ["--setting", "u_max=0.5", "--setting", 'energy="passive"']
    settings += ["--setting", "gains.kick=500.0", "--setting", "gains.kick_speed=0.8"]
    cmd = [sys.executable, "-m", "underact.verify.cli", "generate", str(CORPUS / "reaction_wheel.toml")]
    done = subprocess.run(
        [*cmd, "--out", str(folder), "--controller", "hybrid", *settings], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["controllers"]["hybrid"]["request"]["settings"]["gains"]["kick"] == 500.0
    report = ua.validate(folder, samples=300)
    (step,) = [f for f in report.functions if f.name.endswith("_hybrid_step")]
    assert step.passed and report.passed, report


@pytest.mark.slow
def test_the_command_designs_an_unedited_public_urdf(tmp_path: Path) -> None:
    """Drake's Acrobot.urdf as it is published, its shoulder passive and its upright given by values (a URDF names
    no set points): the design writes a wrapper whose links' masses, COMs and inertias are parameters, so that the
    typical rig spreads them (±20 % masses and inertias, ±10 % COM offsets), and counts every campaign sample."""
    urdf = ROOT / "tests" / "data" / "robots" / "public" / "Acrobot.urdf"
    before = urdf.read_bytes()
    out = tmp_path / "design"
    cmd = [sys.executable, "-m", "underact.verify.cli", "design", str(urdf), "--passive", "shoulder",
           "--set-point", "shoulder=pi,elbow=0", "--u-max", "50", "--candidates", "1", "--samples", "10",
           "--rounds", "1", "--acceptance-samples", "20", "--out", str(out)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=1200)
    assert done.returncode == 0, done.stderr
    assert urdf.read_bytes() == before  # the user's file is read, never written
    wrapper = (out / "Acrobot.model.toml").read_text()
    assert wrapper.startswith("# generated by underact design") and '"*"' in wrapper
    report = json.loads((out / "design.json").read_text())
    TypeAdapter(DesignFile).validate_python(report)  # the documented format (docs/reference/files.md)
    assert report["family"] == "hybrid" and math.isclose(report["set_point"]["shoulder"], math.pi)
    spread = report["rig"]["parameters"]
    assert spread["m_upper_link"] == 0.2 and spread["Iyy_lower_link"] == 0.2 and spread["cz_lower_link"] == 0.1
    assert "cx_lower_link" not in spread  # a zero offset stays zero
    # the shoulder's bearing: the damping no linear balance holds, and the note that says what that means here
    (limit,) = report["bearings"]["limits"]
    assert limit["joint"] == "shoulder" and 1.5 < limit["critical_damping"] < 3.5 and limit["pbh_residual"] < 1e-9
    assert any("no linear balance law holds the set point" in n for n in report["notes"]), report["notes"]
    assert 20 + 2 * 10 <= report["campaign_samples"] <= design_budget(Family.HYBRID, SearchSizes(1, 10, 1, 20))


@pytest.mark.slow
def test_a_hybrid_with_two_actuated_joints_matches_its_numpy_reference(tmp_path: Path) -> None:
    """The corpus's three-link arm (joints 1 and 3 driven, 2 passive): the hybrid law's collocated PFL, energy
    term, kick and brake act on both actuated joints and its delay line carries both commands. Its generated C
    agrees with the independent numpy reference (its own vectorized PFL) step by step at validate's random states
    (mostly the balance and brake modes) and over 0.3 s of the closed loop from the rest state (the swing-up: C
    and numpy each on their own plant model)."""
    from underact.verify.compiled.validate import closed_loop_parity
    from underact.verify.design import scaled_swing, swing_scales

    model = ua.load(CORPUS / "three_link.toml")
    up = list(model.point("upright"))
    rest = rest_state(model, up)
    swing = scaled_swing(swing_scales(model, up, rest), 5.0, "passive")
    law = ua.controller(model, "hybrid", set_point="upright", u_max=5.0, energy="passive", gains=swing["gains"])
    assert law.u.shape == (2, 1) and "kick" in law.gains
    assert [str(c) for c in law.c[1:3]] == ["w_1_1", "w_1_2"]  # one sample of delay, two commands
    ua.generate(model, [law], tmp_path / "c")
    report = ua.validate(tmp_path / "c", samples=300)
    (step,) = [f for f in report.functions if f.name.endswith("_hybrid_step")]
    assert step.passed and report.passed, report
    x0 = [rest[0], rest[1] + 0.05, rest[2], 0.0, 0.0, 0.0]
    parity = closed_loop_parity(model, "hybrid", t_final=0.3, x0=x0, folder=tmp_path / "loop", law=law)
    # 300 steps of the swing-up (kick and PFL) alike to 1e-9 (later a switching instant decided by a last-digit
    # difference lets the two loops part, as any switched loop's do)
    assert parity.max_abs_difference_states <= 1e-9, parity
    assert abs(parity.final_state_c[4] - 0.0) > 0.1  # the passive joint moves: the kick and the PFL acted


def test_the_typical_rig_leaves_a_cyclic_coordinate_unjudged_and_loads_the_bearing_by_gravity() -> None:
    """The reaction wheel's angle enters neither H nor V: where the wheel stops is not judged (its speed still
    settles with the rest). The pendulum's bearing gets 1 % of its peak gravity torque, (mp lp + mw L) g =
    0.3924 N·m, not a fraction of the wheel motor's limit; the wheel's motor 1 % of that limit."""
    from underact.verify.design import cyclic_coordinates

    model = ua.load(CORPUS / "reaction_wheel.toml")
    assert {str(q) for q in cyclic_coordinates(model)} == {"wheel"}
    rig = typical_rig(model, 0.5)
    assert set(rig["success"]["band"]) == {"pendulum"}
    friction = rig["plant"]["friction"]
    assert friction["pendulum"]["coulomb"] == pytest.approx(0.003924, rel=2e-3)  # to three digits
    assert friction["wheel"]["coulomb"] == 0.005


def test_a_swing_up_is_judged_over_its_own_time_scale() -> None:
    """max(6 s, six small-swing periods of the passive joint at rest): Spong's acrobot (ω_p = 2.29 rad/s) gets
    16.4 s, the Furuta pendulum (ω_p ≈ 7 rad/s) 6 s."""
    from underact.verify.design import swing_scales, swing_window

    windows = {}
    for name, point in (("acrobot", "upright"), ("furuta", "paper")):
        model = ua.load(name)
        up = list(model.point(point))
        scales = swing_scales(model, up, rest_state(model, up))
        windows[name] = (swing_window(scales), scales.omega_p)
    assert windows["acrobot"][0] == pytest.approx(6 * 2 * math.pi / windows["acrobot"][1], abs=0.05)
    assert windows["acrobot"][0] > 16 and windows["furuta"][0] == 6.0


def test_the_design_never_replaces_a_file_it_did_not_write(tmp_path: Path) -> None:
    """A file of the user's where the design would write its URDF wrapper (in a folder underact marked as its
    own): refused with the path and the fix, the file unchanged, nothing run."""
    from underact.derive.outdir import RESULTS_MARK

    out = tmp_path / "design"
    out.mkdir()
    (out / RESULTS_MARK).write_text("results written by underact; the folder may be reused by it\n")
    mine = out / "Acrobot.model.toml"
    mine.write_text("# my own notes\n")
    urdf = ROOT / "tests" / "data" / "robots" / "public" / "Acrobot.urdf"
    cmd = [sys.executable, "-m", "underact.verify.cli", "design", str(urdf), "--passive", "shoulder",
           "--set-point", "shoulder=pi,elbow=0", "--u-max", "50", "--out", str(out)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=300)
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert "was not written by underact design" in done.stderr and str(mine) in done.stderr, done.stderr
    assert mine.read_text() == "# my own notes\n"
    assert not (out / "scenario.toml").exists()


def test_a_model_without_set_points_is_told_how_to_give_one() -> None:
    """The corpus's telescope names no set point: asking for one by name says so and shows the values' form."""
    model = ua.load(CORPUS / "telescope.toml")
    with pytest.raises(ModelError, match="unknown set point") as err:
        model.point("upright")
    assert "it names none" in str(err.value) and "swing=…,extension=…" in str(err.value)
