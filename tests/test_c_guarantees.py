"""The generated C keeps its guarantees under any flags, and no string reaches it unescaped (issue 11, item 3)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from helpers import ROOT, derived
from underact.derive.codegen.generate import float_build_flags, generate

DRIVER = ROOT / "tests" / "data" / "c" / "guard_under_flags.c"
FLAG_SETS = [["-O2"], ["-O2", "-ffast-math"], ["-Ofast"], ["-O2", "-ffinite-math-only"]]


@pytest.fixture(scope="module")
def acrobot_c(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("guard") / "acrobot"
    generate(derived("acrobot"), out)
    return out


def _run_driver(folder: Path, flags: list[str], precision: str) -> dict[str, float]:
    extra = float_build_flags("acrobot") if precision == "float" else []
    exe = folder.parent / f"driver-{precision}-{'_'.join(f.strip('-') for f in flags)}"
    strict = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    sources = [str(folder / "acrobot_controller.c"), str(folder / "acrobot_controllers.c"), str(DRIVER)]
    cmd = ["gcc", *strict, *flags, *extra, f"-I{folder}", *sources, "-o", str(exe), "-lm"]
    build = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
    assert build.returncode == 0, build.stderr[-2000:]
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True, timeout=30).stdout
    return {k: float(v) for k, v in re.findall(r"(\w+) (-?[\d.e+-]+|nan|inf)", out)}


@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("flags", FLAG_SETS, ids=lambda f: " ".join(f))
def test_nan_guard_and_settings_checks_survive_fast_math(acrobot_c: Path, flags: list[str], precision: str) -> None:
    r = _run_driver(acrobot_c, flags, precision)
    assert r["init"] == 0 and r["ok"] == 0
    assert r["nan"] == 1 and r["inf"] == 1 and r["dt"] == 1  # NaN/Inf state or sample time: fault 1
    assert r["u_nan"] == 0.0  # the safe torque (safe_u = 0), never NaN
    assert r["umax_nan"] == 2 and r["umax_neg"] == 2 and r["safe"] == 2 and r["gain"] == 2  # settings fault 2
    assert r["u_umax"] == 0.0
    # u_max = 0 is a configuration fault, not "no limit"; no limit is the explicit flag, which init sets only for a
    # law without a limit (the acrobot's LQR has none)
    assert r["init_no_limit"] == 1 and r["umax_zero"] == 2 and r["no_limit"] == 0
    if flags != ["-O2"]:
        # the hazard is real: under these flags gcc folds a comparison-based finiteness test to "finite"
        assert r["naive"] == 1, "the compiler kept v - v == v - v; the test no longer shows the hazard"


EVIL_UNIT = "kg */ int evil(void) { return 42; } /* \\"
EVIL_SET = "table */ #include <stdio.h> /*"


def _hostile_model(tmp_path: Path) -> Path:
    text = (ROOT / "tests" / "data" / "corpus" / "acrobot.toml").read_text()
    text = text.replace('unit = "kg", description = "mass of link 1"', f"unit = '{EVIL_UNIT}'")  # TOML literal
    text = text.replace('kind = "chain"', f'kind = "chain"\ndefault_parameter_set = "{EVIL_SET}"')
    path = tmp_path / "hostile.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_strings_from_a_model_and_the_command_line_cannot_inject_code(tmp_path: Path) -> None:
    """A unit that closes the comment, a set name with a directive, an --out path with a newline and */ in it:
    the C compiles strictly, defines nothing the model did not, and the Makefile holds no injected rule."""
    from helpers import run

    model_file = _hostile_model(tmp_path)
    assert EVIL_UNIT in model_file.read_text()
    out = tmp_path / "out\nall:\n\ttouch INJECTED\n*/ x"
    r = run("generate", str(model_file), "--out", str(out))
    assert r.returncode == 0, r.stderr
    params = next(out.glob("*_params.h")).read_text()
    assert "int evil" in params and "*/ int evil" not in params  # kept as text, inside the comment
    build = subprocess.run(["make", "-C", str(out), "PRECISION=float"], capture_output=True, text=True, check=False)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    assert not (out / "INJECTED").exists() and not (tmp_path / "INJECTED").exists()
    symbols = subprocess.run(["nm", *map(str, out.glob("*.o"))], capture_output=True, text=True, check=True).stdout
    assert " evil" not in symbols
    for header in out.glob("*.h"):  # preprocessed: comments are gone, so what is left is what the C says
        cpp = subprocess.run(["gcc", "-E", "-P", str(header)], capture_output=True, text=True, check=True).stdout
        assert "evil" not in cpp and "stdio" not in cpp and "INJECTED" not in cpp, header.name
    for f in out.iterdir():
        if f.suffix in (".c", ".h") or f.name == "Makefile":
            assert "\ntouch INJECTED" not in f.read_text(), f.name


@pytest.mark.parametrize(
    ("name", "why"),
    [
        pytest.param("casadi", "CasADi", marks=pytest.mark.slow),
        pytest.param("int", "keyword", marks=pytest.mark.slow),
        ("x" * 65, "at most 64"),
        ("tête", "not an identifier"),
    ],
)
def test_model_names_that_would_break_the_c_are_refused(tmp_path: Path, name: str, why: str) -> None:
    from helpers import run

    text = (ROOT / "tests" / "data" / "corpus" / "acrobot.toml").read_text().replace('"user-acrobot"', f'"{name}"')
    path = tmp_path / "m.toml"
    path.write_text(text, encoding="utf-8")
    r = run("generate", str(path), "--out", str(tmp_path / "g"))
    assert r.returncode == 2 and why in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "g").exists()


def test_interpolation_refuses_what_escapes_a_comment() -> None:
    from underact.derive.codegen.ctext import Verbatim, interpolated
    from underact.derive.errors import CodegenError

    assert interpolated("kg·m²") == "kg·m²" and interpolated(3) == 3
    assert interpolated(Verbatim("/* mine */")) == "/* mine */"
    for bad in ("a */ b", "line\nbreak", "tab\tx", "a /* b", "back\\slash"):
        with pytest.raises(CodegenError, match="refused to write"):
            interpolated(bad)
