"""``underact design``: a controller for any model, tuned on a rig, accepted on fresh seeds, emitted as C."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from underact.derive.cli import add_model_options, derive_args
from underact.derive.cliargs import examples, integer, real
from underact.derive.errors import ModelError
from underact.verify.commands.common import SubParsers, default_out, out_help


def register(sub: SubParsers) -> None:
    """Add ``underact design`` and its options to the command line."""
    p = sub.add_parser(
        "design",
        epilog=examples(
            "underact design my_robot.toml --set-point upright --u-max 0.5 --out my_design",
            "underact design acrobot.urdf --passive shoulder --set-point shoulder=pi,elbow=0 --rig my_rig.toml",
        ),
        help="design, tune and accept a controller for a model's set point, and write its C",
        description=(
            "Decide whether the set point can be held (controllability, holding torque), choose the family (the "
            "discrete LQR with an observer when the rest state is inside its saturation-free level set, else the "
            "hybrid swing-up, catch and balance), tune it by campaigns on the rig (default: the typical rig — "
            "±20 % masses and inertias, ±10 % lengths, 8192-count encoders, 1 kHz, one sample of delay, Coulomb "
            "friction 1 % of the torque limit on the actuated joints, 1 % of the peak gravity torque on the passive "
            "bearings; up to --rounds rounds), accept it on a fresh seed, check it at twice the Coulomb friction, "
            "and write the scenario, the search, the generated C, the firmware check and the campaign report to "
            "--out."
        ),
    )
    p.add_argument("model", help="built-in model name or model file (.toml or .urdf)")
    p.add_argument(
        "--set-point",
        required=True,
        metavar="NAME",
        help="a named set point of the model, or every coordinate's value (a URDF names none): shoulder=pi,elbow=0",
    )
    p.add_argument("--u-max", type=real(0, 1e6, open_low=True), help="the actuator's torque limit [N·m or N]")
    p.add_argument("--rig", metavar="RIG.toml", help="a file with the rig's [campaign] table (default: typical)")
    p.add_argument("--out", metavar="DIR", help=out_help("design-<model>"))
    p.add_argument("--candidates", type=integer(1, 1000), default=12, help="tuning candidates (default 12)")
    p.add_argument("--samples", type=integer(10, 100_000), default=100, help="samples per tuning candidate")
    p.add_argument(
        "--acceptance-samples", type=integer(10, 1_000_000), default=1000, help="acceptance campaign (default 1000)"
    )
    p.add_argument(
        "--rounds",
        type=integer(1, 20),
        default=3,
        help="tuning rounds at most, each from the last winner on fresh seeds, until one reaches 99.5 %% (default 3)",
    )
    p.add_argument(
        "--margins",
        action="store_true",
        help="also bisect the accepted design's robustness margins on its rig (each uncertain quantity's largest "
        "range at 99 %%; in the campaign report and design.json)",
    )
    p.add_argument(
        "--margin-samples", type=integer(10, 100_000), default=200, help="samples per margin campaign (default 200)"
    )
    add_model_options(p)
    p.set_defaults(func=run)


def _rig(path: str | None) -> dict[str, Any] | None:
    """The [campaign] table of a rig file (ModelError naming the file otherwise)."""
    if path is None:
        return None
    from underact.derive.datafile import read_toml

    data = read_toml(Path(path), "rig")
    table = data.get("campaign")
    if not isinstance(table, dict):
        raise ModelError(
            "a rig file holds a [campaign] table",
            source=path,
            field="campaign",
            hint="docs/campaigns.md describes the table",
        )
    return table


def _model_source(args: argparse.Namespace, out: Path) -> str:
    """What the design's scenario names the model by: the built-in name, the model file's absolute path, or a
    URDF wrapper (kind = "urdf") written to ``out`` for a URDF — its links' masses, COMs and inertias made
    parameters (``symbolic = ["*"]``) so that the rig can spread them — with --passive and --lock, or for a user's
    URDF wrapper without ``symbolic`` (the user's file is read, never changed)."""
    from underact.derive.models import is_model_file

    if not is_model_file(args.model):
        if args.links is not None or args.passive:
            raise ModelError(
                "a design's scenario names a built-in without options",
                field="--links/--passive",
                hint="write the model as a file (underact models lists the built-ins)",
            )
        return str(args.model)
    path = Path(args.model).resolve()
    if path.suffix != ".urdf":
        if args.passive or args.lock:
            raise ModelError("--passive and --lock apply to URDF files", field="--passive", value=args.passive)
        wrapper = _urdf_wrapper(path)
        if wrapper is None:
            return str(path)
    else:
        wrapper = {"name": path.stem, "kind": "urdf", "file": str(path)}
        if args.passive:
            wrapper["passive"] = [p.strip() for p in args.passive.split(",") if p.strip()]
        if args.lock:
            wrapper["lock"] = {k: float(v) for k, v in (item.split("=", 1) for item in args.lock)}
    import tomli_w

    from underact.derive.cache import write_atomic
    from underact.verify.design_run import HEADER, refuse_foreign

    wrapper["symbolic"] = ["*"]
    target = out / f"{path.stem}.model.toml"
    refuse_foreign(target)
    header = f"{HEADER} — the URDF with its passive joints, its links' inertias as parameters\n"
    write_atomic(target, (header + tomli_w.dumps(wrapper)).encode())
    return str(target)


def _urdf_wrapper(path: Path) -> dict[str, Any] | None:
    """A user's URDF wrapper without ``symbolic``, its file path made absolute (None: not such a file)."""
    import tomllib

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None  # derive_args already loaded it: a file it could read; anything else stays as it is
    if data.get("kind") != "urdf" or "symbolic" in data or not isinstance(data.get("file"), str):
        return None
    return {**data, "file": str((path.parent / data["file"]).resolve())}


def run(args: argparse.Namespace) -> int:
    from underact.derive.outdir import results_folder
    from underact.verify.design import design

    model = derive_args(args)
    out = results_folder(Path(args.out) if args.out else default_out("design", model.name))
    source = _model_source(args, out)
    if source != str(args.model) and source.endswith(".model.toml"):  # the wrapper's model: inertias as parameters
        from underact.verify.api import load

        model = load(source)
    from underact.derive.controllers.request import parse_set_point

    # a named set point, or the coordinates' values (a URDF names none): shoulder=3.14159,elbow=0
    set_point = parse_set_point(args.set_point, model) if "=" in args.set_point else args.set_point
    from underact.verify.campaign.run import start_local_cluster

    start_local_cluster()  # its workers start while the design derives and compiles
    report = design(
        model,
        set_point,
        out,
        model_source=source,
        u_max=args.u_max,
        rig=_rig(args.rig),
        candidates=args.candidates,
        samples=args.samples,
        acceptance_samples=args.acceptance_samples,
        rounds=args.rounds,
        margin_samples=args.margin_samples if args.margins else 0,
        say=lambda text: print(text, flush=True),
    )
    print(f"design {model.name} at {args.set_point}: {report.verdict}")
    if report.files:
        print("wrote " + ", ".join(report.files))
    sys.stdout.flush()
    return 0 if report.feasibility.reason is None else 1
