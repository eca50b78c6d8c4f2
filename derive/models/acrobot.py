"""Spong's acrobot benchmark."""

from __future__ import annotations

import math

from underact.derive.controllers.law import SwingUpGains
from underact.derive.controllers.tables import ASMCTable, ObserverTable
from underact.derive.models.links import planar_link
from underact.derive.profile import EmitHybrid, EmitLQR, EmitTable, HybridDesign, ModelProfile
from underact.derive.spec import ChainModel, Joint, Origin, Parameter

# Spong's swing-up through the elbow (total energy, PFL gains of Drake's acrobot example) with a latched catch on
# the discrete LQR's cost-to-go at 1 kHz, one sample of delay, velocities from 50 Hz-filtered differences.
# Chosen by campaigns on seed 1 (±20 % masses and inertias, 8192-count encoders); judged on seed 2 (README).
# Its balance dithers 24.9 N·m with a period of 68 samples (15 Hz): what verify.dither's rule asks for the typical
# rig's shoulder bearing (0.245 N·m) and elbow motor (0.5 N·m), not tuned (on the rig's tuning seed 3021, 100
# samples: 77 % against 0 % without it); judged on the rig's seed 21 (README).
HYBRID = HybridDesign(
    u_max=50.0,
    q_weights=(10.0, 10.0, 1.0, 1.0),
    swing=SwingUpGains(
        k_energy=5.0, kp=50.0, kd=5.0, k_brake=2.0, speed_limit=30.0, brake_energy=2.0, dither=24.9, dither_period=68
    ),
    catch_factor=0.7,
    hysteresis=10.0,
    set_point="upright",
)
# The sliding-mode balance design of the acrobot-asmc-campaign scenario: sliding poles (−3, −3, −3) chosen so
# that the motion on the surface stays fast at every corner of ±10 % on the masses and inertias (the slowest
# corner's pole −1.31 /s, against −0.66 for the LQR-derived surface `underact tune` found), σ* = 0.7 certified
# over that box (σ* ≤ 0.592 there), gains from `underact tune` on that scenario's conditions, the whole state
# from a Kalman observer on the encoders (2π/8192/√12 rad) and the commands, for 1 kHz and one sample of delay
# (README, "An adaptive sliding-mode balance controller that balances").
ASMC = EmitTable(
    "asmc",
    ASMCTable(
        type="asmc",
        sliding_poles=[-3.0, -3.0, -3.0],
        u_max=50.0,
        gains={
            "k_s": 49.43, "epsilon": 0.05882, "Gamma_1": 2.061, "Gamma_2": 0.1105, "gamma_xi": 0.006741,
            "leakage": 0.01, "sigma_star": 0.7,
        },
        parameter_box={"m1": 0.1, "m2": 0.1, "I1": 0.1, "I2": 0.1},
        Ts=1e-3,
        observer=ObserverTable(measurement_noise=2.214e-4, process_torque=1.0, delay_steps=1),
    ),
    set_point="upright",
)  # fmt: skip
PROFILE = ModelProfile(emit=(EmitHybrid(), EmitLQR()), hybrid=HYBRID, asmc=ASMC)


def acrobot() -> ChainModel:
    """Acrobot (Spong 1995 benchmark parameters): shoulder passive, elbow actuated, vertical plane.

    ::

              y (up)
              ^
              |
        ------o------> x      shoulder (passive), g = (0, −g, 0)
              |\\
              | \\  link 1, θ1 from the downward vertical, counter-clockwise
              |  o  elbow (actuated, torque τ)
              |   \\ link 2, θ2 relative to link 1

    θ = (0, 0) hangs straight down; (π, 0) is upright. Parameters: m1 = m2 = 1 kg,
    l1 = 1 m, l2 = 2 m, lc1 = 0.5 m, lc2 = 1 m, I1 = 0.083, I2 = 0.33 kg·m² (about COMs), g = 9.8.
    """
    params = [
        Parameter("m1", 1.0, "kg"),
        Parameter("m2", 1.0, "kg"),
        Parameter("l1", 1.0, "m"),
        Parameter("l2", 2.0, "m"),
        Parameter("lc1", 0.5, "m"),
        Parameter("lc2", 1.0, "m"),
        Parameter("I1", 0.083, "kg*m^2"),
        Parameter("I2", 0.33, "kg*m^2"),
        Parameter("g", 9.8, "m/s^2"),
    ]
    joints = [
        Joint(
            "theta1",
            "revolute",
            planar_link("m1", "lc1", "I1"),
            origin=Origin(rpy=(0, 0, "-pi/2")),
            description="link 1 from the downward vertical [rad]",
        ),
        Joint(
            "theta2",
            "revolute",
            planar_link("m2", "lc2", "I2"),
            origin=Origin(xyz=("l1", 0, 0)),
            description="link 2 relative to link 1 [rad]",
        ),
    ]
    return ChainModel(
        "acrobot",
        joints,
        ["theta2"],
        params,
        gravity=(0, "-g", 0),
        default_set="spong",
        description=acrobot.__doc__ or "",
        set_points={"upright": {"theta1": math.pi, "theta2": 0.0}, "hanging": {"theta1": 0.0, "theta2": 0.0}},
        profile=PROFILE,
    )
