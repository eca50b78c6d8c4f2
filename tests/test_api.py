"""The library: ``import underact as ua`` scripts the whole pipeline, prints nothing, and says what is wrong.

The first test is the README's script, run as written (the README block is extracted and executed, so the
two cannot drift apart).
"""

from __future__ import annotations

import re
from pathlib import Path

import control
import numpy as np
import pytest

import underact as ua
from helpers import ROOT
from underact.derive.errors import ModelError


def _readme_script() -> str:
    text = (ROOT / "README.md").read_text()
    match = re.search(r"## Python API\n.*?```python\n(.*?)```", text, re.S)
    assert match, "the README has a '## Python API' section with a python block"
    return match.group(1)


@pytest.mark.slow
def test_the_readme_script_runs_the_pipeline_silently(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    script = _readme_script()
    assert len(script.strip().splitlines()) <= 15, "the README promises a script of at most 15 lines"
    scope: dict[str, object] = {"__name__": "readme"}
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(script, "README.md", "exec"), scope)
    finally:
        os.chdir(cwd)
    out, err = capfd.readouterr()
    # nothing in the API prints: the one line is the script's own print
    assert len(out.strip().splitlines()) == 1 and out.startswith("VerifyReport(") and err == "", (out, err)
    report, sys, law, run, check, result = (scope[k] for k in ("report", "sys", "law", "run", "check", "result"))
    assert report.passed and report["set_point"].status.value == "pass"  # type: ignore[attr-defined]
    assert isinstance(sys, control.StateSpace) and sys.nstates == 4 and sys.ninputs == 1
    K = np.array([law.gains[str(k)] for k in law.k])  # type: ignore[attr-defined]
    K_ct, _, _ = control.lqr(sys, np.eye(4), np.eye(1))
    assert np.allclose(K, np.asarray(K_ct).ravel(), rtol=1e-6)  # the law's LQR is python-control's on that system
    assert float(run.final_error().max()) < 0.005  # type: ignore[attr-defined]  # 0.01 rad off at t = 0: converging
    assert check.passed  # type: ignore[attr-defined]
    assert (tmp_path / "pendubot_c" / "manifest.json").is_file()
    assert len(result.outcomes) == 50 and 0.0 <= result.success_rate <= 1.0  # type: ignore[attr-defined]


def test_models_have_a_short_repr_and_a_state_space() -> None:
    model = ua.load("acrobot")
    assert len(repr(model)) < 200 and "acrobot" in repr(model)
    sys = model.linearize({"theta1": np.pi, "theta2": 0.0})
    assert sys.state_labels == ["theta1", "theta2", "theta1_dot", "theta2_dot"] and sys.input_labels == ["u_theta2"]
    assert np.max(np.linalg.eigvals(sys.A).real) > 0  # upright: unstable open loop
    assert sys.holding_input.shape == (1,)


def test_a_model_is_frozen_down_to_its_matrices() -> None:
    model = ua.load("acrobot")
    before = model.H[1, 1]
    with pytest.raises(TypeError):
        model.H[1, 1] = 123
    with pytest.raises(TypeError):
        model.B[0, 0] = 5
    assert model.H[1, 1] == before


def test_notebook_tables_escape_what_they_show() -> None:
    model = ua.load("acrobot")
    page = model._repr_html_()
    assert page.count("<tr>") == 1 + model.n and "passive" in page and "actuated" in page
    report = ua.verify(model, only=["symmetry", "set_point"])
    table = report._repr_html_()
    assert table.count("<tr>") == 3 and "PASS" in table and "<script" not in table
    assert "&lt;" in ua.VerifyReport("x<y", report.checks)._repr_html_()


def test_bad_input_gets_a_model_error_naming_it() -> None:
    model = ua.load("acrobot")
    with pytest.raises(ModelError, match="set point names every coordinate"):
        model.linearize({"theta1": 0.0})
    with pytest.raises(ModelError, match="unknown set point"):
        ua.controller(model, "lqr", set_point="nowhere")
    with pytest.raises(ModelError, match=r"g2\(q_eq\) ≠ 0"):
        model.linearize([0.3, 0.0])  # not an equilibrium
    with pytest.raises(ModelError, match="unknown built-in model"):
        ua.load("acrobat")


def test_the_recursive_path_through_the_library() -> None:
    model = ua.load(
        ROOT / "tests" / "data" / "robots" / "public" / "iiwa14_no_collision.urdf", passive=["iiwa_joint_4"]
    )
    assert isinstance(model, ua.RecursiveModel)
    report = ua.verify(model, only=["skew_symmetry", "energy_balance"], samples=300)
    assert report.passed and "pass" in repr(report)
    from underact.derive.setpoint import nearest_admissible

    point = nearest_admissible(model, {str(q): 0.0 for q in model.coordinates}).point
    law = ua.controller(model, "lqr", set_point=point)
    assert law.model is model and len(law.reference) == 7
    with pytest.raises(ModelError, match=r"simulate.*needs the closed form"):
        ua.simulate(model, law)


@pytest.mark.slow
def test_the_main_job_is_a_function_that_prints_nothing(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    report = ua.build(["cartpole", ua.load("acrobot")], stages=ua.Stage.CODEGEN, out=tmp_path, validate_samples=2000)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert report.passed and [m.name for m in report.models] == ["cartpole", "acrobot"]
    assert [(r.model, r.precision) for r in report.validations] == [
        ("cartpole", "double"), ("cartpole", "float"), ("acrobot", "double"), ("acrobot", "float"),
    ]  # fmt: skip
    assert (tmp_path / "generated" / "cartpole" / "manifest.json").is_file() and not report.checks
    # a built-in's folder names its model: it can be judged again as it is
    assert ua.validate(tmp_path / "generated" / "cartpole", precision="double", samples=2000).passed
    assert "2 models" in repr(report) and "passed" in repr(report)


@pytest.mark.slow
def test_a_failed_required_check_fails_the_job() -> None:
    from dataclasses import replace

    import sympy as sp

    good = ua.load("acrobot")
    H = sp.Matrix(good.H)
    H[0, 1] = H[0, 1] + sp.sin(good.coordinates[1]) / 10  # no longer symmetric
    broken = replace(good, H=H)
    report = ua.build([broken], stages=ua.Stage.VERIFY, samples=2000)
    assert not report.passed and any(f.startswith("verify acrobot: ") for f in report.failures), report.failures


def test_a_campaign_from_a_model_file_a_law_and_a_rig(tmp_path: Path) -> None:
    """``ua.campaign(rig, law=…)``: the rig alone (no model, no [controller]); the plant is the law's model
    loaded again from its file. A DLQR designed for one sample of delay holds the cart-pendulum on ±10 % on
    every parameter from pendulum starts within ±0.07 rad (24 seeded samples, each its own plant)."""
    import dataclasses

    model = ua.load(ROOT / "tests" / "data" / "corpus" / "cart_pendulum.toml")
    law = ua.controller(model, "dlqr", Ts=0.001, delay_steps=1, set_point="upright")
    up = model.set_points["upright"]["pendulum"]
    rig = {
        "campaign": {
            "samples": 24, "seed": 5, "parameters": {"*": 0.1}, "delay_steps": 1,
            "initial_state": {"pendulum": [up - 0.07, up + 0.07]},
            "success": {"band": {"pendulum": 0.05}, "within": 2.0},
        }
    }  # fmt: skip
    result = ua.campaign(rig, law=law, t_final=3.0)
    assert len(result.outcomes) == 24 and result.success_rate == 1.0
    assert all(up - 0.07 <= o.x0[1] <= up + 0.07 for o in result.outcomes)
    assert len({o.parameters["mp"] for o in result.outcomes}) == 24  # every sample its own plant
    assert len(repr(result)) < 200 and "24/24" in repr(result)
    in_code = dataclasses.replace(law, model=dataclasses.replace(model, origin=None))
    with pytest.raises(ModelError, match="built in code"):
        ua.campaign(rig, law=in_code)
    with pytest.raises(ModelError, match="needs the controller it judges"):
        ua.campaign(rig)


@pytest.mark.slow
def test_the_main_job_spread_over_processes_finds_what_one_process_finds() -> None:
    """Two workers (spawned processes) and one: the same checks, statuses and figures, in the models' order."""
    names = ["pendubot", "cartpole"]
    one = ua.build(names, stages=ua.Stage.VERIFY, samples=1000, workers=1)
    two = ua.build(names, stages=ua.Stage.VERIFY, samples=1000, workers=2)
    assert list(one.checks) == list(two.checks) == names
    for name in names:
        assert [(r.name, r.status, r.detail) for r in one.checks[name]] == [
            (r.name, r.status, r.detail) for r in two.checks[name]
        ]
    assert one.failures == two.failures
