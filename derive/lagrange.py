"""Lagrangian derivation: H from the kinetic energy, C from Christoffel symbols, G = ∂V/∂q.

For chains (and energy models that are trigonometric polynomials in their revolute
coordinates) every step runs in the canonical :class:`~underact.derive.trigpoly.TrigPoly` algebra,
so results are compact and exact without ``trigsimp``/``simplify``:

    H   = Σ_k m_k Jv_kᵀ Jv_k + Jω_kᵀ I_k Jω_k          (Jω in the link frame)
    c_ijk = ½ (∂H_ij/∂q_k + ∂H_ik/∂q_j − ∂H_jk/∂q_i),   C_ij = Σ_k c_ijk q'_k
    G   = ∂V/∂q,   V = −Σ_k m_k gᵀ r_k

Energy models outside that class fall back to plain sympy differentiation (``method``
"generic").
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import sympy as sp
from sympy.polys.domains import QQ

from underact.derive.errors import ClosedFormTooCostly, DerivationError
from underact.derive.kinematics import LinkKinematics, chain_kinematics, dot, matvec, transpose, vadd
from underact.derive.model import DerivedModel, Model, RecursiveModel, Regressor
from underact.derive.regressor import TauTerm, regressor_from_trigpoly, regressor_generic
from underact.derive.resolve import Resolved, resolve
from underact.derive.spec import JointType, ModelSpec
from underact.derive.trigpoly import NotTrigPolynomial, TrigPoly, TrigRing, find_atoms

Progress = Callable[[str, int, int], None]


def _no_progress(stage: str, k: int, total: int) -> None:
    return None


def _ring(
    res: Resolved, extra_exprs: Sequence[sp.Expr], with_signs: bool
) -> tuple[TrigRing, list[int], list[sp.Symbol]]:
    angles = tuple(q for q, t in zip(res.coordinates, res.joint_types) if t is JointType.REVOLUTE)
    prismatic = [q for q, t in zip(res.coordinates, res.joint_types) if t is JointType.PRISMATIC]
    params = list(res.parameters)
    signs = [sp.Symbol(f"_sgn_{q}") for q in res.coordinates] if with_signs else []
    gens = tuple(params + prismatic + list(res.velocities) + list(res.accelerations) + signs)
    atoms, const_angles = find_atoms(extra_exprs, angles, gens)
    R = TrigRing(angles, gens, tuple(atoms), tuple(const_angles))
    pset = set(params)
    param_pos = list(range(len(params))) + [R.gen_position(a) for a in atoms if a.free_symbols & pset]
    return R, param_pos, signs


def _chain_energy(
    res: Resolved, R: TrigRing, progress: Progress, kin: Sequence[LinkKinematics] = ()
) -> tuple[list[list[TrigPoly]], TrigPoly]:
    """H (n×n TrigPoly) and V from the kinematics of the chain (or tree): link k contributes through the
    joints on its path to the base only."""
    n = res.n
    kin = list(kin) or chain_kinematics(res, R)  # the cost estimate's, when it ran
    H = [[R.zero() for _ in range(n)] for _ in range(n)]
    V = R.zero()
    assert res.gravity is not None  # resolve() gives every chain one
    g = [R.from_sympy(res.gravity[i]) for i in range(3)]
    for k, (j, lk) in enumerate(zip(res.joints, kin)):
        progress("mass matrix", k + 1, len(res.joints))
        m = R.from_sympy(j.mass)
        I = [[R.from_sympy(j.inertia[a, b]) for b in range(3)] for a in range(3)]
        path = res.support(k)
        # the coordinates that move link k (a chain's: 0…k); a mimic joint's motion is its leader's
        cols = sorted({res.joints[p].coordinate for p in path})
        Jv = [[lk.com[r].diff(res.coordinates[c]) for c in cols] for r in range(3)]
        Rt = transpose(lk.rotation)
        Jw: list[list[TrigPoly]] = []  # columns: link-frame angular velocity per coordinate rate
        for c in cols:
            col = [R.zero(), R.zero(), R.zero()]
            for p in path:
                joint = res.joints[p]
                if joint.coordinate == c and joint.type is JointType.REVOLUTE:
                    w = matvec(Rt, kin[p].axis_world)
                    col = vadd(col, w if not joint.mimics else [x * R.const(joint.multiplier) for x in w])
            Jw.append(col)
        IJw = [matvec(I, col) for col in Jw]
        for a, ca_ in enumerate(cols):
            for b in range(a, len(cols)):
                cb = cols[b]
                e = m * (Jv[0][a] * Jv[0][b] + Jv[1][a] * Jv[1][b] + Jv[2][a] * Jv[2][b]) + dot(Jw[a], IJw[b])
                H[ca_][cb] = H[ca_][cb] + e
        V = V - m * dot(g, lk.com)
    for a in range(n):
        for b in range(a):
            H[a][b] = H[b][a]
    return H, V


def _energy_trig(res: Resolved, R: TrigRing) -> tuple[list[list[TrigPoly]], TrigPoly]:
    assert res.kinetic is not None and res.potential is not None
    T = R.from_sympy(res.kinetic)
    V = R.from_sympy(res.potential)
    n = res.n
    vpos = [R.gen_position(v) for v in res.velocities]
    H = [[T.diff_gen(vpos[a]).diff_gen(vpos[b]) for b in range(n)] for a in range(n)]
    quad = R.zero()
    for a in range(n):
        for b in range(n):
            quad = quad + H[a][b].scale(R.poly.gens[vpos[a]] * R.poly.gens[vpos[b]])
    half = R.const(sp.Rational(1, 2))
    if not (T - half * quad).is_zero():
        raise DerivationError(
            f"model {res.name}: energy.kinetic is not a quadratic form in the velocities "
            f"{', '.join(map(str, res.velocities))}; remainder {(T - half * quad).to_sympy()}"
        )
    for a in range(n):
        for b in range(n):
            if any(not H[a][b].diff_gen(p).is_zero() for p in vpos):
                raise DerivationError(f"model {res.name}: H[{a},{b}] depends on velocities")
    return H, V


def _christoffel(H: list[list[TrigPoly]], res: Resolved, R: TrigRing, progress: Progress) -> list[list[TrigPoly]]:
    n = res.n
    dH = []
    for k in range(n):
        progress("Christoffel symbols", k + 1, n)
        dH.append([[H[i][j].diff(res.coordinates[k]) for j in range(n)] for i in range(n)])
    vel = [R.gen_position(v) for v in res.velocities]
    half = QQ(1, 2)
    # C_ij = ½ Σ_k (∂H_ij/∂q_k + ∂H_ik/∂q_j − ∂H_jk/∂q_i) q'_k (Christoffel symbols of the first kind)
    return [
        [
            R.combination(
                (t, sign, vel[k])
                for k in range(n)
                for t, sign in ((dH[k][i][j], half), (dH[j][i][k], half), (dH[i][j][k], -half))
            )
            for j in range(n)
        ]
        for i in range(n)
    ]


def _half(t: TrigPoly, R: TrigRing) -> TrigPoly:
    return TrigPoly(R, {k: v * QQ(1, 2) for k, v in t.items()})


def _to_matrix(rows: list[list[TrigPoly]]) -> sp.Matrix:
    return sp.Matrix([[e.to_sympy() for e in row] for row in rows])


def _friction(res: Resolved) -> sp.Matrix:
    return sp.Matrix(
        [res.viscous[i] * res.velocities[i] + res.coulomb[i] * sp.sign(res.velocities[i]) for i in range(res.n)]
    )


def _input_matrix(res: Resolved) -> sp.Matrix:
    B = sp.zeros(res.n, len(res.actuated))
    for col, i in enumerate(res.actuated):
        B[i, col] = 1
    return B


def _constants(res: Resolved) -> list[sp.Expr]:
    exprs: list[sp.Expr] = []
    for j in res.joints:
        for M in (j.axis, j.xyz, j.rotation, j.com, j.inertia):
            exprs += list(M)
        exprs.append(j.mass)
    if res.gravity is not None:
        exprs += list(res.gravity)
    if res.kinetic is not None and res.potential is not None:
        exprs += [res.kinetic, res.potential]
    return exprs + list(res.viscous) + list(res.coulomb)


def derive_model(
    spec: ModelSpec | Resolved, progress: Progress | None = None, time_limit: float | None = None
) -> DerivedModel:
    """Derive H, C, G, F, B, T, V and the regressor of ``spec``.

    Parameters
    ----------
    spec: a ChainModel or EnergyModel (validated here) or an already resolved model.
    progress: optional callback ``(stage, k, total)`` for long derivations.
    time_limit: [s] refuse a chain whose closed form is estimated to take longer
        (:mod:`derive.closed_form_cost`, before any expansion) with a DerivationError that
        says what it would cost and what to do; None: no limit.
    """
    t0 = time.perf_counter()
    progress = progress or _no_progress
    res = spec if isinstance(spec, Resolved) else resolve(spec)
    n = res.n
    with_signs = any(c != 0 for c in res.coulomb)
    method = "trigpoly"
    try:
        R, param_pos, signs = _ring(res, _constants(res), with_signs)
        kin: tuple[LinkKinematics, ...] = ()
        if res.kind == "chain" and time_limit is not None:
            kin = _check_cost(res, R, time_limit)
        if res.kind == "chain":
            Ht, Vt = _chain_energy(res, R, progress, kin)
        else:
            Ht, Vt = _energy_trig(res, R)
    except NotTrigPolynomial:
        method = "generic"
    if method == "generic":
        return _derive_generic(res, t0)

    Ct = _christoffel(Ht, res, R, progress)
    Gt = [Vt.diff(q) for q in res.coordinates]
    progress("regressor", 0, 1)
    qd = [R.poly.gens[R.gen_position(v)] for v in res.velocities]
    tau: list[list[TauTerm]] = []
    for i in range(n):
        row: list[TauTerm] = [(Gt[i], None)]
        for j in range(n):
            row += [(Ht[i][j], R.gen_position(res.accelerations[j])), (Ct[i][j], R.gen_position(res.velocities[j]))]
        row.append((R.from_sympy(res.viscous[i]), R.gen_position(res.velocities[i])))
        if with_signs:
            row.append((R.from_sympy(res.coulomb[i]), R.gen_position(signs[i])))
        tau.append(row)
    reg = regressor_from_trigpoly(tau, R, param_pos)
    if with_signs:
        back = {s: sp.sign(v) for s, v in zip(signs, res.velocities)}
        reg = replace(reg, Y=reg.Y.xreplace(back), Y_base=reg.Y_base.xreplace(back))
    progress("regressor", 1, 1)

    H = _to_matrix(Ht)
    C = _to_matrix(Ct)
    G = sp.Matrix([g.to_sympy() for g in Gt])
    T = _kinetic_trig(Ht, qd, R).to_sympy() if res.kind == "chain" else res.kinetic
    return _assemble(res, H, C, G, _friction(res), T, Vt.to_sympy(), reg, method, t0)


def _check_cost(res: Resolved, R: TrigRing, time_limit: float) -> tuple[LinkKinematics, ...]:
    """The links' kinematics, computed for the estimate; a DerivationError when it is over ``time_limit``."""
    from underact.derive.closed_form_cost import estimate

    cost = estimate(res, R, limit=time_limit)
    if cost.seconds > time_limit:
        raise ClosedFormTooCostly(
            f"model {res.name}: its closed-form H, C, G would take {cost.describe()} to derive, over the "
            f"limit of {time_limit:g} s (estimated in {cost.kinematics_seconds:.2g} s from the kinematics, before any "
            "expansion; a spatial arm of 6 or 7 joints with its axes crossing grows this way). Fix: use the recursive "
            "model (every command but those needing the closed form takes it), --lock the joints the task does not "
            "move (a 5-joint spatial arm takes seconds), or raise the limit with --closed-form-limit SECONDS",
            seconds=cost.seconds,
            cost=cost.describe(),
        )
    return cost.kinematics


def model_for(spec: ModelSpec | Resolved, progress: Progress | None = None, time_limit: float | None = None) -> Model:
    """The closed-form model of ``spec`` where its estimate is within ``time_limit`` seconds, else (a chain
    whose closed form would take longer) the :class:`RecursiveModel`, made in milliseconds."""
    res = spec if isinstance(spec, Resolved) else resolve(spec)
    try:
        return derive_model(res, progress, time_limit)
    except ClosedFormTooCostly as err:
        return recursive_model(res, f"closed form estimated at {err.cost}, over the limit of {time_limit:g} s")


def recursive_model(spec: ModelSpec | Resolved, why: str = "asked for") -> RecursiveModel:
    """The model of chain ``spec`` without its closed form: H, C, G by the recursive algorithms.

    why: the reason it has no closed form, kept in ``closed_form_cost`` (printed by ``derive``).
    DerivationError for a model given by its energies (it has no links to recurse over).
    """
    t0 = time.perf_counter()
    res = spec if isinstance(spec, Resolved) else resolve(spec)
    if res.kind != "chain" or res.gravity is None:
        raise DerivationError(
            f"model {res.name}: a model given by its energies has no recursive form (it has no links); "
            "it is derived in closed form"
        )
    return RecursiveModel(**_mechanics(res), closed_form_cost=why, seconds=time.perf_counter() - t0)


def shell_model(res: Resolved) -> DerivedModel:
    """The model of ``res`` with every derivation product zero: what the cache fills in."""
    n = len(res.coordinates)
    Z = sp.zeros(n, 1)
    reg = Regressor(sp.zeros(n, 0), [], sp.zeros(n, 0), [], "exact")
    return _assemble(
        res, sp.zeros(n, n), sp.zeros(n, n), Z, Z, sp.S.Zero, sp.S.Zero, reg, "cached", time.perf_counter()
    )


def _assemble(
    res: Resolved,
    H: sp.Matrix,
    C: sp.Matrix,
    G: sp.Matrix,
    F: sp.Matrix,
    T: sp.Expr,
    V: sp.Expr,
    reg: Regressor,
    method: str,
    t0: float,
) -> DerivedModel:
    return DerivedModel(
        **{**_mechanics(res), "F": F},
        H=H,
        C=C,
        G=G,
        T=T,
        V=V,
        regressor=reg,
        method=method,
        seconds=time.perf_counter() - t0,
    )


def _mechanics(res: Resolved) -> dict[str, Any]:
    """The fields every model of ``res`` has (:class:`~underact.derive.model.ModelMechanics`), as keywords."""
    from underact.derive.profile import profile_for  # profile imports the controllers, which import the model

    return {
        "name": res.name,
        "description": res.description,
        "kind": res.kind,
        "coordinates": res.coordinates,
        "velocities": res.velocities,
        "accelerations": res.accelerations,
        "joint_types": res.joint_types,
        "parameter_symbols": tuple(res.parameters),
        "parameter_sets": res.parameter_sets,
        "default_set": res.default_set,
        "actuated": res.actuated,
        "F": _friction(res),
        "B": _input_matrix(res),
        "limits": res.limits,
        "parameter_units": {k: p.unit for k, p in res.parameter_info.items()},
        "set_points": res.set_points,
        "source": res,
        "profile": res.profile if res.profile is not None else profile_for(res.kind),
    }


def _kinetic_trig(H: list[list[TrigPoly]], qd: Sequence[Any], R: TrigRing) -> TrigPoly:
    """T = ½ q'ᵀ H q' in TrigPoly form (qd: velocity generators of R)."""
    T = R.zero()
    n = len(H)
    for i in range(n):
        T = T + _half(H[i][i].scale(qd[i] * qd[i]), R)
        for j in range(i + 1, n):
            T = T + H[i][j].scale(qd[i] * qd[j])
    return T


def _derive_generic(res: Resolved, t0: float) -> DerivedModel:
    """Plain sympy differentiation for energy models outside the trigonometric-polynomial class."""
    assert res.kinetic is not None and res.potential is not None
    q, qd, qdd = res.coordinates, res.velocities, res.accelerations
    n = res.n
    T, V = res.kinetic, res.potential
    H = sp.Matrix(n, n, lambda i, j: sp.diff(T, qd[i], qd[j]))
    rem = sp.simplify(T - (sp.Matrix(qd).T * H * sp.Matrix(qd))[0, 0] / 2)
    if rem != 0 or any(sp.diff(H[i, j], v) != 0 for i in range(n) for j in range(n) for v in qd):
        raise DerivationError(f"model {res.name}: energy.kinetic is not a quadratic form in the velocities")
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(
                (sp.diff(H[i, j], q[k]) + sp.diff(H[i, k], q[j]) - sp.diff(H[j, k], q[i])) * qd[k] / 2 for k in range(n)
            )
    G = sp.Matrix([sp.diff(V, qi) for qi in q])
    F = _friction(res)
    tau = H * sp.Matrix(qdd) + C * sp.Matrix(qd) + G + F
    reg = regressor_generic(tau, list(res.parameters), list(q) + list(qd) + list(qdd))
    return _assemble(res, H, C, G, F, T, V, reg, "generic", t0)
