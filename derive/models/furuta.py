"""The Furuta (rotary) pendulum of the paper's Section 4."""

from __future__ import annotations

from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis, K5Term
from underact.derive.controllers.law import EnergyShaping, SwingUpGains, Switching
from underact.derive.controllers.tables import ASMCTable
from underact.derive.profile import (
    AVSCDesign,
    BenchTargets,
    DynamicsReference,
    EmitAVSC,
    EmitBangBang,
    EmitHybrid,
    EmitLQR,
    EmitTable,
    HybridDesign,
    ModelProfile,
)
from underact.derive.spec import ChainModel, Coordinate, EnergyModel, Joint, Link, Origin, Parameter

TABLE2 = [
    Parameter("I0", 0.001569, "kg*m^2", "arm inertia about the vertical axis"),
    Parameter("L0", 0.16, "m", "arm length (axis to pendulum pivot)"),
    Parameter("m1", 0.056, "kg", "arm mass (enters only furuta-rigid)"),
    Parameter("m2", 0.022, "kg", "pendulum mass"),
    Parameter("l1", 0.08, "m", "pivot to pendulum COM"),
    Parameter("J1", 0.0001785, "kg*m^2", "pendulum inertia about its COM"),
    Parameter("g", 9.81, "m/s^2", "gravitational acceleration"),
]

# the paper's Sec. 4.2 experiment gains (its Sec. 4.1 simulation gives none; k5 is not given: 1)
PAPER_GAINS = {
    "k1": 1.0,
    "k2": 0.5,
    "k3": 10.0,
    "k4": 1.0,
    "k5": 1.0,
    "Gamma_a1": 0.01,
    "Gamma_a2": 0.01,
    "Gamma_a3": 0.01,
    "Gamma_b1": 0.01,
    "Gamma_b2": 0.01,
    "Gamma_b3": 0.01,
}
# (4.5)–(4.7): the paper's basis and the last term −k5 s2
DESIGN = AVSCDesign(BoundingBasis.PAPER, PAPER_GAINS, AVSCOptions(k5_term=K5Term.S2))
# furuta-rigid's C carries the paper's AVSC (exact sgn and a boundary layer), the LQR and the bang-bang swing-up;
# furuta's carries the hybrid controller and the LQR, and the AVSC by name (``--controller avsc``)
EMIT = (EmitAVSC("avsc"), EmitAVSC("avsc_bl", Switching.SAT, 0.05), EmitLQR(), EmitBangBang())
# Åström–Furuta pumping of the pendulum's energy through the arm's acceleration (PFL), aiming 1.8 mJ above the
# upright energy, with a breakaway kick (10.6 rad/s² while |θ2'| < 0.74 rad/s) for a pendulum held by its
# bearing's stiction; latched catch on the discrete LQR's cost-to-go, R raised until the box |θ1| ≤ 0.041,
# |θ2| ≤ 0.128 rad, |θ1'| ≤ 0.47, |θ2'| ≤ 1.29 rad/s is caught within 0.1 N·m; once caught a stiffer loop
# (Q 100/10/0.1/0.1, R 750) that arm friction does not hold off; 1 kHz, one sample of delay, velocities from
# 50 Hz-filtered differences. Designed by `underact design furuta --set-point paper --u-max 0.1` on the typical
# rig (±20 % masses and inertias, ±10 % lengths, 8192-count encoders, arm Coulomb 1 mN·m, pendulum bearing
# 0.1 mN·m, moving starts): tuned on seeds 1011 and 2011, selected on seed 11, accepted on seed 5011 (99.9 % of
# 1000), held out at arm Coulomb 2 mN·m on seed 5012 (100 % of 1000); the typical rig's bearing is 1 % of the
# pendulum's peak gravity torque (0.173 mN·m) since, where it holds 100 % too (docs/campaigns.md).
HYBRID = HybridDesign(
    u_max=0.1,
    q_weights=(1.0, 10.0, 0.1, 0.1),
    r_weight=1.368,
    catch={"theta1": 0.04059, "theta2": 0.1277, "theta1_dot": 0.4679, "theta2_dot": 1.293},
    swing=SwingUpGains(
        k_energy=5.783e6,
        kp=1.873,
        kd=0.7934,
        k_brake=0.0034,
        speed_limit=58.83,
        brake_energy=0.01727,
        energy_target=0.001788,
        energy=EnergyShaping.PASSIVE,
        kick=10.62,
        kick_speed=0.7353,
    ),
    catch_factor=0.7678,
    hysteresis=9.575,
    set_point="paper",
    tight_q_weights=(100.0, 10.0, 0.1, 0.1),
    tight_r_weight=750.0,
)

SET_POINTS = {"paper": {"theta1": 0.4, "theta2": 0.0}, "hanging": {"theta1": 0.0, "theta2": 3.141592653589793}}

# the sliding-mode balance design of the furuta-asmc-campaign scenario: σ* = 0.5 is certified there over
# ±10 % on I0, m2, J1 (README, "An adaptive sliding-mode balance controller that balances")
ASMC = EmitTable(
    "asmc",
    ASMCTable(
        type="asmc",
        q_weights=[1.0, 10.0, 0.1, 0.1],
        r_weight=1000.0,
        u_max=0.1,
        gains={"sigma_star": 0.5},
        parameter_box={"I0": 0.1, "m2": 0.1, "J1": 0.1},  # ±10 % on the masses and inertias
    ),
    set_point="paper",
)

_SKETCH = """
    Top view and side view::

        arm (θ1, actuated)           pendulum (θ2, passive)
            ^ y                          ^ z (up)    θ2 = 0 upright
            |   / L0                     |  / l1
            |  /                         | /   θ2 about the arm's axis
            o------> x                 --o--------> (along the arm)
         vertical axis z                pivot at the arm's tip
"""


def furuta() -> EnergyModel:
    """Furuta pendulum as the paper's (4.2): one pendulum mass m2 throughout (README, paper erratum 6).

    θ1: arm angle about the vertical axis [rad], actuated; θ2: pendulum angle, 0 = upright.

        M = [[I0 + m2 (L0² + l1² sin²θ2),  m2 L0 l1 cos θ2],
             [m2 L0 l1 cos θ2,             J1 + m2 l1²    ]],   V = m2 g l1 cos θ2

    This M omits the J1 sin²θ2 term of a rigid pendulum (README, paper erratum 8; see ``furuta-rigid``):
    it is no rigid-body inertia, hence an energy model. m1 is kept for parity with
    ``furuta-rigid`` and does not enter.
    """
    kinetic = (
        "(I0 + m2*(L0^2 + l1^2*sin(theta2)^2))*theta1_dot^2/2"
        " + m2*L0*l1*cos(theta2)*theta1_dot*theta2_dot"
        " + (J1 + m2*l1^2)*theta2_dot^2/2"
    )
    return EnergyModel(
        name="furuta",
        coordinates=[
            Coordinate("theta1", "revolute", description="arm angle [rad]"),
            Coordinate("theta2", "revolute", description="pendulum angle, 0 = upright [rad]"),
        ],
        kinetic=kinetic,
        potential="m2*g*l1*cos(theta2)",
        actuated=["theta1"],
        parameters=TABLE2,
        default_set="table2",
        description=furuta.__doc__ or "",
        set_points=SET_POINTS,
        # an energy model: judged by the paper's closed form (4.2), not by RNEA
        profile=ModelProfile(
            avsc=DESIGN,
            emit=(EmitHybrid(), EmitLQR()),
            reference=DynamicsReference.FURUTA_PAPER,
            hybrid=HYBRID,
            asmc=ASMC,
            bench=BenchTargets(codegen=True),
        ),
    )


def furuta_rigid() -> ChainModel:
    """Furuta pendulum from the full rigid-body Lagrangian (adds J1 sin²θ2 to M11, README, paper erratum 8).

    Arm: a rod of mass m1 from the axis to L0, COM at L0/2, inertia about the COM
    I0 − m1 L0²/4 about the vertical, so that its inertia about the axis is I0 as in (4.2).
    Pendulum: mass m2, COM at l1 along its length, inertia J1 about both axes
    perpendicular to its length and 0 along it (a slender rod). Joint 2 turns about the
    arm's axis with the sign that makes M12 = +m2 L0 l1 cos θ2 as in (4.2).
    """
    arm_iz = "I0 - m1*L0^2/4"
    joints = [
        Joint(
            "theta1",
            "revolute",
            Link("m1", ("L0/2", 0, 0), ((0, 0, 0), (0, arm_iz, 0), (0, 0, arm_iz))),
            axis=(0, 0, 1),
            description="arm angle [rad]",
        ),
        Joint(
            "theta2",
            "revolute",
            Link("m2", (0, 0, "l1"), (("J1", 0, 0), (0, "J1", 0), (0, 0, 0))),
            axis=(-1, 0, 0),
            origin=Origin(xyz=("L0", 0, 0)),
            description="pendulum angle, 0 = upright [rad]",
        ),
    ]
    return ChainModel(
        name="furuta-rigid",
        joints=joints,
        actuated=["theta1"],
        parameters=TABLE2,
        gravity=(0, 0, "-g"),
        default_set="table2",
        description=furuta_rigid.__doc__ or "",
        set_points=SET_POINTS,
        profile=ModelProfile(avsc=DESIGN, emit=EMIT, reference=DynamicsReference.RNEA),
    )


furuta.__doc__ = (furuta.__doc__ or "") + _SKETCH
furuta_rigid.__doc__ = (furuta_rigid.__doc__ or "") + _SKETCH
