"""The admissible set point next to a pose (derive/setpoint.py, ``underact setpoint``).

Judged by what the solver does not compute itself: the closed form of the Pendubot's
admissible set (θ1 + θ2 = π/2 mod π), verify's 30-digit evaluation of g2, Pinocchio's
gravity on the same URDF, and the optimality condition of the nearest point.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from helpers import ROOT, SEED, derived, run
from underact.derive.cli import derive_spec, model_spec
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.setpoint import Hold, nearest_admissible
from underact.verify.properties.equilibria import check_set_point

ARM = ROOT / "tests" / "data" / "robots" / "ur5_failed_elbow.urdf"
THREE_LINK = ROOT / "tests" / "data" / "corpus" / "three_link.toml"


def _names(model: DerivedModel) -> list[str]:
    return [str(q) for q in model.coordinates]


def test_the_pendubot_balances_where_its_closed_form_says() -> None:
    model = derived("pendubot-vertical")
    rng = np.random.default_rng(SEED)
    for theta1, theta2 in rng.uniform(-0.5, 0.5, (20, 2)) + [math.pi / 2, 0.0]:
        held = nearest_admissible(model, {"theta1": theta1, "theta2": theta2}, Hold.ACTUATED)
        assert held.point["theta1"] == theta1  # the actuated joint is not moved
        # θ1 + θ2 = π/2 (mod π), the solution next to the guess
        assert abs(held.point["theta2"] - (math.pi / 2 - theta1)) <= 1e-12
        nearest = nearest_admissible(model, {"theta1": theta1, "theta2": theta2}, Hold.NEAREST)
        # the nearest point of the line θ1 + θ2 = π/2: half the excess off each angle
        excess = (theta1 + theta2 - math.pi / 2) / 2
        assert abs(nearest.point["theta1"] - (theta1 - excess)) <= 1e-12
        assert abs(nearest.point["theta2"] - (theta2 - excess)) <= 1e-12
        assert nearest.moved <= held.moved + 1e-15
        assert held.unstable_modes == 2  # near the upright branch


def test_the_hanging_branch_is_found_from_a_pose_near_it() -> None:
    model = derived("pendubot-vertical")
    found = nearest_admissible(model, {"theta1": -1.4, "theta2": 0.2})
    assert abs(found.point["theta2"] - (-math.pi / 2 + 1.4)) <= 1e-12
    assert found.unstable_modes == 0  # hanging: stable in the open loop


def test_two_passive_joints_of_an_nlink_chain_are_solved_together() -> None:
    model = derived("nlink", links=3, passive=(2, 3))
    guess = {"theta1": 1.3, "theta2": 0.4, "theta3": -0.3}
    found = nearest_admissible(model, guess)
    assert found.point["theta1"] == 1.3
    checked = check_set_point(model, found.point)  # verify's own 30-digit evaluation of G
    assert checked.admissible and max(abs(g) for g in checked.g2) <= 1e-12
    assert found.residual <= 1e-12


def test_a_model_files_set_point_is_solved_and_checked_by_verify() -> None:
    model = derive_spec(model_spec(str(THREE_LINK)))
    guess = {"q1": 1.2, "q2": 0.1, "q3": 0.25}
    for hold in Hold:
        found = nearest_admissible(model, guess, hold)
        checked = check_set_point(model, found.point)
        assert checked.admissible, (hold, checked.g2)
        if hold is Hold.ACTUATED:
            assert found.point["q1"] == 1.2 and found.point["q3"] == 0.25


def test_the_nearest_point_is_a_kkt_point() -> None:
    """q* − q_g is along ∇g2(q*) (one passive joint): the first-order condition of min ‖q − q_g‖, g2 = 0."""
    import sympy as sp

    model = derive_spec(model_spec(str(THREE_LINK)))
    guess = {"q1": 1.2, "q2": 0.1, "q3": 0.25}
    found = nearest_admissible(model, guess, Hold.NEAREST)
    values = model.parameter_values()
    g2 = model.G[model.passive[0]].xreplace(values)
    point = {q: found.point[str(q)] for q in model.coordinates}
    grad = np.array([float(sp.diff(g2, q).xreplace(point)) for q in model.coordinates])
    d = np.array([found.point[k] - guess[k] for k in _names(model)])
    cosine = abs(d @ grad) / (np.linalg.norm(d) * np.linalg.norm(grad))
    assert cosine >= 1 - 1e-10


def test_a_fully_actuated_model_has_nothing_to_solve() -> None:
    model = derived("nlink", links=2, passive=())
    with pytest.raises(ModelError, match="every joint is actuated"):
        nearest_admissible(model, {"theta1": 0.0, "theta2": 0.0})


@pytest.mark.slow
def test_the_lqr_error_names_an_admissible_set_point_that_works() -> None:
    bad = run("simulate", "pendubot-vertical", "--controller", "lqr", "--set-point", "theta1=1.4,theta2=0.3")
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert "LQR needs an equilibrium" in bad.stderr
    fix = bad.stderr.split("--set-point '")[1].split("'")[0]
    values = dict(part.split("=") for part in fix.split(","))
    assert float(values["theta1"]) == 1.4 and abs(float(values["theta2"]) - (math.pi / 2 - 1.4)) <= 1e-15
    good = run("simulate", "pendubot-vertical", "--controller", "lqr", "--set-point", fix, "--offset", "0.001")
    assert good.returncode == 0, good.stderr


@pytest.mark.slow
def test_the_command_prints_the_set_point_text_and_refuses_a_partial_pose() -> None:
    out = run("setpoint", "pendubot-vertical", "--near", "theta1=1.4,theta2=0.3", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["hold"] == "actuated" and data["residual"] <= 1e-12
    text = dict(part.split("=") for part in data["set_point"].split(","))  # what --set-point takes
    assert float(text["theta1"]) == 1.4 and abs(float(text["theta2"]) - (math.pi / 2 - 1.4)) <= 1e-15
    partial = run("setpoint", "pendubot-vertical", "--near", "theta1=1.4")
    assert partial.returncode != 0 and "Traceback" not in partial.stderr
    assert "--near" in partial.stderr and "missing coordinates theta2" in partial.stderr


@pytest.mark.slow
def test_the_six_joint_arm_balances_its_failed_elbow_where_pinocchio_says() -> None:
    pin = pytest.importorskip("pinocchio")
    out = run(
        "setpoint",
        str(ARM),
        "--passive",
        "elbow_joint",
        "--near",
        "shoulder_pan_joint=0,shoulder_lift_joint=-pi/2,elbow_joint=0,wrist_1_joint=0,wrist_2_joint=0,wrist_3_joint=0",
        "--json",
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    pmodel = pin.buildModelFromUrdf(str(ARM))
    names = [pmodel.names[i] for i in range(1, pmodel.njoints)]
    q = np.array([data["point"][k] for k in names])
    g = pin.computeGeneralizedGravity(pmodel, pmodel.createData(), q)
    elbow = names.index("elbow_joint")
    assert abs(g[elbow]) <= 1e-12 * max(1.0, float(np.max(np.abs(g))))
    assert abs(data["point"]["elbow_joint"]) > 1e-3  # the zero pose was not admissible: it moved
    actuated = [i for i in range(len(names)) if i != elbow]
    assert np.allclose(data["holding_torque"], g[actuated], rtol=1e-9, atol=1e-9)


def test_newton_stays_on_the_turn_of_the_guess_where_gravity_is_extremal() -> None:
    """The UR5's elbow horizontal (every joint at 0): ∂g2/∂q is nearly 0 there, and an unbounded Newton step
    wound the elbow 14 turns round (89.52 rad); bounded steps and wrapping give the rest point next to the pose."""
    model = derive_spec(model_spec(str(ARM), passive="elbow_joint"))
    zero = dict.fromkeys(_names(model), 0.0)
    found = nearest_admissible(model, zero)
    elbow = found.point["elbow_joint"]
    assert -math.pi < elbow <= math.pi and abs(elbow) > 1.0  # the elbow stands up (or hangs), within a turn
    assert check_set_point(model, found.point).admissible
    assert all(found.point[k] == 0.0 for k in zero if k != "elbow_joint")  # the actuated joints are held
