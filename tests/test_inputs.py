"""One input test per kernel entry (derive/codegen/inputs.py): the same results, NULL inputs included."""

from __future__ import annotations

import ctypes
import platform
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from helpers import SEED
from underact.derive.codegen.inputs import ZEROS, hoist_input_tests

STRICT = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wno-unused-parameter"]


def _library(tmp_path: Path, text: str, name: str) -> ctypes.CDLL:
    source = tmp_path / f"{name}.c"
    source.write_text(text)
    library = tmp_path / f"lib{name}.so"
    subprocess.run([*STRICT, "-fPIC", "-shared", "-o", str(library), str(source), "-lm"], check=True)
    return ctypes.CDLL(str(library))


def _call(lib: ctypes.CDLL, fname: str, inputs: list[np.ndarray | None], n_out: int) -> np.ndarray:
    Arg = ctypes.POINTER(ctypes.c_double) * len(inputs)
    keep = [np.ascontiguousarray(v, float) if v is not None else None for v in inputs]
    arg = Arg(*[v.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) if v is not None else None for v in keep])
    out = np.zeros(n_out)
    res = (ctypes.POINTER(ctypes.c_double) * 1)(out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    assert getattr(lib, fname)(arg, res, None, None, 0) == 0
    return out


def test_hoisted_kernels_give_casadis_results_with_and_without_null_inputs(tmp_path: Path) -> None:
    """A kernel that reads three inputs (one of them twice, one only through sin and cos): CasADi's own C and the
    hoisted C, both compiled strict, agree bit for bit on seeded inputs, and a NULL input reads as zeros in both
    (CasADi's convention); the hoisted text tests each input once and keeps no per-read test."""
    q, v, u = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("u")
    out = ca.vertcat(ca.sin(q[1]) * v[0] + u * ca.cos(q[1]), v[0] * v[1] / (2 + ca.cos(q[0])) - u)
    f = ca.Function("kernel", [q, v, u], [out])
    cg = ca.CodeGenerator("kernel.c", {"casadi_real": "double", "casadi_int": "int", "with_export": False})
    cg.add(f)
    cg.generate(str(tmp_path) + "/")
    original = (tmp_path / "kernel.c").read_text()
    hoisted = hoist_input_tests(original)
    assert "]? arg[" in original and "]? arg[" not in hoisted
    assert hoisted.count(f"arg[0] ? arg[0] : {ZEROS}") == 1 and hoisted.count(f"static const casadi_real {ZEROS}[") == 1
    a, b = _library(tmp_path, original, "original"), _library(tmp_path, hoisted, "hoisted")
    rng = np.random.default_rng(SEED)
    for _ in range(50):
        x = [rng.normal(size=2), rng.normal(size=2), rng.normal(size=1)]
        want = np.asarray(f(*x)).ravel()
        for nulls in ([], [2], [0, 1], [0, 1, 2]):
            given = [None if i in nulls else x[i] for i in range(3)]
            zeroed = [np.zeros_like(x[i]) if i in nulls else x[i] for i in range(3)]
            ours, theirs = _call(b, "kernel", given, 2), _call(a, "kernel", given, 2)
            assert np.array_equal(ours, theirs)
            np.testing.assert_array_equal(ours, np.asarray(f(*zeroed)).ravel())
        np.testing.assert_allclose(_call(b, "kernel", x, 2), want, rtol=1e-15, atol=1e-15)


def test_a_text_without_kernels_is_unchanged() -> None:
    text = "/* no kernel here */\nint x(void) { return 0; }\n"
    assert hoist_input_tests(text) == text


@pytest.mark.skipif(platform.machine() != "x86_64", reason="reads x86-64 relocations in objdump's listing")
def test_the_generated_pendubot_dynamics_test_each_input_once(tmp_path: Path) -> None:
    """The committed Pendubot C: no per-read input tests in any kernel, and its forward dynamics, compiled at -O2,
    calls sincos once where CasADi's text made gcc call sin and cos (README, issue 14)."""
    from helpers import ROOT

    folder = ROOT / "generated" / "pendubot"
    text = (folder / "pendubot_dynamics.c").read_text()
    assert "]? arg[" not in text and f"static const casadi_real {ZEROS}[" in text
    obj = tmp_path / "dyn.o"
    subprocess.run([*STRICT, "-I", str(folder), "-c", "-o", str(obj), str(folder / "pendubot_dynamics.c")], check=True)
    dump = subprocess.run(["objdump", "-dr", str(obj)], check=True, capture_output=True, text=True).stdout
    body = dump[dump.index("<pendubot_forward_dynamics_double>:") :]  # precision.h names the double build so
    body = body[: body.index("\n\n")]
    calls = [line.split()[-1] for line in body.splitlines() if "R_X86_64_PLT32" in line]
    assert calls == ["sincos-0x4"], calls
