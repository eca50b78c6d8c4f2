"""Spong's acrobot benchmark."""

from __future__ import annotations

import math

from underact.derive.controllers.law import SwingUpGains
from underact.derive.models.links import planar_link
from underact.derive.profile import EmitHybrid, EmitLQR, HybridDesign, ModelProfile
from underact.derive.spec import ChainModel, Joint, Origin, Parameter

# Spong's swing-up through the elbow (total energy, PFL gains of Drake's acrobot example) with a latched catch on
# the discrete LQR's cost-to-go at 1 kHz, one sample of delay, velocities from 50 Hz-filtered differences.
# Chosen by campaigns on seed 1 (±20 % masses and inertias, 8192-count encoders); judged on seed 2 (README).
HYBRID = HybridDesign(
    u_max=50.0,
    q_weights=(10.0, 10.0, 1.0, 1.0),
    swing=SwingUpGains(k_energy=5.0, kp=50.0, kd=5.0, k_brake=2.0, speed_limit=30.0, brake_energy=2.0),
    catch_factor=0.7,
    hysteresis=10.0,
    set_point="upright",
)
PROFILE = ModelProfile(emit=(EmitHybrid(), EmitLQR()), hybrid=HYBRID)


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
