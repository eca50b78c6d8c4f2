"""``underact verify``: certify the properties control proofs assume (definiteness, skew symmetry, energy
balance, regressor, uncertainty bounds, set points, controllability)."""

from __future__ import annotations

import argparse
import json

from underact.derive.cli import (
    add_model_arguments,
    derive_args,
    table,
)
from underact.derive.cliargs import SAMPLES, SEED, examples, real
from underact.derive.model import require_closed_form
from underact.derive.progress import TerminalProgress
from underact.verify.commands.common import SubParsers


def register(sub: SubParsers) -> None:
    """Add ``underact verify`` and its options to the command line."""
    p = sub.add_parser(
        "verify",
        epilog=examples(
            "underact verify furuta",
            "underact verify my_robot.toml --set-point upright --json",
            "underact verify arm.urdf --passive elbow --only skew_symmetry,energy_balance",
        ),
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
        metavar="NAME|Q=V,…",
        help="a set point to check: one of the model's named set points (upright), or every coordinate's value, "
        "e.g. theta1=0.785398,theta2=0 (default: the model's named set points)",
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
    p.add_argument("--seed", type=SEED, default=0, help="seed of the random states the bounds are tried on (default 0)")
    p.add_argument("--only", help="comma-separated check names to run")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from underact.derive.controllers.request import parse_set_point
    from underact.verify.properties.checks import FAIL, Context, run_checks, select_checks
    from underact.verify.properties.inputs import load_basis, load_coriolis

    only = select_checks(args.only)
    model = derive_args(args)
    ctx = Context(model, k1=args.k1, k2=args.k2, parameter_box=args.param_box, samples=args.samples, seed=args.seed)
    if args.set_point:
        name = args.set_point.strip() if args.set_point.strip() in model.set_points else "given"
        ctx.set_points = {name: parse_set_point(args.set_point, model)}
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
