"""underact — symbolic models, property certificates, controllers and C code for underactuated manipulators.

The command line lives in ``verify`` because it runs the whole pipeline (derive → verify
→ generate → validate); ``derive`` never imports ``verify``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from underact.derive.cli import (
    add_closed_form_limit_argument,
    add_lock_argument,
    add_model_arguments,
    add_parameter_set_argument,
    derive_args,
    derive_spec,
    table,
)
from underact.derive.cli import add_commands as add_derive_commands
from underact.derive.cliargs import LINK_LIST, LINKS, SAMPLES, SEED, Parser, integer, real
from underact.derive.errors import ModelError, UnderactError
from underact.derive.model import Model, require_closed_form
from underact.derive.models import BUILTINS, get
from underact.derive.progress import TerminalProgress
from underact.derive.version import __version__
from underact.verify.closedloop.schema import MAX_T_FINAL

if TYPE_CHECKING:
    from underact.derive.controllers.law import ControllerLaw
    from underact.derive.model import DerivedModel
    from underact.verify.compiled.validate import ValidationReport


def cmd_build(args: argparse.Namespace) -> int:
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


def cmd_verify(args: argparse.Namespace) -> int:

    from underact.derive.controllers.request import parse_set_point
    from underact.verify.properties.checks import FAIL, Context, run_checks, select_checks
    from underact.verify.properties.inputs import load_basis, load_coriolis

    only = select_checks(args.only)
    model = derive_args(args)
    ctx = Context(model, k1=args.k1, k2=args.k2, parameter_box=args.param_box, samples=args.samples, seed=args.seed)
    if args.set_point:
        ctx.set_points = {"given": parse_set_point(args.set_point, model)}
        ctx.explicit_set_point = True
    if args.coriolis:
        ctx.coriolis = load_coriolis(args.coriolis, require_closed_form(model, "--coriolis"))
    if args.bounds:
        ctx.basis = load_basis(args.bounds, require_closed_form(model, "--bounds"))
    progress = TerminalProgress(f"verifying {model.name}")
    results = run_checks(ctx, only=only, progress=progress)
    progress.done()
    if args.json:
        print(json.dumps({"model": model.name, "checks": [r.as_dict() for r in results]}, indent=2, default=str))
    else:
        print(
            f"model {model.name}: {model.n} coordinates, actuated "
            f"{', '.join(str(model.coordinates[i]) for i in model.actuated)}"
        )
        rows: list[dict[str, object]] = [
            {"check": r.name, "status": r.status.upper(), "seconds": f"{r.seconds:.2f}", "method": r.method}
            for r in results
        ]
        print(table(rows))
        print()
        for r in results:
            print(f"[{r.status.upper()}] {r.name}: {r.detail}")
        print(f"total {sum(r.seconds for r in results):.2f} s")
    return 1 if any(r.status == FAIL for r in results) else 0


def _is_scenario(target: str) -> bool:
    """A built-in scenario, or a .toml that names a ``model`` (a model file has ``kind`` or ``joints``)."""
    from underact.derive.datafile import read_toml
    from underact.verify.closedloop.scenario import builtin_scenarios

    if target in builtin_scenarios():
        return True
    path = Path(target)
    if path.suffix != ".toml" or not path.is_file():
        return False
    try:
        data = read_toml(path, "scenario or model file")
    except UnderactError:
        return True  # let the scenario loader say what is wrong with it
    return "model" in data and "kind" not in data


def cmd_simulate(args: argparse.Namespace) -> int:
    from underact.verify.closedloop.scenario import model_scenario, run_scenario, run_scenario_data

    out = Path(args.out) if args.out else None
    if args.sample is not None:
        return replay_sample(args.scenario, args.sample, out)
    if _is_scenario(args.scenario):
        if args.controller or args.set_point or args.parameter_set:
            raise UnderactError(
                f"{args.scenario} is a scenario: its [controller], set_point and parameter_set decide (--controller, "
                "--set-point and --parameter-set are for simulating a model)"
            )
        run = run_scenario(args.scenario, out)
    else:
        model = require_closed_form(derive_args(args, args.scenario), "simulate (its plant is the closed form)")
        law = chosen_laws(model, args)[0] if (args.controller or args.set_point) else _default_law(model)
        data = model_scenario(model, args.scenario, law, args.offset, args.t_final)
        run = run_scenario_data(data, "command line", data["name"], out, law=law, model=model)
    if run.files:
        print("wrote " + ", ".join(run.files))
    return 0 if all(v.converged for v in run.verdicts) else 1


def replay_sample(scenario: str, index: int, out: Path | None) -> int:
    """``simulate SCENARIO --sample K``: campaign sample K again, in the numpy loop, with its verdict."""
    from underact.verify.campaign.loop import outcome, python_sample
    from underact.verify.campaign.report import write_replay
    from underact.verify.campaign.spec import campaign_setup, draw

    setup = campaign_setup(scenario)
    if index >= setup.table.samples:
        raise UnderactError(f"--sample {index}: the campaign of {setup.name} has samples 0…{setup.table.samples - 1}")
    sample = draw(setup.config, index)
    trace = python_sample(setup, sample)
    verdict = outcome(setup.config, sample, trace)
    print(
        f"campaign {setup.name}, sample {index} (seed {setup.config.seed}): "
        f"{'success' if verdict.success else 'FAILURE'}; settle time {verdict.settle_time}; "
        f"peak |u| {verdict.peak_u:.3g}; diverged {verdict.diverged}; parameters {verdict.parameters}"
    )
    if out is not None:
        files = write_replay(setup.name, list(setup.config.state_names), trace, out, verdict.as_dict())
        print("wrote " + ", ".join(map(str, files)))
    return 0 if verdict.success else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    from underact.derive.outdir import results_folder
    from underact.verify.campaign.loop import build_library, c_sample
    from underact.verify.campaign.report import write_report
    from underact.verify.campaign.run import run_campaign
    from underact.verify.campaign.spec import campaign_setup, draw

    setup = campaign_setup(args.scenario, args.samples)
    out = results_folder(Path(args.out or f"campaign-{setup.name}"))
    blob = build_library(setup, out / "build")
    result = run_campaign(setup, args.scheduler, progress=None, blob=blob)
    worst = result.worst()
    files = write_report(result, out, c_sample(blob, setup.config, draw(setup.config, worst.index)))
    t = result.totals()
    low, high = t["success_rate_wilson95"]
    print(
        f"campaign {setup.name}: {t['successes']}/{t['samples']} succeeded = {100 * t['success_rate']:.1f} % "
        f"(95 % Wilson {100 * low:.1f}–{100 * high:.1f} %), diverged {t['diverged']}, settle-time percentiles "
        f"{t['settle_time_percentiles_s']}, {t['seconds']:.1f} s on {t['workers']} workers ({t['scheduler']})"
    )
    print(f"worst sample {worst.index}: replay with underact simulate {args.scenario} --sample {worst.index}")
    margins = _margins(setup.law)
    if margins:
        print(margins)
    files += _asmc_certificate(setup, out)
    print("wrote " + ", ".join(map(str, files)))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from underact.verify.campaign.tune import check_outputs, print_report, tune, write_search, write_tuned

    stem = Path(args.scenario).stem if args.scenario.endswith(".toml") else args.scenario
    out = Path(args.out) if args.out else Path(f"{stem}-tuned.toml")
    check_outputs(out)  # before minutes of campaigns, not after
    report, tuned = tune(
        args.scenario,
        args.candidates,
        args.samples,
        args.keep,
        args.validate_samples,
        args.scheduler,
        tuning_seed=args.tuning_seed,
    )
    write_search(report, out.with_suffix(".json"))
    write_tuned(report, tuned, report_source(args.scenario), out)
    print_report(report)
    return 0


def report_source(scenario: str) -> str:
    """The scenario's source as load_scenario names it (a file path, or "scenario NAME")."""
    from underact.verify.closedloop.scenario import load_scenario

    return load_scenario(scenario)[1]


def _margins(law: ControllerLaw) -> str:
    """The discrete LQR's closed-loop spectral radius and margins (of a DLQR or a hybrid's balance), or ''."""
    from underact.derive.controllers.law import DiscreteLQRSettings, HybridSettings

    settings = law.settings.balance if isinstance(law.settings, HybridSettings) else law.settings
    if not isinstance(settings, DiscreteLQRSettings):
        return ""
    m = dict(settings.margins)
    text = (
        f"discrete LQR at Ts = {settings.Ts:g} s, delay {settings.delay}: spectral radius "
        f"{settings.spectral_radius:.6f}, R × {settings.r_scale:.3g}"
    )
    if m:
        text += (
            f"; modulus margin {m['modulus_margin']:.3f} (gain {m['gain_low']:.3g}…{m['gain_high']:.3g}, "
            f"phase ≥ {m['phase_margin_deg_at_least']:.1f}°)"
        )
    return text


def _asmc_certificate(setup: Any, out: Path) -> list[Path]:
    """For an adaptive sliding-mode law: its δ*, σ* certified over the campaign's parameter box (printed,
    certificate.json); nothing for other laws."""
    from underact.derive.cache import write_atomic
    from underact.derive.controllers.law import ASMCSettings
    from underact.verify.properties.asmc_bounds import ANGLE_ERROR, certify_asmc

    if not isinstance(setup.law.settings, ASMCSettings):
        return []
    own = {str(p) for p in setup.model.parameter_symbols}
    box = {n: r for n, r in zip(setup.config.parameter_names, setup.config.relative) if r > 0 and n in own}
    try:
        cert = certify_asmc(setup.law, box)
    except ModelError as err:  # the campaign's figures stand; the proof does not reach this model
        print(f"no certificate for this law: {err}")
        return []
    print(
        f"certified over ±{box} and angle errors ≤ {ANGLE_ERROR} rad: δ* = ({cert.delta_star[0]:.3g}, "
        f"{cert.delta_star[1]:.3g}), σ* = {cert.sigma_star:.3g} (the law's σ* = {cert.law_sigma_star:g}): "
        + ("valid" if cert.valid else "NOT valid: the proof does not cover this box")
    )
    path = out / "certificate.json"
    write_atomic(path, (json.dumps(cert.as_dict(), indent=1) + "\n").encode())
    return [path]


def _default_law(model: DerivedModel) -> ControllerLaw:
    """What ``simulate MODEL`` runs without --controller: the profile's first LQR, else its first controller."""
    from underact.derive.controllers.law import ControllerFamily

    laws = chosen_laws(model, argparse.Namespace(controller=None, set_point=None))
    if not laws:
        raise UnderactError(
            f"model {model.name} carries no controller: give --controller lqr --set-point NAME|q1=…, or a named set "
            "point that is a stabilizable equilibrium"
        )
    return next((law for law in laws if law.family is ControllerFamily.LQR), laws[0])


def add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """--controller and --set-point, the same on generate, validate, firmware and simulate."""
    p.add_argument(
        "--controller",
        metavar="NAME",
        help="a controller the model's profile emits (e.g. avsc_bl, lqr_hanging) or any of lqr, avsc, avsc_bl, "
        "bangbang (default: the profile's)",
    )
    p.add_argument(
        "--set-point",
        metavar="NAME|q1=…,q2=…",
        help="a named set point of the model, or every coordinate's value (numbers or expressions: pi/2-0.3)",
    )


def chosen_laws(model: Model, args: argparse.Namespace) -> list[ControllerLaw]:
    """The controllers a command emits: the request's (or the profile's), each AVSC's bounding basis certified."""
    from underact.derive.controllers.request import ControllerRequest, requested_laws
    from underact.verify.properties.bounds import certify_avsc

    laws = requested_laws(model, ControllerRequest(args.controller, args.set_point))
    for law in laws:
        certify_avsc(law)
    return laws


def regenerate_command(args: argparse.Namespace) -> str:
    """The ``underact generate`` command line that writes the same folder again, every option included."""
    parts = ["underact", "generate", "--all" if args.all else shlex.quote(args.model)]
    if args.links is not None:
        parts += ["--links", str(args.links)]
    if args.passive is not None:
        parts += ["--passive", shlex.quote(args.passive)]
    for item in getattr(args, "lock", None) or ():
        parts += ["--lock", shlex.quote(item)]
    if args.precision != "double":
        parts += ["--precision", args.precision]
    if args.symbolic_parameters:
        parts.append("--symbolic-parameters")
    if args.controller is not None:
        parts += ["--controller", shlex.quote(args.controller)]
    if args.set_point is not None:
        parts += ["--set-point", shlex.quote(args.set_point)]
    if args.out or args.all:
        parts += ["--out", shlex.quote(args.out or "generated")]
    return " ".join(parts)


def cmd_generate(args: argparse.Namespace) -> int:
    from underact.derive.codegen.functions import c_name
    from underact.derive.codegen.generate import generate

    names = list(BUILTINS) if args.all else [args.model]
    if not names or names == [None]:
        raise UnderactError("give a MODEL or --all")
    for name in names:
        model = derive_args(args, name)
        base = Path(args.out) if args.out else Path("generated")
        out = base / c_name(model.name) if (args.all or not args.out) else base
        laws = chosen_laws(model, args)
        progress = TerminalProgress(f"generating {model.name}")
        g = generate(
            model,
            out,
            args.precision,
            args.symbolic_parameters,
            source=regenerate_command(args),
            laws=laws,
            force=args.force,
            progress=progress,
        )
        progress.done()
        print(f"{model.name}: wrote {len(g.files)} files to {g.out} (inputs hash {g.manifest['inputs_hash'][:16]})")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    import json

    from underact.verify.compiled.folder import open_folder, validate_folder
    from underact.verify.compiled.validate import validate

    if args.folder is None and args.model is None:
        raise UnderactError("give a MODEL, or --folder DIR (a folder underact generate wrote)")
    model = derive_args(args) if args.model is not None else None
    laws = chosen_laws(model, args) if model is not None else None
    if args.folder is not None:
        folder = open_folder(args.folder, model=model, laws=laws, use_cache=not args.no_cache)
        model, laws = folder.model, list(folder.laws)
        if folder.edited:
            print(f"note: changed since generation (judged as they are): {', '.join(folder.edited)}", file=sys.stderr)
    assert model is not None
    ok = True
    reports = []
    precisions = ["double", "float"] if args.precision == "both" else [args.precision]
    if args.folder is not None and folder.precision == "float" and args.precision == "both":
        precisions = ["float"]  # a float folder builds in float only
    for precision in precisions:
        progress = TerminalProgress(f"validating {model.name} [{precision}]")
        if args.folder is not None:
            r = validate_folder(
                args.folder, model=model, laws=laws, precision=precision, samples=args.samples, seed=args.seed,
                progress=progress,
            )  # fmt: skip
        else:
            r = validate(model, precision, args.samples, args.seed, progress=progress, laws=laws)
        progress.done()
        reports.append(r)
        ok &= r.passed
        if not args.json:
            print_validation(r)
    if args.json:
        print(json.dumps([r.as_dict() for r in reports], indent=2, default=str))
    return 0 if ok else 1


def print_validation(r: ValidationReport) -> None:
    """One validation report as the command prints it: a table of the functions, the symbols, the 40-digit judge."""
    from underact.verify.compiled.validate import WELL_CONDITIONED

    what = f"the folder {r.source_folder}" if r.source_folder else "compiled"
    print(
        f"{r.model} [{r.precision}]: {what} with strict flags in {r.build_seconds:.1f} s; {r.samples} "
        "seeded samples per function; "
        "passed where |C − reference| ≤ the running rounding bound of the kernel at every sample "
        f"(error/bound ≤ 1); rel err also on states with cond(H) ≤ {WELL_CONDITIONED[r.precision]:.0f}"
    )
    rows: list[dict[str, object]] = [
        {
            "function": f.name,
            "error/bound": f"{f.max_error_to_bound:.3f}",
            "unbounded": f.unbounded_samples,
            "max rel err": f"{f.max_rel_error_well_conditioned:.2e}",
            "(all states)": f"{f.max_rel_error:.2e}",
            "cond(H) at worst": f"{f.worst_condition:.3g}",
            "s": f"{f.seconds:.2f}",
            "ok": "yes" if f.passed else "NO",
        }
        for f in r.functions
    ]
    print(table(rows))
    print(
        "nm -u: "
        + "; ".join(f"{k}: {' '.join(v)}" for k, v in r.nm_undefined.items())
        + (" — libm only" if r.libm_only else " — NOT libm only")
    )
    fd = r.forward_dynamics_40_digits
    if fd is not None:
        print(
            f"forward dynamics against 40 digits on {fd.samples} states (half nearly folded or stretched, "
            f"none discarded): backward error {fd.max_backward_error:.2e} (stable: <= {fd.bound:.2e}, "
            f"cond(H) {fd.worst_condition:.3g} there), relative error {fd.max_rel_error:.2e} — "
            + ("stable" if fd.passed else "NOT backward stable")
        )


def cmd_firmware(args: argparse.Namespace) -> int:
    import json

    from underact.verify.compiled.firmware import firmware

    model = derive_args(args)
    ok = True
    for precision in ["float", "double"] if args.precision == "both" else [args.precision]:
        out = Path(args.out) / precision if args.precision == "both" else Path(args.out)
        laws = chosen_laws(model, args)
        asked = laws[0].name if (args.controller or args.set_point) else None  # None: firmware's default choice
        progress = TerminalProgress(f"firmware {model.name} [{precision}]")
        r = firmware(
            model, out, asked, precision, args.board, loop_offset=args.loop_offset, laws=laws, progress=progress
        )
        progress.done()
        ok &= r.passed
        print(f"{model.name} {r.controller} [{precision}] on {r.board} (QEMU):")
        print(
            f"  text_bytes {r.text_bytes}  data_bytes {r.data_bytes}  bss_bytes {r.bss_bytes}  "
            f"(controller + dynamics objects); image {r.image}"
        )
        print(f"  stack_bytes painted {r.stack_bytes.painted}, -fstack-usage chain {r.stack_bytes.stack_usage_su}")
        print(
            f"  instructions_per_step {r.instructions_per_step}  forward_dynamics {r.forward_dynamics_instructions} "
            f"instructions per call  soft_double {r.soft_double}"
        )
        loop = r.closed_loop
        print(
            f"  max_rel_error {r.max_rel_error:.3g} (vectors vs host double reference); "
            f"closed loop {loop.seconds:g} s: max angle difference {loop.max_angle_difference_rad:.3g} rad "
            f"(tolerance {loop.tolerance_rad:g}), max velocity difference {loop.max_velocity_difference:.3g} "
            f"rad/s (tolerance {loop.velocity_tolerance:g})"
        )
        print(f"  passed {r.passed}  (report: {out / 'report.json'})")
        if args.json:
            print(json.dumps(r.as_dict(), indent=2))
    return 0 if ok else 1


def cmd_bench(args: argparse.Namespace) -> int:
    from underact.verify.bench import bench_derive

    if args.what == "derive":
        return bench_derive(max_links=args.max_links, cap=args.cap, min_links=args.min_links)
    if args.what == "verify":
        from underact.verify.bench import bench_verify

        return bench_verify()
    if args.what == "codegen":
        from underact.verify.bench import bench_codegen

        return bench_codegen()
    if args.what == "campaign":
        from underact.verify.bench import bench_campaign

        return bench_campaign()
    if args.what == "pipeline":
        from underact.verify.pipeline_bench import bench_pipeline

        if not args.model or len(args.model) != 1:
            raise UnderactError("bench pipeline takes one --model FILE (with its --passive and --lock options)")
        extra = ["--passive", ",".join(args.passive)] if args.passive else []
        for item in args.lock or ():
            extra += ["--lock", item]
        return bench_pipeline([args.model[0], *extra], near=args.near)
    if args.what == "dynamics":
        from underact.verify.dynamics_bench import BenchModel, bench_dynamics

        models = [BenchModel("pendubot")] + [BenchModel(f"nlink{k}", links=k) for k in args.links]
        models += [BenchModel(path, tuple(args.passive or ())) for path in args.model]
        return bench_dynamics(models, iters=args.iters)
    raise UnderactError(f"unknown benchmark {args.what!r}")  # argparse's choices keep this unreachable


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="underact", description=__doc__)
    parser.add_argument("--version", action="version", version=f"underact {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="on an error, show the Python traceback too (for bug reports)"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_derive_commands(sub)

    p = sub.add_parser(
        "verify",
        help="certify the properties control proofs assume",
        description=(
            "Check symmetry and positive definiteness of H (with certified eigenvalue bounds), skew-symmetry of H' − "
            "2C, energy balance, "
            "the regressor, underactuation, the AVSC's uncertainty bounds, set points, controllability and the "
            "sliding-mode law's δ*, σ*. "
            "Exits 1 if a required property fails."
        ),
    )
    add_model_arguments(p)
    p.add_argument(
        "--json",
        action="store_true",
        help='print {"model", "checks": [{"name", "status", "method", "detail", "seconds"}]}',
    )
    p.add_argument(
        "--set-point",
        metavar="Q=V,…",
        help="a set point to check, e.g. theta1=0.785398,theta2=0 (default: the model's named set points)",
    )
    p.add_argument(
        "--k1",
        type=real(0, 1e6, open_low=True),
        help="sliding-surface gain of the actuated joints (default: the model's AVSC design, else 1)",
    )
    p.add_argument("--k2", type=real(0, 1e6, open_low=True), help="sliding-surface gain of the passive joints")
    p.add_argument("--coriolis", metavar="FILE", help='check a user-supplied C instead: JSON {"C": [["expr", …], …]}')
    p.add_argument(
        "--bounds",
        metavar="FILE",
        help='bounding functions: JSON {"W1": ["expr", …], "W2": [...]} in <q>_dot and e_<q>',
    )
    p.add_argument(
        "--param-box",
        type=real(0, 0.99),
        default=0.2,
        help=(
            "relative parameter box for the uncertainty bounds, and for the sliding-mode certificate where the "
            "model's design states none (default 0.2 = ±20 %%)"
        ),
    )
    p.add_argument("--samples", type=SAMPLES, default=100_000, help="random states used to try to break the bounds")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--only", help="comma-separated check names to run")
    p.set_defaults(func=cmd_verify)

    p = sub.add_parser(
        "simulate",
        help="run a closed-loop scenario and judge the paper's claims",
        description=(
            "Simulate a scenario (built-in: paper-pendubot, paper-furuta, furuta-swingup-lqr; or a TOML file) to "
            "convergence, "
            "write trajectory.csv, PNG plots and verdicts.json."
        ),
    )
    p.add_argument(
        "scenario",
        metavar="SCENARIO|MODEL",
        help="built-in scenario name or scenario .toml; or a model (built-in name, model .toml, .urdf): its "
        "controller run from a small offset off the set point",
    )
    p.add_argument("--out", metavar="DIR", help="output folder")
    add_controller_arguments(p)
    p.add_argument(
        "--offset", type=real(-10, 10), default=0.01, metavar="RAD", help="MODEL: start this far off the set point"
    )
    p.add_argument(
        "--t-final",
        type=real(0, MAX_T_FINAL, open_low=True),
        default=5.0,
        metavar="S",
        help="MODEL: simulated time [s]",
    )
    p.add_argument("--links", type=LINKS, help="MODEL nlink: number of links (2…10)")
    p.add_argument("--passive", help="MODEL: passive joints (nlink: numbers; a URDF: joint names)")
    add_lock_argument(p)
    add_parameter_set_argument(p)
    add_closed_form_limit_argument(p)
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="derive again instead of reading the on-disk cache (the entry is refreshed)",
    )
    p.add_argument(
        "--sample",
        type=integer(0, 999_999),
        metavar="K",
        help="SCENARIO with a [campaign]: replay its sample K in the numpy loop (see underact campaign)",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "campaign",
        help="judge a controller over a Monte Carlo campaign of the generated C closed loop (Dask)",
        description=(
            "Run a scenario's [campaign]: every sample perturbs the plant's parameters, the initial state, the sensor "
            "(noise, quantization, filtered velocities) and the timing (sample rate, delay) and runs the generated "
            "controller and plant in C. Samples run on a Dask LocalCluster (one worker per core) or on --scheduler. "
            "Writes campaign.json (per sample and totals: success rate with a 95 %% Wilson interval), plots and "
            "report.html."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or scenario .toml with a [campaign]")
    p.add_argument("--samples", type=integer(1, 1_000_000), help="override the campaign's number of samples")
    p.add_argument("--out", metavar="DIR", help="output folder (default campaign-<name>)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser(
        "tune",
        help="choose a hybrid controller's swing-up and catch settings by campaigns",
        description=(
            "Search a hybrid scenario's swing-up gains (k_energy, kp, kd), energy offset, catch factor and "
            "hysteresis: a seeded Latin hypercube of candidates around the scenario's settings runs --samples "
            "campaign samples each on a tuning seed, the best --keep run three times as many on another, and the "
            "winner and the original settings then run the scenario's own campaign side by side. Writes the tuned "
            "scenario (TOML, the figures in its header) and the search (JSON)."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or scenario .toml (hybrid controller)")
    p.add_argument("--candidates", type=integer(1, 1000), default=16, help="candidates besides the scenario's own")
    p.add_argument("--samples", type=integer(1, 100_000), default=100, help="campaign samples per candidate")
    p.add_argument("--keep", type=integer(1, 100), default=4, help="finalists re-run on a second tuning seed")
    p.add_argument(
        "--validate-samples", type=integer(1, 1_000_000), help="samples of the validation (default: the campaign's)"
    )
    p.add_argument(
        "--tuning-seed",
        type=integer(0, 2**31),
        help="seed of the first stage, the next one for the second (default: the campaign's seed + 1000 and + 2000, "
        "or for a file tune wrote, the seeds after its own)",
    )
    p.add_argument("--out", metavar="FILE", help="the tuned scenario (default <scenario>-tuned.toml; .json beside)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser(
        "generate",
        help="generate C (CasADi kernels + firmware API) for a model",
        description=(
            "Generate C for a model's dynamics and controllers: CasADi kernels, a firmware API (state struct, init, "
            "step with "
            "saturation and a NaN guard), parameter header, CMakeLists.txt, Makefile and manifest. Written atomically."
        ),
    )
    p.add_argument("model", nargs="?", help="built-in model name or model file (.toml or .urdf)")
    p.add_argument("--all", action="store_true", help="every built-in model, each into OUT/<model>")
    p.add_argument("--out", metavar="DIR", help="output folder (default generated/<model>)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace OUT even if it holds files no previous generate wrote (they are deleted)",
    )
    p.add_argument(
        "--precision",
        choices=["double", "float"],
        default="double",
        help="casadi_real of the generated files (either builds both ways; see the Makefile)",
    )
    p.add_argument(
        "--symbolic-parameters",
        action="store_true",
        help="keep parameters as an input vector p instead of folding nominal values in",
    )
    p.add_argument("--links", type=LINKS, help="nlink: number of links (2…10)")
    p.add_argument("--passive", help="passive joints: nlink: numbers, e.g. 2,3; a URDF file: joint names, e.g. elbow")
    add_lock_argument(p)
    add_parameter_set_argument(p)
    add_closed_form_limit_argument(p)
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="derive again instead of reading the on-disk cache (the entry is refreshed)",
    )
    add_controller_arguments(p)
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser(
        "validate",
        help="compile the generated C and compare it with the independent numpy reference",
        description=(
            "Generate, compile with gcc -std=c99 -Wall -Wextra -Werror -pedantic (float: + -Wdouble-promotion "
            "-Wfloat-conversion), "
            "call every function on seeded random inputs and compare with RNEA / the paper's closed forms / the "
            "paper's control laws. With --folder DIR: compile that generated folder's own C as it is and judge it "
            "(its model and controllers rebuilt from its manifest, or MODEL and --controller)."
        ),
    )
    add_model_arguments(p, optional=True)
    add_controller_arguments(p)
    p.add_argument(
        "--folder",
        metavar="DIR",
        help="judge this generated folder's C (nothing is written into it) instead of generating afresh",
    )
    p.add_argument("--precision", choices=["double", "float", "both"], default="both")
    p.add_argument(
        "--samples",
        type=SAMPLES,
        help="seeded states per function (default: 100 000 for n ≤ 2, fewer as n³ grows: 6 944 for six joints, "
        "4 373 for seven; at least 2 000)",
    )
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser(
        "firmware",
        help="cross-compile the controller for Cortex-M4F and run it under QEMU",
        description=(
            "Cross-compile the generated controller and dynamics with arm-none-eabi-gcc (Cortex-M4F, hard float), run "
            "a test image on "
            "qemu-system-arm with semihosting: reference vectors, a closed loop, stack and instruction counts; writes "
            "DIR/report.json."
        ),
    )
    add_model_arguments(p)
    add_controller_arguments(p)
    p.add_argument("--precision", choices=["float", "double", "both"], default="float")
    p.add_argument("--board", default="mps2-an386", choices=["mps2-an386"])
    p.add_argument(
        "--loop-offset",
        type=real(-10, 10),
        metavar="RAD",
        help="start the 2 s closed loop this far from the set point (default 0.05; an AVSC: from rest)",
    )
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_firmware)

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
    p.set_defaults(func=cmd_build)

    p = sub.add_parser(
        "bench",
        help="run a benchmark and print its figures",
        description="Benchmarks printing figures measured side by side.",
    )
    p.add_argument(
        "what",
        choices=["derive", "verify", "codegen", "campaign", "dynamics", "pipeline"],
        help=(
            "derive: planar chains N = 2…10 against sympy.physics.mechanics; verify: time of every check per model; "
            "codegen: ns per call of the generated C vs the numpy reference; campaign: 1000 samples × 10 s of the "
            "generated closed loop on Dask vs the numpy loop; dynamics: generated FD, ID, H vs Pinocchio's ABA, RNEA, "
            "CRBA (the bench extra) on the Pendubot, planar chains and the models given with --model; pipeline: every "
            "command a new user runs (derive, setpoint, verify, generate, validate, firmware) on one --model, each "
            "one's seconds and peak memory against the targets (60 s, 4 GiB)"
        ),
    )
    p.add_argument(
        "--links",
        type=LINK_LIST,
        default=[2, 4, 6, 8, 10],
        help="dynamics: planar chain sizes, comma-separated (default 2,4,6,8,10)",
    )
    p.add_argument(
        "--model", action="append", default=[], metavar="FILE", help="dynamics: also a model file (URDF or TOML)"
    )
    p.add_argument("--passive", action="append", metavar="JOINT", help="dynamics: a passive joint of a URDF --model")
    add_lock_argument(p)
    p.add_argument("--near", metavar="Q", help="pipeline: the pose `setpoint --near` starts from (default: zero)")
    p.add_argument("--iters", type=integer(1000, 100_000_000), default=200_000, help="dynamics: calls per measurement")
    p.add_argument("--min-links", type=LINKS, default=2)
    p.add_argument("--max-links", type=LINKS, default=10)
    p.add_argument(
        "--cap", type=real(0, 86400, open_low=True), default=120.0, help="time cap per sympy.physics.mechanics run [s]"
    )
    p.set_defaults(func=cmd_bench)
    return parser


MEMORY_LIMIT_GIB = 8.0  # address space of a command (and the compilers it runs); UNDERACT_MEMORY_GIB overrides


def limit_memory() -> None:
    """Cap the address space so that an input that slipped past the limits ends in MemoryError, not a swapping
    machine. Only lowers an unlimited soft limit; UNDERACT_MEMORY_GIB=0 leaves it alone."""
    import os
    import resource

    gib = float(os.environ.get("UNDERACT_MEMORY_GIB", MEMORY_LIMIT_GIB))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if gib > 0 and soft == resource.RLIM_INFINITY:
        cap = int(gib * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY else min(cap, hard), hard))


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; exit 0 (done), 1 (a check or claim failed), 2 (a usage or input error, one line),
    3 (a defect of underact: one line, the traceback with --debug), 130 (interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    limit_memory()
    try:
        return int(args.func(args))
    except UnderactError as err:
        if args.debug:
            traceback.print_exc()
        print(f"underact: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("underact: interrupted", file=sys.stderr)
        return 130
    except (MemoryError, RecursionError) as err:
        if args.debug:
            traceback.print_exc()
        print(
            f"underact: error: the input needs more {'memory' if isinstance(err, MemoryError) else 'recursion'} than "
            "underact allows; simplify it (see the README's limits), or rerun with --debug and report it",
            file=sys.stderr,
        )
        return 3
    except Exception as err:
        if args.debug:
            raise
        print(
            f"underact: internal error: {type(err).__name__}: {str(err)[:300]} — a defect of underact, not of your "
            "input; rerun with --debug for the traceback and report it",
            file=sys.stderr,
        )
        return 3


def run() -> None:
    sys.exit(main())


if __name__ == "__main__":
    run()
