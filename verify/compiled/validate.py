"""``underact validate``: compile the generated C, call it, compare with the independent reference.

1. Generate the model's folder into a build directory, compile the kernels with
   ``gcc -std=c99 -Wall -Wextra -Werror -pedantic`` (float builds add the mapping header,
   ``-fsingle-precision-constant -Wdouble-promotion -Wfloat-conversion``) and a host harness
   (codegen_templates/harness) into a shared library loaded with ctypes.
2. Feed every function ≥ 100 000 seeded random inputs in one batched call and compare with
   :mod:`underact.verify.reference.dynamics` (RNEA / closed forms / the paper's control laws),
   computed in long double. A function passes when at every sample and output
   |C − reference| ≤ the running rounding bound of the kernel's own instruction sequence in its
   precision (:mod:`underact.verify.compiled.roundoff`) plus the reference's own rounding: a
   criterion argued from the unit roundoff, the same at every sample (more samples can only
   find a violation), right for outputs that are exactly 0 (bound 0: they must be exactly 0).
3. ``nm -u`` on the kernel objects must list only libm symbols (float: only float ones).
"""

from __future__ import annotations

import ctypes
import math
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from underact.derive.codegen.ctext import Verbatim
from underact.derive.codegen.functions import c_name, controller_function, model_functions
from underact.derive.codegen.generate import (
    FLOAT_FUNCTIONS,
    default_controllers,
    float_build_flags,
    generate,
    template_environment,
)
from underact.derive.controllers.law import ControllerLaw
from underact.derive.model import Model
from underact.derive.outdir import results_folder
from underact.verify.compiled import toolchain
from underact.verify.compiled.roundoff import Precision, running_bound
from underact.verify.reference.controllers import law_reference
from underact.verify.reference.dynamics import (
    ChainReference,
    DynamicsModel,
    ReferenceDynamics,
    loop_step,
    reference_for,
)
from underact.verify.reference.precise import PreciseJudgement, judge_forward_dynamics

PRECISE_SAMPLES = 40  # states judged at 40 digits (half nearly singular: see verify.reference.precise)
# the libm routines generated code may call: those the float build maps to their f forms, and sincos
LIBM_DOUBLE = {*FLOAT_FUNCTIONS, "sincos"}
LIBM_FLOAT = {f + "f" for f in LIBM_DOUBLE}
# what GCC may call even in freestanding code (its manual: "GCC requires the freestanding
# environment provide memcpy, memmove, memset and memcmp"); -O2 turns CasADi's zero-filling
# copy loop into memset. Every embedded C library has them; none allocates.
FREESTANDING_RUNTIME = {"memcpy", "memmove", "memset", "memcmp"}
# "well-conditioned" states, reported apart: those where a solve with H loses at most
# 10⁻¹² (double) or 10⁻⁵ (float) to rounding, u·cond(H) ≤ that: cond(H) ≤ 900 (double), ≤ 17 (float)
UNIT_ROUNDOFF = {p.value: p.unit_roundoff for p in Precision}
# the reference's precision: x86-64 extended (u = 2⁻⁶⁴) where numpy has it
REFERENCE_DTYPE: type = np.longdouble
# the reference's own rounding, charged beside the kernel's bound (_reference_error): its double
# run's deviation scaled to the wide unit roundoff, this many times, and at least this many
# wide roundings of the sample's largest output (64 u ≈ 3.5e-18 in long double)
REFERENCE_SAFETY = 4
REFERENCE_ROUNDINGS = 64
WELL_CONDITIONED = {"double": 1e-12 / (10 * UNIT_ROUNDOFF["double"]), "float": 1e-5 / (10 * UNIT_ROUNDOFF["float"])}


@dataclass
class Library:
    lib: ctypes.CDLL
    folder: Path
    precision: str
    undefined: dict[str, list[str]]
    funcs: dict[str, dict[str, Any]]
    controllers: list[dict[str, Any]]


def _sizes(f: ca.Function) -> dict[str, Any]:
    n_in = [f.nnz_in(i) for i in range(f.n_in())]
    n_out = [f.nnz_out(i) for i in range(f.n_out())]
    return {
        "name": f.name(),
        "n_in": sum(n_in),
        "n_out": sum(n_out),
        "in_sizes": n_in,
        "out_sizes": n_out,
        "in_offsets": list(np.cumsum([0] + n_in[:-1])),
        "out_offsets": list(np.cumsum([0] + n_out[:-1])),
        "sz_arg": f.sz_arg(),
        "sz_res": f.sz_res(),
        "sz_iw": f.sz_iw(),
        "sz_w": f.sz_w(),
        "function": f,
    }


def build(
    model: Model,
    precision: str = "double",
    folder: Path | None = None,
    sanitize: bool = False,
    cc: str = "gcc",
    extra_laws: list | None = None,  # type: ignore[type-arg]
    laws: list[ControllerLaw] | None = None,
) -> Library:
    """Generate, compile strictly and load the model's code with the host harness.

    laws: the controllers to emit (None: the model's default ones); extra_laws: emitted besides them (e.g. a
    variant under test).
    """
    folder = results_folder(folder or Path(tempfile.mkdtemp(prefix=f"underact-{c_name(model.name)}-")))
    gen_dir = folder / c_name(model.name)
    laws = (default_controllers(model) if laws is None else list(laws)) + list(extra_laws or [])
    generate(model, gen_dir, precision="double", laws=laws, force=True)  # a subfolder of a results folder of ours
    return compile_folder(model, laws, gen_dir, precision, sanitize=sanitize, cc=cc)


def compile_folder(
    model: Model,
    laws: list[ControllerLaw],
    gen_dir: Path,
    precision: str = "double",
    *,
    sanitize: bool = False,
    cc: str = "gcc",
) -> Library:
    """Compile a generated folder of ``model`` and ``laws`` strictly in place, with the host harness, and load it.

    gen_dir: a folder of the project's (its objects and the library are written there)."""
    pre = c_name(model.name)
    fs = model_functions(model)
    ctrl_funcs = [controller_function(l) for l in laws]
    funcs = {f.name(): _sizes(f) for f in fs.functions + ctrl_funcs}
    ctrls = [{"name": l.name, "nc": len(l.c), "law": l} for l in laws]
    env = template_environment()
    harness = env.get_template("harness/batch.c.jinja").render(
        preamble=Verbatim("/* underact validation harness (generated per run) */"),
        prefix=pre,
        n=model.n,
        m=model.m,
        functions=[{k: v for k, v in s.items() if k != "function"} for s in funcs.values()],
        controllers=ctrls,
    )
    (gen_dir / f"{pre}_harness.c").write_text(harness)
    kflags = list(toolchain.STRICT_C)
    hflags = list(toolchain.HARNESS_C)
    if precision == "float":
        kflags += float_build_flags(pre)
        hflags += ["-Dcasadi_real=float"]
    if sanitize:
        kflags += toolchain.SANITIZERS
        hflags += toolchain.SANITIZERS
    toolchain.require(cc, purpose="the generated C cannot be compiled")
    objs = []
    undefined: dict[str, list[str]] = {}
    for src in (f"{pre}_dynamics.c", f"{pre}_controllers.c", f"{pre}_controller.c"):
        obj = src[:-2] + ".o"
        toolchain.compile_c([src], obj, [*kflags, "-c"], cwd=gen_dir, compiler=cc)
        objs.append(obj)
        undefined[src] = toolchain.undefined_symbols(obj, cwd=gen_dir)
    toolchain.compile_c([f"{pre}_harness.c"], f"{pre}_harness.o", [*hflags, "-c"], cwd=gen_dir, compiler=cc)
    so = gen_dir / f"lib{pre}_validate.so"
    if not sanitize:
        toolchain.compile_c([*objs, f"{pre}_harness.o"], so.name, ["-shared"], cwd=gen_dir, compiler=cc, link=["-lm"])
    # a sanitized library cannot be loaded into this (unsanitized) process;
    # underact.verify.compiled.sanitize links an executable instead
    lib = None if sanitize else toolchain.load_library(so)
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
    """One generated function against the reference.

    passed: at every sample and output, |C − reference| ≤ the running error bound of the
    kernel's instruction sequence in its precision plus the reference's share
    (:mod:`underact.verify.compiled.roundoff`); ``max_error_to_bound`` is the largest ratio
    (≤ 1 to pass), ``unbounded_samples`` the samples where no bound exists (ill-conditioned
    divisors), which pass unjudged. max_rel_error: ‖C − reference‖∞ / ‖reference‖∞ per sample
    (a zero output must be exactly zero), over all samples and over the well-conditioned ones,
    for information; worst_state: the inputs with the largest error-to-bound ratio.
    """

    name: str
    samples: int
    max_error_to_bound: float
    unbounded_samples: int
    max_rel_error: float
    max_rel_error_well_conditioned: float
    worst_state: list[float]
    worst_condition: float
    seconds: float
    passed: bool


@dataclass
class ValidationReport:
    """``underact validate`` for one model and precision; ``as_dict()`` is its JSON.

    libm_only: the objects call nothing but libm (in the build's precision) and
    :data:`FREESTANDING_RUNTIME`. source_folder: the generated folder judged as it is
    (:func:`underact.verify.compiled.folder.validate_folder`), with ``edited_files`` those changed by hand.
    """

    model: str
    precision: str
    samples: int
    build_seconds: float
    functions: list[FunctionReport]
    nm_undefined: dict[str, list[str]]
    libm_only: bool
    passed: bool
    seconds: float
    folder: str
    forward_dynamics_40_digits: PreciseJudgement | None = None
    source_folder: str | None = None  # a generated folder judged as it is (None: generated for this run)
    edited_files: list[str] = field(default_factory=list)  # its files changed since generation

    def as_dict(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        out["functions"] = [f.__dict__ for f in self.functions]
        fd = self.forward_dynamics_40_digits
        out["forward_dynamics_40_digits"] = fd.as_dict() if fd is not None else None
        return out

    def worst(self) -> FunctionReport:
        return max(self.functions, key=lambda f: f.max_error_to_bound)


@dataclass
class ParityReport:
    """The same closed loop in C and in numpy: largest differences over the run."""

    model: str
    controller: str
    steps: int
    dt: float
    max_abs_difference: float
    max_abs_difference_states: float
    c_seconds: float
    numpy_seconds: float
    final_state_c: list[float]
    final_state_numpy: list[float]
    first_time_difference_above_1e_9: float | None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """‖a − b‖∞ / ‖b‖∞ per row; a row whose reference is exactly 0 must be exactly 0 (else ∞)."""
    err = np.max(np.abs(a - b), axis=1)
    scale = np.max(np.abs(b), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(scale > 0, err / scale, np.where(err == 0, 0.0, np.inf))


def _error_to_bound(got: np.ndarray, want: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """|got − want| / bound per entry: 0 where both are 0 or the bound is ∞, ∞ where the bound is 0 and they differ."""
    err = np.abs(got - want)
    err = np.where(np.isnan(err), np.inf, err)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isinf(bound), 0.0, np.where(bound > 0, err / bound, np.where(err == 0, 0.0, np.inf)))


def _inputs(model: Model, rng: np.random.Generator, N: int) -> dict[str, np.ndarray]:
    n, m = model.n, model.m
    q = rng.uniform(-math.pi, math.pi, (N, n))
    return {
        "q": q,
        "qd": rng.uniform(-3, 3, (N, n)),
        "qdd": rng.uniform(-5, 5, (N, n)),
        "u": rng.uniform(-1, 1, (N, m)) * 0.05,
        "dt": np.full((N, 1), 1e-3),
    }


REFERENCE_CHUNK = 2_000  # samples per reference batch: memory stays bounded whatever --samples asks


def default_samples(n: int) -> int:
    """Seeded samples per function when none are asked for: 100 000 for the built-ins' n ≤ 2, fewer as n grows
    (the reference's Coriolis matrix takes 2n Newton–Euler passes of O(n) per sample, the kernels up to O(n³)), so
    that a seven- or eight-joint arm validates both precisions in well under a minute; at least 2 000."""
    return max(2_000, min(100_000, 1_500_000 // n**3))


def _reference(
    ref: DynamicsModel, I: dict[str, np.ndarray], pre: str
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The reference's outputs of every dynamics kernel at the inputs I (flattened as the kernels write them)
    and, per sample, the size of the terms it sums where they cancel; in chunks of REFERENCE_CHUNK samples."""
    N = next(iter(I.values())).shape[0]
    values: list[dict[str, np.ndarray]] = []
    scales: list[dict[str, np.ndarray]] = []
    for start in range(0, N, REFERENCE_CHUNK):
        chunk = {k: v[start : start + REFERENCE_CHUNK] for k, v in I.items()}
        coriolis = _coriolis(ref, chunk["q"], chunk["qd"])
        values.append(_dynamics_values(ref, chunk, pre, coriolis[0]))
        scales.append(_term_scales(ref, chunk, pre, coriolis[1]))
    join = lambda parts: {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}  # noqa: E731
    return join(values), join(scales)


def _coriolis(ref: DynamicsModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """The reference's C (N, n, n) and the size of the terms its entries sum (N,) (None where it has no such
    figure: a closed form): for a chain, from Ḣ and A = ∂(H q')/∂q (:meth:`ChainReference.coriolis_parts`),
    C = ½ (Ḣ + A − Aᵀ) and terms max_ij ½ (|Ḣ| + |A| + |Aᵀ|)_ij."""
    if not isinstance(ref, ChainReference):
        return ref.coriolis_matrix(q, qd), None
    Hdot, A = ref.coriolis_parts(q, qd)
    At = np.swapaxes(A, 1, 2)
    return 0.5 * (Hdot + A - At), np.max(0.5 * (np.abs(Hdot) + np.abs(A) + np.abs(At)), axis=(1, 2))


def _term_scales(
    ref: DynamicsModel, I: dict[str, np.ndarray], pre: str, coriolis_terms: np.ndarray | None
) -> dict[str, np.ndarray]:
    """Per sample (N,), the size of the terms the reference sums where they cancel (C's Christoffel
    terms, V's link terms): its rounding is relative to them, not to the (maybe exactly 0) result."""
    q, qd = I["q"], I["qd"]
    out = {}
    H = np.abs(ref.mass_matrix(q))
    # C from complex steps through RNEA: its intermediates are momenta, of the size of H q'
    momenta = np.max(H, axis=(1, 2)) * np.max(np.abs(qd), axis=1)
    out[f"{pre}_coriolis"] = np.maximum(coriolis_terms, momenta) if coriolis_terms is not None else momenta
    T = 0.5 * np.einsum("ni,nij,nj->n", np.abs(qd), H, np.abs(qd))
    out[f"{pre}_energy"] = T + ref.potential_terms(q)
    return out


def _dynamics_values(ref: DynamicsModel, I: dict[str, np.ndarray], pre: str, C: np.ndarray) -> dict[str, np.ndarray]:
    """The reference's outputs of every dynamics kernel at the inputs I, flattened as the kernels write them
    (C: the reference's Coriolis matrix at I's q, q', shared with the term scales)."""
    R = ReferenceDynamics(ref)
    q, qd, qdd, u = I["q"], I["qd"], I["qdd"], I["u"]
    col = lambda M: M.transpose(0, 2, 1).reshape(M.shape[0], -1)  # column-major, as CasADi writes  # noqa: E731
    return {
        f"{pre}_mass_matrix": col(ref.mass_matrix(q)),
        f"{pre}_coriolis": col(C),
        f"{pre}_gravity": ref.gravity_vector(q),
        f"{pre}_forward_dynamics": R.forward_dynamics(q, qd, u),
        f"{pre}_inverse_dynamics": R.inverse_dynamics(q, qd, qdd),
        f"{pre}_energy": R.energy(q, qd)[:, None],
        f"{pre}_rk4_step": R.rk4_step(np.hstack([q, qd]), u, 1e-3),
    }


def validate(
    model: Model,
    precision: str = "double",
    samples: int | None = None,
    seed: int = 0,
    folder: Path | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    laws: list[ControllerLaw] | None = None,
) -> ValidationReport:
    """Generate, compile, run and compare every function on ``samples`` seeded states
    (None: :func:`default_samples` of the model's size); ``progress(stage, k, total)`` hears of each step.
    laws: the controllers to emit and judge (None: the model's default ones)."""
    t0 = time.perf_counter()
    step = progress or (lambda stage, k, total: None)
    step("compile", 0, 1)
    # before compiling: a model without a reference fails fast
    references = _references(model)
    L = build(model, precision, folder, laws=laws)
    return judge_library(model, L, samples, seed, progress=progress, started=t0, references=references)


def _references(model: Model) -> tuple[DynamicsModel, DynamicsModel]:
    """The model's reference in extended precision (its own rounding negligible beside the kernel's:
    REFERENCE_DTYPE) and in double (whose rounding, scaled, is the wide one's)."""
    return reference_for(model, dtype=REFERENCE_DTYPE), reference_for(model)


def judge_library(
    model: Model,
    L: Library,
    samples: int | None = None,
    seed: int = 0,
    *,
    progress: Callable[[str, int, int], None] | None = None,
    started: float | None = None,
    references: tuple[DynamicsModel, DynamicsModel] | None = None,
) -> ValidationReport:
    """Judge a compiled library (:func:`compile_folder`) of ``model`` in its precision: every kernel and
    controller on ``samples`` seeded states against the reference, the symbols it calls, the forward
    dynamics at 40 digits. started: [s] perf_counter when the build began (its time is reported)."""
    t0 = time.perf_counter() if started is None else started
    build_s = time.perf_counter() - t0
    precision = L.precision
    samples = default_samples(model.n) if samples is None else samples
    step = progress or (lambda stage, k, total: None)
    ref, ref_double = references or _references(model)
    wide_dtype: type = REFERENCE_DTYPE
    if precision == "float":
        # float's unit roundoff (6e-8) is 5e8 times double's: the double reference's own rounding, charged at its
        # floor (REFERENCE_ROUNDINGS units of the size of what it sums), is negligible beside the float bound, so
        # the double run is the wide one (no extended-precision run, which costs 3-4 times as much)
        ref, wide_dtype = ref_double, np.float64
    rng = np.random.default_rng(seed)
    I = _inputs(model, rng, samples)
    if precision == "float":
        # the kernels see float inputs: compare with the reference at exactly those inputs, so that
        # the figure measures the float arithmetic, not the rounding of the inputs
        I = {k: v.astype(np.float32).astype(np.float64) for k, v in I.items()}
    n, pre = model.n, c_name(model.name)
    wide_inputs: dict[str, np.ndarray] = {k: v.astype(wide_dtype) for k, v in I.items()}
    step("reference", 0, 2)
    wide, scales = _reference(ref, wide_inputs, pre)
    step("reference", 1, 2)
    narrow = wide if ref is ref_double else _reference(ref_double, I, pre)[0]
    q, qd, qdd, u, dt = (I[k] for k in ("q", "qd", "qdd", "u", "dt"))
    cond = np.linalg.cond(wide[f"{pre}_mass_matrix"].reshape(-1, n, n).astype(np.float64))
    well = cond <= WELL_CONDITIONED[precision]
    inputs = {
        f"{pre}_mass_matrix": q,
        f"{pre}_coriolis": np.hstack([q, qd]),
        f"{pre}_gravity": q,
        f"{pre}_forward_dynamics": np.hstack([q, qd, u]),
        f"{pre}_inverse_dynamics": np.hstack([q, qd, qdd]),
        f"{pre}_energy": np.hstack([q, qd]),
        f"{pre}_rk4_step": np.hstack([q, qd, u, dt]),
    }
    reports = []
    for k, (name, X) in enumerate(inputs.items()):
        step("compare", k, len(inputs) + 1 + len(L.controllers))
        t1 = time.perf_counter()
        got = call_batch(L, name, X)
        bound, seconds = running_bound(L.funcs[name]["function"], X, precision), time.perf_counter() - t1
        reports.append(_report(name, got, wide[name], narrow[name], bound, X, cond, well, seconds, scales.get(name)))
    identity = f"{pre}_inverse_dynamics"
    tau = (wide[identity], narrow[identity])
    reports.append(_regressor_report(L, f"{pre}_regressor", inputs[identity], tau, cond, well))
    for c in L.controllers:
        reports.append(_controller_report(L, c, model, (ref, ref_double), rng, samples, precision, wide_dtype))
    libm = _libm_only(L.undefined, precision, L.funcs)
    # every state judged, however ill-conditioned: the compiled forward dynamics' backward error at 40 digits
    step("forward dynamics at 40 digits", 0, 1)
    fd_name = f"{pre}_forward_dynamics"
    precise = judge_forward_dynamics(
        model,
        lambda q, qd, u: call_batch(L, fd_name, np.concatenate([q, qd, u])[None, :])[0],
        samples=PRECISE_SAMPLES,
        seed=seed,
        unit_roundoff=UNIT_ROUNDOFF[precision],
        single_precision_inputs=precision == "float",
    )
    return ValidationReport(
        model.name,
        precision,
        samples,
        build_s,
        reports,
        L.undefined,
        libm,
        all(r.passed for r in reports) and libm and precise.passed,
        time.perf_counter() - t0,
        str(L.folder),
        precise,
    )


def _regressor_report(
    L: Library, name: str, X: np.ndarray, tau: tuple[np.ndarray, np.ndarray], cond: np.ndarray, well: np.ndarray
) -> FunctionReport:
    """Y_b θ_b, formed here in double from the compiled regressor ``name``'s (rounded) Y and θ at the inverse
    dynamics' inputs X, must reproduce the reference's τ (``tau``: wide and double)."""
    t1 = time.perf_counter()
    meta = L.funcs[name]
    n = len(tau[0][0])
    YT = call_batch(L, name, X)
    nb = meta["out_sizes"][1]
    Y = YT[:, : n * nb].reshape(-1, nb, n).transpose(0, 2, 1)
    th = YT[:, n * nb :]
    eYT = running_bound(meta["function"], X, L.precision)
    eY = eYT[:, : n * nb].reshape(-1, nb, n).transpose(0, 2, 1)
    eth = eYT[:, n * nb :]
    prod = (
        np.einsum("nij,nj->ni", np.abs(Y), eth)
        + np.einsum("nij,nj->ni", eY, np.abs(th) + eth)
        + nb * UNIT_ROUNDOFF["double"] * np.einsum("nij,nj->ni", np.abs(Y), np.abs(th))
    )
    got = np.einsum("nij,nj->ni", Y, th)
    return _report(f"{name} (Y θ)", got, tau[0], tau[1], prod, X, cond, well, time.perf_counter() - t1)


def _libm_only(undef: dict[str, list[str]], precision: str, functions: Iterable[str]) -> bool:
    allowed = (LIBM_FLOAT if precision == "float" else LIBM_DOUBLE | LIBM_FLOAT) | FREESTANDING_RUNTIME
    for src, syms in undef.items():
        for s in syms:
            if s in allowed:
                continue
            if src.endswith("_controller.c") and any(s.startswith(f"{f}_") for f in functions):
                continue  # the API calls its own kernels (named with their precision: _step_float)
            return False
    return True


def _reference_error(want: np.ndarray, want_double: np.ndarray, terms: np.ndarray | None = None) -> np.ndarray:
    """What the wide reference's own rounding may be, per entry (N, k).

    Its error scales with the unit roundoff: the deviation of its double run from it, scaled by
    u_wide / u_double, estimates it (charged REFERENCE_SAFETY times); and at least
    REFERENCE_ROUNDINGS u_wide of the size of what it sums (the sample's largest output, or the
    cancelling terms ``terms`` (N,)), for where the double run happens to be exact.
    """
    u_wide = float(np.finfo(want.dtype).eps) / 2 if want.dtype.kind == "f" else UNIT_ROUNDOFF["double"]
    size = np.max(np.abs(want), axis=1).astype(np.float64)
    if terms is not None:
        size = np.maximum(size, np.asarray(terms, np.float64))
    floor = REFERENCE_ROUNDINGS * u_wide * size[:, None]
    scale = u_wide / UNIT_ROUNDOFF["double"]
    if scale >= 1:  # no wider type on this platform: the reference is charged its floor only
        return np.broadcast_to(floor, want.shape).copy()
    return np.asarray(REFERENCE_SAFETY * scale * np.abs(want_double - want).astype(np.float64) + floor)


def _report(
    name: str,
    got: np.ndarray,
    want: np.ndarray,
    want_double: np.ndarray,
    bound: np.ndarray,
    X: np.ndarray,
    cond: np.ndarray,
    well: np.ndarray,
    seconds: float,
    terms: np.ndarray | None = None,
) -> FunctionReport:
    """got: the kernel's outputs (N, k); want: the wide reference's; want_double: the same reference in double;
    bound: the kernel's running error bound (N, k); terms: the size of the reference's cancelling terms (N,)."""
    want = np.asarray(want).reshape(got.shape)
    bound = bound.reshape(got.shape) + _reference_error(want, np.asarray(want_double).reshape(got.shape), terms)
    ratio = np.max(_error_to_bound(got, want, bound), axis=1)
    rel = _rel(got, want)
    k = int(np.argmax(ratio))
    # no well-conditioned state in the sample: report all of them
    rel_w = float(rel[well].max()) if well.any() else float(rel.max())
    worst = float(ratio.max())
    return FunctionReport(
        name,
        int(got.shape[0]),
        worst,
        int(np.isinf(bound).any(axis=1).sum()),
        float(rel.max()),
        rel_w,
        [float(v) for v in X[k]],
        float(cond[k]),
        seconds,
        bool(worst <= 1.0 and np.isfinite(got).all()),
    )


def _controller_report(
    L: Library,
    c: dict[str, Any],
    model: Model,
    refs: tuple[DynamicsModel, DynamicsModel],
    rng: np.random.Generator,
    N: int,
    precision: str,
    wide_dtype: type = REFERENCE_DTYPE,
) -> FunctionReport:
    """refs: the dynamics reference in the wide precision (``wide_dtype``) and in double (the same object when
    the wide precision is double)."""
    law: ControllerLaw = c["law"]
    t1 = time.perf_counter()
    n = model.n
    x = np.hstack([rng.uniform(-math.pi, math.pi, (N, n)), rng.uniform(-3, 3, (N, n))])
    r = np.tile(np.array(law.reference, float), (N, 1))
    nc = len(law.c)
    cin = np.abs(rng.normal(0, 1, (N, nc))) if nc else np.zeros((N, 0))
    for name, (lo, hi) in law.state_ranges.items():  # a counter: every value it takes
        cin[:, law.state_names.index(name)] = rng.integers(math.ceil(lo), math.ceil(hi), N)
    k = np.tile(law.gain_vector(), (N, 1))
    dt = np.full((N, 1), 1e-3)
    if precision == "float":
        x, r, cin, k, dt = (a.astype(np.float32).astype(np.float64) for a in (x, r, cin, k, dt))
    gains = dict(zip(law.gain_names, k[0]))
    name = f"{c_name(model.name)}_{law.name}_step"
    X = np.hstack([x, r, cin, k, dt])
    got = call_batch(L, name, X)
    xw: np.ndarray = x.astype(wide_dtype)
    u, nxt = law_reference(law, refs[0]).step(xw, r.astype(wide_dtype), cin.astype(wide_dtype), gains, dt[0, 0])
    if refs[0] is refs[1]:
        u_d, nxt_d = u, nxt
    else:
        u_d, nxt_d = law_reference(law, refs[1]).step(x, r, cin, gains, float(dt[0, 0]))
    return _report(
        name,
        got,
        np.hstack([u, nxt]),
        np.hstack([u_d, nxt_d]),
        running_bound(L.funcs[name]["function"], X, precision),
        np.hstack([x, cin]),
        np.ones(N),
        np.ones(N, bool),
        time.perf_counter() - t1,
    )


def closed_loop_parity(
    model: Model,
    controller: str = "avsc_bl",
    t_final: float = 20.0,
    dt: float = 1e-3,
    x0: list[float] | None = None,
    folder: Path | None = None,
    law: ControllerLaw | None = None,
) -> ParityReport:
    """The same closed loop stepped in C (firmware API + RK4 kernel) and in numpy (reference law + reference RK4).

    Both run to the law's default set point (the firmware struct's ``ref``).
    law: a controller law to emit and compare instead of a default one (its name is ``controller``).
    """
    L = build(model, "double", folder, extra_laws=[law] if law is not None else None)
    c = next(cc for cc in L.controllers if cc["name"] == controller)
    law = c["law"]
    assert law is not None
    n, m, pre = model.n, model.m, c_name(model.name)
    steps = round(t_final / dt)
    X0 = np.array(x0 or [0.0] * (2 * n), float)
    c0 = np.array(law.exercised_state(), float)
    traj = np.zeros((steps, 2 * n + m))
    fn = getattr(L.lib, f"{pre}_{controller}_closed_loop")
    fn.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    t0 = time.perf_counter()
    fn(steps, dt, X0.ctypes.data, c0.ctypes.data, traj.ctypes.data)
    c_seconds = time.perf_counter() - t0
    ref_traj, py_seconds = reference_loop(model, law, X0, c0, dt, steps)
    gap = np.nonzero(np.max(np.abs(traj[:, : 2 * n] - ref_traj[:, : 2 * n]), axis=1) > 1e-9)[0]
    diff = np.abs(traj - ref_traj)
    return ParityReport(
        model.name,
        controller,
        steps,
        dt,
        float(diff.max()),
        float(diff[:, : 2 * n].max()),
        c_seconds,
        py_seconds,
        traj[-1, : 2 * n].tolist(),
        ref_traj[-1, : 2 * n].tolist(),
        float(gap[0] * dt) if gap.size else None,
    )


def reference_loop(
    model: Model, law: ControllerLaw, x0: np.ndarray, c0: np.ndarray, dt: float, steps: int
) -> tuple[np.ndarray, float]:
    """The sampled closed loop on the references: rows (x_k, u_k), shape (steps, 2n + m), and its wall time [s].

    The law's family reference with N = 1 at the law's default set point, the profile's
    closed-loop dynamics reference integrated by RK4 over each sample (zero-order hold).
    """
    reference = law_reference(law, reference_for(model))
    step = loop_step(model, dt)
    gains = dict(zip(law.gain_names, law.gain_vector()))
    r = np.array([law.reference], float)
    x, cs = np.array(x0, float), np.array(c0, float)[None, :]
    out = np.zeros((steps, x.size + model.m))
    t0 = time.perf_counter()
    with np.errstate(all="ignore"):  # a diverging loop runs to inf/NaN; the caller judges the trajectory
        for k in range(steps):
            u, cs = reference.step(x[None, :], r, cs, gains, dt)
            out[k, : x.size] = x
            out[k, x.size :] = u[0]
            x = step(x, u[0])
    return out, time.perf_counter() - t0
