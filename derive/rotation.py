"""Exact fixed rotations for joint origins, without a new dimension per decimal angle.

URDF files are full of decimal angles (``rpy="0 1.5707963267948966 0.2"``). Kept as
cos(0.2), sin(0.2), each such angle adds a dimension to the trigonometric algebra and the
derivation blows up (two joints: 52 s instead of 0.27 s). Rounded to a multiple of π, the
robot silently changes. Here a numeric angle θ becomes

- k·π/12 exactly when the given decimal is the double nearest to k·π/12 (it cannot mean
  anything else: the file cannot write k·π/12 more precisely), so cos and sin are exact
  algebraic numbers (0, ±1, ±1/2, ±√2/2, ±√3/2, …);
- otherwise an exactly orthogonal rational rotation: θ = k·π/2 + φ with |φ| ≤ π/4, and
  cos φ = (1 − t²)/(1 + t²), sin φ = 2t/(1 + t²) for a rational t within 1e-20 of tan(φ/2).
  The rotation differs from the given angle by less than 1e-19 rad, a thousand times
  below the resolution of the double the file holds; :func:`exact_rotation` reports it.

Symbolic angles (a parameter) are kept as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import mpmath
import sympy as sp

# the half-angle tangent's denominator bound: |t − p/q| < 1/q² ≤ 1e-20 for q ≤ 1e10
_DENOMINATOR = 10**10


@dataclass(frozen=True)
class ExactAngle:
    """cos, sin of one angle as exact numbers, and how far the angle they encode is from the given one [rad]."""

    cos: sp.Expr
    sin: sp.Expr
    deviation: float


def exact_angle(theta: sp.Expr) -> ExactAngle:
    """Exact cos θ and sin θ for a constant angle θ (see the module docstring); symbolic θ unchanged."""
    if theta.free_symbols or not theta.is_number:
        return ExactAngle(sp.cos(theta), sp.sin(theta), 0.0)
    c, s = sp.cos(theta), sp.sin(theta)
    if (c.is_Rational and s.is_Rational) or not isinstance(theta, sp.Rational):
        # already exact (0, pi/2, pi/3 written symbolically, ...)
        return ExactAngle(c, s, 0.0)
    with mpmath.workdps(40):
        value = mpmath.mpf(theta.p) / theta.q
        twelfths = int(mpmath.nint(value / (mpmath.pi / 12)))
        snapped = twelfths * mpmath.pi / 12
        if twelfths != 0 and float(value) == float(snapped):  # the given decimal is the double of k·π/12
            angle = sp.pi * sp.Rational(twelfths, 12)
            return ExactAngle(sp.cos(angle), sp.sin(angle), float(abs(value - snapped)))
        quarter = int(mpmath.nint(value / (mpmath.pi / 2)))
        phi = value - quarter * mpmath.pi / 2
        t = _rational_near(mpmath.tan(phi / 2))
        tq = sp.Rational(t.numerator, t.denominator)
        cphi, sphi = (1 - tq**2) / (1 + tq**2), 2 * tq / (1 + tq**2)
        encoded = quarter * mpmath.pi / 2 + 2 * mpmath.atan(mpmath.mpf(t.numerator) / t.denominator)
        deviation = float(abs(encoded - value))
    # rotate (cos φ, sin φ) by quarter turns exactly
    for _ in range(quarter % 4):
        cphi, sphi = -sphi, cphi
    return ExactAngle(cphi, sphi, deviation)


def _rational_near(x: mpmath.mpf) -> Fraction:
    """The rational nearest ``x`` with a denominator up to 10¹⁰ (within about 1e-20); for a tangent below
    1e-9 (an angle a few 1e-12 rad off a quarter turn, as in ``1.57079632679``), which that bound would
    round to 0 — a rotation 5e-12 rad off the file's —, the nearest with a denominator up to 10²⁰."""
    exact_text = Fraction(str(mpmath.nstr(x, 35)))
    if abs(x) < 1e-9:
        return exact_text.limit_denominator(_DENOMINATOR**2)
    return exact_text.limit_denominator(_DENOMINATOR)


def exact_rotation(rpy: sp.Matrix) -> tuple[sp.Matrix, float]:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) with exact entries, and the largest angle deviation [rad]."""
    r, p, y = (exact_angle(sp.sympify(a)) for a in rpy)
    Rx = sp.Matrix([[1, 0, 0], [0, r.cos, -r.sin], [0, r.sin, r.cos]])
    Ry = sp.Matrix([[p.cos, 0, p.sin], [0, 1, 0], [-p.sin, 0, p.cos]])
    Rz = sp.Matrix([[y.cos, -y.sin, 0], [y.sin, y.cos, 0], [0, 0, 1]])
    return Rz * Ry * Rx, max(r.deviation, p.deviation, y.deviation)


def exact_unit_vector(v: sp.Matrix, norm2: sp.Expr) -> tuple[sp.Matrix, float]:
    """v/‖v‖ exactly, and the angle [rad] between it and the given direction.

    A hand-written axis ((0, 0, 1), (1, 1, 0)) is divided by its exact norm (√2 stays √2).
    A decimal axis from a file ((0.267, 0.535, 0.802)) would bring the square root of a
    huge rational into every expression; it becomes the exactly unit rational vector
    within 1e-19 rad of it (inverse stereographic projection of rational coordinates).
    """
    root = sp.sqrt(norm2)
    small = norm2.is_Rational and max(abs(norm2.p), norm2.q) < 10**6
    if root.is_Rational or small:
        return v / root, 0.0
    with mpmath.workdps(40):
        u = [mpmath.mpf(sp.Rational(a).p) / sp.Rational(a).q for a in v]
        length = mpmath.sqrt(sum(x * x for x in u))
        u = [x / length for x in u]
        # project from the pole opposite to the largest component, so that the projection is well conditioned
        k = max(range(3), key=lambda i: abs(u[i]))
        sign = 1 if u[k] > 0 else -1
        others = [i for i in range(3) if i != k]
        s, t = (
            Fraction(str(mpmath.nstr(u[i] / (1 + sign * u[k]), 35))).limit_denominator(_DENOMINATOR) for i in others
        )
        sr, tr = sp.Rational(s.numerator, s.denominator), sp.Rational(t.numerator, t.denominator)
        d = 1 + sr**2 + tr**2
        out = [sp.Integer(0)] * 3
        out[others[0]], out[others[1]] = 2 * sr / d, 2 * tr / d
        out[k] = sign * (1 - sr**2 - tr**2) / d
        # the chord between the unit vectors: the angle between them to first order
        deviation = float(mpmath.sqrt(sum((mpmath.mpf(o.p) / o.q - x) ** 2 for o, x in zip(out, u))))
    return sp.Matrix(out), deviation
