"""A six-joint UR5-class arm from a URDF, its elbow actuator failed: the new-user path at the size of an
industrial arm. Its dynamics C stays small enough to embed, builds strictly in both precisions, equals the
numpy Newton–Euler reference and Pinocchio's own reading of the same URDF, and the exact structural checks
pass on it."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, SEED
from underact.derive import derive_model
from underact.derive.codegen.functions import model_functions
from underact.derive.codegen.generate import generate
from underact.derive.model import DerivedModel
from underact.derive.urdf_model import load_urdf
from underact.verify.compiled.validate import FREESTANDING_RUNTIME, LIBM_FLOAT
from underact.verify.dynamics_bench import STRUCTURAL_CHECKS, TARGET_ARM
from underact.verify.properties.checks import Context, run_checks
from underact.verify.reference.dynamics import ReferenceDynamics, reference_for
from underact.verify.status import Status

ARM = ROOT / "tests" / "data" / "robots" / "ur5_failed_elbow.urdf"
PASSIVE = "elbow_joint"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def arm() -> DerivedModel:
    return derive_model(load_urdf(ARM, passive=[PASSIVE]))


def _states(n: int, m: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(SEED)
    return rng.uniform(-np.pi, np.pi, (count, n)), rng.uniform(-2, 2, (count, n)), rng.uniform(-5, 5, (count, m))


def test_the_arm_has_six_joints_and_one_passive(arm: DerivedModel) -> None:
    assert arm.n == 6 and arm.m == 5
    assert [str(arm.coordinates[i]) for i in range(arm.n) if i not in arm.actuated] == [PASSIVE]


def test_its_generated_dynamics_are_small_and_build_strictly_in_both_precisions(
    arm: DerivedModel, tmp_path: Path
) -> None:
    out = tmp_path / "ur5"
    generate(arm, out)
    dynamics = out / "ur5_failed_elbow_dynamics.c"
    assert dynamics.stat().st_size <= TARGET_ARM["c_kilobytes"] * 1000, dynamics.stat().st_size
    for precision in ("double", "float"):
        subprocess.run(["make", "-s", "-C", str(out), f"PRECISION={precision}"], check=True, capture_output=True)
        undefined = subprocess.run(
            ["nm", "-u", str(out / "ur5_failed_elbow_dynamics.o")], check=True, capture_output=True, text=True
        ).stdout.split()
        symbols = {s for s in undefined if s != "U"}
        allowed = LIBM_FLOAT | FREESTANDING_RUNTIME
        if precision == "double":
            allowed = allowed | {s[:-1] for s in LIBM_FLOAT}
        assert symbols <= allowed, symbols - allowed  # float: no double math routine


def test_its_kernels_equal_the_newton_euler_reference(arm: DerivedModel) -> None:
    funcs = {f.name().removeprefix("ur5_failed_elbow_"): f for f in model_functions(arm).functions}
    ref = ReferenceDynamics(reference_for(arm))
    q, qd, u = _states(arm.n, arm.m, 40)
    qdd_ref = ref.forward_dynamics(q, qd, u)
    for k in range(len(q)):
        qdd = funcs["forward_dynamics"](q[k], qd[k], u[k]).full().ravel()
        assert np.allclose(qdd, qdd_ref[k], rtol=1e-9, atol=1e-9 * np.max(np.abs(qdd_ref[k]))), k
        tau = funcs["inverse_dynamics"](q[k], qd[k], qdd_ref[k]).full().ravel()
        assert np.allclose(tau, ref.B @ u[k], rtol=1e-9, atol=1e-9), k
        H = funcs["mass_matrix"](q[k]).full()
        assert np.allclose(H, ref.ref.mass_matrix(q[k]), rtol=1e-12, atol=1e-12), k
    # the RK4 step calls the forward-dynamics kernel four times: one step equals the reference's
    x = np.concatenate([q[0], qd[0]])
    step = funcs["rk4_step"](x, u[0], 1e-3).full().ravel()
    assert np.allclose(step, ref.rk4_step(x, u[0], 1e-3), rtol=1e-12, atol=1e-12)


def test_pinocchio_reads_the_same_arm_from_the_urdf(arm: DerivedModel) -> None:
    pin = pytest.importorskip("pinocchio")
    pmodel = pin.buildModelFromUrdf(str(ARM))
    data = pmodel.createData()
    assert pmodel.nq == arm.n
    fd = next(f for f in model_functions(arm).functions if f.name().endswith("_forward_dynamics"))
    B = np.array(arm.B.tolist(), float)
    q, qd, u = _states(arm.n, arm.m, 20)
    for k in range(len(q)):
        theirs = pin.aba(pmodel, data, q[k], qd[k], B @ u[k])  # the file declares no joint friction
        ours = fd(q[k], qd[k], u[k]).full().ravel()
        assert np.allclose(ours, theirs, rtol=1e-8, atol=1e-8 * np.max(np.abs(theirs))), k


def test_the_exact_structural_checks_pass_on_it(arm: DerivedModel) -> None:
    results = run_checks(Context(arm), only=STRUCTURAL_CHECKS)
    assert [r.name for r in results] == list(STRUCTURAL_CHECKS)
    assert all(r.status is Status.PASS for r in results), [(r.name, r.detail) for r in results]
