"""Generated C: up to date, headed, atomic, strict-clean, and equal to the independent reference."""

from __future__ import annotations

import ctypes
import difflib
import json
import math
import re
import shlex
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, derived
from underact.derive import derive_model
from underact.derive.codegen.functions import c_name
from underact.derive.codegen.generate import default_controllers, generate
from underact.derive.models import BUILTINS
from underact.derive.origin import ModelOrigin
from underact.verify.compiled.validate import FREESTANDING_RUNTIME, LIBM_FLOAT, build, validate

REFRESH = "underact generate --all --out generated"


@pytest.mark.parametrize("name", list(BUILTINS))
def test_generated_folder_is_up_to_date(name: str, tmp_path: Path) -> None:
    model = replace(derived(name), origin=ModelOrigin.of(name))  # as `generate --all` loads it
    committed = ROOT / "generated" / c_name(model.name)
    fresh = generate(model, tmp_path / c_name(model.name), source=REFRESH).out
    assert committed.is_dir(), f"generated/{c_name(model.name)} is missing: run `{REFRESH}`"
    names = sorted(p.name for p in fresh.iterdir())
    assert names == sorted(p.name for p in committed.iterdir()), f"file list differs: run `{REFRESH}`"
    for n in names:
        a, b = (committed / n).read_text(), (fresh / n).read_text()
        if a != b:
            diff = "".join(
                list(difflib.unified_diff(a.splitlines(True), b.splitlines(True), f"generated/{n}", f"fresh/{n}"))[:40]
            )
            pytest.fail(f"generated/{c_name(model.name)}/{n} is stale; refresh with `{REFRESH}`\n{diff}")


def test_every_generated_file_says_do_not_edit() -> None:
    files = [p for p in (ROOT / "generated").rglob("*") if p.is_file()]
    assert files
    for p in files:
        head = p.read_text()[:600]
        if p.name == "manifest.json":
            assert '"inputs_hash"' in head and '"tools"' in head
        else:
            assert "do not edit" in head, p
    assert "generated/** linguist-generated=true" in (ROOT / ".gitattributes").read_text()


def test_interrupted_generation_leaves_previous_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    model = derived("pendubot")
    out = tmp_path / "pendubot"
    generate(model, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    from underact.derive import outdir

    def boom(*a, **k):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt("interrupted")

    monkeypatch.setattr(outdir, "swap_in", boom)
    with pytest.raises(KeyboardInterrupt):
        generate(model, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".pendubot.")]  # no temporary left behind


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("name", ["pendubot", "furuta"])
def test_paper_models_validate_with_100k_samples(name: str, precision: str) -> None:
    r = validate(derived(name), precision, samples=100_000, seed=3)
    assert r.libm_only, r.nm_undefined
    fd = r.forward_dynamics_40_digits
    assert fd is not None and fd.passed and fd.samples == 40, fd  # every state judged, none discarded
    for f in r.functions:
        assert f.samples == 100_000
        assert f.passed, f
    if precision == "float":
        for syms in r.nm_undefined.values():
            assert all(s in LIBM_FLOAT | FREESTANDING_RUNTIME or s.endswith("_step_float") for s in syms), (
                syms
            )  # no double math


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pendubot-vertical", "furuta-rigid", "acrobot", "cartpole", "nlink"])
def test_other_builtins_validate_in_double(name: str) -> None:
    r = validate(derived(name), "double", samples=20_000, seed=4)
    assert r.libm_only
    bad = [f for f in r.functions if not f.passed]
    assert not bad, bad


def test_nan_guard_fires_and_keeps_state(tmp_path: Path) -> None:
    model = derived("pendubot")
    L = build(model, "double", tmp_path)
    fn = L.lib.pendubot_avsc_api_batch
    fn.argtypes = [
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_double,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_void_p,
    ]
    x = np.array(
        [
            [0.1, 0.2, 0.3, 0.4],
            [math.nan, 0, 0, 0],
            [0, math.inf, 0, 0],
            [0, 0, -math.inf, 0],
            [1e300, 1e300, 1e300, 1e300],
            [5e-324, 0, 0, 0],
        ]
    )
    c = np.tile(np.linspace(0.1, 0.7, 7), (x.shape[0], 1))
    u = np.zeros((x.shape[0], 1))
    c_out = np.zeros_like(c)
    fault = np.zeros(x.shape[0], dtype=np.int32)
    fn(x.shape[0], x.ctypes.data, c.ctypes.data, 1e-3, u.ctypes.data, c_out.ctypes.data, fault.ctypes.data)
    assert list(fault[:4]) == [0, 1, 1, 1]
    assert np.all(u[1:4] == 0.0) and np.array_equal(c_out[1:4], c[1:4])  # safe torque, state kept
    assert fault[4] == 1  # 1e300 overflows inside the kernel: the output check catches it
    assert fault[5] == 0 and np.all(np.isfinite(u[5]))  # denormal input is fine
    assert np.all(np.isfinite(u[fault == 0]))


@pytest.mark.slow
def test_closed_loop_parity_lqr_20s_double() -> None:
    """C controller API + C RK4 kernel vs the numpy reference over 20 s at 1 kHz (smooth loop)."""
    from underact.verify.compiled.validate import closed_loop_parity

    r = closed_loop_parity(
        derived("pendubot-vertical"), controller="lqr", t_final=20.0, dt=1e-3, x0=[math.pi / 2 + 0.1, -0.1, 0.0, 0.0]
    )
    assert r.steps == 20_000
    assert r.max_abs_difference <= 1e-9, r


@pytest.mark.slow
def test_closed_loop_parity_boundary_layer_avsc_20s_double() -> None:
    """The paper's Pendubot scenario with a boundary-layer AVSC (sat(s/ε), ε = 1 rad/s, wide enough for the
    10 kHz sampled loop not to chatter): C firmware API + C RK4 vs the numpy reference, 20 s, equal to 1e-9."""
    from underact.derive.controllers import AVSCOptions, Switching, designed_avsc
    from underact.verify.compiled.validate import closed_loop_parity

    model = derived("pendubot")
    law = designed_avsc(model, AVSCOptions(switching=Switching.SAT, epsilon=1.0), name="avsc_parity")
    r = closed_loop_parity(model, controller="avsc_parity", t_final=20.0, dt=1e-4, law=law)
    assert r.steps == 200_000
    assert r.max_abs_difference <= 1e-9, r
    assert abs(r.final_state_c[0] - math.pi / 4) < 0.01  # link 1 reached its set point, as in the continuous-time run


@pytest.mark.slow
def test_closed_loop_avsc_boundary_layer_diverges_from_rounding_level(tmp_path: Path) -> None:
    """The sampled boundary-layer AVSC loop chatters: C and numpy agree to 1e-9 only at first, then
    rounding-level differences grow — recorded here so that a change in this behaviour is noticed."""
    from underact.verify.compiled.validate import closed_loop_parity

    r = closed_loop_parity(derived("pendubot"), controller="avsc_bl", t_final=2.0, dt=5e-4)
    assert r.first_time_difference_above_1e_9 is not None and r.first_time_difference_above_1e_9 > 0.0
    assert np.allclose(r.final_state_c[:2], r.final_state_numpy[:2], atol=0.05)  # positions still close after 2 s


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pendubot", "furuta"])
def test_sanitizers_clean_and_nan_guard_fires(name: str) -> None:
    from underact.verify.compiled.sanitize import sanitize

    r = sanitize(derived(name), samples=20_000)
    assert r.clean, r.stdout[-2000:] + r.stderr
    lines = [line for line in r.stdout.splitlines() if "guard fired" in line]
    assert len(lines) == len(default_controllers(derived(name))) > 0, r.stdout  # one line per controller, each judged
    for line in lines:
        fired, total = (int(v) for v in re.findall(r"guard fired on (\d+) of (\d+) non-finite", line)[0])
        assert fired == total > 1000, line


def test_a_model_file_without_a_controller_generates_and_builds(tmp_path: Path) -> None:
    """derive/models/pendubot.toml has no named set point: the C carries the dynamics and no controller."""
    from underact.derive.models import load

    model = derive_model(load(str(ROOT / "derive" / "models" / "pendubot.toml")))
    assert default_controllers(model) == []
    L = build(model, "double", tmp_path)
    assert L.controllers == [] and L.undefined[f"{c_name(model.name)}_controller.c"] == []
    header = (L.folder / f"{c_name(model.name)}_controller.h").read_text()
    assert "carries no controller" in header


@pytest.mark.slow
def test_regenerate_hint_reproduces_the_folder(tmp_path: Path) -> None:
    """The command written into the files (and the manifest) rebuilds the same folder, options included."""
    import json

    from helpers import run

    out = tmp_path / "n 4"
    r = run(
        "generate",
        "nlink",
        "--links",
        "4",
        "--passive",
        "3,4",
        "--precision",
        "float",
        "--out",
        str(out),
        cache=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    hint = manifest["regenerate"]
    assert "--links 4" in hint and "--passive 3,4" in hint and "--precision float" in hint
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    r = run(*shlex.split(hint)[1:], cache=tmp_path)
    assert r.returncode == 0, r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == first
    assert manifest["options"]["precision"] == "float"


USER_PROGRAM = r"""
#include <stdio.h>
HEADERS
int main(void) {
  static furuta_lqr_ctl_t ctl;
  furuta_real x[4] = {0.0, 0.05, 0.0, 0.0}, u[1], H[4], q[2] = {0.0, 0.05};
  const casadi_real* arg[furuta_mass_matrix_SZ_ARG];
  casadi_real* res[furuta_mass_matrix_SZ_RES];
  furuta_lqr_ctl_init(&ctl);
  furuta_lqr_ctl_step(&ctl, x, 1e-3f, u);
  arg[0] = q; res[0] = H;
  furuta_mass_matrix(arg, res, 0, 0, 0);
  printf("%.6f %.6f\n", (double)u[0], (double)H[0]);
  return 0;
}
"""


@pytest.mark.parametrize(
    ("library", "program"), [("double", "double"), ("float", "float"), ("float", "double"), ("double", "float")]
)
@pytest.mark.parametrize("include", ["library", "headers"])
def test_a_library_used_in_the_other_precision_does_not_build(
    tmp_path: Path, library: str, program: str, include: str
) -> None:
    """A float library used from a program compiled as double (or the reverse) stops the build: at compile time
    through <m>_library.h (written by make with the library's precision), at link time through the
    precision-named symbols when the program includes the headers directly. Matching builds run."""
    import shutil
    import subprocess

    if shutil.which("gcc") is None or shutil.which("make") is None:
        pytest.skip("gcc / make not installed")
    out = tmp_path / "furuta"
    generate(derived("furuta"), out)
    subprocess.run(["make", "-s", f"PRECISION={library}"], cwd=out, check=True, capture_output=True)
    headers = (
        '#include "furuta_library.h"'
        if include == "library"
        else '#include "furuta_dynamics.h"\n#include "furuta_controller.h"'
    )
    (out / "main.c").write_text(USER_PROGRAM.replace("HEADERS", headers))
    # the program says its precision (-Dcasadi_real=...); through <m>_library.h one that says none gets the library's
    flags = (
        [f"-Dcasadi_real={program}"]
        if include == "library"
        else (["-Dcasadi_real=float"] if program == "float" else [])
    )
    r = subprocess.run(
        ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", *flags, "main.c", "libfuruta.a", "-lm", "-o", "main"],
        cwd=out,
        capture_output=True,
        text=True,
        check=False,
    )
    if include == "library" and library == program:
        unsaid = subprocess.run(
            ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "main.c", "libfuruta.a", "-lm", "-o", "main2"],
            cwd=out,
            capture_output=True,
            text=True,
            check=False,
        )
        assert unsaid.returncode == 0, unsaid.stderr
    if library == program:
        assert r.returncode == 0, r.stderr
        ran = subprocess.run(["./main"], cwd=out, capture_output=True, text=True, check=True)
        u, H00 = map(float, ran.stdout.split())
        assert math.isfinite(u) and H00 > 0
    elif include == "library":
        assert r.returncode != 0
        assert f"libfuruta.a was built with casadi_real = {library}" in r.stderr, r.stderr
    else:
        assert r.returncode != 0
        assert f"furuta_lqr_ctl_step_{program}" in r.stderr and "undefined reference" in r.stderr, r.stderr


def test_cmake_build_records_its_precision(tmp_path: Path) -> None:
    """The CMake build (UNDERACT_FLOAT=ON) links libm, builds strictly and writes <m>_library.h with float."""
    import shutil
    import subprocess

    if shutil.which("cmake") is None or shutil.which("gcc") is None:
        pytest.skip("cmake / gcc not installed")
    src = tmp_path / "furuta"
    generate(derived("furuta"), src)
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(src), "-B", str(build), "-DUNDERACT_FLOAT=ON"], ["cmake", "--build", str(build)]):
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert r.returncode == 0, r.stdout + r.stderr
    assert "#define FURUTA_LIBRARY_REAL float" in (build / "furuta_library.h").read_text()


def test_importing_underact_pins_the_blas_kernels_before_numpy_loads() -> None:
    """generated/ is reproducible across CPUs only if OpenBLAS runs the same kernels (derive.determinism)."""
    import os
    import subprocess
    import sys

    from underact.derive import BLAS_CORETYPE

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    probe = "import underact.verify.cli, os, sys; print(os.environ.get('OPENBLAS_CORETYPE'), 'numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], check=False, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [BLAS_CORETYPE, "True"]  # pinned, and NumPy loaded after that
    mine = {**env, "OPENBLAS_CORETYPE": "Prescott"}
    chosen = subprocess.run([sys.executable, "-c", probe], check=True, env=mine, capture_output=True, text=True)
    assert chosen.stdout.split()[0] == "Prescott"  # a user's own choice stands


_GENERATE_PROBE = """
import sys, warnings
if sys.argv[1] == "numpy-first":
    import numpy  # noqa: F401  OpenBLAS chooses its kernels by this CPU
import underact as ua
model = ua.load(sys.argv[4])
if sys.argv[3] == "settings":
    laws = [ua.controller(model, "dlqr", Ts=0.002, delay_steps=1, r_weight=10.0)]
elif sys.argv[3] == "in-code":  # built by its design function: the profile's law of its name is another one
    import numpy as np
    from underact.derive.controllers.lqr import lqr
    laws = [lqr(model, [0.4, 0.0], np.diag([10.0, 1.0, 1.0, 1.0]))]
else:
    laws = None
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    manifest = ua.generate(model, laws, sys.argv[2])
print(sorted({w.category.__name__ for w in caught}), manifest.get("design_blas"))
print(*(w.message for w in caught), file=sys.stderr)
"""


def _generate_in_child(order: str, out: Path, laws: str, model: str = "furuta") -> tuple[str, str, str]:
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    probe = [sys.executable, "-c", _GENERATE_PROBE, order, str(out), laws, model]
    done = subprocess.run(probe, check=False, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    warned, _, recorded = done.stdout.partition(" ")
    return warned, recorded, done.stderr


def _native_kernels() -> str:
    """The kernels NumPy picks on this CPU by itself."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    native = "import numpy; from threadpoolctl import threadpool_info as t; print(t()[0].get('architecture'))"
    return subprocess.run([sys.executable, "-c", native], check=True, env=env, capture_output=True, text=True).stdout


@pytest.mark.slow
def test_generate_writes_the_same_c_whichever_was_imported_first(tmp_path: Path) -> None:
    """NumPy imported before underact runs the CPU's own BLAS kernels (the Furuta pendulum's designs then differ in
    their last digits on an AVX-512 machine); ua.generate writes the folder on the pinned kernels anyway (a child
    process rebuilds the model and laws from their origin): the same bytes as with underact imported first, and
    nothing to warn about."""
    user_file = str(Path(__file__).parent / "data" / "corpus" / "cart_pendulum.toml")
    for model, laws in (("furuta", "profile"), (user_file, "settings")):
        for order in ("underact-first", "numpy-first"):
            warned, recorded, _ = _generate_in_child(order, tmp_path / laws / order, laws, model)
            assert warned == "[]" and recorded.startswith("None"), (order, warned, recorded)
        first, second = (_listing(tmp_path / laws / o) for o in ("underact-first", "numpy-first"))
        assert first.keys() == second.keys() and first == second


@pytest.mark.slow
def test_a_law_built_in_code_is_generated_here_and_said_not_reproducible(tmp_path: Path) -> None:
    """A law from a design function has no request a child could rebuild it from (the profile's law of its name
    has other gains, which the child detects): generated in the caller's process, with the warning and the
    kernels recorded when they are not the pinned ones."""
    from underact.derive.determinism import BLAS_CORETYPE

    own = _native_kernels().strip()
    warned, recorded, stderr = _generate_in_child("numpy-first", tmp_path / "f", "in-code")
    if own == BLAS_CORETYPE:
        assert warned == "[]" and recorded.startswith("None")
    else:
        assert warned == "['DesignNotReproducible']" and "NumPy was imported before underact" in stderr
        assert f"'pinned': '{BLAS_CORETYPE}'" in recorded and own in recorded


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_every_committed_manifest_has_the_documented_format() -> None:
    """generated/*/manifest.json against :class:`Manifest` (docs/reference/files.md renders its schema); a key the
    schema does not know, or another writer, is refused."""
    from pydantic import TypeAdapter, ValidationError

    from underact.derive.codegen.manifest import Manifest

    schema = TypeAdapter(Manifest)
    manifests = sorted((ROOT / "generated").glob("*/manifest.json"))
    assert len(manifests) == len(BUILTINS)
    for path in manifests:
        data = schema.validate_json(path.read_bytes())
        assert set(data["files"]) == {p.name for p in path.parent.iterdir()} - {"manifest.json"}, path
    data = json.loads(manifests[0].read_text())
    unlisted = {k: v for k, v in data.items() if k != "files"}
    for bad in ({**data, "extra": 1}, {**data, "written_by": "someone"}, unlisted):
        with pytest.raises(ValidationError):
            schema.validate_python(bad)
