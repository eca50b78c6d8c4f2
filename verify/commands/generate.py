"""``underact generate``: write the C folder (CasADi kernels, controllers, firmware API) of a model."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from underact.derive.cli import (
    add_model_options,
    derive_args,
)
from underact.derive.cliargs import examples
from underact.derive.errors import UnderactError
from underact.derive.models import BUILTINS
from underact.derive.progress import TerminalProgress
from underact.verify.commands.common import SubParsers, add_controller_arguments, chosen_laws, default_out, out_help


def register(sub: SubParsers) -> None:
    """Add ``underact generate`` and its options to the command line."""
    p = sub.add_parser(
        "generate",
        epilog=examples(
            "underact generate pendubot-vertical --controller lqr --set-point upright --out pendubot_c",
            "underact generate my_robot.toml --precision float --out my_robot_c",
            "underact generate --all --out generated",
        ),
        help="generate C (CasADi kernels + firmware API) for a model",
        description=(
            "Generate C for a model's dynamics and controllers: CasADi kernels, a firmware API (state struct, init, "
            "step with "
            "saturation and a NaN guard), parameter header, CMakeLists.txt, Makefile and manifest. Written atomically."
        ),
    )
    p.add_argument("model", nargs="?", help="built-in model name or model file (.toml or .urdf)")
    p.add_argument("--all", action="store_true", help="every built-in model, each into OUT/<model>")
    p.add_argument(
        "--out", metavar="DIR", help=out_help("generate-<model>") + "; with --all: DIR/<model> (default generate-all)"
    )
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
    add_model_options(p)
    add_controller_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from underact.derive.codegen.functions import c_name
    from underact.derive.codegen.generate import generate

    names = list(BUILTINS) if args.all else [args.model]
    if not names or names == [None]:
        raise UnderactError("give a MODEL or --all")
    for name in names:
        model = derive_args(args, name)
        if args.all:
            out = Path(args.out or "generate-all") / c_name(model.name)
        else:
            out = Path(args.out) if args.out else default_out("generate", model.name)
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
    if args.out:
        parts += ["--out", shlex.quote(args.out)]
    return " ".join(parts)
