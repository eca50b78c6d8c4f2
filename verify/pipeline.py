"""The main job as a function: derive → verify → generate → validate → simulate (``underact build``).

:func:`build` runs the stages over models (default: every built-in) and the built-in scenarios and
returns a :class:`BuildReport` — what each stage found, and the failures that make the job fail.
Nothing prints; ``progress(stage, k, total)`` hears of each step. A claim of the paper that a
simulation refutes is a finding, not a failure: a run fails only where a required check fails, the
generated C does not validate, or a simulation does not converge.
"""

from __future__ import annotations

import enum
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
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


def build(
    models: Sequence[str | Model] | None = None,
    *,
    stages: Stage = Stage.ALL,
    out: str | Path | None = None,
    samples: int = 100_000,
    validate_samples: int = 20_000,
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
    samples : random states the uncertainty-bound checks try; validate_samples : per generated function.
    use_cache : read and write the derivation cache.

    Returns
    -------
    The :class:`BuildReport`; ``report.passed`` when no required step failed.
    """
    step = progress or (lambda stage, k, total: None)
    report = BuildReport()
    names = list(models) if models is not None else list(BUILTINS)
    for k, entry in enumerate(names):
        step("derive", k, len(names))
        if isinstance(entry, str):  # a built-in: its generated folder's manifest can name it again
            entry = replace(load_model(get(entry), use_cache=use_cache), origin=ModelOrigin.of(entry))
        report.models.append(entry)
    if Stage.VERIFY in stages:
        _verify(report, samples, step)
    if Stage.CODEGEN in stages:
        base = Path(out) / "generated" if out is not None else Path(tempfile.mkdtemp(prefix="underact-build-"))
        _generate_and_validate(report, base, validate_samples, step)
    if Stage.SIMULATE in stages:
        _simulate(report, Path(out) if out is not None else None, step)
    return report


def _verify(report: BuildReport, samples: int, step: Progress) -> None:
    for k, model in enumerate(report.models):
        step("verify", k, len(report.models))
        results = tuple(run_checks(Context(model, samples=samples)))
        report.checks[model.name] = results
        report.failures += [f"verify {model.name}: {r.name}" for r in results if r.status == FAIL]


def _generate_and_validate(report: BuildReport, base: Path, samples: int, step: Progress) -> None:
    from underact.verify.compiled.pinned import generate_reproducibly
    from underact.verify.compiled.validate import validate

    report.generated = base
    for k, model in enumerate(report.models):
        step("generate + validate", k, len(report.models))
        generate_reproducibly(model, None, base / c_name(model.name))
        for precision in ("double", "float"):
            r = validate(model, precision, samples, folder=base / f"validate-{precision}")
            report.validations.append(r)
            if not r.passed:
                failed = [f"validate {model.name} [{precision}]: {f.name}" for f in r.functions if not f.passed]
                report.failures += failed or [f"validate {model.name} [{precision}]: nm -u / 40 digits"]


def _simulate(report: BuildReport, out: Path | None, step: Progress) -> None:
    from underact.verify.closedloop.scenario import builtin_scenarios, run_scenario

    scenarios = builtin_scenarios()
    for k, name in enumerate(scenarios):
        step("simulate", k, len(scenarios))
        run = run_scenario(name, out / name if out is not None else None, say=lambda s: None)
        report.scenarios[name] = run
        report.failures += [f"simulate {name}: '{v.claim}' not converged" for v in run.verdicts if not v.converged]
