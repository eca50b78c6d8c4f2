"""The generated controller cross-compiled for Cortex-M4F and run under QEMU (needs the Debian toolchain)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from helpers import derived
from underact.verify.compiled.firmware import HOST_FLOAT_FACTOR, VECTOR_TOL, firmware, toolchain_available

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not toolchain_available(), reason="arm-none-eabi-gcc / qemu-system-arm not installed (.ci/run installs them)"
    ),
]


# the float AVSC's targets: step < 1 500 instructions, worst stack < 512 B, controller + dynamics code < 16 KB
AVSC_TARGETS = (1500, 512, 16 * 1024)


@pytest.mark.parametrize(
    "name, controller, precision, targets",
    [
        ("pendubot", "avsc_bl", "float", AVSC_TARGETS),
        ("furuta", "lqr", "float", None),
        ("furuta", "lqr", "double", None),  # the double path (1e-9) of the C and its host comparison
        ("furuta", "hybrid", "float", None),  # the firmware precision (its double build is the campaigns')
    ],
)
def test_firmware_image_runs_and_matches_host(
    name: str, controller: str, precision: str, targets: tuple[int, int, int] | None, tmp_path: Path
) -> None:
    r = firmware(derived(name), tmp_path, controller, precision)
    assert (tmp_path / "report.json").exists()
    assert r.passed, r
    # the image carries only the kernels the chip runs: the plant's forward dynamics and RK4 step
    text = (tmp_path / "src" / f"{name}_dynamics.c").read_text()
    entries = set(re.findall(r"^(?:CASADI_SYMBOL_EXPORT )?int (\w+)\(const casadi_real\*\* arg", text, re.M))
    assert entries == {f"{name}_forward_dynamics", f"{name}_rk4_step"}, entries
    assert r.max_rel_error <= (1e-4 if precision == "float" else 1e-9)
    assert r.closed_loop.max_angle_difference_rad <= r.closed_loop.tolerance_rad
    assert r.closed_loop.max_velocity_difference <= r.closed_loop.velocity_tolerance  # the whole state
    if precision == "float":  # the same C in float on the host: its own error, the target's judge
        host = r.controller_host_float_rel_error
        assert host is not None and 0 <= host <= VECTOR_TOL["float"], host  # these laws are float-safe
        assert r.controller_tolerance == max(VECTOR_TOL["float"], HOST_FLOAT_FACTOR * host)
        assert r.controller_max_rel_error <= r.controller_tolerance
    else:
        assert r.controller_host_float_rel_error is None and r.controller_tolerance == VECTOR_TOL["double"]
    if precision == "float":
        assert r.soft_double is False
        for syms in r.nm_undefined.values():
            assert not any(s.startswith("__aeabi_d") for s in syms)
    assert r.instructions_per_step > 50 and r.stack_bytes.painted > 0
    # the plant's forward dynamics counted alone; in float (the FPU's precision) a 2-DOF kernel with a sincos
    # and a few divisions takes hundreds of instructions, in double (software routines on an M4F) far more
    assert r.forward_dynamics_instructions > 30, r.forward_dynamics_instructions
    if precision == "float":
        assert r.forward_dynamics_instructions < 2000, r.forward_dynamics_instructions
    if targets is not None:  # the same image, judged against the firmware targets
        instructions, stack, code = targets
        assert r.instructions_per_step < instructions, r.instructions_per_step
        assert max(r.stack_bytes.painted, r.stack_bytes.stack_usage_su) < stack, r.stack_bytes
        assert r.code_bytes < code, r.code_bytes


@pytest.mark.parametrize("precision", ["float", "double"])
def test_multi_input_controller_on_the_target(precision: str, tmp_path: Path) -> None:
    """Two actuated joints (nlink3, joint 3 passive): the host reference uses every row of K."""
    from underact.derive import derive_model
    from underact.derive.models import nlink

    model = derive_model(nlink(3, passive=[3]))
    r = firmware(model, tmp_path, "lqr", precision)
    assert model.m == 2
    assert r.passed, r
    assert r.controller_max_rel_error <= (1e-4 if precision == "float" else 1e-9)


def test_urdf_model_on_the_target_and_a_diverging_loop_named(tmp_path: Path) -> None:
    """The URDF arm's LQR through the firmware path; from 0.05 rad its loop diverges, and the error says so."""
    from helpers import ROOT
    from underact.derive import derive_model
    from underact.derive.errors import ModelError
    from underact.derive.models import load

    model = derive_model(load(str(ROOT / "tests" / "data" / "robots" / "arm3.toml")))
    with pytest.raises(ModelError, match="--loop-offset"):
        firmware(model, tmp_path / "far", "lqr", "double")
    r = firmware(model, tmp_path / "near", "lqr", "double", loop_offset=0.001)
    assert r.passed, r
    assert r.closed_loop.max_angle_difference_rad <= 1e-6 and r.max_rel_error <= 1e-9
