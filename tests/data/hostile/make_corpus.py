"""Writes the hostile-input corpus beside this file: ``python tests/data/hostile/make_corpus.py``.

Each case is one file named ``<surface>--<case>.<ext>``; the surface tells the test which
command reads it (tests/test_hostile.py): ``model`` and ``urdf`` -> ``derive FILE``,
``physics`` -> ``verify FILE``, ``scenario`` -> ``simulate FILE``, ``coriolis`` / ``bounds`` ->
``verify acrobot --coriolis/--bounds FILE``, ``cli`` -> the argument vector in the file.
``expected.json`` maps each file to a fragment its error message must contain. Every case
must end in underact's own error (exit 2, no traceback) within the test's time bound.
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
CORPUS = HERE.parent / "corpus"
BASE_MODEL = (CORPUS / "acrobot.toml").read_text()
BASE_ENERGY = """\
name = "energy-cart"
kind = "energy"
actuated = ["x"]

[parameters]
M = 1.0
m = 0.2
l = 0.5
g = 9.81

[[coordinates]]
name = "x"
type = "prismatic"

[[coordinates]]
name = "theta"

[energy]
kinetic = "(M + m)/2*x_dot^2 + m*l*cos(theta)*x_dot*theta_dot + m*l^2/2*theta_dot^2"
potential = "m*g*l*cos(theta)"
"""
BASE_URDF = (CORPUS / "rotary_pendulum.urdf").read_text()

BASE_SCENARIO = """\
name = "hostile-base"
model = "acrobot"
t_final = 0.5
set_point = { theta1 = 3.141592653589793, theta2 = 0.0 }
initial_state = { theta1 = 3.13, theta2 = 0.0, theta1_dot = 0.0, theta2_dot = 0.0 }

[controller]
type = "lqr"

[[claims]]
text = "stays up"
kind = "settles"
coordinate = "theta1"
target = 3.141592653589793
band = 0.1
within = 0.5
"""

cases: dict[str, tuple[bytes | str, str]] = {}


def case(name: str, content: bytes | str, expect: str = "") -> None:
    assert name not in cases, name
    cases[name] = (content, expect)


def model(name: str, old: str, new: str, expect: str = "") -> None:
    assert old in BASE_MODEL, old
    case(f"model--{name}.toml", BASE_MODEL.replace(old, new, 1), expect)


def scenario(name: str, old: str, new: str, expect: str = "") -> None:
    assert old in BASE_SCENARIO, old
    case(f"scenario--{name}.toml", BASE_SCENARIO.replace(old, new, 1), expect)


def urdf(name: str, old: str, new: str, expect: str = "") -> None:
    assert old in BASE_URDF, old
    case(f"urdf--{name}.urdf", BASE_URDF.replace(old, new, 1), expect)


MASS = 'm1 = { value = 1.0, unit = "kg", description = "mass of link 1" }'
COM = 'link = { mass = "m1", com = ["lc1", 0, 0]'


def mass_expr(name: str, expr: str, expect: str = "") -> None:
    model(name, COM, f'link = {{ mass = "{expr}", com = ["lc1", 0, 0]', expect)


# --- files that are not text, not TOML, too deep ---------------------------------------------
case("model--not-utf8.toml", b'name = "x"\n\xff\xfe\x00junk = 1\n', "UTF-8")
case("model--nul-bytes.toml", BASE_MODEL.replace("user-acrobot", "user\x00acrobot"), "")
case("model--empty.toml", "", "")
case("model--syntax.toml", BASE_MODEL + "\n[[joints]\n", "TOML")
case("model--deep-arrays.toml", "name = " + "[" * 5000 + "]" * 5000 + "\n", "")
case("model--deep-inline-tables.toml", "name = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n", "")
case("model--binary.toml", bytes(range(256)) * 8, "")
case("model--huge-line.toml", 'name = "' + "a" * 300_000 + '"\n', "")

# --- expressions: grammar, size and value bombs -------------------------------------------------
mass_expr("parens-198", "(" * 198 + "m1" + ")" * 198, "nest")
mass_expr("parens-5000", "(" * 5000 + "m1" + ")" * 5000, "longer")
mass_expr("unary-minus-5000", "-" * 5000 + "m1", "nest")
mass_expr("power-tower", "9^9^9", "exponent")
mass_expr("power-tower-long", "^".join(["2"] * 300), "")
mass_expr("big-exponent-literal", "m1*1e9999999", "literal")
mass_expr("tiny-exponent-literal", "m1*1e-99999999", "literal")
mass_expr("long-integer", "m1*" + "9" * 5000, "literal")
mass_expr("long-decimal", "m1*0." + "1" * 5000, "literal")
mass_expr("overflow-product", "m1*1e100*1e100*1e100*1e100", "finite")
mass_expr("sqrt-negative", "sqrt(-1)*m1", "real")
mass_expr("divide-by-zero", "m1/0", "finite")
mass_expr("zero-over-zero", "0/0", "finite")
mass_expr("log-of-zero", "m1*exp(-1e400)", "")
mass_expr("negative-mass", "-m1", "mass")
mass_expr("huge-power-symbol", "m1^999999999", "exponent")
mass_expr("long-expression", "+".join(["m1"] * 6000), "long")
mass_expr("many-terms-expand", "(" + "+".join(f"m1*{k}" for k in range(1, 400)) + ")^40", "exponent")
mass_expr("injection-import", "__import__('os').system('touch /tmp/underact-pwned')", "")
mass_expr("injection-lambda", "(lambda: 0)()", "")
mass_expr("injection-attribute", "m1.__class__", "")
mass_expr("injection-string", "'m1'", "")
mass_expr("injection-subscript", "m1[0]", "")
mass_expr("injection-semicolon", "m1; import os", "")
mass_expr("unknown-function", "gamma(m1)", "")
mass_expr("function-without-call", "sin", "")
mass_expr("atan2-one-argument", "atan2(m1)", "")
mass_expr("empty-expression", "", "")
mass_expr("only-operator", "*", "")
mass_expr("unicode-digit", "m1*\u0663", "")
mass_expr("unicode-name", "m\u2081", "")
mass_expr("trig-of-huge", "m1*sin(1e308)", "")
mass_expr("velocity-in-mass", "m1*theta1_dot", "")
model("com-imaginary", COM, 'link = { mass = "m1", com = ["lc1*sqrt(-1)", 0, 0]', "real")
model("com-infinite", COM, 'link = { mass = "m1", com = [inf, 0, 0]', "finite")
model("com-nan", COM, 'link = { mass = "m1", com = [nan, 0, 0]', "finite")
model("com-two-entries", COM, 'link = { mass = "m1", com = ["lc1", 0]', "")
model("com-string-number", COM, 'link = { mass = "m1", com = ["1e999", 0, 0]', "literal")

# --- parameter values ---------------------------------------------------------------------------
model("param-nan", MASS, 'm1 = { value = nan, unit = "kg" }', "finite")
model("param-inf", MASS, 'm1 = { value = inf, unit = "kg" }', "finite")
model("param-negative-inf", MASS, 'm1 = { value = -inf, unit = "kg" }', "finite")
model("param-string", MASS, 'm1 = { value = "heavy", unit = "kg" }', "number")
model("param-bool", MASS, 'm1 = { value = true, unit = "kg" }', "number")
model("param-array", MASS, 'm1 = { value = [1, 2], unit = "kg" }', "number")
model("param-huge", MASS, 'm1 = { value = 1e308, unit = "kg" }', "")
model("param-denormal", MASS, 'm1 = { value = 5e-324, unit = "kg" }', "")
model("param-huge-int", MASS, "m1 = 99999999999999999999999999999999999999999", "")
model("param-typo-key", MASS, 'm1 = { valeu = 1.0, unit = "kg" }', "value")
model("param-unit-number", MASS, "m1 = { value = 1.0, unit = 3 }", "string")
model("param-unit-newline", MASS, 'm1 = { value = 1.0, unit = "kg\\n#include <x>" }', "")
model("param-name-sympy", "I1 = {", "E = {", "reserved")
model("param-name-pi", "I1 = {", "pi = {", "reserved")
model("param-name-sin", "I1 = {", "sin = {", "reserved")
model("param-name-digit", "I1 = {", "1I = {", "")
model("param-name-dunder", "I1 = {", "__class__ = {", "")
model("param-name-long", "I1 = {", "I" + "x" * 300 + " = {", "")
model("param-unused-name", "I1 = {", "I1x = {", "")
model(
    "parameter-set-unknown-param", "[set_points.upright]", "[parameter_sets.fast]\nzz = 3\n\n[set_points.upright]", ""
)
model("parameter-set-nan", "[set_points.upright]", "[parameter_sets.fast]\nm1 = nan\n\n[set_points.upright]", "finite")
case(
    "model--many-parameters.toml",
    BASE_MODEL.replace("[parameters]\n", "[parameters]\n" + "".join(f"p{k} = {k}\n" for k in range(20_000))),
    "parameters",
)

# --- structure: joints, names, axes, limits, friction --------------------------------------------
model("top-level-typo", 'kind = "chain"', 'kind = "chain"\nactuaded = ["elbow"]', "actuated")
model("kind-unknown", 'kind = "chain"', 'kind = "tree"', "")
model("kind-number", 'kind = "chain"', "kind = 3", "")
model("name-number", 'name = "user-acrobot"', "name = 42", "")
model("name-long", 'name = "user-acrobot"', 'name = "' + "a" * 300 + '"', "")
model("name-casadi", 'name = "user-acrobot"', 'name = "casadi"', "CasADi")
model("name-keyword", 'name = "user-acrobot"', 'name = "while"', "keyword")
model("name-path", 'name = "user-acrobot"', 'name = "../../etc/passwd"', "")
model("name-newline", 'name = "user-acrobot"', 'name = "a\\nb"', "")
model("name-comment", 'name = "user-acrobot"', 'name = "a*/b"', "")
model("actuated-unknown", 'actuated = ["elbow"]', 'actuated = ["wrist"]', "")
model("actuated-empty", 'actuated = ["elbow"]', "actuated = []", "")
model("actuated-duplicate", 'actuated = ["elbow"]', 'actuated = ["elbow", "elbow"]', "")
model("actuated-string", 'actuated = ["elbow"]', 'actuated = "elbow"', "")
model("gravity-short", 'gravity = [0, "-g", 0]', "gravity = [0, 1]", "")
model("gravity-nan", 'gravity = [0, "-g", 0]', "gravity = [0, nan, 0]", "finite")
model("gravity-expression-bomb", 'gravity = [0, "-g", 0]', 'gravity = [0, "-g^99999999", 0]', "exponent")
model("joint-type-unknown", 'type = "revolute"', 'type = "spherical"', "")
model("joint-name-duplicate", 'name = "elbow"', 'name = "shoulder"', "")
model("joint-name-sympy", 'name = "elbow"', 'name = "oo"', "")
model("joint-no-link", COM, 'lonk = { mass = "m1", com = ["lc1", 0, 0]', "")
model("axis-zero", "axis = [0, 0, 1]", "axis = [0, 0, 0]", "axis")
model("axis-nan", "axis = [0, 0, 1]", "axis = [0, 0, nan]", "finite")
model("axis-huge", "axis = [0, 0, 1]", "axis = [0, 0, 1e308]", "")
model("axis-four", "axis = [0, 0, 1]", "axis = [0, 0, 1, 0]", "")
model("axis-strings", "axis = [0, 0, 1]", 'axis = ["x", 0, 1]', "")
model(
    "joints-fifty",
    "[[joints]]",
    "".join(f'[[joints]]\nname = "j{k}"\ntype = "revolute"\nlink = {{ mass = 1 }}\n\n' for k in range(50))
    + "[[joints]]",
    "joints",
)
model("inertia-nan", 'iyy = "I1"', "iyy = nan", "finite")
model("inertia-negative", 'izz = "I1"', "izz = -1", "")
model("inertia-wrong-key", 'iyy = "I1"', 'iyy = "I1", iqq = 1', "")
model(
    "limits-reversed",
    '[[joints]]\nname = "elbow"',
    '[[joints]]\nname = "elbow"\nlimits = { lower = 1, upper = -1 }',
    "",
)
model("limits-nan", '[[joints]]\nname = "elbow"', '[[joints]]\nname = "elbow"\nlimits = { lower = nan, upper = 1 }', "")
model("friction-negative", '[[joints]]\nname = "elbow"', '[[joints]]\nname = "elbow"\nfriction = { viscous = -1 }', "")
model("friction-nan", '[[joints]]\nname = "elbow"', '[[joints]]\nname = "elbow"\nfriction = { coulomb = nan }', "")
model("origin-nan", '[[joints]]\nname = "elbow"', '[[joints]]\nname = "elbow"\norigin = { rpy = [nan, 0, 0] }', "")
model("origin-huge", '[[joints]]\nname = "elbow"', '[[joints]]\nname = "elbow"\norigin = { xyz = [1e308, 0, 0] }', "")
model("length-1e308", 'l1 = { value = 1.0, unit = "m"', 'l1 = { value = 1e308, unit = "m"', "")
model("set-point-unknown", "shoulder = 1.5707963267948966", "wrist = 1.0", "")
model("set-point-nan", "shoulder = 1.5707963267948966", "shoulder = nan", "finite")
model("set-point-string", "shoulder = 1.5707963267948966", 'shoulder = "up"', "")
model("controller-unknown-type", "[set_points.upright]", '[controllers.x]\ntype = "pid"\n\n[set_points.upright]', "")
model("controller-name-unicode", "[set_points.upright]", '[controllers."θ"]\ntype = "lqr"\n\n[set_points.upright]', "")
model(
    "controller-weights-nan",
    "[set_points.upright]",
    '[controllers.lqr]\ntype = "lqr"\nq_weights = [nan, 1, 1, 1]\n\n[set_points.upright]',
    "finite",
)
model(
    "controller-weights-negative",
    "[set_points.upright]",
    '[controllers.lqr]\ntype = "lqr"\nq_weights = [-1, 1, 1, 1]\n\n[set_points.upright]',
    "",
)
model(
    "controller-u-max-nan",
    "[set_points.upright]",
    '[controllers.lqr]\ntype = "lqr"\nu_max = nan\n\n[set_points.upright]',
    "finite",
)
model(
    "controller-u-max-negative",
    "[set_points.upright]",
    '[controllers.lqr]\ntype = "lqr"\nu_max = -3\n\n[set_points.upright]',
    "",
)
model(
    "controller-r-zero",
    "[set_points.upright]",
    '[controllers.lqr]\ntype = "lqr"\nr_weight = 0\n\n[set_points.upright]',
    "",
)
model(
    "controller-set-point-unknown",
    "[set_points.upright]",
    '[controllers.lqr]\ntype = "lqr"\nset_point = "sideways"\n\n[set_points.upright]',
    "",
)

# --- energy models: physics at load time -------------------------------------------------------
for name, kinetic, expect in [
    ("kinetic-zero", "0", "kinetic"),
    ("kinetic-negative", "-(x_dot^2 + theta_dot^2)", "kinetic"),
    ("kinetic-singular", "x_dot^2", "kinetic"),
    ("kinetic-cubic", "x_dot^3 + theta_dot^2", "quadratic"),
    ("kinetic-nonpolynomial", "sin(x_dot) + theta_dot^2", "quadratic"),
    ("kinetic-indefinite", "x_dot^2 - theta_dot^2", "kinetic"),
    ("kinetic-imaginary", "sqrt(-1)*x_dot^2 + theta_dot^2", "real"),
    ("kinetic-bomb", "(x + theta)^1000*x_dot^2 + theta_dot^2", "exponent"),
    ("kinetic-huge-power", "x^999999999*x_dot^2 + theta_dot^2", "exponent"),
]:
    lines = BASE_ENERGY.splitlines()
    idx = next(i for i, line in enumerate(lines) if line.strip().startswith("kinetic"))
    lines[idx] = f'kinetic = "{kinetic}"'
    case(f"model--energy-{name}.toml", "\n".join(lines) + "\n", expect)
for name, potential, expect in [
    ("potential-velocity", "x_dot*g", ""),
    ("potential-bomb", "9^9^9*x", "exponent"),
    ("potential-unknown-name", "h*x", "unknown name"),
]:
    lines = BASE_ENERGY.splitlines()
    idx = next(i for i, line in enumerate(lines) if line.strip().startswith("potential"))
    lines[idx] = f'potential = "{potential}"'
    case(f"model--energy-{name}.toml", "\n".join(lines) + "\n", expect)

# --- URDF files and wrappers ---------------------------------------------------------------------
urdf("mass-negative", '<mass value="0.3"/>', '<mass value="-0.3"/>', "")
urdf("mass-nan", '<mass value="0.3"/>', '<mass value="nan"/>', "")
urdf("mass-text", '<mass value="0.3"/>', '<mass value="heavy"/>', "")
urdf("inertia-inf", 'ixx="0.0001"', 'ixx="inf"', "")
urdf("axis-zero", '<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "")
urdf("origin-nan", '<origin xyz="0 0 0.15" rpy="0 0 0"/>', '<origin xyz="0 0 0.15" rpy="nan 0 0"/>', "")
urdf("floating", 'type="continuous"', 'type="floating"', "")
urdf("unknown-type", 'type="continuous"', 'type="ball"', "")
urdf("missing-parent", '<parent link="base"/>', '<parent link="nowhere"/>', "")
urdf("cycle", '<parent link="base"/><child link="arm"/>', '<parent link="pendulum"/><child link="arm"/>', "")
urdf("truncated", "</robot>", "", "")
urdf("xml-syntax", "<robot", "<<robot", "")
urdf("no-joints", '<joint name="motor"', '<joint_x name="motor"', "")
urdf("damping-negative", '<dynamics damping="0.002"/>', '<dynamics damping="-1"/>', "")
case(
    "urdf--billion-laughs.urdf",
    '<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
    + "".join(f'<!ENTITY lol{k} "{("&lol" + (str(k - 1) if k > 1 else "") + ";") * 10}">' for k in range(1, 10))
    + ']>\n<robot name="&lol9;"><link name="a"/></robot>\n',
    "",
)
case(
    "urdf--external-entity.urdf",
    '<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n<robot name="&x;"><link name="a"/></robot>\n',
    "",
)
case("urdf--not-utf8.urdf", b'<?xml version="1.0"?>\n<robot name="\xff\xfe"/>\n', "")
case("urdf--empty.urdf", "", "")
case("urdf--deep.urdf", "<robot>" + "<a>" * 20_000 + "</a>" * 20_000 + "</robot>", "")
WRAP = 'kind = "urdf"\nfile = "../corpus/rotary_pendulum.urdf"\npassive = ["pivot"]\n'
case("model--urdf-wrapper-missing-file.toml", WRAP.replace("../corpus/rotary_pendulum.urdf", "nothing.urdf"), "")
case("model--urdf-wrapper-directory.toml", WRAP.replace("../corpus/rotary_pendulum.urdf", "."), "")
case("model--urdf-wrapper-passive-unknown.toml", WRAP.replace('["pivot"]', '["wrist"]'), "")
case("model--urdf-wrapper-typo.toml", WRAP + "pasive = []\n", "passive")
case("model--urdf-wrapper-file-number.toml", WRAP.replace('"../corpus/rotary_pendulum.urdf"', "3"), "")
case("model--urdf-wrapper-symbolic-unknown.toml", WRAP + 'symbolic = ["wing"]\n', "")
case(
    "model--urdf-wrapper-self.toml", WRAP.replace("../corpus/rotary_pendulum.urdf", "model--urdf-wrapper-self.toml"), ""
)

# --- scenarios -------------------------------------------------------------------------------------
scenario("t-final-huge", "t_final = 0.5", "t_final = 1e308", "t_final")
scenario("t-final-negative", "t_final = 0.5", "t_final = -1", "t_final")
scenario("t-final-nan", "t_final = 0.5", "t_final = nan", "t_final")
scenario("t-final-zero", "t_final = 0.5", "t_final = 0", "t_final")
scenario("t-final-string", "t_final = 0.5", 't_final = "long"', "t_final")
case("scenario--output-dt-tiny.toml", BASE_SCENARIO + "\n[solver]\noutput_dt = 1e-12\n", "output_dt")
case("scenario--output-dt-negative.toml", BASE_SCENARIO + "\n[solver]\noutput_dt = -0.1\n", "output_dt")
case("scenario--solver-method-unknown.toml", BASE_SCENARIO + '\n[solver]\nmethod = "Euler"\n', "method")
case("scenario--solver-rtol-negative.toml", BASE_SCENARIO + "\n[solver]\nrtol = -1\n", "rtol")
case("scenario--solver-atol-nan.toml", BASE_SCENARIO + "\n[solver]\natol = nan\n", "atol")
case("scenario--solver-max-step-zero.toml", BASE_SCENARIO + "\n[solver]\nmax_step = 0\n", "max_step")
case("scenario--solver-typo.toml", BASE_SCENARIO + "\n[solver]\nrtoll = 1e-6\n", "rtol")
case("scenario--firmware-ts-tiny.toml", BASE_SCENARIO + "\n[firmware]\nTs = 1e-9\n", "Ts")
case("scenario--firmware-ts-negative.toml", BASE_SCENARIO + "\n[firmware]\nTs = -0.001\n", "Ts")
case("scenario--firmware-ts-string.toml", BASE_SCENARIO + '\n[firmware]\nTs = "fast"\n', "Ts")
scenario("model-unknown", 'model = "acrobot"', 'model = "tricycle"', "tricycle")
scenario("model-missing-file", 'model = "acrobot"', 'model = "nothing.toml"', "")
scenario("model-number", 'model = "acrobot"', "model = 7", "")
scenario("model-directory", 'model = "acrobot"', 'model = "."', "")
scenario("initial-state-unknown", "theta2_dot = 0.0 }", "theta2_dot = 0.0, theta9 = 1 }", "theta9")
scenario("initial-state-nan", "theta1 = 3.13,", "theta1 = nan,", "finite")
scenario("initial-state-huge", "theta1_dot = 0.0,", "theta1_dot = 1e300,", "")
scenario("initial-state-string", "theta1 = 3.13,", 'theta1 = "up",', "")
scenario("set-point-nan", "set_point = { theta1 = 3.141592653589793", "set_point = { theta1 = nan", "finite")
scenario("controller-unknown", 'type = "lqr"', 'type = "mpc"', "")
scenario("controller-weights-nan", 'type = "lqr"', 'type = "lqr"\nq_weights = [nan, 1, 1, 1]', "")
scenario("controller-weights-short", 'type = "lqr"', 'type = "lqr"\nq_weights = [1, 1]', "q_weights")
scenario("controller-u-max-nan", 'type = "lqr"', 'type = "lqr"\nu_max = nan', "")
scenario("controller-typo", 'type = "lqr"', 'type = "lqr"\nr_wieght = 1', "r_weight")
scenario("claim-kind-unknown", 'kind = "settles"', 'kind = "dances"', "")
scenario("claim-band-negative", "band = 0.1", "band = -0.1", "band")
scenario("claim-band-nan", "band = 0.1", "band = nan", "band")
scenario("claim-within-huge", "within = 0.5", "within = 1e308", "within")
scenario("claim-coordinate-unknown", 'coordinate = "theta1"', 'coordinate = "theta7"', "theta7")
scenario("claim-target-string", "target = 3.141592653589793", 'target = "up"', "")
scenario("claims-not-array", "[[claims]]", "[claims]", "")
scenario("top-typo", "t_final = 0.5", "t_final = 0.5\ninitial_sate = {}", "initial_state")
scenario("parameter-set-unknown", "t_final = 0.5", 't_final = 0.5\nparameter_set = "heavy"', "heavy")
case("scenario--not-utf8.toml", b'model = "acrobot"\n\xc3\x28 = 1\n', "UTF-8")
case("scenario--syntax.toml", BASE_SCENARIO + "\n[[claims]\n", "TOML")
case("scenario--deep.toml", BASE_SCENARIO + "x = " + "[" * 5000 + "]" * 5000 + "\n", "")

# --- campaign tables ----------------------------------------------------------------------------------
CAMPAIGN = (HERE.parents[2] / "verify" / "closedloop" / "scenarios" / "acrobot-lqr-campaign.toml").read_text()


def campaign(name: str, old: str, new: str, expect: str = "") -> None:
    assert old in CAMPAIGN, old
    case(f"campaign--{name}.toml", CAMPAIGN.replace(old, new, 1), expect)


campaign("parameter-unknown", 'parameters = { "*" = 0.1 }', "parameters = { mass = 0.1 }", "campaign.parameters.mass")
campaign("parameter-range", 'parameters = { "*" = 0.1 }', 'parameters = { "*" = 1.5 }', "less than 1")
campaign("parameter-nan", 'parameters = { "*" = 0.1 }', 'parameters = { "*" = nan }', "finite")
campaign("samples-zero", "samples = 200", "samples = 0", "samples")
campaign("samples-huge", "samples = 200", "samples = 1e9", "samples")
case(
    "campaign--work-huge.toml",
    CAMPAIGN.replace("samples = 200", "samples = 1000000").replace("t_final = 5.0", "t_final = 500.0"),
    "samples × steps",
)
campaign("seed-negative", "seed = 1", "seed = -1", "seed")
campaign("delay-huge", "delay_steps = 1", "delay_steps = 100000", "delay_steps")
campaign("typo", "delay_steps = 1", "delay_step = 1", "delay_steps")
campaign("rate-zero", "sample_rate_hz = 1000.0", "sample_rate_hz = 0.0", "sample_rate_hz")
campaign("rate-huge", "sample_rate_hz = 1000.0", "sample_rate_hz = 1e9", "sample_rate_hz")
case(
    "campaign--steps-too-many.toml",
    CAMPAIGN.replace("t_final = 5.0", "t_final = 500.0").replace("sample_rate_hz = 1000.0", "sample_rate_hz = 1e5"),
    "steps",
)
campaign("range-reversed", "theta2 = [-0.05, 0.05]", "theta2 = [0.05, -0.05]", "low > high")
campaign("range-short", "theta2 = [-0.05, 0.05]", "theta2 = [0.05]", "theta2")
campaign("range-unknown", "theta2 = [-0.05, 0.05]", "theta9 = [-0.05, 0.05]", "theta9")
campaign("quantization-unknown", "theta2 = 0.0007669903939428206 }", "theta7 = 0.001 }", "theta7")
campaign("quantization-negative", "theta2 = 0.0007669903939428206 }", "theta2 = -0.001 }", "quantization")
campaign("filter-nan", "velocity_filter_hz = 50.0", "velocity_filter_hz = nan", "finite")
campaign("band-unknown", "band = { theta1 = 0.05, theta2 = 0.1 }", "band = { theta5 = 0.05 }", "theta5")
campaign("band-empty", "band = { theta1 = 0.05, theta2 = 0.1 }", "band = {}", "band")
campaign("within-long", "within = 4.0", "within = 40.0", "longer than t_final")
campaign("no-success", "success = { band", "successes = { band", "success")
campaign("controller-swing-up", "[controller]", '[swing_up]\ntype = "energy"\n\n[controller]', "swing")
campaign("no-campaign", "[campaign]", "[campaign_x]", "campaign")
# the rig a campaign adds (issue 13): joint friction and a DC motor; the hybrid controller's table
RIG = "success = { band = { theta1 = 0.05, theta2 = 0.1 }, within = 4.0, hold = 1.0 }"
campaign("friction-joint", RIG, RIG + "\nplant = { friction = { elbow = { viscous = 0.1 } } }", "elbow")
campaign("friction-negative", RIG, RIG + "\nplant = { friction = { theta2 = { coulomb = -0.1 } } }", "coulomb")
campaign("friction-key", RIG, RIG + "\nplant = { friction = { theta2 = { stiction = 0.1 } } }", "stiction")
campaign(
    "motor-no-voltage", RIG, RIG + "\nplant = { motor = { resistance = 1.0, torque_constant = 0.1 } }", "voltage_max"
)
campaign(
    "motor-zero-resistance",
    RIG,
    RIG + "\nplant = { motor = { resistance = 0.0, torque_constant = 0.1, voltage_max = 12.0 } }",
    "resistance",
)
campaign("hybrid-energy", 'type = "lqr"', 'type = "hybrid"\nenergy = "kinetic"', "energy")
campaign("hybrid-gain", 'type = "lqr"', 'type = "hybrid"\ngains = { k_engery = 1.0 }', "k_engery")
campaign("hybrid-hysteresis", 'type = "lqr"', 'type = "hybrid"\nhysteresis = 0.5', "hysteresis")

# --- verify inputs: a Coriolis matrix and bounding functions ----------------------------------------
GOOD_C = [["0", "0"], ["0", "0"]]
for name, content, expect in [
    ("syntax", "{", "JSON"),
    ("not-utf8", b'{"C": "\xff"}', "UTF-8"),
    ("empty", "", "JSON"),
    ("list", "[]", ""),
    ("shape", json.dumps({"C": [["0"]]}), "2×2"),
    ("not-strings", json.dumps({"C": [[{}, "0"], ["0", "0"]]}), ""),
    ("nan", '{"C": [[NaN, 0], [0, 0]]}', "finite"),
    ("infinity", '{"C": [[Infinity, 0], [0, 0]]}', "finite"),
    ("bool", json.dumps({"C": [[True, "0"], ["0", "0"]]}), ""),
    ("deep", '{"C": ' + "[" * 20_000 + "]" * 20_000 + "}", ""),
    ("unknown-name", json.dumps({"C": [["zeta", "0"], ["0", "0"]]}), "zeta"),
    ("bomb", json.dumps({"C": [["theta1_dot^999999999", "0"], ["0", "0"]]}), "exponent"),
    ("parens", json.dumps({"C": [["(" * 1000 + "0" + ")" * 1000, "0"], ["0", "0"]]}), "nest"),
    ("huge-literal", json.dumps({"C": [["1e99999999", "0"], ["0", "0"]]}), "literal"),
    ("injection", json.dumps({"C": [["__import__('os')", "0"], ["0", "0"]]}), ""),
    ("extra-key", json.dumps({"C": GOOD_C, "D": 1}), ""),
    ("huge-int", '{"C": [[' + "9" * 5000 + ", 0], [0, 0]]}", ""),
]:
    case(f"coriolis--{name}.json", content, expect)
for name, content, expect in [
    ("syntax", "{", "JSON"),
    ("not-utf8", b'{"W1": "\xff"}', "UTF-8"),
    ("missing-w2", json.dumps({"W1": ["1"]}), "W2"),
    ("empty-w1", json.dumps({"W1": [], "W2": ["1"]}), "W1"),
    ("not-list", json.dumps({"W1": "1", "W2": ["1"]}), "W1"),
    ("bomb", json.dumps({"W1": ["theta1_dot^999999999"], "W2": ["1"]}), "exponent"),
    (
        "expand-bomb",
        json.dumps({"W1": ["(theta1_dot + theta2_dot + e_theta1 + e_theta2)^200"], "W2": ["1"]}),
        "exponent",
    ),
    ("nan", '{"W1": [NaN], "W2": ["1"]}', "finite"),
    ("unknown-name", json.dumps({"W1": ["speed"], "W2": ["1"]}), "speed"),
    ("deep", '{"W1": ' + "[" * 20_000 + "]" * 20_000 + "}", ""),
    ("many-terms", json.dumps({"W1": ["1"] * 20_000, "W2": ["1"]}), "W1"),
    ("extra-key", json.dumps({"W1": ["1"], "W2": ["1"], "W3": ["1"]}), "W3"),
    ("complex", json.dumps({"W1": ["sqrt(-1)"], "W2": ["1"]}), "real"),
]:
    case(f"bounds--{name}.json", content, expect)

# --- command-line values ------------------------------------------------------------------------------
for name, argv, expect in [
    ("samples-zero", ["verify", "acrobot", "--samples", "0"], "--samples"),
    ("samples-negative", ["verify", "acrobot", "--samples", "-5"], "--samples"),
    ("samples-huge", ["verify", "acrobot", "--samples", "1000000000000"], "--samples"),
    ("param-box-nan", ["verify", "acrobot", "--param-box", "nan"], "--param-box"),
    ("param-box-negative", ["verify", "acrobot", "--param-box", "-0.1"], "--param-box"),
    ("param-box-one", ["verify", "acrobot", "--param-box", "1.5"], "--param-box"),
    ("k1-inf", ["verify", "acrobot", "--k1", "inf"], "--k1"),
    ("k1-nan", ["verify", "acrobot", "--k1", "nan"], "--k1"),
    ("k2-negative", ["verify", "acrobot", "--k2", "-1"], "--k2"),
    ("seed-negative", ["verify", "acrobot", "--seed", "-1"], "--seed"),
    ("only-typo", ["verify", "acrobot", "--only", "symetry"], "symmetry"),
    ("only-empty", ["verify", "acrobot", "--only", ","], "--only"),
    ("set-point-garbage", ["verify", "acrobot", "--set-point", "theta1=="], "--set-point"),
    ("set-point-nan", ["verify", "acrobot", "--set-point", "theta1=nan,theta2=0"], "finite"),
    ("set-point-unknown", ["verify", "acrobot", "--set-point", "theta9=0"], "theta9"),
    ("links-zero", ["derive", "nlink", "--links", "0"], "links"),
    ("links-huge", ["derive", "nlink", "--links", "1000"], "links"),
    ("passive-bad", ["derive", "nlink", "--links", "3", "--passive", "x,y"], "passive"),
    ("passive-out-of-range", ["derive", "nlink", "--links", "3", "--passive", "9"], "passive"),
    ("model-unknown", ["derive", "tricycle"], "tricycle"),
    ("model-missing-file", ["derive", "{tmp}/nothing.toml"], "nothing.toml"),
    ("model-directory", ["derive", "{tmp}"], ""),
    ("model-name-long", ["derive", "a" * 300], ""),
    ("model-dangling-link", ["derive", "{tmp}/dangling.toml"], ""),
    ("t-final-nan", ["simulate", "acrobot", "--t-final", "nan"], "--t-final"),
    ("t-final-huge", ["simulate", "acrobot", "--t-final", "1e308"], "--t-final"),
    ("t-final-negative", ["simulate", "acrobot", "--t-final", "-1"], "--t-final"),
    ("offset-nan", ["simulate", "acrobot", "--offset", "nan"], "--offset"),
    ("offset-huge", ["simulate", "acrobot", "--offset", "1e300"], "--offset"),
    ("out-is-file", ["generate", "acrobot", "--out", "{tmp}/file.txt"], "is a file"),
    ("out-unwritable", ["generate", "acrobot", "--out", "/proc/underact-out"], ""),
    ("out-dot-foreign", ["generate", "acrobot", "--out", "{tmp}"], "--force"),
    ("simulate-out-is-file", ["simulate", "acrobot", "--t-final", "0.1", "--out", "{tmp}/file.txt"], ""),
    ("validate-samples-zero", ["validate", "acrobot", "--samples", "0"], "--samples"),
    ("validate-samples-huge", ["validate", "acrobot", "--samples", "100000000000"], "--samples"),
    ("firmware-loop-offset-nan", ["firmware", "acrobot", "--out", "{tmp}/fw", "--loop-offset", "nan"], "--loop-offset"),
    ("controller-unknown", ["generate", "acrobot", "--controller", "mpc", "--out", "{tmp}/g"], "mpc"),
    ("controller-set-point-nan", ["generate", "acrobot", "--set-point", "theta1=nan", "--out", "{tmp}/g"], ""),
    ("bench-links-huge", ["bench", "derive", "--max-links", "1000"], "--max-links"),
    ("bench-cap-nan", ["bench", "derive", "--cap", "nan"], "--cap"),
    ("build-samples-zero", ["build", "--samples", "0"], "--samples"),
]:
    case(f"cli--{name}.json", json.dumps(argv), expect)


def main() -> None:
    for old in HERE.glob("*--*"):
        old.unlink()
    for name, (content, _) in cases.items():
        path = HERE / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    expected = {name: expect for name, (_, expect) in sorted(cases.items())}
    (HERE / "expected.json").write_text(json.dumps(expected, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    print(f"{len(cases)} hostile cases written to {HERE}")


if __name__ == "__main__":
    main()
