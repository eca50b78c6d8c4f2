"""Cart-pole: a prismatic joint carrying a pendulum."""

from __future__ import annotations

import math

from underact.derive.spec import ChainModel, Joint, Link, Origin, Parameter

_ZERO = ((0, 0, 0), (0, 0, 0), (0, 0, 0))


def cartpole() -> ChainModel:
    """Cart-pole: actuated cart (prismatic x), passive pole with a point mass at length l.

    ::

                 o  mp (point mass)
                / l
               /  θ from the downward vertical, counter-clockwise
          [====o====]  mc, force f along x
        --------------------> x        g = (0, −g, 0)

    θ = 0 hangs down, θ = π is upright. Parameters (Barto et al.): mc = 1 kg, mp = 0.1 kg,
    l = 0.5 m, g = 9.81 m/s².
    """
    params = [
        Parameter("mc", 1.0, "kg", "cart mass"),
        Parameter("mp", 0.1, "kg", "pole point mass"),
        Parameter("l", 0.5, "m", "pivot to point mass"),
        Parameter("g", 9.81, "m/s^2"),
    ]
    joints = [
        Joint("x", "prismatic", Link("mc", (0, 0, 0), _ZERO), axis=(1, 0, 0), description="cart position [m]"),
        Joint(
            "theta",
            "revolute",
            Link("mp", ("l", 0, 0), _ZERO),
            origin=Origin(rpy=(0, 0, "-pi/2")),
            description="pole angle from the downward vertical [rad]",
        ),
    ]
    return ChainModel(
        "cartpole",
        joints,
        ["x"],
        params,
        gravity=(0, "-g", 0),
        description=cartpole.__doc__ or "",
        set_points={"upright": {"x": 0.0, "theta": math.pi}, "hanging": {"x": 0.0, "theta": 0.0}},
    )
