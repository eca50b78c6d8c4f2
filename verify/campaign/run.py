"""Running a campaign on Dask: samples in batches on a LocalCluster, or on the scheduler given.

Every worker receives the compiled library (a task's result the scheduler can recompute, so that workers that
join after others were lost get it too; each checks its digest before loading it) and the loop's numbers; it
draws each of its samples from ``(seed, k)``, runs it in C and returns the outcomes. The result is the same on any
cluster, in any order. Batches lost with their worker run again; with a checkpoint every finished sample is on
disk as it arrives, and a stopped campaign resumes from it.
"""

from __future__ import annotations

import atexit
import concurrent.futures
import errno
import math
import os
import shutil
import sys
import tempfile
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from underact.derive.errors import CampaignStopped, UnderactError
from underact.verify.campaign.address import CONNECT_TIMEOUT, scheduler_address
from underact.verify.campaign.keep import keeping
from underact.verify.campaign.loop import LibraryBlob, SampleOutcome, build_library, c_sample, outcome
from underact.verify.campaign.outcomes import Outcomes
from underact.verify.campaign.spec import CampaignSetup, LoopConfig, draw

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

    from underact.verify.outputs import CampaignTotals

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


def percentiles_text(percentiles: dict[str, float] | None) -> str:
    """``totals()["settle_time_percentiles_s"]`` as a reader wants it: 'p5 1.02 s, p50 1.61 s, p95 2.30 s'
    (milliseconds at most: the sample period), or 'none settled'."""
    if not percentiles:
        return "none settled"
    return ", ".join(f"{k} {v:.3g} s" for k, v in percentiles.items())


@dataclass
class CampaignResult:
    """All samples' outcomes (by index, :class:`Outcomes`: in columns) and the campaign's totals."""

    setup: CampaignSetup
    outcomes: Outcomes
    seconds: float
    workers: int
    scheduler: str
    resumed: int = 0  # samples taken from a checkpoint, not run

    def __repr__(self) -> str:
        n = len(self.outcomes)
        return (
            f"CampaignResult({self.setup.name}: {self.setup.law.name} on {self.setup.model.name}, "
            f"{self.successes}/{n} succeeded ({self.success_rate:.1%}), {self.seconds:.1f} s on {self.workers} "
            "workers)"
        )

    @property
    def successes(self) -> int:
        return int(self.outcomes.success[self.outcomes.filled].sum())

    @property
    def success_rate(self) -> float:
        n = len(self.outcomes)
        return self.successes / n if n else 0.0

    def totals(self) -> CampaignTotals:
        o = self.outcomes
        done = o.filled
        settle = o.settle[done & ~np.isnan(o.settle)]
        n = int(done.sum())
        low, high = wilson(self.successes, n)
        return {
            "samples": n,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "success_rate_wilson95": [low, high],
            "diverged": int(o.diverged[done].sum()),
            "settle_time_percentiles_s": (
                {f"p{q}": float(np.percentile(settle, q)) for q in (5, 50, 95)} if settle.size else None
            ),
            "peak_u_max": float(np.max(o.peak_u[done], initial=0.0)),
            "saturation_fraction_mean": float(np.mean(o.saturation[done])) if n else 0.0,
            "seconds": self.seconds,
            "workers": self.workers,
            "scheduler": self.scheduler,
        }

    def worst(self) -> SampleOutcome:
        """The failed sample furthest from its bands (a diverged one first), else the slowest to settle; the lowest
        index among equals."""
        o = self.outcomes
        where = o.indices()
        failed = where[~o.success[where]]
        if failed.size:
            diverged = o.diverged[failed]
            pool = failed[diverged] if diverged.any() else failed
            far = np.max(o.final_error[pool], axis=1, initial=-np.inf)
            return o.outcome(int(pool[int(np.argmax(far))]))
        settle = np.nan_to_num(o.settle[where], nan=0.0)
        return o.outcome(int(where[int(np.argmax(settle))]))


def _batches(indices: list[int], workers: int) -> list[list[int]]:
    size = max(1, min(50, len(indices) // max(1, 4 * workers)))
    return [indices[k : k + size] for k in range(0, len(indices), size)]


RETRIES = 3  # a batch lost with its worker (killed, out of memory) is run again up to this many times


def _probe(address: str, timeout: float) -> None:
    """Ask ``address`` who it is, on an event loop of its own, all within ``timeout`` [s] (Dask's Client waits
    forever on a server that accepts and never answers): TimeoutError if it says nothing in time, ValueError if
    it answers as something other than a Dask scheduler."""
    import asyncio
    import concurrent.futures

    from distributed.comm import connect

    async def ask() -> object:
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        reply = pool.submit(lambda: asyncio.run(asyncio.wait_for(ask(), timeout))).result(timeout + 5)
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise ValueError(f"it answered, but not as a Dask scheduler ({str(reply)[:80]})")


def dask_client(
    scheduler: str | None = None, processes: bool = True, connect_timeout: float = CONNECT_TIMEOUT
) -> tuple[Client, LocalCluster | None]:
    """A client of ``scheduler`` (its handshake bounded by ``connect_timeout`` [s]), or of a new LocalCluster on
    127.0.0.1 (its dashboard too): one single-threaded worker process per core, each importing this module as it
    starts (so that the first samples do not wait for it), or (``processes`` False: what a script without a
    ``__main__`` guard needs, since worker processes re-import the main module) one worker thread per core, the C
    loop releasing the GIL in its ctypes calls."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        address = scheduler_address(scheduler)
        bound = f"{connect_timeout}s"
        try:
            _probe(address, connect_timeout)
            with dask.config.set({"distributed.comm.timeouts.connect": bound}):
                return Client(address, timeout=bound), None
        except Exception as err:  # refused, unreachable, silent, or not a Dask scheduler (an HTTP server)
            reason = f"{type(err).__name__}: {str(err).splitlines()[0][:200]}" if str(err) else type(err).__name__
            raise UnderactError(
                f"cannot reach a Dask scheduler at {address} within {connect_timeout:g} s ({reason}) (fix: start one "
                "with `dask scheduler` and give its tcp:// address, or --connect-timeout for a slow network)"
            ) from None
    where = {"host": "127.0.0.1"} if processes else {}  # threads: the scheduler is in-process (inproc://)
    scratch = tempfile.mkdtemp(prefix="underact-dask-")  # the workers' scratch space, removed with the cluster
    with dask.config.set({"temporary-directory": scratch}):
        cluster = LocalCluster(
            n_workers=os.cpu_count() or 1,
            threads_per_worker=1,
            processes=processes,
            dashboard_address="127.0.0.1:0",
            local_directory=scratch,
            **where,
            **({"preload": [__name__]} if processes else {}),
        )
    weakref.finalize(cluster, shutil.rmtree, scratch, ignore_errors=True)
    return Client(cluster), cluster


_LOCAL: dict[bool, tuple[Client, LocalCluster]] = {}  # the kept LocalClusters, by ``processes``
_STARTING: dict[bool, concurrent.futures.Future[tuple[Client, LocalCluster | None]]] = {}


def start_local_cluster(processes: bool = True) -> None:
    """Inside :func:`~underact.verify.campaign.keep.keeping_local_cluster`: start its LocalCluster in the
    background, so that its workers start and import while the caller derives the model and compiles the
    campaign's C (the next :func:`local_client` waits for it). Does nothing outside the block, or when one is
    running or starting."""
    if not keeping() or processes in _LOCAL or processes in _STARTING:
        return
    pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="underact-cluster")
    _STARTING[processes] = pool.submit(dask_client, None, processes)
    pool.shutdown(wait=False)


def local_client(processes: bool = True) -> Client:
    """A client of the LocalCluster kept inside :func:`~underact.verify.campaign.keep.keeping_local_cluster`
    (:func:`dask_client` without a scheduler), started on first use or by :func:`start_local_cluster`; one that
    has stopped is replaced."""
    starting = _STARTING.pop(processes, None)
    if starting is not None:
        _keep(processes, *starting.result())
    held = _LOCAL.get(processes)
    if held is not None and held[0].status == "running" and held[1].status.name == "running":
        return held[0]
    if held is not None:
        _close_local(processes)
    return _keep(processes, *dask_client(None, processes))


def _keep(processes: bool, client: Client, cluster: LocalCluster | None) -> Client:
    assert cluster is not None
    _LOCAL[processes] = (client, cluster)
    return client


def _close_local(processes: bool) -> None:
    client, cluster = _LOCAL.pop(processes)
    _quietly(client.close)
    _quietly(cluster.close)


def close_local_clusters() -> None:
    """Close the kept LocalClusters, and any still starting."""
    for processes in list(_STARTING):
        _keep(processes, *_STARTING.pop(processes).result())
    for processes in list(_LOCAL):
        _close_local(processes)


atexit.register(close_local_clusters)  # a process that ends inside the block (nothing to do otherwise)


@contextmanager
def campaign_client(
    scheduler: str | None = None, processes: bool = True, connect_timeout: float = CONNECT_TIMEOUT
) -> Iterator[Client]:
    """A client for a run of campaigns: of ``scheduler``, or of the kept LocalCluster inside
    :func:`~underact.verify.campaign.keep.keeping_local_cluster`, or of a LocalCluster of its own; closed after
    the block unless kept."""
    if not scheduler and keeping():
        yield local_client(processes)
        return
    client, cluster = dask_client(scheduler, processes, connect_timeout)
    try:
        yield client
    finally:
        _quietly(client.close)
        if cluster is not None:
            _quietly(cluster.close)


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


class SamplesBar:
    """One progress bar (tqdm, on a terminal's stderr; silent elsewhere) over the samples of many campaigns,
    ``total`` of them (None: not known yet, set :attr:`total` when it is); ``say`` prints a line above the bar.
    A context manager: inside, every campaign advances it (:func:`counting_samples`)."""

    def __init__(self, label: str, total: int | None, say: Callable[[str], None] = print) -> None:
        from tqdm import tqdm

        self._say = say
        self.enabled = sys.stderr.isatty()
        self.bar = tqdm(total=total, desc=label, unit="sample", disable=not self.enabled, leave=False)
        self._counting: Any = None

    @property
    def total(self) -> int | None:
        return self.bar.total  # type: ignore[no-any-return]

    @total.setter
    def total(self, value: int) -> None:
        self.bar.total = value
        self.bar.refresh()

    def say(self, text: str) -> None:
        """``text`` to the listener, above the bar."""
        if self.enabled:
            with self.bar.external_write_mode():
                self._say(text)
        else:
            self._say(text)

    def tick(self, samples: int) -> None:
        """``samples`` more campaign samples done."""
        self.bar.update(samples)

    def __enter__(self) -> Self:
        self._counting = counting_samples(self.tick)
        self._counting.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._counting.__exit__(*exc)
        self.bar.close()


def _library(blob: LibraryBlob) -> LibraryBlob:
    """A task that holds the library: the scheduler keeps its bytes, so a worker that joins after others were
    lost gets them again (scattered data would be gone with its workers)."""
    return blob


def run_campaign(
    setup: CampaignSetup,
    scheduler: str | None = None,
    progress: bool | None = None,
    blob: LibraryBlob | None = None,
    client: Client | None = None,
    processes: bool = True,
    checkpoint: Path | None = None,
    resume: bool = False,
    connect_timeout: float = CONNECT_TIMEOUT,
) -> CampaignResult:
    """Run every sample of ``setup`` on Dask (a LocalCluster of one worker per core, or ``scheduler``, or the
    given ``client``, which stays open).

    checkpoint : a file every finished sample is written to as it arrives
        (:mod:`underact.verify.campaign.checkpoint`); with ``resume``, the samples it already holds are reused, bit
        for bit, and only the others run. A campaign stopped early (interrupted, its cluster gone, the disk full)
        raises :class:`CampaignStopped` naming what finished.
    connect_timeout : [s] the bound on reaching ``scheduler``.
    """
    from distributed import as_completed

    from underact.verify.campaign.checkpoint import Checkpoint, fingerprint

    if scheduler is not None:
        scheduler_address(scheduler)  # an input error before anything is built
    blob = blob or build_library(setup)
    total = setup.table.samples
    outcomes = Outcomes(total, setup.config.parameter_names, setup.config.n)
    store = None
    if checkpoint is not None:
        sink = lambda o: outcomes.add([o])  # noqa: E731 — each resumed line straight into the columns
        store = Checkpoint.open(checkpoint, setup.name, fingerprint(setup, blob), total, resume, sink)
    resumed = outcomes.finished
    todo = [int(k) for k in np.flatnonzero(~outcomes.filled)]
    t0 = time.perf_counter()
    workers = 0
    show = sys.stderr.isatty() if progress is None else progress
    from tqdm import tqdm

    bar = tqdm(total=total, initial=outcomes.finished, desc=f"campaign {setup.name}", unit="sample", disable=not show)
    local = not scheduler and client is None
    clients = ExitStack()  # a client made here is closed after, unless it is the kept local one
    if todo and client is None:
        client = clients.enter_context(campaign_client(scheduler, processes, connect_timeout))
    try:
        if todo:
            assert client is not None
            workers = len(client.scheduler_info()["workers"]) or 1
            shared = client.submit(_library, blob, pure=False)
            futures = [
                client.submit(run_batch, shared, setup.config, b, pure=False, retries=RETRIES)
                for b in _batches(todo, workers)
            ]
            arriving = as_completed(futures)
            del futures  # each batch's result is released on the cluster once it is read here
            for fut in arriving:
                batch = fut.result()
                fut.release()
                if store is not None:
                    store.append(batch)
                outcomes.add(batch)
                bar.update(len(batch))
                if (tick := _ON_SAMPLES.get()) is not None:
                    tick(len(batch))
    except UnderactError:
        raise
    except (Exception, KeyboardInterrupt) as err:
        raise _stopped(setup.name, outcomes.finished, total, store, err) from err
    finally:
        bar.close()
        if store is not None:
            store.close()
        clients.close()
    where = scheduler or ("LocalCluster" if local else "client")
    return CampaignResult(setup, outcomes, time.perf_counter() - t0, workers, where, resumed)


def _quietly(close: Callable[[], object]) -> None:
    """Close a client or cluster whose scheduler may be gone, without its shutdown noise."""
    import logging

    quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [q.level for q in quiet]
    for q in quiet:
        q.setLevel(logging.CRITICAL)
    try:
        close()
    except Exception:  # nothing is left to save once the campaign has ended or stopped
        pass
    finally:
        for q, level in zip(quiet, levels):
            q.setLevel(level)


def _stopped(name: str, finished: int, total: int, store: object, err: BaseException) -> CampaignStopped:
    """The one-line answer to a campaign that stopped early: why, how much finished, where it is."""
    from underact.verify.campaign.checkpoint import Checkpoint

    if isinstance(err, KeyboardInterrupt):
        why = "interrupted"
    elif isinstance(err, MemoryError):
        why = "out of memory"
    elif isinstance(err, OSError) and err.errno == errno.ENOSPC:
        why = "the disk is full"
    else:
        first = str(err).splitlines()[0][:160] if str(err) else ""
        why = f"the Dask cluster failed or went away ({type(err).__name__}{': ' + first if first else ''})"
    path = str(store.path) if isinstance(store, Checkpoint) else None
    where = (
        f"they are saved in {path}; run the same command with --resume to run the other {total - finished}"
        if path
        else "no checkpoint was kept (give --out to keep one)"
    )
    return CampaignStopped(
        f"campaign {name} stopped after {finished} of {total} samples: {why}; {where}",
        finished=finished,
        total=total,
        checkpoint=path,
    )
