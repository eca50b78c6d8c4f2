"""Every sample's outcome of a campaign, held in columns: bounded memory for a million samples.

A :class:`SampleOutcome` as a Python object (its parameter dict, its lists) takes about 6 KB; here a sample is
8 bytes per number it carries — (4 + 2n + n + P)·8 bytes for n coordinates and P parameters, about 150 bytes for
a two-joint arm with ten parameters, so 10⁶ samples take about 150 MB. Indexing or iterating gives the
:class:`SampleOutcome` back, equal to the one the worker returned (every float is kept as the double it was).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from typing import overload

import numpy as np

from underact.verify.campaign.loop import SampleOutcome


class Outcomes(Sequence[SampleOutcome]):
    """The outcomes of samples 0 … total − 1 in columns (module docstring); ``add`` fills them batch by batch in
    any order. Shapes: success, settle (nan: never), peak_u, saturation, diverged, faults: (total,);
    parameters (total, P) in ``names``' order; x0 (total, 2n); final_error (total, n)."""

    def __init__(self, total: int, names: Sequence[str], n: int) -> None:
        self.total = total
        self.names = tuple(names)
        self.filled = np.zeros(total, bool)
        self.success = np.zeros(total, bool)
        self.settle = np.full(total, np.nan)
        self.peak_u = np.zeros(total)
        self.saturation = np.zeros(total)
        self.diverged = np.zeros(total, bool)
        self.faults = np.zeros(total, np.int64)
        self.parameters = np.zeros((total, len(self.names)))
        self.x0 = np.zeros((total, 2 * n))
        self.final_error = np.zeros((total, n))

    def add(self, outcomes: Iterable[SampleOutcome]) -> None:
        for o in outcomes:
            k = o.index
            if tuple(o.parameters) != self.names:
                raise ValueError(f"sample {k} carries parameters {list(o.parameters)}, not {list(self.names)}")
            self.filled[k] = True
            self.success[k] = o.success
            self.settle[k] = math.nan if o.settle_time is None else o.settle_time
            self.peak_u[k] = o.peak_u
            self.saturation[k] = o.saturation_fraction
            self.diverged[k] = o.diverged
            self.faults[k] = o.faults
            self.parameters[k] = list(o.parameters.values())
            self.x0[k] = o.x0
            self.final_error[k] = o.final_error

    @property
    def finished(self) -> int:
        """How many samples are in."""
        return int(self.filled.sum())

    def indices(self) -> np.ndarray:
        """The sample indices that are in, ascending."""
        return np.flatnonzero(self.filled)

    def outcome(self, k: int) -> SampleOutcome:
        """Sample ``k`` as the worker returned it."""
        if not self.filled[k]:
            raise KeyError(f"sample {k} has not finished")
        settle = float(self.settle[k])
        return SampleOutcome(
            index=int(k),
            parameters=dict(zip(self.names, map(float, self.parameters[k]))),
            x0=[float(v) for v in self.x0[k]],
            success=bool(self.success[k]),
            settle_time=None if math.isnan(settle) else settle,
            peak_u=float(self.peak_u[k]),
            saturation_fraction=float(self.saturation[k]),
            diverged=bool(self.diverged[k]),
            faults=int(self.faults[k]),
            final_error=[float(v) for v in self.final_error[k]],
        )

    def __len__(self) -> int:
        return self.finished

    @overload
    def __getitem__(self, i: int) -> SampleOutcome: ...

    @overload
    def __getitem__(self, i: slice) -> list[SampleOutcome]: ...

    def __getitem__(self, i: int | slice) -> SampleOutcome | list[SampleOutcome]:
        where = np.arange(self.total) if self.filled.all() else self.indices()  # complete: position = index
        if isinstance(i, slice):
            return [self.outcome(int(k)) for k in where[i]]
        return self.outcome(int(where[i]))

    def __iter__(self) -> Iterator[SampleOutcome]:
        for k in self.indices():
            yield self.outcome(int(k))
