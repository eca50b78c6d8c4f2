"""One table per controller family, read alike by model files and scenarios (derive.controllers.tables).

The same table text builds the same law from a scenario's ``[controller]`` and a model file's
``[controllers.NAME]``; a model file can declare every family; defaults live in the design functions;
errors name the key, the family's allowed keys and the nearest one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import underact as ua
from underact.derive.controllers.asmc import asmc
from underact.derive.controllers.tables import FAMILY_TABLES, ASMCTable, controller_table
from underact.derive.errors import ModelError
from underact.verify.closedloop.scenario import build_controller

CORPUS = Path(__file__).parent / "data" / "corpus"
UPRIGHT = [1.5707963267948966, 0.0]
TABLES = {
    "lqr": 'type = "lqr"\nq_weights = [10, 1, 1, 1]\nr_weight = 2.0\nu_max = 3.0\n',
    "asmc": 'type = "asmc"\nq_weights = [10, 1, 1, 1]\ngains = { k_s = 4.0, Gamma_2 = 0.2 }\nu_max = 5.0\n',
    "dlqr": 'type = "dlqr"\nTs = 0.002\ndelay_steps = 1\n'
    "observer = { measurement_noise = 1e-4, process_torque = 0.01 }\n",
}


def _model_file(tmp_path: Path, name: str, table: str) -> Path:
    text = (CORPUS / "acrobot.toml").read_text()
    head, joints = text.split("[[joints]]", 1)
    path = tmp_path / f"acrobot_{name}.toml"
    path.write_text(f'{head}[controllers.{name}]\nset_point = "upright"\n{table}\n[[joints]]{joints}')
    return path


def _as_data(table: str) -> dict[str, object]:
    import tomllib

    return tomllib.loads(table)


@pytest.mark.parametrize("family", list(TABLES))
def test_a_model_file_and_a_scenario_build_the_same_law_from_the_same_table(family: str, tmp_path: Path) -> None:
    model = ua.load(_model_file(tmp_path, family, TABLES[family]), cache=False)
    (from_file,) = model.profile.controllers(model)
    from_scenario = build_controller(model, _as_data(TABLES[family]), UPRIGHT)
    assert from_file.name == family and from_file.family is from_scenario.family
    assert from_file.gains == pytest.approx(from_scenario.gains, rel=1e-12, abs=1e-12)
    assert from_file.state_names == from_scenario.state_names and from_file.u_max == from_scenario.u_max
    assert tuple(from_file.reference) == pytest.approx(UPRIGHT)


def test_every_family_a_model_file_declares_reaches_the_generated_c(tmp_path: Path) -> None:
    model = ua.load(_model_file(tmp_path, "dlqr", TABLES["dlqr"]), cache=False)
    manifest = ua.generate(model, None, tmp_path / "c")
    entry = manifest["controllers"]["dlqr"]
    assert entry["function"] == "user_acrobot_dlqr_step"
    assert any(s.startswith("xhat") or "hat" in s for s in entry["states"]), entry["states"]  # the observer's state


def test_defaults_are_the_design_function_s_own() -> None:
    model = ua.load(CORPUS / "acrobot.toml")
    Q = np.eye(4)
    table_law = ASMCTable(type="asmc").build(model, UPRIGHT)  # type: ignore[arg-type]
    direct = asmc(model, UPRIGHT, Q, np.eye(1))  # type: ignore[arg-type]
    assert table_law.gains == direct.gains
    one = ASMCTable(type="asmc", gains={"Gamma_2": 0.5}).build(model, UPRIGHT)  # type: ignore[arg-type]
    assert one.gains["Gamma_1"] == direct.gains["Gamma_1"] and one.gains["Gamma_2"] == 0.5


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('type = "lqr"\nr_wieght = 1\n', r"controllers\.x\.r_wieght: unknown key \(fix: did you mean 'r_weight'\?"),
        ('type = "lqr"\ndelay_steps = 1\n', r"controllers\.x\.delay_steps: unknown key .*allowed here: .*q_weights"),
        ('type = "pid"\n', r"controllers\.x\.type = 'pid': unknown controller type \(fix: avsc, .*pfl\)"),
        ('type = "asmc"\ngains = { k = 1 }\n', r"controllers\.x\.gains\.k: unknown gain"),
        (
            'type = "dlqr"\nTs = 0\n',
            r"acrobot_x\.toml: controllers\.x\.Ts = 0: Input should be greater than or equal to",
        ),
        (
            'type = "lqr"\nq_weights = [1, 1]\n',
            r"controllers\.x\.q_weights = \[1\.0, 1\.0\]: q_weights needs 4",
        ),
    ],
)
def test_a_bad_table_names_the_file_the_key_and_the_fix(table: str, message: str, tmp_path: Path) -> None:
    path = _model_file(tmp_path, "x", table)
    with pytest.raises(ModelError, match=message) as caught:
        model = ua.load(path, cache=False)
        model.profile.controllers(model)  # some faults show when the law is designed
    assert "acrobot_x.toml" in str(caught.value) or "controllers.x" in str(caught.value)


def test_every_family_has_one_table_and_the_scenario_schema_is_their_union() -> None:
    from underact.verify.closedloop.schema import ScenarioFile

    assert set(FAMILY_TABLES) == {"avsc", "lqr", "dlqr", "hybrid", "asmc", "bangbang", "energy", "pfl"}
    annotation = str(ScenarioFile.model_fields["controller"].annotation)
    assert all(t.__name__ in annotation for t in set(FAMILY_TABLES.values()))
    with pytest.raises(ModelError, match=r"scenario: controller\.type = 'nope'"):
        controller_table({"type": "nope"}, "scenario")


@pytest.mark.parametrize("family", list(TABLES))
def test_settings_given_to_ua_controller_and_the_cli_build_the_model_file_s_law(family: str, tmp_path: Path) -> None:
    """``ua.controller(model, family, **settings)`` and ``--setting KEY=VALUE`` read the same table as a model file."""
    import tomllib

    from underact.derive.controllers.request import parse_settings, requested_laws, settings_request

    model = ua.load(_model_file(tmp_path, family, TABLES[family]), cache=False)
    (from_file,) = model.profile.controllers(model)
    settings = {k: v for k, v in tomllib.loads(TABLES[family]).items() if k != "type"}
    from_api = ua.controller(model, family, set_point="upright", **settings)
    texts = [f"{key}={value}" for key, value in (line.split(" = ", 1) for line in TABLES[family].splitlines()[1:])]
    (from_cli,) = requested_laws(model, settings_request(family, "upright", parse_settings(texts)))
    for law in (from_api, from_cli):
        assert law.family is from_file.family and law.state_names == from_file.state_names
        assert law.gains == pytest.approx(from_file.gains, rel=1e-12, abs=1e-12)
        assert law.request is not None and law.request.table == settings


def test_a_setting_changes_the_design_it_names() -> None:
    """r_weight = 10 gives python-control's LQR gain for R = 10 (not the default R = 1)."""
    import control as ct

    model = ua.load("cartpole")
    law = ua.controller(model, "lqr", r_weight=10.0, q_weights=[10.0, 10.0, 1.0, 1.0])
    sys = model.linearize(law.reference)
    K, _, _ = ct.lqr(sys.A, sys.B, np.diag([10.0, 10.0, 1.0, 1.0]), 10.0 * np.eye(1))
    ours = np.array([law.gains[f"K_1_{j + 1}"] for j in range(4)])
    assert ours == pytest.approx(np.asarray(K)[0], rel=1e-8)
    default = ua.controller(model, "lqr")
    assert np.array([default.gains[f"K_1_{j + 1}"] for j in range(4)]) != pytest.approx(ours, rel=1e-3)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda m: ua.controller(m, "asmc", gains={"kk": 1.0}), "settings.gains.kk: unknown gain"),
        (lambda m: ua.controller(m, "asmc", r_weight=-1.0), "settings.r_weight = -1"),
        (lambda m: ua.controller(m, "avsc_bl", r_weight=1.0), "ask for its family"),
        (lambda m: ua.controller(m, "lqr", r_weight=object()), "must be numbers, strings, lists or tables"),
        (lambda m: ua.controller(m, "lqr", type="dlqr"), "the family is --controller's"),
    ],
)
def test_bad_settings_name_the_key_and_the_fix(call: object, message: str) -> None:
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace(".", r"\.")):
        call(ua.load("furuta"))  # type: ignore[operator]


@pytest.mark.parametrize(
    ("texts", "message"),
    [(["x"], "expected KEY=VALUE"), (["a..b=1"], "names joined by dots"), (["a=[1,"], "not a TOML value"),
     (["a=1", "a=2"], "given twice")],
)  # fmt: skip
def test_bad_setting_text_is_refused(texts: list[str], message: str) -> None:
    from underact.derive.controllers.request import parse_settings

    with pytest.raises(ModelError, match=message):
        parse_settings(texts)
