"""``underact validate``: compile generated C strictly and compare it with the independent numpy reference."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from underact.derive.cli import (
    add_model_arguments,
    derive_args,
    table,
)
from underact.derive.cliargs import SAMPLES, SEED, examples
from underact.derive.errors import UnderactError
from underact.derive.progress import TerminalProgress
from underact.verify.commands.common import SubParsers, add_controller_arguments, chosen_laws

if TYPE_CHECKING:
    from underact.verify.compiled.validate import ValidationReport


def register(sub: SubParsers) -> None:
    """Add ``underact validate`` and its options to the command line."""
    p = sub.add_parser(
        "validate",
        epilog=examples(
            "underact validate furuta --precision both",
            "underact validate --folder pendubot_c",
            "underact validate my_robot.toml --samples 2000",
        ),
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
    p.add_argument(
        "--precision",
        choices=["double", "float", "both"],
        default="both",
        help="which build of the C to judge (default both)",
    )
    p.add_argument(
        "--samples",
        type=SAMPLES,
        help="seeded states per function (default: 100 000 for n ≤ 2, fewer as n³ grows: 6 944 for six joints, "
        "4 373 for seven; at least 2 000)",
    )
    p.add_argument("--seed", type=SEED, default=0, help="seed of the sampled inputs (default 0)")
    p.add_argument("--json", action="store_true", help="print the reports as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from underact.verify.compiled.folder import open_folder, validate_folder
    from underact.verify.compiled.validate import validate

    if args.folder is None and args.model is None:
        raise UnderactError("give a MODEL, or --folder DIR (a folder underact generate wrote)")
    model = derive_args(args) if args.model is not None else None
    # with --folder, the folder's manifest says which laws it carries unless --controller / --set-point do
    asked = args.folder is None or args.controller is not None or args.set_point is not None
    laws = chosen_laws(model, args) if model is not None and asked else None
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
