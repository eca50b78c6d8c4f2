"""``underact build``: the main job: derive → verify → generate → validate → simulate over the built-ins."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from underact.derive.cli import table
from underact.derive.cliargs import SAMPLES, examples, integer
from underact.derive.progress import TerminalProgress
from underact.verify.commands.common import SubParsers
from underact.verify.pipeline import (
    FULL_SAMPLES,
    FULL_VALIDATE_SAMPLES,
    QUICK_SAMPLES,
    QUICK_VALIDATE_SAMPLES,
    BuildReport,
    Stage,
    build,
)

if TYPE_CHECKING:
    from underact.verify.compiled.validate import ValidationReport


def register(sub: SubParsers) -> None:
    """Add ``underact build`` and its options to the command line."""
    p = sub.add_parser(
        "build",
        epilog=examples("underact build", "underact build --full --workers 2"),
        help="run the main job over every built-in model",
        description=(
            "derive → verify → generate → validate → simulate for every built-in model and every built-in scenario "
            "that makes claims (the campaign files are judged by `underact campaign`); print summary tables. Quick "
            "sample counts by default, --full for the full run; the models and scenarios spread over --workers "
            "processes. Exits 1 if "
            "a required check fails, generated code does not validate, or a simulation does not converge."
        ),
    )
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="derive again instead of reading the on-disk cache (the entry is refreshed)",
    )
    p.add_argument(
        "--out", metavar="DIR", help="write each scenario's outputs to DIR/<scenario> (none written without it)"
    )
    p.add_argument(
        "--full",
        action="store_true",
        help=f"the full sample counts ({FULL_SAMPLES} uncertainty-bound states per model, {FULL_VALIDATE_SAMPLES} "
        f"validation samples per function) instead of the quick defaults ({QUICK_SAMPLES}, {QUICK_VALIDATE_SAMPLES})",
    )
    p.add_argument(
        "--samples", type=SAMPLES, help=f"random states for the uncertainty-bound checks (default {QUICK_SAMPLES})"
    )
    p.add_argument(
        "--validate-samples",
        type=SAMPLES,
        help=f"seeded samples per generated function in the validation step (default {QUICK_VALIDATE_SAMPLES})",
    )
    p.add_argument(
        "--workers",
        type=integer(1, 256),
        help="processes the models and scenarios are spread over (default: one per core)",
    )
    p.add_argument("--skip-verify", action="store_true", help="leave out the property checks")
    p.add_argument("--skip-codegen", action="store_true", help="leave out generate + validate")
    p.add_argument("--skip-simulate", action="store_true", help="leave out the scenarios")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """:func:`underact.verify.pipeline.build` with a progress line, then its tables; exit 1 if a step failed."""
    stages = Stage.ALL
    for skipped, stage in (
        (args.skip_verify, Stage.VERIFY),
        (args.skip_codegen, Stage.CODEGEN),
        (args.skip_simulate, Stage.SIMULATE),
    ):
        if skipped:
            stages &= ~stage
    progress = TerminalProgress("build")
    report = build(
        stages=stages,
        out=args.out,
        samples=args.samples,
        validate_samples=args.validate_samples,
        full=args.full,
        workers=args.workers,
        use_cache=not args.no_cache,
        progress=progress,
    )
    progress.done()
    print_build(report)
    if report.failures:
        print("\nFAILED: " + "; ".join(report.failures))
        return 1
    print("\nbuild OK (a claim that fails is a finding about the paper, not a build failure)")
    return 0


def print_build(report: BuildReport) -> None:
    """The job's tables, one per stage that ran."""
    print("== derive")
    print(table([model.summary_row() for model in report.models]))
    if report.checks:
        rows: list[dict[str, object]] = []
        for name, results in report.checks.items():
            row: dict[str, object] = {"model": name, **{r.name: r.status for r in results}}
            row["seconds"] = f"{sum(r.seconds for r in results):.1f}"
            rows.append(row)
        print("\n== verify (pass/warn/fail; details: underact verify MODEL)")
        print(table(rows))
    if report.generated is not None:
        print(
            f"\n== generate + validate (C in {report.generated}; {_samples(report)} samples per function; full runs: "
            "underact build --full, underact validate MODEL)"
        )
        print(table([_validation_row(r) for r in report.validations]))
    if report.scenarios:
        print("\n== simulate: the paper's claims, measured (details: underact simulate SCENARIO --out DIR)")
        rows = [
            {"scenario": name, "claim": v.claim, "verdict": v.status, "converged": "yes" if v.converged else "NO"}
            for name, run in report.scenarios.items()
            for v in run.verdicts
        ]
        print(table(rows))


def _samples(report: BuildReport) -> str:
    counts = sorted({r.samples for r in report.validations})
    return "/".join(str(c) for c in counts) or "no"


def _validation_row(r: ValidationReport) -> dict[str, object]:
    worst = r.worst()
    return {
        "model": r.model,
        "precision": r.precision,
        "functions": len(r.functions),
        "worst error/bound": f"{worst.max_error_to_bound:.3f}",
        "worst function": worst.name,
        "libm only": "yes" if r.libm_only else "NO",
        "ok": "yes" if r.passed else "NO",
    }
