"""A small interval arithmetic over sympy expression trees, for rigorous enclosures.

Every operation rounds outward by a relative 4 ulp (``_pad``), so that the enclosure
contains the exact range despite double-precision rounding. Supported: numbers, symbols
(bound to intervals), +, ×, integer powers, 1/x for x not containing 0, sqrt, sin, cos.

An interval's ends are floats or numpy arrays of one shape (a batch of boxes, e.g. the cells of a
subdivided region): one walk of the expression tree then encloses it on every box at once.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

_EPS = 4 * 2.220446049250313e-16


def _pad(lo: Any, hi: Any) -> Interval:
    return Interval(lo - abs(lo) * _EPS - 1e-300, hi + abs(hi) * _EPS + 1e-300)


def _batched(*ends: Any) -> bool:
    return any(isinstance(e, np.ndarray) for e in ends)


@dataclass(frozen=True)
class Interval:
    """[lo, hi]; lo, hi floats, or arrays of one shape for a batch of intervals."""

    lo: Any
    hi: Any

    @staticmethod
    def point(x: float) -> Interval:
        return _pad(x, x)

    def __add__(self, o: Interval) -> Interval:
        return _pad(self.lo + o.lo, self.hi + o.hi)

    def __mul__(self, o: Interval) -> Interval:
        p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        if _batched(*p):
            return _pad(functools.reduce(np.minimum, p), functools.reduce(np.maximum, p))
        return _pad(min(p), max(p))

    def __pow__(self, k: int) -> Interval:
        if k == 0:
            return Interval(1.0, 1.0)
        if k < 0:
            return self.reciprocal() ** (-k)
        a, b = self.lo**k, self.hi**k
        if k % 2 == 0:
            if _batched(a, b):
                straddles = (self.lo <= 0) & (self.hi >= 0)
                return _pad(np.where(straddles, 0.0, np.minimum(a, b)), np.maximum(a, b))
            lo = 0.0 if self.lo <= 0 <= self.hi else min(a, b)
            return _pad(lo, max(a, b))
        return _pad(a, b)

    def reciprocal(self) -> Interval:
        batched = _batched(self.lo, self.hi)
        if np.any((self.lo <= 0) & (self.hi >= 0)) if batched else self.lo <= 0 <= self.hi:
            raise ZeroDivisionError("interval contains 0")
        return _pad(1 / self.hi, 1 / self.lo)

    def abs_max(self) -> Any:
        """max |x| over the interval (per interval of a batch)."""
        if _batched(self.lo, self.hi):
            return np.maximum(np.abs(self.lo), np.abs(self.hi))
        return max(abs(self.lo), abs(self.hi))


def _cos_batch(x: Interval) -> Interval:
    """cos on a batch: the ends' values, 1 where the interval holds a 2kπ, −1 where it holds a (2k+1)π."""
    lo_end, hi_end = np.broadcast_arrays(np.asarray(x.lo, float), np.asarray(x.hi, float))
    c_lo, c_hi = np.cos(lo_end), np.cos(hi_end)
    lo, hi = np.minimum(c_lo, c_hi), np.maximum(c_lo, c_hi)
    two_pi = 2 * math.pi
    has_max = np.floor(hi_end / two_pi) >= np.ceil(lo_end / two_pi)
    has_min = np.floor((hi_end - math.pi) / two_pi) >= np.ceil((lo_end - math.pi) / two_pi)
    wide = hi_end - lo_end >= two_pi
    hi = np.where(has_max | wide, 1.0, hi)
    lo = np.where(has_min | wide, -1.0, lo)
    return _pad(np.maximum(lo, -1.0), np.minimum(hi, 1.0))


def _cos(x: Interval) -> Interval:
    if _batched(x.lo, x.hi):
        return _cos_batch(x)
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


def enclose(expr: sp.Expr, box: Mapping[sp.Symbol, Interval], memo: dict[sp.Basic, Interval] | None = None) -> Interval:
    """An interval containing expr(x) for every x in ``box`` (symbols missing from box: error). memo: the
    enclosures of subexpressions already met on this same box (a repeated cos(q), a repeated product is
    enclosed once; pass one dict to several calls on one box to share them)."""
    return _enclose(expr, box, {} if memo is None else memo)


def _enclose(e: sp.Expr, box: Mapping[sp.Symbol, Interval], memo: dict[sp.Basic, Interval]) -> Interval:
    if e.is_Number:
        return Interval.point(float(e))
    if e.is_Symbol:
        if e not in box:
            raise KeyError(f"no interval for symbol {e}")
        return box[e]  # type: ignore[index]
    known = memo.get(e)
    if known is None:
        known = memo[e] = _enclose_node(e, box, memo)
    return known


def _enclose_node(e: sp.Expr, box: Mapping[sp.Symbol, Interval], memo: dict[sp.Basic, Interval]) -> Interval:
    if e.is_Add:
        acc = _enclose(e.args[0], box, memo)
        for a in e.args[1:]:
            acc = acc + _enclose(a, box, memo)
        return acc
    if e.is_Mul:
        acc = _enclose(e.args[0], box, memo)
        for a in e.args[1:]:
            acc = acc * _enclose(a, box, memo)
        return acc
    if e.is_Pow:
        base = _enclose(e.base, box, memo)
        if e.exp.is_Integer:
            return base ** int(e.exp)
        if e.exp == sp.S.Half:
            if _batched(base.lo, base.hi):
                if np.any(base.lo < 0):
                    raise ValueError("sqrt of an interval reaching below 0")
                return _pad(np.sqrt(base.lo), np.sqrt(base.hi))
            if base.lo < 0:
                raise ValueError("sqrt of an interval reaching below 0")
            return _pad(math.sqrt(base.lo), math.sqrt(base.hi))
        if e.exp == -sp.S.Half:
            return _enclose(sp.sqrt(e.base), box, memo).reciprocal()
    if isinstance(e, sp.cos):
        return _cos(_enclose(e.args[0], box, memo))
    if isinstance(e, sp.sin):
        return _sin(_enclose(e.args[0], box, memo))
    if e.is_number:
        return Interval.point(float(e))
    raise ValueError(f"no interval rule for {type(e).__name__}: {e}")


Gradient = tuple["Interval | None", ...]
"""Enclosures of ∂e/∂z for each variable z (None: e does not depend on it, the derivative is exactly 0)."""


def enclose_gradient(
    expr: sp.Expr,
    box: Mapping[sp.Symbol, Interval],
    variables: Sequence[sp.Symbol],
    memo: dict[sp.Basic, tuple[Interval, Gradient]] | None = None,
) -> Gradient:
    """Enclosures of ∂expr/∂z over ``box`` for each z of ``variables``, by forward-mode automatic differentiation
    in interval arithmetic along the expression's own tree (no symbolic derivative is formed): each node carries
    its enclosure and those of its partial derivatives (the product, power and chain rules, outward-rounded).
    memo: shared between calls on one box, as :func:`enclose`'s."""
    index = {z: k for k, z in enumerate(variables)}
    return _grad(expr, box, index, {} if memo is None else memo)[1]


def _add_grads(a: Gradient, b: Gradient) -> Gradient:
    return tuple(x if y is None else y if x is None else x + y for x, y in zip(a, b))


def _scale(g: Gradient, s: Interval) -> Gradient:
    return tuple(None if x is None else x * s for x in g)


def _grad(
    e: sp.Expr,
    box: Mapping[sp.Symbol, Interval],
    index: Mapping[sp.Symbol, int],
    memo: dict[sp.Basic, tuple[Interval, Gradient]],
) -> tuple[Interval, Gradient]:
    zero: Gradient = (None,) * len(index)
    if e.is_Number:
        return Interval.point(float(e)), zero
    if e.is_Symbol:
        if e not in box:
            raise KeyError(f"no interval for symbol {e}")
        k = index.get(e)  # type: ignore[call-overload]
        unit = zero if k is None else zero[:k] + (Interval(1.0, 1.0),) + zero[k + 1 :]
        return box[e], unit  # type: ignore[index]
    known = memo.get(e)
    if known is None:
        known = memo[e] = _grad_node(e, box, index, memo, zero)
    return known


def _grad_node(
    e: sp.Expr,
    box: Mapping[sp.Symbol, Interval],
    index: Mapping[sp.Symbol, int],
    memo: dict[sp.Basic, tuple[Interval, Gradient]],
    zero: Gradient,
) -> tuple[Interval, Gradient]:
    if e.is_Add or e.is_Mul:
        v, g = _grad(e.args[0], box, index, memo)
        for a in e.args[1:]:
            va, ga = _grad(a, box, index, memo)
            if e.is_Add:
                v, g = v + va, _add_grads(g, ga)
            else:  # (v·va)' = v'·va + v·va'
                v, g = v * va, _add_grads(_scale(g, va), _scale(ga, v))
        return v, g
    if e.is_Pow:
        base, db = _grad(e.base, box, index, memo)
        if e.exp.is_Integer:
            k = int(e.exp)
            return base**k, _scale(db, Interval.point(float(k)) * base ** (k - 1))
        if e.exp in (sp.S.Half, -sp.S.Half):
            root = _enclose(sp.sqrt(e.base), box, {})
            if e.exp == sp.S.Half:  # (√b)' = b'/(2√b)
                return root, _scale(db, (Interval.point(2.0) * root).reciprocal())
            inv = root.reciprocal()  # (b^−½)' = −½ b' b^−3/2
            return inv, _scale(db, Interval.point(-0.5) * inv**3)
    if isinstance(e, sp.cos):
        arg, da = _grad(e.args[0], box, index, memo)
        return _cos(arg), _scale(da, Interval.point(-1.0) * _sin(arg))
    if isinstance(e, sp.sin):
        arg, da = _grad(e.args[0], box, index, memo)
        return _sin(arg), _scale(da, _cos(arg))
    if e.is_number:
        return Interval.point(float(e)), zero
    raise ValueError(f"no interval rule for {type(e).__name__}: {e}")
