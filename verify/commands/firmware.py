"""``underact firmware``: cross-compile the controller for the Cortex-M4F and run it under QEMU."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from underact.derive.cli import (
    add_model_arguments,
    derive_args,
)
from underact.derive.cliargs import examples, real
from underact.derive.progress import TerminalProgress
from underact.verify.commands.common import SubParsers, add_controller_arguments, chosen_laws, default_out, out_help


def register(sub: SubParsers) -> None:
    """Add ``underact firmware`` and its options to the command line."""
    p = sub.add_parser(
        "firmware",
        epilog=examples(
            "underact firmware pendubot-vertical --controller lqr --set-point upright --out pendubot_fw",
            "underact firmware my_robot.toml --precision both --out my_robot_fw",
        ),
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
    p.add_argument(
        "--precision",
        choices=["float", "double", "both"],
        default="float",
        help="the image's arithmetic: float (the M4F's FPU; default), double (software routines) or both",
    )
    p.add_argument(
        "--board", default="mps2-an386", choices=["mps2-an386"], help="the QEMU machine the image runs on (Cortex-M4F)"
    )
    p.add_argument(
        "--loop-offset",
        type=real(-10, 10),
        metavar="RAD",
        help="start the 2 s closed loop this far from the set point (default 0.05; an AVSC: from rest)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help=out_help("firmware-<model>", "results folder: the sources, the image, report.json"),
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from underact.verify.compiled.firmware import firmware

    model = derive_args(args)
    ok = True
    base = Path(args.out) if args.out else default_out("firmware", model.name)
    for precision in ["float", "double"] if args.precision == "both" else [args.precision]:
        out = base / precision if args.precision == "both" else base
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
        host = r.controller_host_float_rel_error
        print(
            f"  controller vectors {r.controller_max_rel_error:.3g} (tolerance {r.controller_tolerance:.3g}"
            + (f": the same C in float on the host is off by {host:.3g}" if host is not None else "")
            + f"); forward dynamics vectors {r.forward_dynamics_max_rel_error:.3g}"
        )
        print(f"  passed {r.passed}  (report: {out / 'report.json'})")
        if args.json:
            print(json.dumps(r.as_dict(), indent=2))
    return 0 if ok else 1
