"""URDF files as model sources, cross-checked against Pinocchio (the `pin` test extra) and the RNEA reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from helpers import ROOT, SEED, random_chain_urdf, run
from underact.derive import derive_model
from underact.derive.errors import ModelError
from underact.derive.models import load
from underact.derive.numeric import PlantFunctions
from underact.derive.rotation import exact_angle
from underact.derive.spec import JointType
from underact.derive.urdf_model import identifier, load_urdf
from underact.verify.reference.dynamics import ReferenceDynamics, reference_for

ROBOTS = ROOT / "tests" / "data" / "robots"
ARM = ROBOTS / "arm3_failed_elbow.urdf"


# --- the loader


def test_urdf_chain_order_fixed_joints_friction_limits() -> None:
    spec = load_urdf(ARM, passive=["elbow"])
    assert spec.name == "arm3_failed_elbow" and identifier("2 link-arm") == "r_2_link_arm"
    assert [j.name for j in spec.joints] == ["shoulder_yaw", "shoulder_pitch", "elbow"]
    assert spec.actuated == ["shoulder_yaw", "shoulder_pitch"]
    yaw, pitch, elbow = spec.joints
    assert yaw.limits is None and pitch.limits is not None and pitch.limits.upper == 2.5  # continuous: no limits
    assert yaw.friction.viscous == 0.05 and yaw.friction.coulomb == 0.01 and elbow.friction.viscous == 0.02
    # the fixed mount (0.1 up, 0.2 rad yaw) is folded into the first joint's origin
    assert yaw.origin.xyz == pytest.approx((0, 0, 0.22)) and yaw.origin.rpy == pytest.approx((0, 0, 0.2))
    # the flange's −0.3 rad and the elbow's +0.3 rad cancel: no spurious residue angle
    assert elbow.origin.rpy == (0.0, 0.0, 0.0) and elbow.origin.xyz == pytest.approx((0.3, 0, 0))


def test_urdf_dynamics_equal_the_rnea_reference_and_derive_fast() -> None:
    model = derive_model(load(str(ARM), passive=["elbow"]))
    assert model.seconds < 10.0  # decimal angles add no dimension to the algebra (0.15 s here)
    assert model.joint_types == [JointType.REVOLUTE] * 3 and model.passive == [2]
    assert model.source.rotation_deviation < 1e-16  # type: ignore[union-attr]
    ref = ReferenceDynamics(reference_for(model))  # RNEA on the file's own float angles
    plant = PlantFunctions(model)
    rng = np.random.default_rng(SEED)
    for _ in range(50):
        x = rng.uniform(-3, 3, 6)
        u = rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(plant.mass_matrix(x[:3]), ref.ref.mass_matrix(x[:3]), atol=1e-14)
        np.testing.assert_allclose(plant.xdot(x, u)[3:], ref.forward_dynamics(x[:3], x[3:], u), rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize(
    "text, match",
    [
        (
            '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="floating"><parent link="a"/>'
            '<child link="b"/></joint></robot>',
            "floating joints are not supported",
        ),
        (
            '<robot name="r"><link name="a"/><link name="b"/><link name="c"/>'
            '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
            '<joint name="j2" type="revolute"><parent link="a"/><child link="c"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
            '<joint name="j3" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>',
            "closed kinematic loop",
        ),
        ('<robot name="r"><link name="a"/></robot>', "no moving joint"),
        ("<robot name=", "not well-formed XML"),
    ],
)
def test_urdf_that_is_no_chain_is_rejected_naming_the_file(text: str, match: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ModelError, match=match) as err:
        load_urdf(path)
    assert str(path) in str(err.value)


def test_unknown_passive_joint_is_named() -> None:
    with pytest.raises(ModelError, match="moving joints: shoulder_yaw, shoulder_pitch, elbow"):
        load_urdf(ARM, passive=["wrist"])


def test_symbolic_links_give_parameters_and_a_regressor() -> None:
    spec = load_urdf(ARM, passive=["elbow"], symbolic=["forearm"])
    names = {p.name for p in spec.parameters}
    assert {"m_forearm", "cx_forearm", "Ixx_forearm", "Iyz_forearm"} <= names
    model = derive_model(spec)
    numeric = derive_model(load_urdf(ARM, passive=["elbow"]))
    q = dict(zip(model.coordinates, (0.3, -0.7, 1.1)))
    H1 = model.H.xreplace(model.parameters).xreplace(q)
    H2 = numeric.H.xreplace(numeric.parameters).xreplace(q)
    assert float(max(abs(a - b) for a, b in zip(H1, H2))) < 1e-14
    assert any("m_forearm" in str(t) for t in model.regressor.theta_base)


def test_decimal_angles_are_exact_rotations() -> None:
    a = exact_angle(sp.Rational(1, 5))
    assert a.cos.is_Rational and a.sin.is_Rational and a.cos**2 + a.sin**2 == 1  # exactly orthogonal
    assert abs(float(a.cos) - math.cos(0.2)) < 1e-16 and a.deviation < 1e-19
    half_pi = exact_angle(sp.Rational(15707963267948966, 10**16))  # the double nearest to π/2
    assert half_pi.cos == 0 and half_pi.sin == 1
    near = exact_angle(sp.Rational(15708, 10**4))  # 1.5708 is not π/2: kept as given
    assert near.cos != 0 and abs(float(near.cos) - math.cos(1.5708)) < 1e-16


def test_cli_derive_and_verify_a_urdf(tmp_path: Path) -> None:
    r = run("derive", str(ARM), "--passive", "elbow", cache=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "arm3_failed_elbow" in r.stdout
    r = run("verify", str(ARM), "--passive", "elbow", "--only", "symmetry,skew_symmetry,energy_balance", cache=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "[PASS] skew_symmetry" in r.stdout


# --- Pinocchio as the oracle


def _pin_state(pmodel, q: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Our coordinates -> Pinocchio's configuration (continuous joints are (cos θ, sin θ) there)."""
    out = np.zeros(pmodel.nq)
    for k, joint in enumerate(list(pmodel.joints)[1:]):
        if joint.nq == 2:
            out[joint.idx_q : joint.idx_q + 2] = (math.cos(q[k]), math.sin(q[k]))
        else:
            out[joint.idx_q] = q[k]
    return out


def _compare_with_pinocchio(path: Path, passive: list[str], tmp_path: Path, samples: int = 20) -> None:
    pin = pytest.importorskip("pinocchio")
    from underact.verify.compiled.validate import build, call_batch

    model = derive_model(load_urdf(path, passive=passive))
    pmodel = pin.buildModelFromUrdf(str(path))
    pdata = pmodel.createData()
    assert pmodel.nv == model.n
    pre = identifier(model.name)
    L = build(model, "double", tmp_path)
    rng = np.random.default_rng(SEED)
    n, m = model.n, model.m
    q, v = rng.uniform(-math.pi, math.pi, (samples, n)), rng.uniform(-2, 2, (samples, n))
    u = rng.uniform(-1, 1, (samples, m))
    H_c = call_batch(L, f"{pre}_mass_matrix", q).reshape(samples, n, n).transpose(0, 2, 1)
    C_c = call_batch(L, f"{pre}_coriolis", np.hstack([q, v])).reshape(samples, n, n).transpose(0, 2, 1)
    G_c = call_batch(L, f"{pre}_gravity", q)
    qdd_c = call_batch(L, f"{pre}_forward_dynamics", np.hstack([q, v, u]))
    F = np.array(
        [
            [float(f.xreplace(model.parameters).xreplace(dict(zip(model.velocities, v[k])))) for f in model.F]
            for k in range(samples)
        ]
    )
    B = np.array(model.B.tolist(), float)
    for k in range(samples):
        qp = _pin_state(pmodel, q[k])
        H = pin.crba(pmodel, pdata, qp)
        H = np.triu(H) + np.triu(H, 1).T
        G = pin.computeGeneralizedGravity(pmodel, pdata, qp)
        nle = pin.rnea(pmodel, pdata, qp, v[k], np.zeros(n))
        qdd = pin.aba(pmodel, pdata, qp, v[k], B @ u[k] - F[k])
        np.testing.assert_allclose(H_c[k], H, atol=1e-10, rtol=1e-10)
        np.testing.assert_allclose(G_c[k], G, atol=1e-10, rtol=1e-10)
        np.testing.assert_allclose(C_c[k] @ v[k] + G_c[k], nle, atol=1e-10, rtol=1e-10)
        np.testing.assert_allclose(qdd_c[k], qdd, atol=1e-9, rtol=1e-9)
        # skew: H' − 2C with H' from Pinocchio's H along q' (central differences of the configuration)
        h = 1e-6
        Hp = pin.crba(pmodel, pdata, _pin_state(pmodel, q[k] + h * v[k]))
        Hm = pin.crba(pmodel, pdata, _pin_state(pmodel, q[k] - h * v[k]))
        Hdot = (np.triu(Hp) + np.triu(Hp, 1).T - np.triu(Hm) - np.triu(Hm, 1).T) / (2 * h)
        N = Hdot - 2 * C_c[k]
        assert np.max(np.abs(N + N.T)) < 1e-7 * max(1.0, np.max(np.abs(Hdot)))


@pytest.mark.slow
def test_generated_c_of_a_urdf_equals_pinocchio(tmp_path: Path) -> None:
    _compare_with_pinocchio(ARM, ["elbow"], tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_random_chains_equal_pinocchio(seed: int, tmp_path: Path) -> None:
    """20 seeded random chains (10 planar, 10 spatial with revolute, continuous and prismatic joints)."""
    planar = seed % 2 == 0
    path = tmp_path / f"chain{seed}.urdf"
    path.write_text(random_chain_urdf(SEED + seed, 3, planar))
    _compare_with_pinocchio(path, ["j2"], tmp_path / "build")


# --- a URDF wrapped in a model file: set points and controllers of the user's own


def test_model_file_wraps_a_urdf_with_set_points_and_controllers() -> None:
    from underact.derive.codegen.generate import default_controllers
    from underact.derive.controllers import ControllerFamily

    model = derive_model(load(str(ROBOTS / "arm3.toml")))
    assert model.passive == [2] and set(model.set_points) == {"balance"}
    laws = {law.name: law for law in default_controllers(model)}
    assert list(laws) == ["lqr", "avsc_bl"]
    assert laws["lqr"].family is ControllerFamily.LQR and laws["avsc_bl"].family is ControllerFamily.AVSC
    assert laws["lqr"].u.shape == (2, 1)  # two actuated joints
    balance = tuple(model.set_points["balance"][str(q)] for q in model.coordinates)
    assert laws["lqr"].reference == balance and laws["avsc_bl"].reference == balance
    assert laws["avsc_bl"].gains["k2"] == 4.0 and laws["avsc_bl"].settings.options.switching.value == "sat"  # type: ignore[union-attr]


@pytest.mark.parametrize(
    "table, match",
    [
        ('[controllers.x]\ntype = "pid"\n', "controllers.x.type = 'pid': unknown controller type"),
        ('[controllers.x]\ntype = "lqr"\nset_point = "nowhere"\n', "set_point = 'nowhere': unknown set point"),
        ('[controllers.x]\ntype = "lqr"\nq_weight = [1]\n', "controllers.x.q_weight: unknown key"),
        (
            '[controllers.x]\ntype = "avsc"\noptions = { switching = "smooth" }\n',
            "controllers.x.options.switching = 'smooth': Input should be 'sign', 'sat' or 'tanh'",
        ),
    ],
)
def test_bad_controller_tables_are_named(table: str, match: str, tmp_path: Path) -> None:
    from underact.derive.codegen.generate import default_controllers

    text = (
        (ROBOTS / "arm3.toml")
        .read_text()
        .split("[controllers.lqr]")[0]
        .replace('file = "arm3_failed_elbow.urdf"', f'file = "{ARM}"')
    )
    path = tmp_path / "robot.toml"
    path.write_text(text + table)
    with pytest.raises(ModelError, match=match):
        default_controllers(derive_model(load(str(path))))


@pytest.mark.slow
def test_urdf_model_file_validates_lqr_and_general_avsc(tmp_path: Path) -> None:
    r = run("validate", str(ROBOTS / "arm3.toml"), "--precision", "double", "--samples", "5000", cache=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "arm3_failed_elbow_lqr_step" in r.stdout and "arm3_failed_elbow_avsc_bl_step" in r.stdout
