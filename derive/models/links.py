"""Small helpers shared by the built-in model factories."""

from __future__ import annotations

from underact.derive.spec import ExprLike, Link


def planar_link(mass: ExprLike, com_x: ExprLike, inertia_z: ExprLike) -> Link:
    """A slender link along its frame's x axis moving in the x-y plane.

    mass [kg]; com_x: COM distance from the joint along x [m]; inertia_z: moment of inertia
    about the COM, perpendicular to the plane [kg·m²]. The tensor is that of a thin rod,
    diag(0, Iz, Iz): physical (triangle inequality holds with equality), and only Iz acts
    in planar motion.
    """
    return Link(mass=mass, com=(com_x, 0, 0), inertia=((0, 0, 0), (0, inertia_z, 0), (0, 0, inertia_z)))
