"""``underact simulate``: run a closed-loop scenario, or a model with its controller, and judge the claims."""

from __future__ import annotations

import argparse
from pathlib import Path

from underact.derive.cli import (
    add_model_options,
    derive_args,
)
from underact.derive.cliargs import examples, integer, real
from underact.derive.errors import UnderactError
from underact.derive.model import require_closed_form
from underact.verify.closedloop.schema import MAX_T_FINAL
from underact.verify.commands.common import SubParsers, add_controller_arguments, chosen_laws, default_law


def register(sub: SubParsers) -> None:
    """Add ``underact simulate`` and its options to the command line."""
    p = sub.add_parser(
        "simulate",
        epilog=examples(
            "underact simulate paper-furuta --out furuta_run",
            "underact simulate pendubot-vertical --controller lqr --set-point upright --offset 0.05 --out pv_run",
            "underact simulate furuta-hybrid-campaign --sample 17 --out replay_17",
        ),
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
    p.add_argument(
        "--out", metavar="DIR", help="output folder: trajectory.csv, the plots, verdicts.json (none written without it)"
    )
    add_controller_arguments(p)
    p.add_argument(
        "--offset",
        type=real(-10, 10),
        default=0.01,
        metavar="RAD",
        help="MODEL: start this far off the set point (default 0.01); each passive joint's claim is to settle "
        "inside ±min(0.02, OFFSET / 2) of it",
    )
    p.add_argument(
        "--t-final",
        type=real(0, MAX_T_FINAL, open_low=True),
        default=5.0,
        metavar="S",
        help="MODEL: simulated time [s]",
    )
    add_model_options(p)
    p.add_argument(
        "--sample",
        type=integer(0, 999_999),
        metavar="K",
        help="SCENARIO with a [campaign]: replay its sample K in the numpy loop (see underact campaign)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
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
        _refuse_an_unknown_name(args.scenario)
        model = require_closed_form(derive_args(args, args.scenario), "simulate (its plant is the closed form)")
        law = chosen_laws(model, args)[0] if (args.controller or args.set_point) else default_law(model)
        data = model_scenario(model, args.scenario, law, args.offset, args.t_final)
        run = run_scenario_data(data, "command line", data["name"], out, law=law, model=model)
    if run.files:
        print("wrote " + ", ".join(run.files))
    return 0 if all(v.converged for v in run.verdicts) else 1


def _refuse_an_unknown_name(target: str) -> None:
    """A name that is neither a built-in model, a built-in scenario nor a file: the nearest of either kind."""
    import difflib

    from underact.derive.models import BUILTINS, is_model_file
    from underact.verify.closedloop.scenario import builtin_scenarios

    if target in BUILTINS or is_model_file(target) or Path(target).suffix:
        return  # a model (or a path: the loader says what is wrong with it)
    names = [*BUILTINS, *builtin_scenarios()]
    close = difflib.get_close_matches(target, names, n=1, cutoff=0.6)
    raise UnderactError(
        f"{target!r} is neither a built-in model nor a built-in scenario"
        + (f": did you mean {close[0]}?" if close else "")
        + " (`underact models` and `underact scenarios` list them; a file ends in .toml or .urdf)"
    )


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
        files = write_replay(setup, trace, out, verdict)
        print("wrote " + ", ".join(map(str, files)))
    return 0 if verdict.success else 1
