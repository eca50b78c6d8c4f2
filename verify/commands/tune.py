"""``underact tune``: choose a hybrid controller's swing-up and catch settings by campaigns."""

from __future__ import annotations

import argparse
from pathlib import Path

from underact.derive.cliargs import examples, integer
from underact.verify.commands.common import (
    SCHEDULER_HELP,
    SubParsers,
    default_out,
    out_help,
    report_source,
    scheduler_argument,
)


def register(sub: SubParsers) -> None:
    """Add ``underact tune`` and its options to the command line."""
    p = sub.add_parser(
        "tune",
        epilog=examples(
            "underact tune pendubot-vertical-hybrid-campaign --candidates 24 --samples 100 --out pv-tuned.toml",
            "underact tune pv-tuned.toml",
        ),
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
    p.add_argument(
        "--out", metavar="FILE", help=out_help("tune-<scenario>.toml", "the tuned scenario, its search .json beside")
    )
    p.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_argument, help=SCHEDULER_HELP)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from underact.verify.campaign.run import SamplesBar
    from underact.verify.campaign.tune import check_outputs, print_report, tune, write_search, write_tuned

    stem = Path(args.scenario).stem if args.scenario.endswith(".toml") else args.scenario
    out = Path(args.out) if args.out else default_out("tune", stem, ".toml")
    check_outputs(out)  # before minutes of campaigns, not after
    if not args.scheduler:
        from underact.verify.campaign.run import start_local_cluster

        start_local_cluster()  # its workers start while the scenario is derived and compiled
    with SamplesBar(f"tune {stem}", None) as bar:  # one bar (with its ETA) over every candidate's campaign

        def plan(total: int) -> None:
            bar.total = total

        report, tuned = tune(
            args.scenario,
            args.candidates,
            args.samples,
            args.keep,
            args.validate_samples,
            args.scheduler,
            say=bar.say,
            tuning_seed=args.tuning_seed,
            on_plan=plan,
        )
    write_search(report, out.with_suffix(".json"))
    write_tuned(report, tuned, report_source(args.scenario), out)
    print_report(report)
    return 0
