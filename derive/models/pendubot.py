"""The Pendubot of the paper's Section 3 (horizontal) and its vertical twin."""

from __future__ import annotations

import math
from dataclasses import replace

from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis
from underact.derive.controllers.law import SwingUpGains, Switching
from underact.derive.models.links import planar_link
from underact.derive.profile import (
    AVSCDesign,
    BenchTargets,
    DynamicsReference,
    EmitAVSC,
    EmitHybrid,
    EmitLQR,
    HybridDesign,
    ModelProfile,
)
from underact.derive.spec import ChainModel, Joint, Origin, Parameter

TABLE1 = [
    Parameter("m1", 0.056, "kg", "mass of link 1"),
    Parameter("m2", 0.022, "kg", "mass of link 2"),
    Parameter("l1", 0.16, "m", "length of link 1"),
    Parameter("l2", 0.16, "m", "length of link 2"),
    Parameter("c1", 0.08, "m", "joint 1 to COM of link 1"),
    Parameter("c2", 0.08, "m", "joint 2 to COM of link 2"),
    Parameter("J1", 0.001569, "kg*m^2", "inertia of link 1 about its COM"),
    Parameter("J2", 0.001785, "kg*m^2", "inertia of link 2 about its COM"),
]
# README, paper erratum 9: Table 1's J2 is probably a factor-10 slip (Table 2 has 0.0001785).
J2_SMALL = {"J2": 0.0001785}

# the paper's Sec. 3.1 simulation gains (k5 is not given: 1)
PAPER_GAINS = {
    "k1": 0.3,
    "k2": 20.0,
    "k3": 1.3,
    "k4": 70.0,
    "k5": 1.0,
    "Gamma_a1": 0.1,
    "Gamma_a2": 1.0,
    "Gamma_a3": 0.01,
    "Gamma_b1": 1.0,
    "Gamma_b2": 1.0,
    "Gamma_b3": 1.0,
}

# The AVSC (3.9)–(3.17) with the paper's gains; the C carries it with exact sgn and with a
# boundary layer sat(s/ε), ε = 0.05, that a sampled loop can run, plus an LQR where a named
# set point is stabilizable. Validation uses RNEA; long closed loops the closed form (3.6)/(3.8).
PROFILE = ModelProfile(
    avsc=AVSCDesign(BoundingBasis.PAPER, PAPER_GAINS, AVSCOptions()),
    emit=(EmitAVSC("avsc"), EmitAVSC("avsc_bl", Switching.SAT, 0.05), EmitLQR()),
    reference=DynamicsReference.RNEA,
    loop_reference=DynamicsReference.PENDUBOT_PAPER,
    # generated FD ≤ 15 ns per call, set where Pinocchio's ABA took 417 ns (issue 14)
    bench=BenchTargets(forward_dynamics_ns=15.0, aba_ns_where_set=417.0, codegen=True),
)


# The vertical twin's hybrid controller: Spong's swing-up by collocated PFL with the whole chain's energy, a
# latched catch on the 1 kHz DLQR's cost-to-go (one sample of delay, velocities from 50 Hz-filtered angle
# differences), |u| <= 2 N·m. Chosen by `underact tune` (three rounds, tuning seeds 1002 and 2002 of the
# pendubot-vertical-hybrid-campaign, parameter set table1-j2-small) and judged on seeds 2, 3, 4 (README).
# Its balance dithers (derive.controllers.hybrid: a square wave that keeps the elbow's bearing sliding, so that the
# stick-slip cycle no linear balance escapes does not start): 0.4 N·m with a period of 30 samples (33 Hz). Chosen
# on the typical rig's tuning seeds (200 samples each): a grid of 0.3/0.4/0.5 N·m × 20/30/40 samples at the rig's
# shoulder Coulomb friction (seed 3021) and at twice it (seed 3022); every point but 0.3 N·m/20 at twice the
# friction (105/200) reached 98.5-99.5 %, and 0.4/30 is the grid's centre, all of whose neighbours did. Judged on
# seed 21 (the typical rig) and seed 23 (twice the friction; seed 22 was spent on an earlier 0.3 N·m/20 trial).
HYBRID_VERTICAL = HybridDesign(
    u_max=2.0,
    q_weights=(10.0, 10.0, 1.0, 1.0),
    r_weight=3.081,
    catch={"theta1": 0.1439, "theta2": 0.147, "theta1_dot": 2.706, "theta2_dot": 2.104},
    swing=SwingUpGains(
        k_energy=472.2,
        kp=659.0,
        kd=8.317,
        k_brake=0.01,
        speed_limit=40.0,
        brake_energy=0.01,
        energy_target=0.04205,
        dither=0.4,
        dither_period=30,
    ),
    catch_factor=3.454,
    hysteresis=1.999,
    set_point="upright",
    parameter_set="table1-j2-small",  # with Table 1's J2 as printed no R keeps this catch within 2 N·m
)
PROFILE_VERTICAL = replace(
    PROFILE,
    emit=(EmitHybrid(), *PROFILE.emit),
    hybrid=HYBRID_VERTICAL,
)


def _joints() -> list[Joint]:
    return [
        Joint(
            "theta1",
            "revolute",
            planar_link("m1", "c1", "J1"),
            axis=(0, 0, 1),
            description="angle of link 1 from the x axis, counter-clockwise [rad]",
        ),
        Joint(
            "theta2",
            "revolute",
            planar_link("m2", "c2", "J2"),
            axis=(0, 0, 1),
            origin=Origin(xyz=("l1", 0, 0)),
            description="angle of link 2 relative to link 1 [rad]",
        ),
    ]


def pendubot() -> ChainModel:
    """Pendubot in the horizontal plane (paper Sec. 3, Table 1): link 1 actuated, no gravity.

    Seen from above (gravity along −z, perpendicular to the plane of motion)::

            y
            ^         . link 2 (passive)
            |       .   θ2 relative to link 1
            |  l1 o
            |   /
            | / θ1   link 1 (actuated, torque τ)
            o-------------> x

    θ1: link 1 from the x axis, counter-clockwise [rad]; θ2: link 2 relative to link 1.
    Parameter sets: ``table1`` (default, J2 = 0.001785 kg·m² as printed) and
    ``table1-j2-small`` (J2 = 0.0001785, the value Table 2 gives for the same link).
    """
    return ChainModel(
        name="pendubot",
        joints=_joints(),
        actuated=["theta1"],
        parameters=TABLE1,
        gravity=(0, 0, 0),
        parameter_sets={"table1-j2-small": J2_SMALL},
        default_set="table1",
        description=pendubot.__doc__ or "",
        set_points={"paper": {"theta1": math.pi / 4, "theta2": 0.0}},
        profile=PROFILE,
    )


def pendubot_vertical() -> ChainModel:
    """Pendubot in the vertical plane: the same links under gravity g along −y.

    ::

            y (up)    . link 2, θ2 relative to link 1
            ^       .
            |  l1 o
            |   /
            | / θ1 from the horizontal x axis
            o-------------> x          g = (0, −g, 0)

    Upright (both links up) is θ = (π/2, 0); hanging is θ = (−π/2, 0).
    """
    return ChainModel(
        name="pendubot-vertical",
        joints=_joints(),
        actuated=["theta1"],
        parameters=TABLE1 + [Parameter("g", 9.81, "m/s^2", "gravitational acceleration")],
        gravity=(0, "-g", 0),
        parameter_sets={"table1-j2-small": J2_SMALL},
        default_set="table1",
        description=pendubot_vertical.__doc__ or "",
        set_points={
            "upright": {"theta1": math.pi / 2, "theta2": 0.0},
            "hanging": {"theta1": -math.pi / 2, "theta2": 0.0},
            "paper": {"theta1": math.pi / 4, "theta2": 0.0},
        },
        profile=PROFILE_VERTICAL,
    )
