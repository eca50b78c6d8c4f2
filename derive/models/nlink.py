"""Planar n-link chain generator."""

from __future__ import annotations

from collections.abc import Sequence

from underact.derive.errors import ModelError
from underact.derive.models.links import planar_link
from underact.derive.profile import BenchTargets, ModelProfile
from underact.derive.spec import ChainModel, Joint, Origin, Parameter

# the benchmark's targets for the longer chains (issue 14): forward dynamics this many times faster than
# Pinocchio's ABA, and at most this relative error against 40 digits
FD_VS_ABA = {6: 7.0, 8: 5.0, 10: 4.0}
FD_ERROR = {8: 1e-13, 10: 1e-12}


def nlink(links: int = 3, passive: Sequence[int] | None = None) -> ChainModel:
    """Planar chain of N uniform links in the vertical plane (N = 2…10), last joint passive by default.

    ::

           o  link N
           |  ...
           o  link 2, θ2 relative to link 1
           |
           o  link 1, θ1 from the upward vertical (counter-clockwise)
        ---+---> x          g = (0, −g, 0);  θ = 0 is the upright configuration

    Per link i: mi = 1 kg, li = 1 m, ci = 0.5 m (joint to COM), Ji = 1/12 kg·m² (about the COM).
    ``passive``: 1-based joint numbers without actuator (default: the last one).
    """
    if isinstance(links, bool) or not isinstance(links, int) or not 2 <= links <= 10:
        raise ModelError("number of links must be an integer from 2 to 10", field="links", value=links)
    passive_set = [links] if passive is None else list(passive)
    for p in passive_set:
        if isinstance(p, bool) or not isinstance(p, int) or not 1 <= p <= links:
            raise ModelError(f"passive joint numbers run from 1 to {links}", field="passive", value=p)
    params: list[Parameter] = []
    joints: list[Joint] = []
    for i in range(1, links + 1):
        params += [
            Parameter(f"m{i}", 1.0, "kg"),
            Parameter(f"l{i}", 1.0, "m"),
            Parameter(f"c{i}", 0.5, "m"),
            Parameter(f"J{i}", 1 / 12, "kg*m^2"),
        ]
        origin = Origin(rpy=(0, 0, "pi/2")) if i == 1 else Origin(xyz=(f"l{i - 1}", 0, 0))
        joints.append(Joint(f"theta{i}", "revolute", planar_link(f"m{i}", f"c{i}", f"J{i}"), origin=origin))
    params.append(Parameter("g", 9.81, "m/s^2"))
    actuated = [f"theta{i}" for i in range(1, links + 1) if i not in passive_set]
    return ChainModel(
        name=f"nlink{links}",
        joints=joints,
        actuated=actuated,
        parameters=params,
        gravity=(0, "-g", 0),
        description=(nlink.__doc__ or "").strip().splitlines()[0],
        set_points={"upright": {f"theta{i}": 0.0 for i in range(1, links + 1)}},
        profile=ModelProfile(bench=BenchTargets(fd_vs_aba=FD_VS_ABA.get(links), fd_error=FD_ERROR.get(links))),
    )
