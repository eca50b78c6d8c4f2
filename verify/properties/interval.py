"""A small interval arithmetic over sympy expression trees, for rigorous enclosures.

Every operation rounds outward by a relative 4 ulp (``_pad``), so that the enclosure
contains the exact range despite double-precision rounding. Supported: numbers, symbols
(bound to intervals), +, ×, integer powers, 1/x for x not containing 0, sqrt, sin, cos.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import sympy as sp

_EPS = 4 * 2.220446049250313e-16


def _pad(lo: float, hi: float) -> Interval:
    return Interval(lo - abs(lo) * _EPS - 1e-300, hi + abs(hi) * _EPS + 1e-300)


@dataclass(frozen=True)
class Interval:
    lo: float
    hi: float

    @staticmethod
    def point(x: float) -> Interval:
        return _pad(x, x)

    def __add__(self, o: Interval) -> Interval:
        return _pad(self.lo + o.lo, self.hi + o.hi)

    def __mul__(self, o: Interval) -> Interval:
        p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        return _pad(min(p), max(p))

    def __pow__(self, k: int) -> Interval:
        if k == 0:
            return Interval(1.0, 1.0)
        if k < 0:
            return self.reciprocal() ** (-k)
        a, b = self.lo**k, self.hi**k
        if k % 2 == 0:
            lo = 0.0 if self.lo <= 0 <= self.hi else min(a, b)
            return _pad(lo, max(a, b))
        return _pad(a, b)

    def reciprocal(self) -> Interval:
        if self.lo <= 0 <= self.hi:
            raise ZeroDivisionError("interval contains 0")
        return _pad(1 / self.hi, 1 / self.lo)

    def abs_max(self) -> float:
        return max(abs(self.lo), abs(self.hi))


def _cos(x: Interval) -> Interval:
    if x.hi - x.lo >= 2 * math.pi:
        return Interval(-1.0, 1.0)
    lo, hi = sorted((math.cos(x.lo), math.cos(x.hi)))
    # extrema inside: cos = 1 at 2kπ, cos = −1 at (2k+1)π
    k = math.ceil(x.lo / math.pi)
    while k * math.pi <= x.hi:
        if k % 2 == 0:
            hi = 1.0
        else:
            lo = -1.0
        k += 1
    return _pad(max(lo, -1.0), min(hi, 1.0))


def _sin(x: Interval) -> Interval:
    return _cos(Interval(x.lo - math.pi / 2, x.hi - math.pi / 2))


def enclose(expr: sp.Expr, box: Mapping[sp.Symbol, Interval]) -> Interval:
    """An interval containing expr(x) for every x in ``box`` (symbols missing from box: error)."""
    e = expr
    if e.is_Number:
        return Interval.point(float(e))
    if e.is_Symbol:
        if e not in box:
            raise KeyError(f"no interval for symbol {e}")
        return box[e]  # type: ignore[index]
    if e.is_Add:
        acc = enclose(e.args[0], box)
        for a in e.args[1:]:
            acc = acc + enclose(a, box)
        return acc
    if e.is_Mul:
        acc = enclose(e.args[0], box)
        for a in e.args[1:]:
            acc = acc * enclose(a, box)
        return acc
    if e.is_Pow:
        base = enclose(e.base, box)
        if e.exp.is_Integer:
            return base ** int(e.exp)
        if e.exp == sp.S.Half:
            if base.lo < 0:
                raise ValueError("sqrt of an interval reaching below 0")
            return _pad(math.sqrt(base.lo), math.sqrt(base.hi))
        if e.exp == -sp.S.Half:
            return enclose(sp.sqrt(e.base), box).reciprocal()
    if isinstance(e, sp.cos):
        return _cos(enclose(e.args[0], box))
    if isinstance(e, sp.sin):
        return _sin(enclose(e.args[0], box))
    if e.is_number:
        return Interval.point(float(e))
    raise ValueError(f"no interval rule for {type(e).__name__}: {e}")
