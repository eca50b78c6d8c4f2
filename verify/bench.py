"""Benchmarks that print figures measured side by side in one run (not timed tests)."""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from underact.derive.controllers.law import ControllerLaw
from underact.derive.lagrange import derive_model
from underact.derive.model import Model, require_closed_form
from underact.derive.models import nlink
from underact.derive.resolve import resolve
from underact.verify.reference.dynamics import ReferenceDynamics, reference_for


def _mechanics_worker(links: int, method: str, conn: Any) -> None:
    from underact.verify.reference.mechanics import mechanics_chain

    res = resolve(nlink(links))
    t0 = time.perf_counter()
    mm = mechanics_chain(res, method)  # type: ignore[arg-type]
    seconds = time.perf_counter() - t0
    ops = sum(sp.count_ops(e) for e in list(mm.mass_matrix) + list(mm.forcing))
    conn.send((seconds, ops))


def _timed_mechanics(links: int, method: str, cap: float) -> tuple[float | None, int | None]:
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_mechanics_worker, args=(links, method, child))
    proc.start()
    ready = parent.poll(cap)
    result = parent.recv() if ready else (None, None)
    if proc.is_alive():
        proc.terminate()
    proc.join()
    return result


TARGET_DERIVE_SECONDS = {10: 2.0}  # planar nlink N: H, C, G and the regressor derived within this many seconds
TARGET_REPEATS = 3  # the target's figure is the best of this many derivations (a shared machine is noisy)


def _cold_derive_seconds(links: int) -> float:
    """Seconds of one derivation of planar nlink ``links`` with sympy's expression cache emptied first."""
    from sympy.core.cache import clear_cache

    clear_cache()
    t0 = time.perf_counter()
    derive_model(nlink(links))
    return time.perf_counter() - t0


@dataclass(frozen=True)
class DeriveRow:
    """One planar chain's derivation: underact's seconds and sympy.count_ops of H, C, G; LagrangesMethod's and
    KanesMethod's seconds (None: over the cap, or skipped after a smaller chain was), and Kane's ops of M and
    forcing."""

    links: int
    underact_seconds: float
    ops: int
    lagrange_seconds: float | None
    kane_seconds: float | None
    kane_ops: int | None


@dataclass(frozen=True)
class DeriveBench:
    """One run of :func:`bench_derive`: its rows, the sympy version and the cap per mechanics run [s]."""

    rows: list[DeriveRow]
    sympy: str
    cap: float


def bench_derive(min_links: int = 2, max_links: int = 10, cap: float = 120.0) -> DeriveBench:
    """Planar chains N = min…max: underact's H, C, G against LagrangesMethod and KanesMethod.

    Prints seconds and expression sizes (sympy.count_ops) per N, and the speed-up ratios
    measured in the same run, and returns the rows. Mechanics runs are capped at ``cap`` seconds each.
    """
    print(f"derivation benchmark: planar chains, sympy {sp.__version__}, cap {cap:g} s per mechanics run")
    header = (
        f"{'N':>3} {'underact s':>11} {'ops H,C,G':>10} {'Lagrange s':>11} {'Kane s':>9} {'ops M,f (Kane)':>15}"
        f" {'x Lagrange':>11} {'x Kane':>8}"
    )
    print(header)
    print("-" * len(header))
    skip_lagrange = skip_kane = False
    targets: list[str] = []
    rows: list[DeriveRow] = []
    for links in range(min_links, max_links + 1):
        t0 = time.perf_counter()
        model = derive_model(nlink(links))
        ours = time.perf_counter() - t0
        if links in TARGET_DERIVE_SECONDS:
            best = min(ours, *(_cold_derive_seconds(links) for _ in range(TARGET_REPEATS - 1)))
            limit = TARGET_DERIVE_SECONDS[links]
            met = "met" if best <= limit else "NOT met"
            targets.append(
                f"nlink{links} H, C, G and regressor derived in {best:.2f} s, best of {TARGET_REPEATS} with sympy's "
                f"cache cleared before each (target <= {limit:g} s): {met}"
            )
        ops = sum(sp.count_ops(e) for e in list(model.H) + list(model.C) + list(model.G))
        lag, _ = (None, None) if skip_lagrange else _timed_mechanics(links, "lagrange", cap)
        kane, kops = (None, None) if skip_kane else _timed_mechanics(links, "kane", cap)
        skip_lagrange = skip_lagrange or lag is None
        skip_kane = skip_kane or kane is None
        rows.append(DeriveRow(links, ours, int(ops), lag, kane, int(kops) if kops is not None else None))

        def fmt(x: float | None) -> str:
            return f"{x:.2f}" if x is not None else f">{cap:g}"

        rl = f"{lag / ours:.1f}" if lag else f">{cap / ours:.0f}"
        rk = f"{kane / ours:.1f}" if kane else f">{cap / ours:.0f}"
        print(
            f"{links:>3} {ours:>11.2f} {ops:>10} {fmt(lag):>11} {fmt(kane):>9} {kops or '-'!s:>15} {rl:>11} {rk:>8}",
            flush=True,
        )
    print("ratios: mechanics seconds / underact seconds, measured in this run (Kane gives M and forcing, no C matrix)")
    if targets:
        print("targets:")
        for line in targets:
            print("  " + line)
    return DeriveBench(rows, sp.__version__, cap)


def bench_verify(samples: int = 100_000) -> int:
    """All checks on every built-in 2-DOF model and on nlink --links 6, with times per check."""
    from underact.derive.models import BUILTINS, get
    from underact.verify.properties.checks import Context, run_checks

    # the built-ins with two coordinates (by their specs, not their names), then the planar chain of six
    specs = [get(name) for name in BUILTINS]
    models = [derive_model(spec) for spec in specs if len(resolve(spec).coordinates) == 2] + [derive_model(nlink(6))]
    names: list[str] = []
    rows = []
    total_2dof = 0.0
    for model in models:
        res = run_checks(Context(model, samples=samples))
        names = [r.name for r in res]
        seconds = [r.seconds for r in res]
        if model.n == 2:
            total_2dof += sum(seconds)
        rows.append((model.name, seconds, [r.status for r in res]))
    print(f"verify benchmark: seconds per check ({samples} samples for the uncertainty bounds)")
    short = [n[:9] for n in names]
    print(f"{'model':18}" + "".join(f"{s:>10}" for s in short) + f"{'total':>9}")
    for model_name, secs, st in rows:
        print(f"{model_name:18}" + "".join(f"{x:>9.2f}{s[0]}" for x, s in zip(secs, st)) + f"{sum(secs):>9.2f}")
    print(f"all 2-DOF built-ins: {total_2dof:.2f} s (target < 30 s); nlink6: {sum(rows[-1][1]):.2f} s (target < 60 s)")
    print("status letters: p = pass, w = warn, f = fail")
    return 0


def codegen_models() -> tuple[str, ...]:
    """The built-ins ``underact bench codegen`` measures by default: those whose profile asks for it."""
    from underact.derive.models import BUILTINS, FACTORY_OPTIONS, get

    chosen = []
    for name in BUILTINS:
        profile = None if name in FACTORY_OPTIONS else get(name).profile
        if profile is not None and profile.bench.codegen:
            chosen.append(name)
    return tuple(chosen)


def bench_codegen(models: Sequence[str] = (), iters: int = 1_000_000) -> int:
    """ns per call of each generated function (C loop of ``iters`` calls) next to the numpy
    reference's per-call time, a 20 s closed loop at 10 kHz in C vs numpy, and validation times.

    models: built-in names or model files (default: :func:`codegen_models`)."""
    for source in models or codegen_models():
        _bench_codegen_model(source, iters)
    return 0


def _dynamics_calls(model: Model, R: ReferenceDynamics, rng: np.random.Generator) -> dict[str, _Call]:
    """Every generated dynamics function's input and its reference's call, at one seeded state."""
    from underact.derive.codegen.functions import c_name

    pre, n, m = c_name(model.name), model.n, model.m
    q, qd, qdd = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    u = np.full(m, 0.01)
    return {
        f"{pre}_mass_matrix": (np.concatenate([q]), lambda: R.ref.mass_matrix(q)),
        f"{pre}_coriolis": (np.concatenate([q, qd]), lambda: R.ref.coriolis_matrix(q, qd)),
        f"{pre}_gravity": (q, lambda: R.ref.gravity_vector(q)),
        f"{pre}_forward_dynamics": (np.concatenate([q, qd, u]), lambda: R.forward_dynamics(q, qd, u)),
        f"{pre}_inverse_dynamics": (np.concatenate([q, qd, qdd]), lambda: R.inverse_dynamics(q, qd, qdd)),
        f"{pre}_energy": (np.concatenate([q, qd]), lambda: R.energy(q, qd)),
        f"{pre}_rk4_step": (np.concatenate([q, qd, u, [1e-3]]), lambda: R.rk4_step(np.concatenate([q, qd]), u, 1e-3)),
    }


def _law_call(law: ControllerLaw, R: ReferenceDynamics, xs: np.ndarray) -> _Call | None:
    """The law's generated step's input and its reference's call (None: the law has no reference)."""
    from underact.derive.errors import ReferenceUnavailable
    from underact.verify.reference.controllers import law_reference

    try:
        reference = law_reference(law, R.ref)
    except ReferenceUnavailable:
        return None
    gains = dict(zip(law.gain_names, law.gain_vector()))
    c0 = np.array(law.exercised_state(), float)
    r = np.array(law.reference, float)
    return (
        np.concatenate([xs, r, c0, law.gain_vector(), [1e-3]]),
        lambda: reference.step(xs[None, :], r[None, :], c0[None, :], gains, 1e-3),
    )


def _bench_codegen_model(source: str, iters: int) -> None:
    import ctypes

    from underact.derive.codegen.functions import c_name
    from underact.verify.api import load
    from underact.verify.compiled.validate import build, closed_loop_parity, validate

    model = require_closed_form(load(source), "bench codegen")
    L = build(model, "double")
    pre = c_name(model.name)
    R = ReferenceDynamics(reference_for(model))
    rng = np.random.default_rng(0)
    calls = _dynamics_calls(model, R, rng)
    xs = np.concatenate([rng.uniform(-1, 1, model.n), rng.uniform(-1, 1, model.n)])
    laws = [c["law"] for c in L.controllers]
    for law in laws:
        call = _law_call(law, R, xs)
        if call is not None:
            calls[f"{pre}_{law.name}_step"] = call
    print(f"\n{model.name}: ns per call, generated C ({iters} calls, -O2 double) vs the numpy reference (2000 calls)")
    print(f"{'function':34} {'C ns':>10} {'numpy ns':>12} {'ratio':>9}")
    numpy_ns: dict[str, float] = {}
    for fname, (inp, ref_fn) in calls.items():
        fn = getattr(L.lib, f"{fname}_ns_per_call")
        fn.argtypes = [ctypes.c_long, ctypes.c_void_p]
        fn.restype = ctypes.c_double
        arr = np.ascontiguousarray(inp, dtype=np.float64)
        c_ns = min(fn(iters, arr.ctypes.data) for _ in range(3))
        t0 = time.perf_counter()
        for _ in range(2000):
            ref_fn()
        py_ns = numpy_ns[fname] = (time.perf_counter() - t0) / 2000 * 1e9
        print(f"{fname:34} {c_ns:>10.1f} {py_ns:>12.0f} {py_ns / c_ns:>8.0f}x")
    for law in laws:
        api = getattr(L.lib, f"{pre}_{law.name}_api_ns_per_call")
        api.argtypes = [ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double]
        api.restype = ctypes.c_double
        c0 = np.array(law.exercised_state(), float)
        api_ns = min(api(iters, xs.ctypes.data, c0.ctypes.data, 1e-3) for _ in range(3))
        print(f"{pre}_{law.name}_ctl_step (firmware API, incl. NaN guard): {api_ns:.1f} ns")
    if laws:
        # 20 s at 10 kHz, shortened so that the numpy loop (RK4 + the law's step per sample) stays near a minute
        per_step = (numpy_ns[f"{pre}_rk4_step"] + numpy_ns.get(f"{pre}_{laws[0].name}_step", 0.0)) * 1e-9
        t_final = float(min(20.0, max(0.1, round(LOOP_NUMPY_SECONDS / (per_step * 1e4), 1))))
        par = closed_loop_parity(model, laws[0].name, t_final=t_final, dt=1e-4)
        print(
            f"closed loop {t_final:g} s at 10 kHz ({laws[0].name} + RK4): C {par.c_seconds * 1e3:.1f} ms, numpy "
            f"{par.numpy_seconds:.2f} s, ratio {par.numpy_seconds / par.c_seconds:.0f}x"
        )
    t0 = time.perf_counter()
    rep = validate(model, "double", 100_000)
    per = {f.name: f.seconds for f in rep.functions}
    print(
        f"validation, 100 000 states per function: total {time.perf_counter() - t0:.1f} s (build "
        f"{rep.build_seconds:.1f} s); "
        "per function " + ", ".join(f"{k.replace(pre + '_', '')} {v:.2f}" for k, v in per.items())
    )


_Call = tuple[np.ndarray, Callable[[], object]]
LOOP_NUMPY_SECONDS = 60.0  # [s] the numpy side of the codegen bench's closed loop, about


def bench_campaign(samples: int = 1000, t_final: float = 10.0, scenario: str = "acrobot-lqr-campaign") -> int:
    """``samples`` campaign samples of ``t_final`` s at the scenario's rate in the generated C on a Dask
    LocalCluster, against the numpy loop of one sample measured in the same run (target: 1000 × 10 s at
    1 kHz in ≤ 60 s on 2 cores)."""
    import os

    from underact.verify.campaign.loop import build_library, python_sample
    from underact.verify.campaign.run import run_campaign
    from underact.verify.campaign.spec import campaign_setup, draw

    setup = campaign_setup(scenario, samples, t_final=t_final)
    t0 = time.perf_counter()
    blob = build_library(setup)
    build_s = time.perf_counter() - t0
    result = run_campaign(setup, progress=False, blob=blob)
    t0 = time.perf_counter()
    python_sample(setup, draw(setup.config, 0))
    python_s = time.perf_counter() - t0
    steps = setup.config.steps
    per_sample_c = result.seconds * result.workers / samples
    print(
        f"campaign {setup.name}: {samples} samples × {t_final:g} s at {1 / setup.config.Ts:g} Hz ({steps} steps each)"
    )
    print(
        f"  C on Dask ({result.workers} workers, {os.cpu_count()} cores): {result.seconds:.1f} s wall, "
        "cluster start included"
    )
    print(f"  (target ≤ 60 s); compile {build_s:.1f} s; success {100 * result.success_rate:.1f} %")
    print(
        f"  numpy loop, one sample, same run: {python_s:.2f} s → {samples} samples ≈ {python_s * samples:.0f} s "
        "on one core"
    )
    print(
        f"  per sample and core: C {1e3 * per_sample_c:.2f} ms vs numpy {1e3 * python_s:.0f} ms "
        f"= {python_s / per_sample_c:.0f}×"
    )
    return 0
