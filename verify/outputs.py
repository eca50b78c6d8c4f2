"""The schemas of the JSON files the closed-loop commands write: ``campaign.json`` (``underact campaign``),
``tune-search.json`` and a tuned scenario's ``.json`` (``underact tune``), ``verdicts.json`` (``underact
simulate``).

TypedDicts: the writers are annotated with them, so mypy checks each key and value they write, and pydantic
renders their JSON Schemas for the file-format reference (docs/reference/files.md) and validates the files in
the tests. Unknown keys are refused. (``report.json``, ``design.json``, ``manifest.json``, a campaign sample and
the Results records have theirs beside their writers.)
"""

from __future__ import annotations

from typing import Any, Literal, NotRequired

from pydantic import ConfigDict, with_config
from typing_extensions import TypedDict

from underact.verify.campaign.loop import SampleOutcome

FORBID = ConfigDict(extra="forbid")


@with_config(FORBID)
class CampaignTotals(TypedDict):
    """A campaign's totals: samples run, successes, the success rate with its 95 % Wilson interval, samples that
    diverged, p5/p50/p95 of the settle times [s] of the samples that settled (None: none did), the largest |u|
    [N·m or N], the mean fraction of steps at the torque limit, wall time [s], Dask workers and the scheduler."""

    samples: int
    successes: int
    success_rate: float
    success_rate_wilson95: list[float]
    diverged: int
    settle_time_percentiles_s: dict[str, float] | None
    peak_u_max: float
    saturation_fraction_mean: float
    seconds: float
    workers: int
    scheduler: str


@with_config(FORBID)
class CampaignSummary(TypedDict):
    """``campaign.json`` without its samples: the campaign, where it was read from, the model and controller, what
    the design keeps, the ``[campaign]`` table as read, the totals, the replay command, and the robustness
    margins (``--margins`` only)."""

    campaign: str
    source: str
    model: str
    controller: str
    design: str
    table: dict[str, Any]
    totals: CampaignTotals
    replay: str
    margins: NotRequired[dict[str, Any]]


@with_config(FORBID)
class CampaignFile(CampaignSummary):
    """``campaign.json``: :class:`CampaignSummary` and every sample's outcome, by index."""

    samples: list[SampleOutcome]


@with_config(FORBID)
class KnobEntry(TypedDict):
    """One searched setting: its dotted name in the controller table, its range, and whether it is searched on a
    log scale."""

    name: str
    low: float
    high: float
    log: bool


@with_config(FORBID)
class RunEntry(TypedDict):
    """One campaign of a candidate: its seed, successes and samples."""

    seed: int
    successes: int
    samples: int


@with_config(FORBID)
class CandidateEntry(TypedDict):
    """A candidate's settings (knob name -> value), whether it is the scenario's own (the incumbent), its runs and
    their pooled success rate with its 95 % Wilson interval."""

    settings: dict[str, float]
    incumbent: bool
    runs: list[RunEntry]
    success_rate: float
    success_rate_wilson95: list[float]


@with_config(FORBID)
class ValidationEntry(TypedDict):
    """The winner and the incumbent on the scenario's own campaign: each one's campaign totals."""

    best: CampaignTotals
    incumbent: CampaignTotals


@with_config(FORBID)
class TuneSearchFile(TypedDict):
    """``underact tune``'s search: the scenario, the knobs, every candidate, the winner, the validation, wall time
    [s], the two tuning seeds, and the tuned scenario it wrote (None: none)."""

    writer: Literal["underact tune"]
    scenario: str
    knobs: list[KnobEntry]
    candidates: list[CandidateEntry]
    best: CandidateEntry
    validation: ValidationEntry
    seconds: float
    tuning_seeds: list[int]
    written: str | None


@with_config(FORBID)
class ClaimEntry(TypedDict):
    """One claim's verdict: the claim in words, its kind, what was measured, PASS / FAIL / …, whether the run
    converged (a finer step agreed), and why it failed."""

    claim: str
    kind: str
    measured: dict[str, Any]
    status: str
    converged: bool
    why: str


@with_config(FORBID)
class ConvergenceEntry(TypedDict):
    """The run against one with a finer step: converged, the largest change of any angle [rad] and of any
    controller state (relative), the tolerance and what the reference run was."""

    converged: bool
    max_angle_change: float
    max_state_change: float
    tolerance: float
    reference: str


@with_config(FORBID)
class VerdictsFile(TypedDict):
    """``verdicts.json`` of ``underact simulate SCENARIO``: the scenario, the choices it made (integrator,
    step, …), whether it converged, the convergence check, each claim's verdict, and the firmware rate (None: the
    continuous-time law)."""

    scenario: str
    choices: list[str]
    converged: bool
    convergence: ConvergenceEntry
    claims: list[ClaimEntry]
    firmware_rate: Any
