"""Malformed model files are rejected with the project's error naming file, field and fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from underact.derive import ChainModel, Joint, Link, Parameter
from underact.derive.errors import ExpressionError, ModelError
from underact.derive.lagrange import derive_model
from underact.derive.toml_model import load_model

VALID = """
name = "twolink"
actuated = ["theta1"]
gravity = [0, "-g", 0]

[parameters]
m1 = { value = 1.0, unit = "kg" }
m2 = 0.5
l1 = 0.3
g = 9.81

[[joints]]
name = "theta1"
type = "revolute"
axis = [0, 0, 1]
link = { mass = "m1", com = ["l1/2", 0, 0], inertia = { ixx = 0, iyy = 0.01, izz = 0.01 } }

[[joints]]
name = "theta2"
type = "revolute"
axis = [0, 0, 1]
origin = { xyz = ["l1", 0, 0], rpy = [0, 0, 0] }
link = { mass = "m2", com = [0.1, 0, 0], inertia = [[0, 0, 0], [0, 0.002, 0], [0, 0, 0.002]] }
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


def test_valid_file_loads_and_derives(tmp_path: Path) -> None:
    model = derive_model(load_model(_write(tmp_path, VALID)))
    assert model.n == 2 and model.passive == [1]


# (description, replacement (old, new), field that the error must name, fragment of the reason)
CASES = [
    ("non-positive mass", ('mass = "m2"', 'mass = "-m2"'), "joints[1].link.mass", "mass must be positive"),
    ("zero mass number", ('mass = "m1"', "mass = 0"), "joints[0].link.mass", "mass must be positive"),
    (
        "inertia not symmetric",
        ("[[0, 0, 0], [0, 0.002, 0], [0, 0, 0.002]]", "[[0, 0.001, 0], [0, 0.002, 0], [0, 0, 0.002]]"),
        "joints[1].link.inertia",
        "not symmetric",
    ),
    (
        "negative principal moment",
        ("ixx = 0, iyy = 0.01, izz = 0.01", "ixx = -0.001, iyy = 0.01, izz = 0.01"),
        "joints[0].link.inertia",
        "eigenvalue",
    ),
    (
        "triangle inequality",
        ("ixx = 0, iyy = 0.01, izz = 0.01", "ixx = 0, iyy = 0.001, izz = 0.01"),
        "joints[0].link.inertia",
        "triangle inequality",
    ),
    (
        "unknown joint type",
        (
            'type = "revolute"\naxis = [0, 0, 1]\nlink = { mass = "m1"',
            'type = "spherical"\naxis = [0, 0, 1]\nlink = { mass = "m1"',
        ),
        "joints[0].type",
        "unknown joint type",
    ),
    ("zero-length axis", ("axis = [0, 0, 1]\norigin", "axis = [0, 0, 0]\norigin"), "joints[1].axis", "zero length"),
    ("actuated joint missing", ('actuated = ["theta1"]', 'actuated = ["theta3"]'), "actuated[0]", "does not exist"),
    ("duplicate joint name", ('name = "theta2"', 'name = "theta1"'), "joints[1].name", "duplicate"),
    ("joint named like a parameter", ('name = "theta2"', 'name = "l1"'), "joints[1].name", "duplicate"),
    (
        "unknown parameter in expression",
        ('com = ["l1/2", 0, 0]', 'com = ["l3/2", 0, 0]'),
        "joints[0].link.com[0]",
        "unknown name 'l3'",
    ),
    ("wrong type (bool)", ("m2 = 0.5", "m2 = true"), "parameters.m2.value", "expected a number"),
    (
        "wrong type (list as mass)",
        ('mass = "m2"', "mass = [1, 2]"),
        "joints[1].link.mass",
        "expected a number or an expression",
    ),
    ("gravity of wrong length", ('gravity = [0, "-g", 0]', 'gravity = [0, "-g"]'), "gravity", "list of 3"),
    ("unknown top-level key", ("gravity =", "gravitee = 1\ngravity ="), "gravitee", "unknown key"),
    (
        "unknown link key",
        ('link = { mass = "m1"', 'link = { mas = 1, mass = "m1"'),
        "joints[0].link.mas",
        "unknown key",
    ),
    (
        "missing joint type",
        ('type = "revolute"\naxis = [0, 0, 1]\norigin', "axis = [0, 0, 1]\norigin"),
        "joints[1].type",
        "missing",
    ),
    (
        "limits reversed",
        ("axis = [0, 0, 1]\norigin", "axis = [0, 0, 1]\nlimits = { lower = 1.0, upper = -1.0 }\norigin"),
        "joints[1].limits",
        "lower limit",
    ),
    ("no actuated joint", ('actuated = ["theta1"]', "actuated = []"), "actuated", "no actuated joint"),
    ("reserved name", ("l1 = 0.3", "pi = 0.3\nl1 = 0.3"), "parameters.pi.name", "reserved"),
    (
        "injection in expression",
        ('mass = "m1"', "mass = \"__import__('os').system('echo pwned')\""),
        "joints[0].link.mass",
        "unexpected character",
    ),
    ("function not in grammar", ('mass = "m1"', 'mass = "log(m1)"'), "joints[0].link.mass", "unknown name 'log'"),
    (
        "parameter set overrides unknown",
        ("g = 9.81", "g = 9.81\n\n[parameter_sets.heavy]\nm9 = 2.0"),
        "parameter_sets.heavy.m9",
        "unknown parameter",
    ),
    ("non-finite number", ("m2 = 0.5", "m2 = inf"), "parameters.m2.value", "finite"),
]


@pytest.mark.parametrize("why, change, field, reason", CASES, ids=[c[0] for c in CASES])
def test_malformed_file_rejected(tmp_path: Path, why: str, change: tuple[str, str], field: str, reason: str) -> None:
    old, new = change
    assert old in VALID, f"test case '{why}' does not apply to the base file"
    path = _write(tmp_path, VALID.replace(old, new, 1))
    with pytest.raises(ModelError) as err:
        load_model(path)
    msg = str(err.value)
    assert str(path) in msg, msg
    assert field in msg, msg
    assert reason in msg, msg
    assert err.value.field.startswith(field), (err.value.field, field)


def test_each_malformed_file_gets_its_own_diagnosis(tmp_path: Path) -> None:
    """The loader tells the cases apart: the errors it raises (field and reason) are pairwise distinct, for at
    least fifteen cases (a generic 'invalid model' for all of them fails this)."""
    seen: dict[tuple[str, str], str] = {}
    for k, (why, (old, new), _, _) in enumerate(CASES):
        with pytest.raises(ModelError) as err:
            (tmp_path / str(k)).mkdir()
            load_model(_write(tmp_path / str(k), VALID.replace(old, new, 1)))
        key = (err.value.field, err.value.reason)
        assert key not in seen, f"{why!r} and {seen[key]!r} get the same error: {err.value}"
        seen[key] = why
    assert len(seen) >= 15


def test_injection_is_expression_error_and_not_executed(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    text = VALID.replace('mass = "m1"', f"mass = \"__import__('os').system('touch {marker}')\"")
    with pytest.raises(ExpressionError):
        load_model(_write(tmp_path, text))
    assert not marker.exists()


def test_not_toml(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="not valid TOML"):
        load_model(_write(tmp_path, "name = ["))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="cannot read model file"):
        load_model(tmp_path / "absent.toml")


def test_python_api_validates_the_same_way() -> None:
    bad = ChainModel("x", [Joint("q1", "revolute", Link(-1.0))], ["q1"], [Parameter("a", 1.0)])
    with pytest.raises(ModelError, match=r"joints\[0\]\.link\.mass"):
        derive_model(bad)


def test_fully_actuated_chain_is_allowed_and_said() -> None:
    from underact.derive.output import to_text

    model = derive_model(ChainModel("arm", [Joint("q1", "revolute", Link(1.0, (0.5, 0, 0)))], ["q1"]))
    assert model.fully_actuated
    assert "fully actuated" in to_text(model)


def test_the_firmware_controller_tolerance_follows_the_host_float_build_within_its_limits() -> None:
    """A float image's controller vectors are judged by the same C's float error on the host (times a factor),
    never looser than that, and never for a law that is not float-safe."""
    from underact.verify.compiled.firmware import FLOAT_UNSAFE, HOST_FLOAT_FACTOR, VECTOR_TOL, controller_tolerance

    base = VECTOR_TOL["float"]
    assert controller_tolerance("double", None) == VECTOR_TOL["double"]
    assert controller_tolerance("float", None) == base
    assert controller_tolerance("float", base / 10) == base  # a well-conditioned law: the flat tolerance
    assert controller_tolerance("float", 5e-4) == HOST_FLOAT_FACTOR * 5e-4  # the law's own float conditioning
    assert controller_tolerance("float", 2 * FLOAT_UNSAFE) == base  # not float-safe: no allowance at all
