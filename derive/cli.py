"""The derive-only commands of ``underact`` (``models``, ``derive``, ``setpoint``) and the helpers every command shares.

:mod:`underact.verify.cli` composes these with the commands that verify, generate and
validate; ``derive`` never imports ``verify``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from underact.derive.cache import load_model, write_atomic
from underact.derive.cliargs import LINKS, examples, real
from underact.derive.errors import ModelError
from underact.derive.model import Model, RecursiveModel
from underact.derive.models import BUILTINS, load, summary
from underact.derive.origin import ModelOrigin
from underact.derive.output import to_json, to_latex, to_text
from underact.derive.progress import TerminalProgress
from underact.derive.resolve import resolve
from underact.derive.setpoint import Hold, nearest_admissible
from underact.derive.spec import ModelSpec


def parse_passive(text: str | None) -> list[str] | None:
    """``--passive 2,3`` -> ["2", "3"] (nlink: joint numbers; a URDF: joint names)."""
    if text is None:
        return None
    if text.strip().lower() == "none":  # said explicitly: no passive joint (a fully actuated URDF)
        return []
    return [x.strip() for x in text.split(",") if x.strip()]


def parse_lock(items: Sequence[str] | None) -> dict[str, float] | None:
    """``--lock J=0.02 --lock K=0`` (or ``--lock J=0.02,K=0``) -> {"J": 0.02, "K": 0.0}; a bad item: a ModelError."""
    if not items:
        return None
    out: dict[str, float] = {}
    for item in (part.strip() for text in items for part in text.split(",")):
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name.strip() or not math.isfinite(number):
            raise ModelError(
                "expected JOINT=VALUE (a finite position in rad or m)",
                field="--lock",
                value=item,
                hint="e.g. --lock panda_finger_joint1=0.02",
            )
        out[name.strip()] = number
    return out


def model_spec(
    source: str, links: int | None = None, passive: str | None = None, lock: Sequence[str] | None = None
) -> ModelSpec:
    """The spec of a built-in model or a model file, with the nlink and URDF options of the command line."""
    return load(source, links, parse_passive(passive), parse_lock(lock))


CLOSED_FORM_LIMIT = 60.0  # [s] the command line's default: a closed form estimated to take longer is refused


def derive_spec(spec: ModelSpec, *, use_cache: bool = True, time_limit: float | None = CLOSED_FORM_LIMIT) -> Model:
    """Derive (or read from the cache) with a progress line on a terminal; a chain whose closed form is
    estimated to take more than ``time_limit`` seconds (None: no limit) is not expanded: its
    :class:`RecursiveModel` is returned, and a note on stderr says so."""
    res = resolve(spec)
    progress = TerminalProgress(f"deriving {res.name}")
    model = load_model(res, use_cache=use_cache, time_limit=time_limit, progress=progress)
    progress.done()
    if isinstance(model, RecursiveModel):
        print(
            f"underact: note: model {res.name}: {model.closed_form_cost}; using its recursive model (CRBA, RNEA, ABA "
            "traced in CasADi). --closed-form-limit SECONDS derives the closed form instead",
            file=sys.stderr,
        )
    return model


def derive_args(args: argparse.Namespace, source: str | None = None) -> Model:
    """The model a command's MODEL (or ``source``), --links, --passive, --parameter-set and --no-cache name."""
    text = source if source is not None else args.model
    lock = getattr(args, "lock", None)
    model = derive_spec(
        model_spec(text, args.links, args.passive, lock),
        use_cache=not args.no_cache,
        time_limit=getattr(args, "closed_form_limit", CLOSED_FORM_LIMIT),
    )
    model = replace(model, origin=ModelOrigin.of(text, args.links, parse_passive(args.passive), parse_lock(lock)))
    name = getattr(args, "parameter_set", None)
    return model.with_parameter_set(name) if name is not None else model


def table(rows: Sequence[dict[str, object]]) -> str:
    """Rows of equal keys as an aligned text table."""
    if not rows:
        return "(nothing)"
    cols = list(rows[0])
    width = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols}
    line = "  ".join(c.ljust(width[c]) for c in cols)
    sep = "  ".join("-" * width[c] for c in cols)
    body = ["  ".join(str(r[c]).ljust(width[c]) for c in cols) for r in rows]
    return "\n".join([line, sep, *body])


def add_parameter_set_argument(p: argparse.ArgumentParser) -> None:
    """--parameter-set NAME (read by :func:`derive_args`)."""
    p.add_argument(
        "--parameter-set",
        metavar="NAME",
        help="one of the model's named parameter sets (default: its default set; `underact derive` lists them)",
    )


def add_closed_form_limit_argument(p: argparse.ArgumentParser) -> None:
    """--closed-form-limit SECONDS (read by :func:`derive_args`)."""
    p.add_argument(
        "--closed-form-limit",
        type=real(0, 1e7, open_low=True),
        default=CLOSED_FORM_LIMIT,
        metavar="S",
        help=f"refuse a model whose closed-form derivation is estimated (before it starts) to take longer "
        f"(default: {CLOSED_FORM_LIMIT:g} s; a derived model is cached and costs nothing the next time)",
    )


def add_lock_argument(p: argparse.ArgumentParser) -> None:
    """--lock JOINT=VALUE, repeatable (read by :func:`derive_args`)."""
    p.add_argument(
        "--lock",
        action="append",
        metavar="JOINT=VALUE",
        help="a URDF file: hold a joint at a position [rad or m], e.g. a gripper: --lock panda_finger_joint1=0.02 "
        "(a mimic joint follows its leader; repeat for more joints)",
    )


def add_model_arguments(
    p: argparse.ArgumentParser,
    what: str = "built-in model name or path to a model file (.toml or .urdf)",
    *,
    optional: bool = False,
) -> None:
    """MODEL (optional: may be left out) and :func:`add_model_options`."""
    p.add_argument("model", help=what, nargs="?" if optional else None)
    add_model_options(p)


def add_model_options(p: argparse.ArgumentParser) -> None:
    """--links, --passive, --lock, --parameter-set, --closed-form-limit, --no-cache: how MODEL is loaded."""
    p.add_argument("--links", type=LINKS, help="nlink: number of links (2…10)")
    p.add_argument(
        "--passive",
        help="passive joints: nlink: numbers, e.g. 2,3 (default: the last); a URDF file (required): joint names, "
        "e.g. elbow, or none for a fully actuated arm",
    )
    add_lock_argument(p)
    add_parameter_set_argument(p)
    add_closed_form_limit_argument(p)
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="derive again instead of reading the on-disk cache (the entry is refreshed)",
    )


def cmd_models(args: argparse.Namespace) -> int:
    print(table([{"model": name, "description": summary(name)} for name in BUILTINS]))
    return 0


def cmd_derive(args: argparse.Namespace) -> int:
    model = derive_args(args)
    if args.latex:
        write_atomic(Path(args.latex), to_latex(model).encode())
    print(to_json(model) if args.json else to_text(model))
    return 0


def cmd_setpoint(args: argparse.Namespace) -> int:
    import json

    from underact.derive.controllers.request import parse_set_point

    model = derive_args(args)
    if args.near is not None:
        guess = parse_set_point(args.near, model, "--near")
    elif model.set_points:
        guess = dict(next(iter(model.set_points.values())))
    else:
        guess = {str(q): 0.0 for q in model.coordinates}
    found = nearest_admissible(model, guess, Hold(args.hold))
    if args.json:
        print(json.dumps(found.as_dict(), indent=2))
        return 0
    actuated = {str(model.coordinates[i]) for i in model.actuated}
    rows: list[dict[str, object]] = [
        {
            "coordinate": k,
            "joint": "actuated" if k in actuated else "passive",
            "guess": f"{found.guess[k]:.6g}",
            "admissible": f"{v:.10g}",
        }
        for k, v in found.point.items()
    ]
    print(
        f"admissible set point of {model.name} near the guess ({found.hold.value} joints held)"
        if found.hold is Hold.ACTUATED
        else f"admissible set point of {model.name} nearest the guess"
    )
    print(table(rows))
    torque = ", ".join(f"{model.coordinates[i]} {u:.6g}" for i, u in zip(model.actuated, found.holding_torque))
    print(
        f"g2(q*) = {found.residual:.2g} (max |.|); moved {found.moved:.4g} from the guess; "
        f"holding torque u = g1(q*): {torque}"
    )
    print(f"open-loop unstable eigenvalues at (q*, 0): {found.unstable_modes}")
    if found.outside_limits:
        print(f"warning: outside the joint limits: {', '.join(found.outside_limits)}")
    print(f"use: --set-point '{found.set_point_text()}'")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``models`` and ``derive`` on a subcommand parser."""
    p = sub.add_parser(
        "models",
        epilog=examples("underact models"),
        help="list the built-in models",
        description="List the built-in models.",
    )
    p.set_defaults(func=cmd_models)

    p = sub.add_parser(
        "derive",
        epilog=examples(
            "underact derive pendubot",
            "underact derive my_robot.toml --json",
            "underact derive arm.urdf --passive elbow --latex arm.tex",
        ),
        help="derive a model's equations of motion",
        description="Derive H, C, G, B, friction and the regressor of a built-in model or a TOML model file.",
    )
    add_model_arguments(p, "built-in model name (see `underact models`) or path to a model file (.toml or .urdf)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--latex", metavar="FILE", help="also write the equations in LaTeX to FILE")
    p.set_defaults(func=cmd_derive)

    p = sub.add_parser(
        "setpoint",
        epilog=examples(
            "underact setpoint pendubot-vertical",
            "underact setpoint arm.urdf --passive elbow --near shoulder=pi,elbow=0 --json",
        ),
        help="the admissible set point (g2(q) = 0) next to a wanted pose",
        description="Solve g2(q) = 0 (gravity on the passive joints) next to a pose: the set point a balance "
        "controller can hold there, its holding torque, and the --set-point text the other commands take.",
    )
    add_model_arguments(p)
    p.add_argument(
        "--near",
        metavar="Q",
        help="the wanted pose, every coordinate: q1=…,q2=… (numbers or expressions: pi/2-0.3); "
        "default: the model's first named set point, else zero",
    )
    p.add_argument(
        "--hold",
        choices=[h.value for h in Hold],
        default=Hold.ACTUATED.value,
        help="actuated: keep the actuated joints at the pose and solve the passive ones (default); "
        "nearest: the admissible point nearest the pose in every coordinate",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=cmd_setpoint)
