"""The toolchain layer: missing tools named with their package, failures with their output, runs bounded in time."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from underact.derive.errors import BuildError, ToolchainMissing
from underact.verify.compiled import toolchain


def test_a_missing_tool_is_named_with_its_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(ToolchainMissing, match=r"arm-none-eabi-gcc is not installed: .*gcc-arm-none-eabi"):
        toolchain.require(*toolchain.CROSS, purpose="the firmware")
    assert not toolchain.cross_toolchain_available()
    with pytest.raises(ToolchainMissing, match=r"gcc is not installed: compiling x \(Debian: apt-get install gcc\)"):
        toolchain.run(["gcc", "--version"], what="compiling x")


@pytest.mark.skipif(not toolchain.available(toolchain.Tool.GCC), reason="gcc not installed")
def test_a_failing_compile_reports_the_compiler_s_message(tmp_path: Path) -> None:
    (tmp_path / "bad.c").write_text("int f(void) { return undeclared_name; }\n")
    with pytest.raises(BuildError, match=r"(?s)compiling bad\.c failed \(exit 1\).*undeclared_name"):
        toolchain.compile_c(["bad.c"], "bad.o", [*toolchain.STRICT_C, "-c"], cwd=tmp_path, what="compiling bad.c")
    assert not (tmp_path / "bad.o").exists()


@pytest.mark.skipif(not toolchain.available(toolchain.Tool.GCC), reason="gcc not installed")
def test_strict_flags_reject_what_firmware_must_not_contain(tmp_path: Path) -> None:
    # an unused variable is a warning, and the strict set makes every warning an error
    (tmp_path / "warn.c").write_text("int f(void) { int unused = 1; return 0; }\n")
    with pytest.raises(BuildError, match="unused"):
        toolchain.compile_c(["warn.c"], "warn.o", [*toolchain.STRICT_C, "-c"], cwd=tmp_path)
    (tmp_path / "ok.c").write_text("#include <math.h>\ndouble f(double x) { return sin(x); }\n")
    toolchain.compile_c(["ok.c"], "ok.o", [*toolchain.STRICT_C, "-c"], cwd=tmp_path)
    if toolchain.available(toolchain.Tool.NM):
        assert toolchain.undefined_symbols("ok.o", cwd=tmp_path) == ["sin"]


def test_a_run_over_its_time_is_stopped(tmp_path: Path) -> None:
    with pytest.raises(BuildError, match=r"did not finish within 0\.5 s"):
        toolchain.run([sys.executable, "-c", "import time; time.sleep(30)"], cwd=tmp_path, timeout=0.5)


def test_an_unloadable_library_is_named(tmp_path: Path) -> None:
    fake = tmp_path / "libnot.so"
    fake.write_text("not an ELF file")
    with pytest.raises(BuildError, match=r"libnot\.so could not be loaded"):
        toolchain.load_library(fake)
