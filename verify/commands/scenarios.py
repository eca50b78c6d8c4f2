"""``underact scenarios``: the built-in scenarios, what each runs and the command that runs it."""

from __future__ import annotations

import argparse
import json

from underact.derive.cli import table
from underact.derive.cliargs import examples
from underact.verify.commands.common import SubParsers


def register(sub: SubParsers) -> None:
    """Add ``underact scenarios`` to the command line."""
    p = sub.add_parser(
        "scenarios",
        epilog=examples("underact scenarios", "underact scenarios --json"),
        help="list the built-in scenarios (simulations with claims, and campaigns)",
        description=(
            "List the built-in scenarios: the paper's figures and the swing-up (simulations whose claims "
            "`underact simulate NAME` measures) and the Monte Carlo campaigns (`underact campaign NAME`). "
            "Example: underact scenarios --json"
        ),
    )
    p.add_argument("--json", action="store_true", help="print them as JSON (name, kind, model, controller, …)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """:func:`underact.verify.closedloop.scenario.scenario_infos` as a table or JSON."""
    from underact.verify.closedloop.scenario import scenario_infos

    infos = scenario_infos()
    if args.json:
        rows = [{**info.__dict__, "kind": info.kind.value, "command": info.command()} for info in infos]
        print(json.dumps(rows, indent=2))
        return 0
    print(
        table(
            [
                {"scenario": i.name, "kind": i.kind.value, "model": i.model, "controller": i.controller,
                 "description": i.description, "run with": i.command()}
                for i in infos
            ]
        )
    )  # fmt: skip
    return 0
