"""``underact validate``: compile the generated C, call it, compare with the independent reference.

1. Generate the model's folder into a build directory, compile the kernels with
   ``gcc -std=c99 -Wall -Wextra -Werror -pedantic`` (float builds add the mapping header,
   ``-fsingle-precision-constant -Wdouble-promotion -Wfloat-conversion``) and a host harness
   (codegen_templates/harness) into a shared library loaded with ctypes.
2. Feed every function ≥ 100 000 seeded random inputs in one batched call and compare with
   :mod:`underact.verify.reference.dynamics` (RNEA / closed forms / the paper's control laws).
3. ``nm -u`` on the kernel objects must list only libm symbols (float: only float ones).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import sympy as sp

from underact.derive.codegen.functions import c_name, controller_function, model_functions
from underact.derive.codegen.generate import default_controllers, generate, template_environment
from underact.derive.model import DerivedModel
from underact.derive.resolve import Resolved
from underact.verify.reference.dynamics import ClosedFormPendubot, ReferenceDynamics, avsc_options, avsc_reference, avsc_reference_batch, reference_for

STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC"]
LIBM_DOUBLE = {"sin", "cos", "tan", "exp", "log", "sqrt", "fabs", "fmax", "fmin", "pow", "tanh", "atan", "atan2", "asin", "acos", "sincos", "floor", "ceil"}
LIBM_FLOAT = {f + "f" for f in LIBM_DOUBLE}
TOL = {"double": 1e-12, "float": 1e-5}
# "well-conditioned" states: those where a solve with H spends at most a tenth of the
# tolerance, u·cond(H) ≤ TOL/10 (u the unit roundoff): cond(H) ≤ 900 (double), ≤ 17 (float)
UNIT_ROUNDOFF = {"double": 2.0**-53, "float": 2.0**-24}
WELL_CONDITIONED = {p: TOL[p] / (10 * UNIT_ROUNDOFF[p]) for p in TOL}


class BuildError(RuntimeError):
    """The generated code did not compile with the strict flags."""


@dataclass
class Library:
    lib: ctypes.CDLL
    folder: Path
    precision: str
    undefined: dict[str, list[str]]
    funcs: dict[str, dict[str, Any]]
    controllers: list[dict[str, Any]]


def _sizes(f) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    n_in = [f.nnz_in(i) for i in range(f.n_in())]
    n_out = [f.nnz_out(i) for i in range(f.n_out())]
    return {"name": f.name(), "n_in": sum(n_in), "n_out": sum(n_out), "in_sizes": n_in, "out_sizes": n_out,
            "in_offsets": list(np.cumsum([0] + n_in[:-1])), "out_offsets": list(np.cumsum([0] + n_out[:-1])),
            "sz_arg": f.sz_arg(), "sz_res": f.sz_res(), "sz_iw": f.sz_iw(), "sz_w": f.sz_w(), "function": f}


def _run(cmd: list[str], cwd: Path) -> None:
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed:\n{r.stderr[-4000:]}")


def build(model: DerivedModel, precision: str = "double", folder: Path | None = None, sanitize: bool = False, cc: str = "gcc",
          extra_laws: list | None = None) -> Library:  # type: ignore[type-arg]
    """Generate, compile strictly and load the model's code with the host harness.

    extra_laws: controllers emitted besides the default ones (e.g. a variant under test).
    """
    folder = folder or Path(tempfile.mkdtemp(prefix=f"underact-{c_name(model.name)}-"))
    pre = c_name(model.name)
    gen_dir = folder / pre
    laws = default_controllers(model) + list(extra_laws or [])
    generate(model, gen_dir, precision="double", laws=laws)
    fs = model_functions(model)
    ctrl_funcs = [controller_function(l) for l in laws]
    funcs = {f.name(): _sizes(f) for f in fs.functions + ctrl_funcs}
    ctrls = [{"name": l.name, "nc": len(l.c), "law": l} for l in laws]
    env = template_environment()
    harness = env.get_template("harness/batch.c.jinja").render(
        preamble="/* underact validation harness (generated per run) */", prefix=pre, n=model.n, m=model.m,
        functions=[{k: v for k, v in s.items() if k != "function"} for s in funcs.values()], controllers=ctrls)
    (gen_dir / f"{pre}_harness.c").write_text(harness)
    kflags = list(STRICT)
    hflags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-fPIC"]
    if precision == "float":
        kflags += ["-Dcasadi_real=float", "-include", f"{pre}_float_math.h", "-fsingle-precision-constant", "-Wdouble-promotion", "-Wfloat-conversion"]
        hflags += ["-Dcasadi_real=float"]
    if sanitize:
        san = ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer", "-g", "-O1"]
        kflags += san
        hflags += san
    objs = []
    undefined: dict[str, list[str]] = {}
    for src in (f"{pre}_dynamics.c", f"{pre}_controllers.c", f"{pre}_controller.c"):
        obj = src[:-2] + ".o"
        _run([cc, *kflags, "-c", src, "-o", obj], gen_dir)
        objs.append(obj)
        r = subprocess.run(["nm", "-u", obj], cwd=gen_dir, capture_output=True, text=True)
        undefined[src] = sorted(line.split()[-1] for line in r.stdout.splitlines() if line.strip())
    _run([cc, *hflags, "-c", f"{pre}_harness.c", "-o", f"{pre}_harness.o"], gen_dir)
    so = gen_dir / f"lib{pre}_validate.so"
    if not sanitize:
        _run([cc, "-shared", "-o", so.name, *objs, f"{pre}_harness.o", "-lm"], gen_dir)
    # a sanitized library cannot be loaded into this (unsanitized) process; underact.verify.compiled.sanitize links an executable
    lib = None if sanitize else ctypes.CDLL(str(so))
    return Library(lib, gen_dir, precision, undefined, funcs, ctrls)  # type: ignore[arg-type]


def call_batch(L: Library, name: str, inputs: np.ndarray) -> np.ndarray:
    meta = L.funcs[name]
    X = np.ascontiguousarray(inputs, dtype=np.float64)
    N = X.shape[0]
    out = np.zeros((N, meta["n_out"]))
    fn = getattr(L.lib, f"{name}_batch")
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    fn(N, X.ctypes.data, out.ctypes.data)
    return out


@dataclass
class FunctionReport:
    name: str
    samples: int
    max_rel_error: float
    max_rel_error_well_conditioned: float
    worst_state: list[float]
    worst_condition: float
    seconds: float
    passed: bool


def _rel(a: np.ndarray, b: np.ndarray, terms: np.ndarray | None = None) -> np.ndarray:
    """‖a − b‖∞ / max(scale, floor) per row; floor = 1e-3 × the median row scale (outputs near 0).

    scale is ‖b‖∞, or, where an output is a sum whose terms cancel (E = T + V, u = u_eq − K x̃),
    the sum of the terms' magnitudes ``terms``: the forward-error scale of such a sum.
    """
    scale = np.max(np.abs(b), axis=1) if terms is None else np.asarray(terms, float).reshape(b.shape[0])
    floor = max(1e-3 * float(np.median(scale)), 1e-300)
    return np.max(np.abs(a - b), axis=1) / np.maximum(scale, floor)


def _inputs(model: DerivedModel, rng: np.random.Generator, N: int) -> dict[str, np.ndarray]:
    n, m = model.n, model.m
    q = rng.uniform(-math.pi, math.pi, (N, n))
    return {"q": q, "qd": rng.uniform(-3, 3, (N, n)), "qdd": rng.uniform(-5, 5, (N, n)), "u": rng.uniform(-1, 1, (N, m)) * 0.05, "dt": np.full((N, 1), 1e-3)}


def validate(model: DerivedModel, res: Resolved, precision: str = "double", samples: int = 100_000, seed: int = 0, folder: Path | None = None) -> dict[str, Any]:
    """Compile, run and compare every generated function; returns a report dict."""
    t0 = time.perf_counter()
    L = build(model, precision, folder)
    build_s = time.perf_counter() - t0
    values = {str(k): v for k, v in model.parameter_values().items()}
    ref = reference_for(model.name, res, values)
    R = ReferenceDynamics(ref)
    rng = np.random.default_rng(seed)
    I = _inputs(model, rng, samples)
    if precision == "float":
        # the kernels see float inputs: compare with the reference at exactly those inputs, so that
        # the figure measures the float arithmetic, not the rounding of the inputs
        I = {k: v.astype(np.float32).astype(np.float64) for k, v in I.items()}
    q, qd, qdd, u, dt = I["q"], I["qd"], I["qdd"], I["u"], I["dt"]
    n, pre = model.n, c_name(model.name)
    Hs = ref.mass_matrix(q)
    cond = np.linalg.cond(Hs)
    well = cond <= WELL_CONDITIONED[precision]
    col = lambda M: M.transpose(0, 2, 1).reshape(M.shape[0], -1)  # column-major, as CasADi writes  # noqa: E731
    cases: dict[str, tuple[np.ndarray, Callable[[], np.ndarray]]] = {
        f"{pre}_mass_matrix": (q, lambda: col(Hs)),
        f"{pre}_coriolis": (np.hstack([q, qd]), lambda: col(ref.coriolis_matrix(q, qd))),
        f"{pre}_gravity": (q, lambda: ref.gravity_vector(q)),
        f"{pre}_forward_dynamics": (np.hstack([q, qd, u]), lambda: R.forward_dynamics(q, qd, u)),
        f"{pre}_inverse_dynamics": (np.hstack([q, qd, qdd]), lambda: R.inverse_dynamics(q, qd, qdd)),
        f"{pre}_energy": (np.hstack([q, qd]), lambda: R.energy(q, qd)[:, None]),
        f"{pre}_rk4_step": (np.hstack([q, qd, u, dt]), lambda: R.rk4_step(np.hstack([q, qd]), u, 1e-3)),
    }
    T = 0.5 * np.einsum("ni,nij,nj->n", qd, Hs, qd)
    # forward-error scales of outputs that are sums of cancelling terms
    Hinv = np.linalg.inv(Hs)
    Bu = np.einsum("ij,nj->ni", R.B, u)
    Cq = np.einsum("nij,nj->ni", ref.coriolis_matrix(q, qd), qd)
    G = ref.gravity_vector(q)
    acc_terms = np.max(np.einsum("nij,nj->ni", np.abs(Hinv), np.abs(Bu) + np.abs(Cq) + np.abs(G) + np.abs(ref.friction(qd))), axis=1)
    Cm = ref.coriolis_matrix(q, qd)
    c_terms = ref.coriolis_terms(q, qd) if hasattr(ref, "coriolis_terms") else np.max(np.abs(Cm), axis=(1, 2))
    g_scale = np.full(q.shape[0], float(np.max(np.abs(G))) if G.size else 0.0)  # G is bounded: its largest size
    tau_terms = np.max(np.einsum("nij,nj->ni", np.abs(Hs), np.abs(qdd)) + np.einsum("nij,nj->ni", np.abs(Cm), np.abs(qd)), axis=1) + g_scale
    terms = {f"{pre}_energy": T + ref.potential_terms(q), f"{pre}_forward_dynamics": acc_terms, f"{pre}_gravity": g_scale,
             f"{pre}_inverse_dynamics": tau_terms, f"{pre}_coriolis": c_terms}
    reports = []
    for name, (X, ref_fn) in cases.items():
        t1 = time.perf_counter()
        got = call_batch(L, name, X)
        want = ref_fn()
        reports.append(_report(name, got, want, X, cond, well, precision, time.perf_counter() - t1, terms.get(name)))
    # regressor: Y_b θ_b must reproduce the inverse dynamics
    t1 = time.perf_counter()
    meta = L.funcs[f"{pre}_regressor"]
    YT = call_batch(L, f"{pre}_regressor", np.hstack([q, qd, qdd]))
    nb = meta["out_sizes"][1]
    Y = YT[:, : n * nb].reshape(-1, nb, n).transpose(0, 2, 1)
    th = YT[:, n * nb:]
    reports.append(_report(f"{pre}_regressor (Y θ)", np.einsum("nij,nj->ni", Y, th), R.inverse_dynamics(q, qd, qdd), np.hstack([q, qd, qdd]), cond, well, precision, time.perf_counter() - t1, tau_terms))
    for c in L.controllers:
        reports.append(_controller_report(L, c, model, ref, rng, samples, precision))
    for rep in reports:
        rep.passed = rep.passed and np.isfinite(rep.max_rel_error)
    out = {
        "model": model.name, "precision": precision, "samples": samples, "build_seconds": build_s,
        "functions": [r.__dict__ for r in reports],
        "nm_undefined": L.undefined,
        "libm_only": _libm_only(L.undefined, precision),
        "passed": all(r.passed for r in reports) and _libm_only(L.undefined, precision),
        "seconds": time.perf_counter() - t0,
        "folder": str(L.folder),
    }
    return out


def _libm_only(undef: dict[str, list[str]], precision: str) -> bool:
    allowed = LIBM_FLOAT if precision == "float" else LIBM_DOUBLE | LIBM_FLOAT
    for src, syms in undef.items():
        for s in syms:
            if s in allowed:
                continue
            if src.endswith("_controller.c") and s.endswith("_step"):
                continue  # the API calls its own kernels
            return False
    return True


def _report(name: str, got: np.ndarray, want: np.ndarray, X: np.ndarray, cond: np.ndarray, well: np.ndarray, precision: str, seconds: float, terms: np.ndarray | None = None) -> FunctionReport:
    want = np.asarray(want).reshape(got.shape)
    rel = _rel(got, want, terms)
    k = int(np.argmax(rel))
    # no well-conditioned state in the sample: judge on all of them
    rel_w = float(rel[well].max()) if well.any() else float(rel.max())
    return FunctionReport(name, int(got.shape[0]), float(rel.max()), rel_w, [float(v) for v in X[k]], float(cond[k]), seconds, bool(rel_w <= TOL[precision]))


def _controller_report(L: Library, c: dict[str, Any], model: DerivedModel, ref, rng: np.random.Generator, N: int, precision: str) -> FunctionReport:  # type: ignore[no-untyped-def]
    law = c["law"]
    t1 = time.perf_counter()
    n = model.n
    x = np.hstack([rng.uniform(-math.pi, math.pi, (N, n)), rng.uniform(-3, 3, (N, n))])
    r = np.tile(_default_ref(model, law), (N, 1))
    nc = len(law.c)
    cin = np.abs(rng.normal(0, 1, (N, nc))) if nc else np.zeros((N, 0))
    k = np.tile(law.gain_vector(), (N, 1))
    dt = np.full((N, 1), 1e-3)
    if precision == "float":
        x, r, cin, k, dt = (a.astype(np.float32).astype(np.float64) for a in (x, r, cin, k, dt))
        gains_f = dict(zip(law.gain_names, k[0]))
    else:
        gains_f = None
    got = call_batch(L, f"{c_name(model.name)}_{law.name}_step", np.hstack([x, r, cin, k, dt]))
    gains = gains_f or dict(zip(law.gain_names, law.gain_vector()))
    want = np.zeros_like(got)
    terms = None
    if law.name.startswith("avsc"):
        opts = avsc_options(law)
        eps, sw = float(opts["eps"]), opts["switching"]  # type: ignore[arg-type]
        a, p = model.actuated[0], model.passive[0]
        uu, nxt = avsc_reference_batch(x, r, cin, gains, 1e-3, actuated=a, passive=p, **opts)  # type: ignore[arg-type]
        want[:, 0] = uu
        want[:, 1:] = nxt
        # size of the cancelling terms of u (−k3 s1 − sgn·ΣδQ − sgn·|s2|ξ − k5·…), for the error scale
        e = x[:, :n] - r
        s1 = x[:, n + a] + gains["k1"] * e[:, a]
        s2 = x[:, n + p] + gains["k2"] * e[:, p]
        Q1 = np.stack([np.sum(x[:, n:] ** 2, 1), np.sum(e * e, 1), np.ones(N)], 1)
        amp = (1 + np.abs(s1) / eps) if sw != "sign" else 1.0
        terms = np.maximum(np.abs(gains["k3"] * s1) + np.abs(np.sum(cin[:, :3] * Q1, 1)) * amp
                           + np.abs(s2) * np.maximum(cin[:, 6], 0) ** 1.5 + gains["k5"] * np.abs(s2), np.max(np.abs(nxt), 1))
    elif law.name == "lqr":
        qe = r[0]
        G = ref.gravity_vector(qe[None, :])[0]
        ueq = G[model.actuated]
        Kmat = k[0].reshape(model.m, 2 * n)
        d = x[:, :n] - qe
        d = np.arctan2(np.sin(d), np.cos(d))  # every built-in LQR coordinate that wraps is revolute
        for j, t in enumerate(model.joint_types):
            if t.value == "prismatic":
                d[:, j] = x[:, j] - qe[j]
        xt = np.hstack([d, x[:, n:]])
        uu = ueq[None, :] - xt @ Kmat.T
        if law.u_max is not None:
            uu = np.clip(uu, -law.u_max, law.u_max)
        want[:, : model.m] = uu
        terms = np.abs(ueq).sum() + np.abs(xt) @ np.abs(Kmat).sum(axis=0)
    elif law.name == "bangbang":
        H = ref.mass_matrix(x[:, :n])
        a, p = model.actuated[0], model.passive[0]
        s = H[:, p, a] * x[:, n + p]
        want[:, 0] = np.where(s < 0, gains["c1_swing"], -gains["c2_swing"])
    else:
        raise ValueError(f"no reference for controller {law.name}")
    cond = np.ones(N)
    return _report(f"{c_name(model.name)}_{law.name}_step", got, want, np.hstack([x, cin]), cond, np.ones(N, bool), precision, time.perf_counter() - t1, terms)


def _default_ref(model: DerivedModel, law) -> np.ndarray:  # type: ignore[no-untyped-def]
    from underact.derive.codegen.generate import _ref_of

    return np.array(_ref_of(model, law), float)


def closed_loop_parity(model: DerivedModel, res: Resolved, controller: str = "avsc_bl", t_final: float = 20.0, dt: float = 1e-3,
                       x0: list[float] | None = None, set_point: list[float] | None = None, folder: Path | None = None,
                       law: Any = None) -> dict[str, Any]:
    """The same closed loop stepped in C (firmware API + RK4 kernel) and in numpy (reference law + RNEA RK4).

    law: a controller law to emit and compare instead of a default one (its name is ``controller``).
    """
    L = build(model, "double", folder, extra_laws=[law] if law is not None else None)
    c = next(cc for cc in L.controllers if cc["name"] == controller)
    law = c["law"]
    n, m, pre = model.n, model.m, c_name(model.name)
    steps = int(round(t_final / dt))
    x0 = list(x0 or [0.0] * (2 * n))
    ref_pt = np.array(set_point if set_point is not None else _default_ref(model, law), float)
    c0 = np.array(law.initial_state({"z": 1.0} if "z" in law.state_names else None), float)
    traj = np.zeros((steps, 2 * n + m))
    fn = getattr(L.lib, f"{pre}_{controller}_closed_loop")
    fn.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    X0 = np.array(x0, float)
    t0 = time.perf_counter()
    fn(steps, dt, X0.ctypes.data, c0.ctypes.data, traj.ctypes.data)
    c_seconds = time.perf_counter() - t0
    if not np.allclose(ref_pt, _default_ref(model, law)):
        raise ValueError("the firmware struct's default set point is used in C; pass set_point=None")
    values = {str(k): v for k, v in model.parameter_values().items()}
    if model.name in ("pendubot", "pendubot-vertical"):
        fast = ClosedFormPendubot(values, vertical=model.name == "pendubot-vertical")
        step = lambda x, u: np.array(fast.rk4_step(x, float(u), dt))  # noqa: E731
    else:
        R = ReferenceDynamics(reference_for(model.name, res, values))
        step = lambda x, u: R.rk4_step(x, np.array([u]), dt)  # noqa: E731
    gains = dict(zip(law.gain_names, law.gain_vector()))
    x = X0.copy()
    cs = c0.copy()
    ref_traj = np.zeros_like(traj)
    if law.name == "lqr":
        Kmat = np.array(law.gain_vector()).reshape(m, 2 * n)
        from underact.derive.numeric import linearization

        _, _, ueq = linearization(model, list(ref_pt))

        def lqr_ref(xx: np.ndarray) -> float:
            d = xx[:n] - ref_pt
            d = np.arctan2(np.sin(d), np.cos(d))
            val = float(ueq[0] - Kmat[0] @ np.concatenate([d, xx[n:]]))
            return min(law.u_max, max(-law.u_max, val)) if law.u_max is not None else val
    t0 = time.perf_counter()
    first_gap = None
    for k in range(steps):
        if law.name == "lqr":
            u = lqr_ref(x)
        else:
            u, cs = avsc_reference(x, ref_pt, cs, gains, dt, actuated=model.actuated[0], passive=model.passive[0], **avsc_options(law))  # type: ignore[arg-type]
        ref_traj[k, : 2 * n] = x
        if first_gap is None and np.max(np.abs(traj[k, : 2 * n] - x)) > 1e-9:
            first_gap = k * dt
        ref_traj[k, 2 * n:] = u
        x = step(x, u)
    py_seconds = time.perf_counter() - t0
    diff = np.abs(traj - ref_traj)
    return {"model": model.name, "controller": controller, "steps": steps, "dt": dt, "max_abs_difference": float(diff.max()),
            "max_abs_difference_states": float(diff[:, : 2 * n].max()), "c_seconds": c_seconds, "numpy_seconds": py_seconds,
            "final_state_c": traj[-1, : 2 * n].tolist(), "final_state_numpy": ref_traj[-1, : 2 * n].tolist(),
            "first_time_difference_above_1e-9": first_gap}
