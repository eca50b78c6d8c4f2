"""Benchmarks that print figures measured side by side in one run (not timed tests)."""

from __future__ import annotations

import multiprocessing as mp
import time
from typing import Any

import sympy as sp

from derive.lagrange import derive_model
from derive.models import nlink
from derive.resolve import resolve


def _mechanics_worker(links: int, method: str, conn: Any) -> None:
    from verify.mechanics_ref import mechanics_chain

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


def bench_derive(min_links: int = 2, max_links: int = 10, cap: float = 120.0) -> int:
    """Planar chains N = min…max: underact's H, C, G against LagrangesMethod and KanesMethod.

    Prints seconds and expression sizes (sympy.count_ops) per N, and the speed-up ratios
    measured in the same run. Mechanics runs are capped at ``cap`` seconds each.
    """
    print(f"derivation benchmark: planar chains, sympy {sp.__version__}, cap {cap:g} s per mechanics run")
    header = f"{'N':>3} {'underact s':>11} {'ops H,C,G':>10} {'Lagrange s':>11} {'Kane s':>9} {'ops M,f (Kane)':>15} {'x Lagrange':>11} {'x Kane':>8}"
    print(header)
    print("-" * len(header))
    skip_lagrange = skip_kane = False
    for links in range(min_links, max_links + 1):
        t0 = time.perf_counter()
        model = derive_model(nlink(links))
        ours = time.perf_counter() - t0
        ops = sum(sp.count_ops(e) for e in list(model.H) + list(model.C) + list(model.G))
        lag, _ = (None, None) if skip_lagrange else _timed_mechanics(links, "lagrange", cap)
        kane, kops = (None, None) if skip_kane else _timed_mechanics(links, "kane", cap)
        skip_lagrange = skip_lagrange or lag is None
        skip_kane = skip_kane or kane is None

        def fmt(x: float | None) -> str:
            return f"{x:.2f}" if x is not None else f">{cap:g}"

        rl = f"{lag / ours:.1f}" if lag else f">{cap / ours:.0f}"
        rk = f"{kane / ours:.1f}" if kane else f">{cap / ours:.0f}"
        print(f"{links:>3} {ours:>11.2f} {ops:>10} {fmt(lag):>11} {fmt(kane):>9} {str(kops or '-'):>15} {rl:>11} {rk:>8}", flush=True)
    print("ratios: mechanics seconds / underact seconds, measured in this run (Kane gives M and forcing, no C matrix)")
    return 0


def bench_verify(samples: int = 100_000) -> int:
    """All checks on every built-in 2-DOF model and on nlink --links 6, with times per check."""
    from derive.models import get
    from verify.checks import Context, run_checks

    cases = [(n, {}) for n in ("pendubot", "pendubot-vertical", "furuta", "furuta-rigid", "acrobot", "cartpole")] + [("nlink", {"links": 6})]
    names: list[str] = []
    rows = []
    total_2dof = 0.0
    for name, opts in cases:
        model = derive_model(get(name, **opts))
        res = run_checks(Context(model, samples=samples))
        names = [r.name for r in res]
        seconds = [r.seconds for r in res]
        if name != "nlink":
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
