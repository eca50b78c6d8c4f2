"""What several commands share: the controller options and the laws they select."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import TYPE_CHECKING

from underact.derive.controllers.request import KINDS
from underact.derive.errors import UnderactError
from underact.derive.model import Model

SubParsers = argparse._SubParsersAction  # type: ignore[type-arg]
"""The ``underact`` parser's subcommand collection each command module registers on."""

if TYPE_CHECKING:
    from underact.derive.controllers.law import ControllerLaw
    from underact.derive.model import DerivedModel


def default_out(command: str, name: str, suffix: str = "") -> Path:
    """``<command>-<name><suffix>`` in the current folder (the name's characters outside [A-Za-z0-9._-] as _).

    The one rule of every command that writes files (generate, firmware, campaign, design, tune): ``--out``
    names the folder (or file), else this; ``simulate`` and ``build`` write only when given ``--out``."""
    return Path(f"{command}-{re.sub(r'[^A-Za-z0-9._-]+', '_', name)}{suffix}")


def out_help(pattern: str, kind: str = "output folder") -> str:
    """The ``--out`` help text of a command that writes, stating the rule: ``pattern`` is its default name
    (:func:`default_out`), e.g. 'generate-<model>'."""
    return f"{kind} (default: ./{pattern} in the current folder)"


def add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """--controller and --set-point, the same on generate, validate, firmware and simulate."""
    p.add_argument(
        "--controller",
        metavar="NAME",
        help="a controller the model's profile emits (e.g. avsc_bl, lqr_hanging) or any of "
        f"{', '.join(KINDS)} (default: the profile's)",
    )
    p.add_argument(
        "--setting",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a key of the controller family's table, as a model file's [controllers.NAME] writes it (repeat: "
        "--setting r_weight=10 --setting gains.k_s=2 --setting q_weights=[10,10,1,1]); values are TOML values",
    )
    p.add_argument(
        "--set-point",
        metavar="NAME|q1=…,q2=…",
        help="a named set point of the model, or every coordinate's value (numbers or expressions: pi/2-0.3)",
    )


def chosen_laws(model: Model, args: argparse.Namespace) -> list[ControllerLaw]:
    """The controllers a command emits: the request's (or the profile's), each AVSC's bounding basis certified."""
    from underact.derive.controllers.request import parse_settings, requested_laws, settings_request
    from underact.verify.properties.bounds import certify_avsc

    settings = parse_settings(getattr(args, "setting", None) or [])
    laws = requested_laws(model, settings_request(args.controller, args.set_point, settings))
    for law in laws:
        certify_avsc(law)
    return laws


def default_law(model: DerivedModel) -> ControllerLaw:
    """What ``simulate MODEL`` runs without --controller: the profile's first LQR, else its first controller."""
    from underact.derive.controllers.law import ControllerFamily

    laws = chosen_laws(model, argparse.Namespace(controller=None, set_point=None, setting=[]))
    if not laws:
        raise UnderactError(
            f"model {model.name} carries no controller: give --controller lqr --set-point NAME|q1=…, or a named set "
            "point that is a stabilizable equilibrium"
        )
    return next((law for law in laws if law.family is ControllerFamily.LQR), laws[0])


def report_source(scenario: str) -> str:
    """The scenario's source as load_scenario names it (a file path, or "scenario NAME")."""
    from underact.verify.closedloop.scenario import load_scenario

    return load_scenario(scenario)[1]


def scheduler_argument(text: str) -> str:
    """argparse type of ``--scheduler``: a Dask scheduler's tcp:// address, checked before anything runs."""
    from underact.derive.errors import ModelError
    from underact.verify.campaign.address import scheduler_address

    try:
        return scheduler_address(text)
    except ModelError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not a Dask scheduler address (fix: {err.hint})") from None


SCHEDULER_HELP = "a running Dask scheduler, tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786; default: a LocalCluster)"
