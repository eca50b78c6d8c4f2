"""The command line, run as a user runs it: in a subprocess."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
import sympy as sp
from sympy.parsing.sympy_parser import parse_expr

from helpers import ROOT, derived, run


@pytest.mark.parametrize("sub", [[], ["models"], ["derive"], ["build"], ["bench"]])
def test_help_exits_zero(sub: list[str]) -> None:
    r = run(*sub, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage: underact" in r.stdout


def test_version() -> None:
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("underact ")


def test_models_lists_every_builtin() -> None:
    from underact.derive.models import BUILTINS

    r = run("models")
    assert r.returncode == 0
    for name in BUILTINS:
        assert name in r.stdout


def test_derive_pendubot_json_roundtrips(tmp_path: Path) -> None:
    r = run("derive", "pendubot", "--json", cache=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    for key in (
        "coordinates",
        "velocities",
        "parameters",
        "actuated",
        "H",
        "C",
        "G",
        "B",
        "regressor",
        "base_parameters",
    ):
        assert key in data
    assert data["coordinates"] == ["theta1", "theta2"]
    assert data["velocities"] == ["theta1_dot", "theta2_dot"]
    assert data["actuated"] == ["theta1"]
    assert data["parameters"]["J2"] == 0.001785
    model = derived("pendubot")
    names = model.symbols_by_name()
    for key, M in (("H", model.H), ("C", model.C)):
        parsed = sp.Matrix([[parse_expr(e, local_dict=names) for e in row] for row in data[key]])
        assert sp.expand(parsed - M) == sp.zeros(2, 2)
    assert [parse_expr(e, local_dict=names) for e in data["base_parameters"]] == model.regressor.theta_base


def test_derive_text_and_latex(tmp_path: Path) -> None:
    tex = tmp_path / "eq.tex"
    r = run("derive", "furuta", "--latex", str(tex), cache=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "H[1,1] =" in r.stdout and "passive: theta2" in r.stdout
    body = tex.read_text()
    assert r"\begin{align}" in body and r"\dot{\theta_{1}}" in body


def test_derive_nlink_options(tmp_path: Path) -> None:
    r = run("derive", "nlink", "--links", "4", "--passive", "2,3", "--json", cache=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["actuated"] == ["theta1", "theta4"] and data["passive"] == ["theta2", "theta3"]


@pytest.mark.slow
def test_derive_model_file(tmp_path: Path) -> None:
    r = run("derive", str(ROOT / "derive" / "models" / "pendubot.toml"), "--json", cache=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["H"] == json.loads(run("derive", "pendubot", "--json", cache=tmp_path).stdout)["H"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["derive", "nosuchmodel"], "unknown built-in model"),
        (["derive", "nlink", "--links", "11"], "--links: must be an integer in [2, 10], got '11'"),
        (["derive", "pendubot", "--links", "3"], "only to the nlink model"),
        (["derive", "nlink", "--passive", "a,b"], "--passive"),
    ],
)
def test_bad_arguments_give_clear_errors(args: list[str], fragment: str, tmp_path: Path) -> None:
    r = run(*args, cache=tmp_path)
    assert r.returncode == 2
    assert fragment in r.stderr and "Traceback" not in r.stderr


def test_bad_model_file_error_names_file_and_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'name = "x"\nactuated = ["q"]\n[parameters]\n[[joints]]\nname = "q"\ntype = "revolute"\nlink = { mass = "m" }\n'
    )
    r = run("derive", str(bad), cache=tmp_path)
    assert r.returncode == 2
    assert str(bad) in r.stderr and "joints[0].link.mass" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_build_prints_summary_table(tmp_path: Path) -> None:
    from underact.derive.models import BUILTINS

    # 92 s alone on a quiet 2-core machine; beside the other xdist worker on a loaded one it passed 300 s
    r = run("build", "--samples", "2000", "--validate-samples", "1000", "--skip-simulate", cache=tmp_path, timeout=900)
    assert r.returncode == 0, r.stderr + r.stdout[-3000:]
    assert "== verify" in r.stdout and "== generate + validate" in r.stdout
    for name in BUILTINS:
        assert name in r.stdout
    assert "base_params" in r.stdout


@pytest.mark.slow
def test_generate_and_validate_commands(tmp_path: Path) -> None:
    r = run("generate", "cartpole", "--out", str(tmp_path / "cp"), cache=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cp" / "cartpole_dynamics.c").exists() and (tmp_path / "cp" / "manifest.json").exists()
    r = run("validate", "cartpole", "--precision", "double", "--samples", "2000", cache=tmp_path)
    assert r.returncode == 0, r.stderr + r.stdout
    assert "cartpole_forward_dynamics" in r.stdout and "libm only" in r.stdout


@pytest.mark.slow
def test_firmware_command(tmp_path: Path) -> None:
    from underact.verify.compiled.firmware import toolchain_available

    if not toolchain_available():
        pytest.skip("arm-none-eabi-gcc / qemu-system-arm not installed")
    r = run("firmware", "furuta", "--controller", "lqr", "--out", str(tmp_path / "fw"), cache=tmp_path)
    assert r.returncode == 0, r.stderr + r.stdout
    report = json.loads((tmp_path / "fw" / "report.json").read_text())
    for key in (
        "text_bytes",
        "data_bytes",
        "bss_bytes",
        "stack_bytes",
        "instructions_per_step",
        "forward_dynamics_instructions",
        "soft_double",
        "max_rel_error",
        "passed",
    ):
        assert key in report
    assert "instructions_per_step" in r.stdout and "forward_dynamics" in r.stdout


ENERGY_FILE = """
name = "wheel"
kind = "energy"
actuated = ["phi"]
[parameters]
J = 0.01
[[coordinates]]
name = "phi"
type = "revolute"
[energy]
kinetic = "J*phi_dot^2/2"
potential = "0"
"""

BAD_CLAIM = """
name = "bad-claim"
model = "pendubot-vertical"
t_final = 0.05
initial_state = { theta1 = 1.5707963267948966, theta2 = 0.0, theta1_dot = 0.0, theta2_dot = 0.0 }
set_point = { theta1 = 1.5707963267948966, theta2 = 0.0 }
[controller]
type = "lqr"
q_weights = [1.0, 1.0, 1.0, 1.0]
[[claims]]
kind = "settle"
coordinate = "theta1"
"""


def _no_tools(tmp_path: Path) -> dict[str, str]:
    """PATH with no compiler, no binutils, no QEMU: the tools a user may not have."""
    empty = tmp_path / "empty-bin"
    empty.mkdir(exist_ok=True)
    return {"PATH": str(empty)}


@pytest.mark.parametrize(
    "case",
    [
        "validate-without-gcc",
        "firmware-without-toolchain",
        "energy-file-validate",
        "firmware-unknown-controller",
        "unknown-claim-kind",
        "set-point-unknown-coordinate",
        "generate-without-model",
        "missing-model-file",
    ],
)
@pytest.mark.slow
def test_user_mistakes_and_missing_tools_end_in_one_clear_error(case: str, tmp_path: Path) -> None:
    """Exit status 2 and one line naming what is wrong and the fix: never a traceback."""
    env: dict[str, str] = {}
    energy = tmp_path / "wheel.toml"
    energy.write_text(ENERGY_FILE)
    scenario = tmp_path / "bad-claim.toml"
    scenario.write_text(BAD_CLAIM)
    args, expected = {
        "validate-without-gcc": (["validate", "pendubot", "--samples", "10"], "gcc is not installed"),
        "firmware-without-toolchain": (["firmware", "pendubot", "--out", str(tmp_path / "fw")], "arm-none-eabi-gcc"),
        "energy-file-validate": (["validate", str(energy), "--samples", "10"], "no independent reference"),
        "firmware-unknown-controller": (
            ["firmware", "furuta", "--controller", "pid", "--out", str(tmp_path / "fw")],
            "--controller = 'pid': unknown controller (fix: this model's profile emits hybrid, lqr; "
            "any model: lqr, avsc, avsc_bl, bangbang, hybrid, asmc)",
        ),
        "unknown-claim-kind": (["simulate", str(scenario)], "claims[0].kind = 'settle': Input should be 'settles'"),
        "set-point-unknown-coordinate": (["verify", "pendubot", "--set-point", "theta9=1"], "theta9"),
        "generate-without-model": (["generate"], "give a MODEL or --all"),
        "missing-model-file": (["derive", str(tmp_path / "nowhere.toml")], "nowhere.toml"),
    }[case]
    if case.endswith(("without-gcc", "without-toolchain")):
        env = _no_tools(tmp_path)
    r = run(*args, cache=tmp_path, env=env)
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith("underact: error: "), r.stderr
    assert expected in r.stderr, r.stderr


@pytest.mark.slow
def test_debug_shows_the_traceback_and_plain_runs_do_not(tmp_path: Path) -> None:
    plain = run("derive", "tricycle", cache=tmp_path)
    debug = run("--debug", "derive", "tricycle", cache=tmp_path)
    assert plain.returncode == debug.returncode == 2
    assert "Traceback" not in plain.stderr and plain.stderr.startswith("underact: error: model = 'tricycle'")
    assert "Traceback (most recent call last)" in debug.stderr and "underact: error: model = 'tricycle'" in debug.stderr


def test_a_defect_is_reported_in_one_line(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import underact.derive.cli as derive_cli
    from underact.verify.cli import main

    def broken(args: object) -> int:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(derive_cli, "cmd_models", broken)  # the parser is built per call: it takes this one
    monkeypatch.setenv("UNDERACT_MEMORY_GIB", "0")
    assert main(["models"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("underact: internal error: ZeroDivisionError: a bug") and "Traceback" not in err
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "models"])


def test_a_command_run_in_process_leaves_the_address_space_limit_as_it_was(capsys) -> None:  # type: ignore[no-untyped-def]
    """main() caps RLIMIT_AS for its command and restores it after: a test or notebook that runs commands in its
    own process is not left capped (AddressSanitizer children then failed to map their shadow memory)."""
    import resource

    from underact.verify.cli import main

    before = resource.getrlimit(resource.RLIMIT_AS)
    assert main(["models"]) == 0
    assert resource.getrlimit(resource.RLIMIT_AS) == before


def test_no_help_text_shows_a_doubled_percent_sign() -> None:
    """argparse %-formats help strings but not descriptions: a description's "95 %%" was printed as it is."""
    from underact.verify.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subparsers.choices.items():
        assert "%%" not in sub.format_help(), name
    assert "%%" not in parser.format_help()


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["verify", "pendubot", "--pasive", "1"], "--pasive: did you mean --passive?"),
        (["verify", "pendubot", "--sampels=10"], "--sampels: did you mean --samples?"),
        (["generat", "pendubot"], "did you mean generate?"),
        (["derive", "arm3.tmol"], "no such model file"),
        (["derive", "pendubt"], "did you mean pendubot?"),
        (["simulate", "paper-pendubt"], "did you mean paper-pendubot?"),
        (["campaign", "furuta-hybrid-campain"], "did you mean furuta-hybrid-campaign?"),
        (["campaign", str(ROOT / "tests" / "data" / "robots" / "arm3.toml")], "this is a model file, not a scenario"),
        (["generate", "acrobot", "--set-point", "theta1=pi"], "controller hybrid takes no set point"),
        (["verify", "pendubot-vertical", "--set-point", "uprite"], "did you mean 'upright'?"),
        (
            ["verify", str(ROOT / "tests" / "data" / "corpus" / "rotary_pendulum.urdf")],
            "--passive: a URDF does not say which joints have no actuator (fix: name them: --passive JOINT[,JOINT…] "
            "(its moving joints: motor, pivot); --passive none for a fully actuated arm)",
        ),
    ],
)
def test_a_misspelt_flag_command_model_or_scenario_gets_the_nearest_name(
    args: list[str], said: str, tmp_path: Path
) -> None:
    r = run(*args, cwd=tmp_path)  # not the repository: a command that wrote would write under tmp_path
    assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_the_scenarios_command_lists_every_built_in_scenario_with_the_command_that_runs_it() -> None:
    from underact.verify.closedloop.scenario import builtin_scenarios

    r = run("scenarios", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [row["name"] for row in rows] == builtin_scenarios()
    for row in rows:
        verb = "campaign" if row["kind"] == "campaign" else "simulate"
        assert row["command"] == f"underact {verb} {row['name']}"
        assert (row["claims"] > 0) is (row["kind"] == "claims"), row
    table = run("scenarios")
    assert table.returncode == 0 and all(name in table.stdout for name in builtin_scenarios())


def test_every_flag_of_every_command_says_what_it_does() -> None:
    from underact.verify.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    silent = [
        (name, action.option_strings[0])
        for name, sub in subparsers.choices.items()
        for action in sub._actions
        if action.option_strings and not action.help
    ]
    assert silent == []


def test_every_command_shows_examples_that_parse() -> None:
    """Each subcommand's --help ends with examples of itself, and each example is a valid command line."""
    import shlex

    from underact.verify.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subparsers.choices.items():
        text = sub.format_help()
        assert "\nexamples:\n" in text, name
        lines = [ln.strip() for ln in text.split("\nexamples:\n", 1)[1].splitlines() if ln.strip()]
        assert lines and all(ln.startswith(f"underact {name}") for ln in lines), (name, lines)
        for line in lines:
            args = parser.parse_args(shlex.split(line)[1:])  # a bad example exits 2 here, failing the test
            assert args.command == name, line


def test_verify_takes_a_named_set_point_as_every_command_does(tmp_path: Path) -> None:
    r = run("verify", "pendubot-vertical", "--set-point", "upright", "--only", "set_point", "--json", cache=tmp_path)
    assert r.returncode == 0, r.stderr
    (check,) = json.loads(r.stdout)["checks"]
    assert check["status"] == "pass" and "upright" in check["detail"], check


@pytest.mark.slow
def test_every_command_that_writes_follows_one_out_rule(tmp_path: Path) -> None:
    """--out, else <command>-<name> in the current folder; the help of each says so (simulate and build write only
    with --out); generate without --out writes generate-<model> where it is run, never into generated/."""
    from underact.verify.cli import build_parser
    from underact.verify.commands.common import default_out

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subparsers.choices.items():
        out = next((a for a in sub._actions if "--out" in a.option_strings), None)
        if out is None or name == "bench":
            continue
        said = out.help or ""
        assert f"default: ./{name}-<" in said or "none written without it" in said, (name, said)
        assert not out.required, name
    assert default_out("design", "user cart/pole") == Path("design-user_cart_pole")
    r = run("generate", "pendubot-vertical", "--controller", "lqr", "--set-point", "upright", cwd=tmp_path,
            cache=tmp_path / "cache")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "generate-pendubot-vertical" / "manifest.json").is_file(), sorted(
        p.name for p in tmp_path.iterdir()
    )


def _in_a_terminal(args: list[str], cwd: Path, cache: Path, timeout: float = 600) -> tuple[int, str]:
    """``underact ARGS`` with its stdout and stderr on a pseudo-terminal (progress bars show only on a terminal):
    the exit code and everything the terminal received."""
    import fcntl
    import os
    import pty
    import select
    import struct
    import subprocess
    import sys
    import termios
    import time

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # a 120-column terminal
    env = {**os.environ, "UNDERACT_CACHE_DIR": str(cache)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "underact.verify.cli", *args], stdout=slave, stderr=slave, cwd=cwd, env=env
    )
    os.close(slave)
    chunks, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                data = os.read(master, 65536)
            except OSError:  # the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode(errors="replace")


@pytest.mark.slow
def test_long_commands_show_progress_on_a_terminal(tmp_path: Path) -> None:
    """generate and tune draw a progress bar on a terminal (tune's over every candidate's campaign, with an ETA)."""
    code, seen = _in_a_terminal(["generate", "pendubot-vertical", "--out", "c"], tmp_path, tmp_path / "cache")
    assert code == 0 and "generating pendubot-vertical" in seen and "%" in seen, seen[-2000:]
    (tmp_path / "s.toml").write_text(
        'extends = "furuta-hybrid-campaign"\nname = "short"\n\n[campaign]\nsamples = 4\nseed = 3\n'
        "parameters = { I0 = 0.2 }\nsample_rate_hz = 1000.0\n"
        "success = { band = { theta1 = 0.05, theta2 = 0.05 }, within = 6.0, hold = 1.0 }\n"
    )
    code, seen = _in_a_terminal(
        ["tune", "s.toml", "--candidates", "1", "--samples", "4", "--keep", "1", "--validate-samples", "4"],
        tmp_path,
        tmp_path / "cache",
    )
    assert code == 0, seen[-3000:]
    bars = [line for line in seen.replace("\r", "\n").splitlines() if line.startswith("tune s:")]
    assert bars and any("sample" in b and "<" in b for b in bars), seen[-3000:]  # tqdm's "elapsed<remaining"


def test_the_controller_flag_lists_what_its_error_accepts() -> None:
    from underact.derive.controllers.request import KINDS
    from underact.verify.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name in ("generate", "validate", "firmware", "simulate"):
        (flag,) = [a for a in subparsers.choices[name]._actions if "--controller" in a.option_strings]
        assert all(kind in (flag.help or "") for kind in KINDS), (name, flag.help)
