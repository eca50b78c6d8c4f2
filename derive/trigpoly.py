"""Exact, canonical trigonometric polynomials: the algebra behind compact derivations.

Every quantity of a serial chain's Lagrangian — positions, rotations, H(q), the Christoffel
symbols, G(q), the regressor — is a *trigonometric polynomial*: a finite sum

    Σ_f  a_f(x) cos(f·θ) + b_f(x) sin(f·θ)

where θ are the revolute joint angles, f ranges over integer frequency vectors and the
coefficients a_f, b_f are polynomials in the remaining symbols x (parameters, prismatic
coordinates, velocities, accelerations). Keeping expressions in this form, with products
reduced by the product-to-sum identities and each frequency vector normalized so that its
first non-zero entry is positive, makes the representation *canonical*: two expressions
are equal iff their term dictionaries are equal. That gives, without ``trigsimp`` or
``simplify``:

- compact results (cos θ1 cos θ2 − sin θ1 sin θ2 collapses to cos(θ1 + θ2) on the fly),
- exact zero tests (used for H = Hᵀ, skew-symmetry, the regressor identity),
- exact coefficient matrices for the base-parameter computation.

Coefficients are ``sympy.polys.rings.PolyElement`` over QQ (dict-based, fast). Angle-free
sub-expressions that are not polynomials in the generators (sqrt(2), 1/m) become extra
generators called *atoms*, substituted back on output; square roots of rationals are
reduced (√2·√2 = 2) so that they stay canonical. Constant angles (a fixed roll of 0.2 rad,
a twist parameter α) become *constant angles*: extra frequency dimensions that are never
differentiated, so that identities such as sin²α + cos²α = 1 still hold exactly.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import sympy as sp
from sympy.core.add import _addsort
from sympy.core.mul import _mulsort
from sympy.polys.domains import QQ
from sympy.polys.rings import PolyElement, PolyRing, ring

Key = tuple[int, tuple[int, ...]]  # (0 = cos | 1 = sin, frequency vector)
COS, SIN = 0, 1


class NotTrigPolynomial(ValueError):
    """An expression is not a trigonometric polynomial in the declared angles."""


@dataclass
class TrigRing:
    """The context of a family of TrigPoly: angle symbols and polynomial generators.

    angles: revolute coordinates θ (appear only inside cos/sin).
    gens: polynomial generators (parameters, prismatic coordinates, velocities, …).
    atoms: angle-free non-polynomial sub-expressions treated as extra generators.
    """

    angles: tuple[sp.Symbol, ...]
    gens: tuple[sp.Symbol, ...]
    atoms: tuple[sp.Expr, ...] = ()
    const_angles: tuple[sp.Expr, ...] = ()
    poly: PolyRing = field(init=False)
    _gen_index: dict[sp.Expr, int] = field(init=False)
    _angle_index: dict[sp.Symbol, int] = field(init=False)
    _atom_symbols: tuple[sp.Symbol, ...] = field(init=False)
    _const_index: dict[sp.Expr, int] = field(init=False)
    _sqrt_rules: dict[int, object] = field(init=False)
    _factored: dict[frozenset[Any], sp.Expr] = field(init=False)
    _harmonics: dict[Key, sp.Expr] = field(init=False)

    def __post_init__(self) -> None:
        # the sympy form of each coefficient polynomial, converted once: a model's H, C, G and regressor
        # repeat few distinct coefficients (planar nlink10: 411 distinct among 6316)
        self._factored = {}
        self._harmonics = {}
        self._atom_symbols = tuple(sp.Dummy(f"atom{i}") for i in range(len(self.atoms)))
        symbols = tuple(self.gens) + self._atom_symbols
        if not symbols:
            symbols = (sp.Dummy("unit"),)
        self.poly = ring(symbols, QQ)[0]
        self._gen_index = {g: i for i, g in enumerate(self.gens)}
        for i, a in enumerate(self.atoms):
            self._gen_index[a] = len(self.gens) + i
        self._angle_index = {a: i for i, a in enumerate(self.angles)}
        self._const_index = {c: len(self.angles) + i for i, c in enumerate(self.const_angles)}
        # atoms sqrt(r), r rational: the generator squared is r
        self._sqrt_rules = {}
        for i, a in enumerate(self.atoms):
            if a.is_Pow and a.exp == sp.S.Half and a.base.is_Rational:
                self._sqrt_rules[len(self.gens) + i] = QQ(int(a.base.p), int(a.base.q))

    @property
    def n_angles(self) -> int:
        return len(self.angles)

    @property
    def n_freq(self) -> int:
        return len(self.angles) + len(self.const_angles)

    @property
    def zero_freq(self) -> tuple[int, ...]:
        return (0,) * self.n_freq

    @property
    def has_irrational_constants(self) -> bool:
        """True if coefficients may hide constant factors that are not rational numbers."""
        return bool(self.const_angles) or any(not (a.free_symbols) for a in self.atoms)

    def reduce(self, p: PolyElement) -> PolyElement:
        """Apply √r·√r = r to the coefficient ``p`` (identity if no such atom exists)."""
        if not self._sqrt_rules:
            return p
        changed = False
        out: dict[tuple[int, ...], object] = {}
        for monom, c in p.items():
            m = list(monom)
            for idx, r in self._sqrt_rules.items():
                if m[idx] >= 2:
                    c = c * r ** (m[idx] // 2)
                    m[idx] %= 2
                    changed = True
            key = tuple(m)
            out[key] = out.get(key, 0) + c
        if not changed:
            return p
        return self.poly.from_dict({k: v for k, v in out.items() if v})

    def combination(self, terms: Iterable[tuple[TrigPoly, Any, int | None]]) -> TrigPoly:
        """Σ factor · t · x_g over ``terms`` (t, factor, g): factor a rational, x_g the generator at index g
        (None: 1). Exactly the sum of ``t.scale(factor * x_g)``, formed by shifting monomial exponents instead
        of multiplying polynomials (a generator x_g is no √-atom, so no reduction applies)."""
        acc: dict[Key, dict[tuple[int, ...], Any]] = {}
        for t, factor, g in terms:
            for key, coeff in t.terms.items():
                target = acc.setdefault(key, {})
                for monom, c in coeff.items():
                    if g is not None:
                        monom = (*monom[:g], monom[g] + 1, *monom[g + 1 :])
                    known = target.get(monom)
                    target[monom] = c * factor if known is None else known + c * factor
        out: dict[Key, PolyElement] = {}
        for key, coeffs in acc.items():
            p = self.poly.from_dict({m: c for m, c in coeffs.items() if c})
            if p:
                out[key] = p
        return TrigPoly(self, out)

    def const(self, value: object) -> TrigPoly:
        """A constant (angle-free) TrigPoly from a number, generator or atom expression."""
        return self.from_sympy(sp.sympify(value) if not isinstance(value, sp.Basic) else value)

    def gen(self, symbol: sp.Symbol) -> TrigPoly:
        return TrigPoly(self, {(COS, self.zero_freq): self.poly.gens[self._gen_index[symbol]]})

    def cos(self, angle: sp.Symbol) -> TrigPoly:
        f = [0] * self.n_freq
        f[self._angle_index[angle]] = 1
        return TrigPoly(self, {(COS, tuple(f)): self.poly.one})

    def sin(self, angle: sp.Symbol) -> TrigPoly:
        f = [0] * self.n_freq
        f[self._angle_index[angle]] = 1
        return TrigPoly(self, {(SIN, tuple(f)): self.poly.one})

    def zero(self) -> TrigPoly:
        return TrigPoly(self, {})

    def poly_to_sympy(self, p: PolyElement) -> sp.Expr:
        expr = poly_expr(p)
        if self.atoms:
            expr = expr.xreplace(dict(zip(self._atom_symbols, self.atoms)))
        return expr

    def harmonic(self, kind: int, f: tuple[int, ...]) -> sp.Expr:
        """cos(f·θ) or sin(f·θ) (θ: the angles, then the constant angles) as sympy, built once per ring."""
        expr = self._harmonics.get((kind, f))
        if expr is None:
            arg = sp.Add(*[fi * a for fi, a in zip(f, tuple(self.angles) + tuple(self.const_angles)) if fi])
            expr = self._harmonics[(kind, f)] = sp.cos(arg) if kind == COS else sp.sin(arg)
        return expr

    def poly_to_sympy_factored(self, p: PolyElement) -> sp.Expr:
        """Like poly_to_sympy, with the common rational and monomial factor pulled out."""
        key = frozenset(p.items())
        cached = self._factored.get(key)
        if cached is None:
            cached = self._factored[key] = self._convert_factored(p)
        return cached

    def _convert_factored(self, p: PolyElement) -> sp.Expr:
        monoms = list(p.keys())
        monom = tuple(min(col) for col in zip(*monoms))
        rest = (
            self.poly.from_dict({tuple(a - b for a, b in zip(m, monom)): c for m, c in p.items()}) if any(monom) else p
        )
        content, prim = rest.primitive()
        if prim.LC < 0:
            content, prim = -content, -prim
        factor = sp.Rational(int(content.numerator), int(content.denominator))
        mono = sp.Mul(*[g**e for g, e in zip(self.poly.symbols, monom) if e])
        expr = sp.Mul(factor, mono, poly_expr(prim))
        if self.atoms:
            expr = expr.xreplace(dict(zip(self._atom_symbols, self.atoms)))
        return expr

    def gen_position(self, symbol: sp.Expr) -> int:
        return self._gen_index[symbol]

    # ---- conversion from sympy -------------------------------------------------------

    def from_sympy(self, expr: sp.Expr) -> TrigPoly:
        """Convert a sympy expression; raise NotTrigPolynomial if it is not one."""
        return _convert(sp.sympify(expr), self)

    def _angle_linear(self, arg: sp.Expr) -> tuple[tuple[int, ...], sp.Expr]:
        """Split ``arg`` into (integer frequency vector, angle-free offset not covered by it)."""
        f = [0] * self.n_freq
        offset = sp.Integer(0)
        for term in sp.Add.make_args(sp.expand(arg)):
            hit = [a for a in term.free_symbols if a in self._angle_index]
            if not hit:
                offset += term
                continue
            if len(hit) > 1:
                raise NotTrigPolynomial(f"argument {arg} mixes angles non-linearly")
            a = hit[0]
            coeff = term / a
            if not (coeff.is_Integer):
                raise NotTrigPolynomial(f"argument {arg} has non-integer multiple {coeff} of {a}")
            f[self._angle_index[a]] += int(coeff)
        if offset != 0:
            if offset in self._const_index:
                f[self._const_index[offset]] += 1
                offset = sp.Integer(0)
            elif -offset in self._const_index:
                f[self._const_index[-offset]] -= 1
                offset = sp.Integer(0)
        return tuple(f), offset


def poly_expr(p: PolyElement) -> sp.Expr:
    """``p.as_expr()``, the same canonical sympy expression built without re-flattening it.

    Each term is Mul(coefficient, x_i^e_i …) and the sum Add(constant, terms …) with their
    arguments sorted as sympy's own flatten sorts them (``_mulsort``, ``_addsort``); a
    polynomial's monomials are distinct, so there is nothing to collect. 3–4× faster than
    ``as_expr`` on a planar chain's coefficients, which dominated the derivation's sympy time.
    """
    terms: list[sp.Expr] = []
    constant: sp.Expr | None = None
    for monom, c in p.items():
        coeff = sp.Rational(int(c.numerator), int(c.denominator))
        factors: list[sp.Expr] = [s if e == 1 else sp.Pow(s, e) for s, e in zip(p.ring.symbols, monom) if e]
        if not factors:
            constant = coeff
            continue
        if len(factors) > 1:
            _mulsort(factors)
        if coeff is sp.S.One:
            terms.append(factors[0] if len(factors) == 1 else sp.Mul._from_args(factors))
        else:
            terms.append(sp.Mul._from_args([coeff, *factors]))
    _addsort(terms)
    if constant is not None:
        terms.insert(0, constant)
    if not terms:
        return sp.S.Zero
    return terms[0] if len(terms) == 1 else sp.Add._from_args(terms)


def find_atoms(
    exprs: Iterable[sp.Expr], angles: Sequence[sp.Symbol], gens: Sequence[sp.Symbol]
) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """(atoms, constant angles) that ``exprs`` need beyond ``angles`` and ``gens``.

    atoms: angle-free, non-polynomial sub-expressions (sqrt(2), 1/m).
    constant angles: angle-free arguments c of cos(c), sin(c) and of cos(f·θ + c).
    """
    angle_set, gen_set = set(angles), set(gens)
    found: dict[sp.Expr, None] = {}
    consts: dict[sp.Expr, None] = {}

    def const_angle(c: sp.Expr) -> None:
        if c == 0:
            return
        if c in consts or -c in consts:
            return
        consts[-c if c.could_extract_minus_sign() else c] = None
        for sym in c.free_symbols:
            visit(sym)

    def visit(e: sp.Expr) -> None:
        if e.is_Rational or e in gen_set:
            return
        if e.is_Add or e.is_Mul:
            for a in e.args:
                visit(a)
            return
        if e.is_Pow and e.exp.is_Integer and e.exp >= 0:
            visit(e.base)
            return
        if isinstance(e, (sp.cos, sp.sin)) and e.args[0].free_symbols & angle_set:
            # cos(f·θ + c): the offset c contributes cos(c), sin(c) as coefficients
            offset = sp.Add(*[t for t in sp.Add.make_args(sp.expand(e.args[0])) if not t.free_symbols & angle_set])
            const_angle(offset)
            return
        if isinstance(e, (sp.cos, sp.sin)):
            const_angle(e.args[0])
            return
        if e.free_symbols & angle_set:
            return  # not convertible; _convert raises with a precise message
        if not e.free_symbols and not e.is_number:
            return
        found.setdefault(e, None)

    for e in exprs:
        visit(sp.sympify(e))
    return list(found), list(consts)


def _convert(e: sp.Expr, R: TrigRing) -> TrigPoly:
    if e.is_Rational:
        return TrigPoly(R, {(COS, R.zero_freq): R.poly(QQ(int(e.p), int(e.q)))}) if e != 0 else R.zero()
    if e in R._gen_index:
        return TrigPoly(R, {(COS, R.zero_freq): R.poly.gens[R._gen_index[e]]})
    if e.is_Add:
        out = R.zero()
        for a in e.args:
            out = out + _convert(a, R)
        return out
    if e.is_Mul:
        out = TrigPoly(R, {(COS, R.zero_freq): R.poly.one})
        for a in e.args:
            out = out * _convert(a, R)
        return out
    if e.is_Pow and e.exp.is_Integer and e.exp >= 0:
        return _convert(e.base, R) ** int(e.exp)
    if isinstance(e, (sp.cos, sp.sin)) and e.args[0].free_symbols & set(R.angles):
        f, offset = R._angle_linear(e.args[0])
        if all(x == 0 for x in f):
            raise NotTrigPolynomial(f"{e}: angle cancels")
        base_c = TrigPoly(R, {(COS, f): R.poly.one}).normalized()
        base_s = TrigPoly(R, {(SIN, f): R.poly.one}).normalized()
        if offset == 0:
            return base_c if isinstance(e, sp.cos) else base_s
        cc, ss = _convert(sp.cos(offset), R), _convert(sp.sin(offset), R)
        if isinstance(e, sp.cos):  # cos(x + c) = cos x cos c − sin x sin c
            return base_c * cc - base_s * ss
        return base_s * cc + base_c * ss  # sin(x + c) = sin x cos c + cos x sin c
    if isinstance(e, (sp.cos, sp.sin)) and (e.args[0] in R._const_index or -e.args[0] in R._const_index):
        f, _ = R._angle_linear(e.args[0])
        return TrigPoly(R, {(COS if isinstance(e, sp.cos) else SIN, f): R.poly.one}).normalized()
    if e.free_symbols & set(R.angles):
        raise NotTrigPolynomial(f"{e} is not a polynomial in sin/cos of the angles {list(R.angles)}")
    unknown = e.free_symbols - set(R.gens)
    if e in R._gen_index:
        return TrigPoly(R, {(COS, R.zero_freq): R.poly.gens[R._gen_index[e]]})
    if unknown:
        raise NotTrigPolynomial(f"{e} uses symbols {sorted(map(str, unknown))} that are not generators")
    raise NotTrigPolynomial(f"{e} is not polynomial in the generators and was not registered as an atom")


class TrigPoly:
    """A trigonometric polynomial in canonical form (see the module docstring)."""

    __slots__ = ("ring", "terms")

    def __init__(self, ring_: TrigRing, terms: Mapping[Key, PolyElement]) -> None:
        self.ring = ring_
        self.terms: dict[Key, PolyElement] = dict(terms)

    # -- helpers
    def normalized(self) -> TrigPoly:
        out: dict[Key, PolyElement] = {}
        for (kind, f), c in self.terms.items():
            _accumulate(out, kind, f, c)
        return TrigPoly(self.ring, out)

    def is_zero(self) -> bool:
        return not self.terms

    def is_constant(self) -> bool:
        """True if no revolute angle appears (constant angles may)."""
        n = self.ring.n_angles
        return all(not any(f[:n]) for (_, f) in self.terms)

    def items(self) -> Iterator[tuple[Key, PolyElement]]:
        return iter(self.terms.items())

    def __len__(self) -> int:
        return len(self.terms)

    # -- arithmetic
    def __add__(self, other: TrigPoly) -> TrigPoly:
        out = dict(self.terms)
        for k, c in other.terms.items():
            s = out.get(k)
            s = c if s is None else s + c
            if s:
                out[k] = s
            else:
                out.pop(k, None)
        return TrigPoly(self.ring, out)

    def __neg__(self) -> TrigPoly:
        return TrigPoly(self.ring, {k: -c for k, c in self.terms.items()})

    def __sub__(self, other: TrigPoly) -> TrigPoly:
        return self + (-other)

    def scale(self, c: PolyElement) -> TrigPoly:
        """Multiply every coefficient by the polynomial ``c`` (no trigonometric part)."""
        if not c:
            return TrigPoly(self.ring, {})
        red = self.ring.reduce
        out = {}
        for k, v in self.terms.items():
            p = red(v * c)
            if p:
                out[k] = p
        return TrigPoly(self.ring, out)

    def __mul__(self, other: TrigPoly) -> TrigPoly:
        out: dict[Key, PolyElement] = {}
        half = QQ(1, 2)
        reduce = self.ring.reduce if self.ring._sqrt_rules else None
        for (ka, fa), ca in self.terms.items():
            a_const = not any(fa)
            for (kb, fb), cb in other.terms.items():
                c = ca * cb
                if reduce is not None:
                    c = reduce(c)
                if not c:
                    continue
                if a_const:
                    _accumulate(out, kb, fb, c)
                    continue
                if not any(fb):
                    _accumulate(out, ka, fa, c)
                    continue
                fs = tuple(x + y for x, y in zip(fa, fb))
                fd = tuple(x - y for x, y in zip(fa, fb))
                h = c * half
                if ka == COS and kb == COS:
                    _accumulate(out, COS, fd, h)
                    _accumulate(out, COS, fs, h)
                elif ka == SIN and kb == SIN:
                    _accumulate(out, COS, fd, h)
                    _accumulate(out, COS, fs, -h)
                elif ka == COS:  # cos a sin b = [sin(a+b) − sin(a−b)]/2
                    _accumulate(out, SIN, fs, h)
                    _accumulate(out, SIN, fd, -h)
                else:  # sin a cos b = [sin(a+b) + sin(a−b)]/2
                    _accumulate(out, SIN, fs, h)
                    _accumulate(out, SIN, fd, h)
        return TrigPoly(self.ring, out)

    def __pow__(self, k: int) -> TrigPoly:
        result = TrigPoly(self.ring, {(COS, self.ring.zero_freq): self.ring.poly.one})
        base = self
        while k:
            if k & 1:
                result = result * base
            k >>= 1
            if k:
                base = base * base
        return result

    # -- calculus
    def diff_angle(self, j: int) -> TrigPoly:
        """∂/∂θ_j (θ_j the j-th angle)."""
        out: dict[Key, PolyElement] = {}
        for (kind, f), c in self.terms.items():
            if f[j] == 0:
                continue
            if kind == COS:  # d cos(f·θ) = −f_j sin(f·θ)
                out[(SIN, f)] = c * (-f[j])
            else:
                out[(COS, f)] = c * f[j]
        return TrigPoly(self.ring, out)

    def diff_gen(self, i: int) -> TrigPoly:
        """∂/∂x_i (x_i the i-th polynomial generator)."""
        x = self.ring.poly.gens[i]
        out = {}
        for k, c in self.terms.items():
            d = c.diff(x)
            if d:
                out[k] = d
        return TrigPoly(self.ring, out)

    def diff(self, symbol: sp.Symbol) -> TrigPoly:
        """∂/∂symbol for an angle or a generator."""
        if symbol in self.ring._angle_index:
            return self.diff_angle(self.ring._angle_index[symbol])
        if symbol in self.ring._gen_index:
            return self.diff_gen(self.ring._gen_index[symbol])
        return TrigPoly(self.ring, {})

    # -- output
    def to_sympy(self) -> sp.Expr:
        """The sympy expression, coefficients collected per harmonic (compact, readable)."""
        R = self.ring
        parts = []
        for (kind, f), c in sorted(self.terms.items(), key=lambda kv: (sum(map(abs, kv[0][1])), kv[0][1], kv[0][0])):
            coeff = R.poly_to_sympy_factored(c)
            if not any(f):
                parts.append(coeff)
                continue
            parts.append(coeff * R.harmonic(kind, f))
        return sp.Add(*parts)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, TrigPoly) and self.terms == other.terms

    def __hash__(self) -> int:  # pragma: no cover - mutable-ish, hash by identity
        return id(self)

    def __repr__(self) -> str:
        return f"TrigPoly({self.to_sympy()})"


def _accumulate(out: dict[Key, PolyElement], kind: int, f: tuple[int, ...], c: PolyElement) -> None:
    """Add c·cos(f·θ) (kind 0) or c·sin(f·θ) (kind 1) into ``out`` in canonical form."""
    for x in f:
        if x != 0:
            if x < 0:
                f = tuple(-y for y in f)
                if kind == SIN:
                    c = -c
            break
    else:
        if kind == SIN:
            return  # sin(0) = 0
    key = (kind, f)
    s = out.get(key)
    s = c if s is None else s + c
    if s:
        out[key] = s
    else:
        out.pop(key, None)


def trig_equal(a: sp.Expr, b: sp.Expr, angles: Sequence[sp.Symbol]) -> bool:
    """Exact equality of two trigonometric polynomials in ``angles`` (any other symbols polynomial).

    Raises NotTrigPolynomial if either side is not of that form.
    """
    a, b = sp.sympify(a), sp.sympify(b)
    angle_set = set(angles)
    others = sorted(((a.free_symbols | b.free_symbols) - angle_set), key=str)
    atoms, consts = find_atoms([a, b], angles, others)
    R = TrigRing(tuple(angles), tuple(others), tuple(atoms), tuple(consts))
    return (R.from_sympy(a) - R.from_sympy(b)).is_zero()
