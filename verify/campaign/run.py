"""Running a campaign on Dask: samples in batches on a LocalCluster, or on the scheduler given.

Every worker receives the compiled library once (scattered with ``broadcast=True``) and
the loop's numbers; it draws each of its samples from ``(seed, k)``, runs it in C and
returns the outcomes. The result is the same on any cluster, in any order.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.derive.errors import UnderactError
from underact.verify.campaign.loop import LibraryBlob, SampleOutcome, build_library, c_sample, outcome
from underact.verify.campaign.spec import CampaignSetup, LoopConfig, draw

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

WILSON_Z = 1.959963984540054  # the 95 % two-sided normal quantile


def run_batch(blob: LibraryBlob, config: LoopConfig, indices: list[int]) -> list[SampleOutcome]:
    """What a worker runs: the samples ``indices``, each drawn, simulated in C and judged."""
    out = []
    for k in indices:
        sample = draw(config, k)
        out.append(outcome(config, sample, c_sample(blob, config, sample)))
    return out


def wilson(successes: int, total: int, z: float = WILSON_Z) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for the default z)."""
    if total == 0:
        return (0.0, 1.0)
    p = successes / total
    denom = 1 + z * z / total
    centre = (p + z * z / (2 * total)) / denom
    half = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class CampaignResult:
    """All samples' outcomes (by index) and the campaign's totals."""

    setup: CampaignSetup
    outcomes: list[SampleOutcome]
    seconds: float
    workers: int
    scheduler: str

    def __repr__(self) -> str:
        n = len(self.outcomes)
        return (
            f"CampaignResult({self.setup.name}: {self.setup.law.name} on {self.setup.model.name}, "
            f"{self.successes}/{n} succeeded ({self.success_rate:.1%}), {self.seconds:.1f} s on {self.workers} "
            "workers)"
        )

    @property
    def successes(self) -> int:
        return sum(o.success for o in self.outcomes)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.outcomes) if self.outcomes else 0.0

    def totals(self) -> dict[str, Any]:
        settle = np.array([o.settle_time for o in self.outcomes if o.settle_time is not None])
        low, high = wilson(self.successes, len(self.outcomes))
        return {
            "samples": len(self.outcomes),
            "successes": self.successes,
            "success_rate": self.success_rate,
            "success_rate_wilson95": [low, high],
            "diverged": sum(o.diverged for o in self.outcomes),
            "settle_time_percentiles_s": (
                {f"p{q}": float(np.percentile(settle, q)) for q in (5, 50, 95)} if settle.size else None
            ),
            "peak_u_max": max((o.peak_u for o in self.outcomes), default=0.0),
            "saturation_fraction_mean": float(np.mean([o.saturation_fraction for o in self.outcomes]))
            if self.outcomes
            else 0.0,
            "seconds": self.seconds,
            "workers": self.workers,
            "scheduler": self.scheduler,
        }

    def worst(self) -> SampleOutcome:
        """The failed sample furthest from its bands, else the slowest to settle."""
        failed = [o for o in self.outcomes if not o.success]
        if failed:
            return max(failed, key=lambda o: (o.diverged, max(o.final_error)))
        return max(self.outcomes, key=lambda o: o.settle_time or 0.0)


def _batches(total: int, workers: int) -> list[list[int]]:
    size = max(1, min(50, total // max(1, 4 * workers)))
    return [list(range(k, min(total, k + size))) for k in range(0, total, size)]


def dask_client(scheduler: str | None = None, processes: bool = True) -> tuple[Client, LocalCluster | None]:
    """A client of ``scheduler``, or of a new LocalCluster: one single-threaded worker process per core, or
    (``processes`` False: what a script without a ``__main__`` guard needs, since worker processes re-import
    the main module) one worker thread per core, the C loop releasing the GIL in its ctypes calls."""
    from distributed import Client, LocalCluster

    try:
        if scheduler:
            return Client(scheduler, timeout="20s"), None
        cluster = LocalCluster(
            n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=processes, dashboard_address=":0"
        )
        return Client(cluster), cluster
    except (OSError, TimeoutError) as err:
        raise UnderactError(f"cannot reach the Dask scheduler {scheduler}: {err}") from err


_ON_SAMPLES: ContextVar[Callable[[int], None] | None] = ContextVar("underact_campaign_samples", default=None)


@contextmanager
def counting_samples(tick: Callable[[int], None]) -> Iterator[None]:
    """Within the block every campaign calls ``tick(k)`` as k more of its samples finish (in the caller's thread):
    one progress bar over work made of many campaigns (``underact design``)."""
    token = _ON_SAMPLES.set(tick)
    try:
        yield
    finally:
        _ON_SAMPLES.reset(token)


def run_campaign(
    setup: CampaignSetup,
    scheduler: str | None = None,
    progress: bool | None = None,
    blob: LibraryBlob | None = None,
    client: Client | None = None,
    processes: bool = True,
) -> CampaignResult:
    """Run every sample of ``setup`` on Dask (a LocalCluster of one worker per core, or ``scheduler``, or the
    given ``client``, which stays open)."""
    from distributed import as_completed

    blob = blob or build_library(setup)
    total = setup.table.samples
    t0 = time.perf_counter()
    own = client is None
    cluster = None
    if client is None:
        client, cluster = dask_client(scheduler, processes)
    try:
        workers = len(client.scheduler_info()["workers"]) or 1
        shared = client.scatter(blob, broadcast=True)
        futures = [client.submit(run_batch, shared, setup.config, b, pure=False) for b in _batches(total, workers)]
        outcomes: list[SampleOutcome] = []
        show = sys.stderr.isatty() if progress is None else progress
        from tqdm import tqdm

        with tqdm(total=total, desc=f"campaign {setup.name}", unit="sample", disable=not show) as bar:
            for fut in as_completed(futures):
                batch = fut.result()
                outcomes += batch
                bar.update(len(batch))
                if (tick := _ON_SAMPLES.get()) is not None:
                    tick(len(batch))
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()
    outcomes.sort(key=lambda o: o.index)
    return CampaignResult(
        setup, outcomes, time.perf_counter() - t0, workers, scheduler or ("LocalCluster" if own else "client")
    )
