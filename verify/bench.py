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
