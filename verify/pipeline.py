"""The main job as a function: derive → verify → generate → validate → simulate (``underact build``).

:func:`build` runs the stages over models (default: every built-in) and the built-in scenarios and
returns a :class:`BuildReport` — what each stage found, and the failures that make the job fail.
Nothing prints; ``progress(stage, k, total)`` hears of each step. A claim of the paper that a
simulation refutes is a finding, not a failure: a run fails only where a required check fails, the
generated C does not validate, or a simulation does not converge.
"""

from __future__ import annotations

import enum
import multiprocessing
import os
import tempfile
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from underact.derive.cache import load_model
from underact.derive.codegen.functions import c_name
from underact.derive.model import Model
from underact.derive.models import BUILTINS, get
from underact.derive.origin import ModelOrigin
from underact.verify.properties.checks import FAIL, CheckResult, Context, run_checks

if TYPE_CHECKING:
    from underact.verify.closedloop.scenario import ScenarioRun
    from underact.verify.compiled.validate import ValidationReport

Progress = Callable[[str, int, int], None]


class Stage(enum.Flag):
    """The stages of the job; ``Stage.ALL`` runs them all (derive always runs)."""

    VERIFY = enum.auto()
    CODEGEN = enum.auto()  # generate + validate in double and float
    SIMULATE = enum.auto()
    ALL = VERIFY | CODEGEN | SIMULATE


@dataclass
class BuildReport:
    """What :func:`build` found.

    models: the derived models; checks: model name -> its verify results; validations: one per model and
    precision; scenarios: the built-in scenarios' runs; failures: one line per failed required step (empty:
    the job passed); generated: the folder the C was written to (None: the stage did not run).
    """

    models: list[Model] = field(default_factory=list)
    checks: dict[str, tuple[CheckResult, ...]] = field(default_factory=dict)
    validations: list[ValidationReport] = field(default_factory=list)
    scenarios: dict[str, ScenarioRun] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    generated: Path | None = None

    @property
    def passed(self) -> bool:
        return not self.failures

    def __repr__(self) -> str:
        status = "passed" if self.passed else f"{len(self.failures)} failures"
        return (
            f"BuildReport({len(self.models)} models, {len(self.checks)} verified, {len(self.validations)} "
            f"validations, {len(self.scenarios)} scenarios: {status})"
        )


QUICK_SAMPLES = 20_000  # uncertainty-bound states per model by default (FULL_SAMPLES with full=True)
FULL_SAMPLES = 100_000
QUICK_VALIDATE_SAMPLES = 2_000  # seeded samples per generated function by default (FULL_… with full=True)
FULL_VALIDATE_SAMPLES = 20_000


def build(
    models: Sequence[str | Model] | None = None,
    *,
    stages: Stage = Stage.ALL,
    out: str | Path | None = None,
    samples: int | None = None,
    validate_samples: int | None = None,
    full: bool = False,
    workers: int | None = None,
    use_cache: bool = True,
    progress: Progress | None = None,
) -> BuildReport:
    """Run the main job.

    Parameters
    ----------
    models : built-in names or models (default: every built-in, :data:`underact.derive.models.BUILTINS`).
    stages : which stages besides derive (:class:`Stage`).
    out : a folder for the outputs: the C in ``out/generated/<model>``, each scenario's in ``out/<scenario>``
        (None: the C in a temporary folder, the scenarios write nothing).
    samples : random states the uncertainty-bound checks try; validate_samples : per generated function
        (None: QUICK_SAMPLES and QUICK_VALIDATE_SAMPLES, or with ``full`` FULL_SAMPLES and FULL_VALIDATE_SAMPLES).
    workers : processes the models and scenarios are spread over (None: one per core, at most one per job;
        1: all in this process). Each model's verify, generate and validate run in one worker.
    use_cache : read and write the derivation cache.

    Returns
    -------
    The :class:`BuildReport`; ``report.passed`` when no required step failed. Its contents do not depend on
    ``workers``: the jobs are seeded and their results kept in the models' and scenarios' order.
    """
    step = progress or (lambda stage, k, total: None)
    samples = samples if samples is not None else FULL_SAMPLES if full else QUICK_SAMPLES
    validate_samples = (
        validate_samples if validate_samples is not None else FULL_VALIDATE_SAMPLES if full else QUICK_VALIDATE_SAMPLES
    )
    report = BuildReport()
    names = list(models) if models is not None else list(BUILTINS)
    for k, entry in enumerate(names):
        step("derive", k, len(names))
        if isinstance(entry, str):  # a built-in: its generated folder's manifest can name it again
            entry = replace(load_model(get(entry), use_cache=use_cache), origin=ModelOrigin.of(entry))
        report.models.append(entry)
    base: Path | None = None
    if Stage.CODEGEN in stages:
        base = Path(out) / "generated" if out is not None else Path(tempfile.mkdtemp(prefix="underact-build-"))
        report.generated = base
    jobs: list[Callable[[], object]] = []
    if stages & (Stage.VERIFY | Stage.CODEGEN):
        jobs += [partial(_model_job, m, stages, samples, validate_samples, base) for m in report.models]
    scenarios: list[str] = []
    if Stage.SIMULATE in stages:
        scenarios = claimed_scenarios()
        jobs += [partial(_scenario_job, name, Path(out) / name if out is not None else None) for name in scenarios]
    results = _run_all(jobs, workers, lambda k: step(_stage_name(stages), k, len(jobs)))
    model_results = results[: len(jobs) - len(scenarios)]
    for model, result in zip(report.models, model_results):
        assert isinstance(result, _ModelResult)
        if result.checks is not None:
            report.checks[model.name] = result.checks
        report.validations += result.validations
        report.failures += result.failures
    for name, run in zip(scenarios, results[len(model_results) :]):
        report.scenarios[name] = run  # type: ignore[assignment]
        report.failures += [f"simulate {name}: '{v.claim}' not converged" for v in run.verdicts if not v.converged]  # type: ignore[attr-defined]
    return report


def claimed_scenarios() -> list[str]:
    """The built-in scenarios that make claims (the paper's figures, the swing-up): those the simulate stage
    judges. The campaign files make none: ``underact campaign`` judges them (their nominal run alone says
    nothing, and the acrobot LQR's took 170 s of the job at its stiff solver's tolerances)."""
    from underact.verify.closedloop.scenario import builtin_scenarios, load_scenario

    return [name for name in builtin_scenarios() if load_scenario(name)[0].get("claims")]


def _stage_name(stages: Stage) -> str:
    ran = [label for stage, label in ((Stage.VERIFY, "verify"), (Stage.CODEGEN, "generate + validate"),
                                     (Stage.SIMULATE, "simulate")) if stage in stages]  # fmt: skip
    return ", ".join(ran) or "derive"


@dataclass(frozen=True)
class _ModelResult:
    """One model's share of a :class:`BuildReport`."""

    checks: tuple[CheckResult, ...] | None
    validations: list[ValidationReport]
    failures: list[str]


def _model_job(model: Model, stages: Stage, samples: int, validate_samples: int, base: Path | None) -> _ModelResult:
    """Verify, generate and validate one model (the stages asked for), in whichever process runs it."""
    checks = None
    failures: list[str] = []
    validations: list[ValidationReport] = []
    if Stage.VERIFY in stages:
        checks = tuple(run_checks(Context(model, samples=samples)))
        failures += [f"verify {model.name}: {r.name}" for r in checks if r.status == FAIL]
    if Stage.CODEGEN in stages and base is not None:
        from underact.verify.compiled.pinned import generate_reproducibly
        from underact.verify.compiled.validate import validate

        generate_reproducibly(model, None, base / c_name(model.name))
        for precision in ("double", "float"):
            r = validate(model, precision, validate_samples, folder=base / f"validate-{precision}" / c_name(model.name))
            validations.append(r)
            if not r.passed:
                failed = [f"validate {model.name} [{precision}]: {f.name}" for f in r.functions if not f.passed]
                failures += failed or [f"validate {model.name} [{precision}]: nm -u / 40 digits"]
    return _ModelResult(checks, validations, failures)


def _scenario_job(name: str, out: Path | None) -> ScenarioRun:
    from underact.verify.closedloop.scenario import run_scenario

    return run_scenario(name, out, say=lambda s: None)


def _call(job: Callable[[], object]) -> object:
    return job()


def _run_all(jobs: list[Callable[[], object]], workers: int | None, done: Callable[[int], None]) -> list[object]:
    """Each job's result, in the jobs' order: in a pool of ``workers`` spawned processes (None: one per core, at
    most one per job), or here when that is one. ``done(k)`` hears how many have finished."""
    count = min(len(jobs), workers if workers is not None else os.cpu_count() or 1)
    done(0)
    if count <= 1:
        results = []
        for k, job in enumerate(jobs):
            results.append(job())
            done(k + 1)
        return results
    out: list[object] = [None] * len(jobs)
    # spawned, not forked: the parent has BLAS and CasADi threads a fork would copy mid-flight
    with ProcessPoolExecutor(max_workers=count, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_call, job): k for k, job in enumerate(jobs)}
        for finished, future in enumerate(as_completed(futures), 1):
            out[futures[future]] = future.result()
            done(finished)
    return out
