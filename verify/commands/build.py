"""``underact build``: the main job: derive → verify → generate → validate → simulate over the built-ins."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from underact.derive.cli import (
    derive_spec,
    table,
)
from underact.derive.cliargs import SAMPLES
from underact.derive.models import BUILTINS, get

if TYPE_CHECKING:
    pass


SubParsers = argparse._SubParsersAction  # type: ignore[type-arg]


def register(sub: SubParsers) -> None:
    """Add ``underact build`` and its options to the command line."""
    p = sub.add_parser(
        "build",
        help="run the main job over every built-in model",
        description=(
            "derive → verify → generate → validate → simulate for every built-in model and scenario; print summary "
            "tables. Exits 1 if "
            "a required check fails, generated code does not validate, or a simulation does not converge."
        ),
    )
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="derive again instead of reading the on-disk cache (the entry is refreshed)",
    )
    p.add_argument("--out", metavar="DIR", help="write each scenario's outputs to DIR/<scenario>")
    p.add_argument("--samples", type=SAMPLES, default=100_000, help="random states for the uncertainty-bound checks")
    p.add_argument(
        "--validate-samples",
        type=SAMPLES,
        default=20_000,
        help="seeded samples per generated function in the validation step",
    )
    p.add_argument("--skip-verify", action="store_true")
    p.add_argument("--skip-codegen", action="store_true")
    p.add_argument("--skip-simulate", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """derive → verify → simulate for the built-ins; non-zero exit if a step fails."""
    from underact.verify.closedloop.scenario import builtin_scenarios, run_scenario
    from underact.verify.properties.checks import FAIL, Context, run_checks

    failed: list[str] = []
    rows: list[dict[str, object]] = []
    models = {}
    for name in BUILTINS:
        model = derive_spec(get(name), use_cache=not args.no_cache)
        models[name] = model
        rows.append(model.summary_row())
    print("== derive")
    print(table(rows))
    if not args.skip_verify:
        vrows = []
        for model in models.values():
            results = run_checks(Context(model, samples=args.samples))
            row: dict[str, object] = {"model": model.name}
            row.update({r.name: r.status for r in results})
            row["seconds"] = f"{sum(r.seconds for r in results):.1f}"
            vrows.append(row)
            failed += [f"verify {model.name}: {r.name}" for r in results if r.status == FAIL]
        print("\n== verify (pass/warn/fail; details: underact verify MODEL)")
        print(table(vrows))
    if not args.skip_codegen:
        import tempfile

        from underact.derive.codegen.functions import c_name
        from underact.derive.codegen.generate import generate
        from underact.verify.compiled.validate import validate

        base = Path(args.out) / "generated" if args.out else Path(tempfile.mkdtemp(prefix="underact-build-"))
        crows: list[dict[str, object]] = []
        for model in models.values():
            generate(model, base / c_name(model.name))
            for precision in ("double", "float"):
                r = validate(model, precision, args.validate_samples, folder=base / f"validate-{precision}")
                worst = r.worst()
                crows.append(
                    {
                        "model": model.name,
                        "precision": precision,
                        "functions": len(r.functions),
                        "worst error/bound": f"{worst.max_error_to_bound:.3f}",
                        "worst function": worst.name,
                        "libm only": "yes" if r.libm_only else "NO",
                        "ok": "yes" if r.passed else "NO",
                    }
                )
                if not r.passed:
                    failed += [
                        f"validate {model.name} [{precision}]: {f.name}" for f in r.functions if not f.passed
                    ] or [f"validate {model.name} [{precision}]: nm -u"]
        print(
            f"\n== generate + validate (C in {base}; {args.validate_samples} samples per function; full runs: underact "
            "validate MODEL)"
        )
        print(table(crows))
    if not args.skip_simulate:
        srows: list[dict[str, object]] = []
        for scn in builtin_scenarios():
            out = Path(args.out) / scn if args.out else None
            run = run_scenario(scn, out, say=lambda s: None)
            for v in run.verdicts:
                srows.append(
                    {
                        "scenario": scn,
                        "claim": v.claim,
                        "verdict": v.status,
                        "converged": "yes" if v.converged else "NO",
                    }
                )
                if not v.converged:
                    failed.append(f"simulate {scn}: '{v.claim}' not converged")
        print("\n== simulate: the paper's claims, measured (details: underact simulate SCENARIO --out DIR)")
        print(table(srows))
    if failed:
        print("\nFAILED: " + "; ".join(failed))
        return 1
    print("\nbuild OK (a claim that fails is a finding about the paper, not a build failure)")
    return 0
