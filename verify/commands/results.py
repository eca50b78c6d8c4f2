"""``underact results``: measure the figures the docs site's Results pages render, and write them as records."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from underact.derive.cli import parse_lock
from underact.derive.cliargs import LINK_LIST, examples, integer
from underact.verify.commands.bench import AGAINST
from underact.verify.commands.common import SCHEDULER_HELP, SubParsers, default_out, out_help, scheduler_argument


def register(sub: SubParsers) -> None:
    """Add ``underact results`` and its options to the command line."""
    p = sub.add_parser(
        "results",
        epilog=examples(
            "underact results campaigns --out docs/results",
            "underact results campaigns --only furuta-hybrid-campaign --out docs/results",
            "underact results dynamics --out docs/results --model arm.urdf --passive elbow",
        ),
        help="measure the Results pages' figures (campaigns, dynamics benchmark) and write them as dated records",
        description=(
            "campaigns: run every built-in campaign scenario at its own samples and seed (the acceptance seeds, "
            "which no design or tuning stage ranked on) and write campaigns/<scenario>.json in --out; dynamics: run "
            "`underact bench dynamics` and write dynamics.json; derive: run `underact bench derive` and write "
            "derive.json. Each record states when, with which source and on "
            "what machine it was measured; the docs site renders its Results pages from these files alone. A file "
            "in the way that is not such a record is never replaced."
        ),
    )
    p.add_argument("what", choices=["campaigns", "dynamics", "derive"], help="which figures to measure")
    p.add_argument(
        "--out", metavar="DIR", help=out_help("results-<what>", "folder of records") + "; the docs: docs/results"
    )
    p.add_argument(
        "--only", action="append", metavar="SCENARIO", help="campaigns: just this built-in campaign (repeatable)"
    )
    p.add_argument(
        "--samples", type=integer(1, 1_000_000), help="campaigns: override each scenario's samples (a quick look)"
    )
    p.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_argument, help=SCHEDULER_HELP)
    p.add_argument(
        "--against",
        choices=AGAINST,
        default=AGAINST[1],
        help="dynamics: the baseline (default pinocchio-casadi, with the header-only templates as a second column)",
    )
    p.add_argument(
        "--links", type=LINK_LIST, default=[2, 4, 6, 8, 10], help="dynamics: planar chain sizes (default 2,4,6,8,10)"
    )
    p.add_argument("--iters", type=integer(1000, 100_000_000), default=200_000, help="dynamics: calls per measurement")
    p.add_argument(
        "--model",
        action=_ModelAction,
        dest="models",
        default=[],
        metavar="FILE",
        help="dynamics: also a model file (URDF or TOML), after the Pendubot and the planar chains (repeatable)",
    )
    p.add_argument(
        "--passive",
        action=_ModelOption,
        dest="models",
        metavar="JOINT[,JOINT]",
        help="dynamics: the passive joints of the --model just before it (a URDF needs them; 'none': fully actuated)",
    )
    p.add_argument(
        "--lock",
        action=_ModelOption,
        dest="models",
        metavar="JOINT=VALUE[,…]",
        help="dynamics: joints of the --model just before it held at a position [rad or m] (a gripper)",
    )
    p.set_defaults(func=run)


@dataclass
class _ModelEntry:
    """A --model FILE and the options that follow it."""

    path: str
    passive: tuple[str, ...] | None = None
    lock: list[str] = field(default_factory=list)


class _ModelAction(argparse.Action):
    """--model FILE: a new entry; its --passive and --lock follow it."""

    def __call__(
        self, parser: argparse.ArgumentParser, ns: argparse.Namespace, value: object, opt: object = None
    ) -> None:
        setattr(ns, self.dest, [*getattr(ns, self.dest), _ModelEntry(str(value))])


class _ModelOption(argparse.Action):
    """--passive J1,J2 or --lock J=V: an option of the last --model."""

    def __call__(
        self, parser: argparse.ArgumentParser, ns: argparse.Namespace, value: object, opt: object = None
    ) -> None:
        models: list[_ModelEntry] = getattr(ns, self.dest)
        if not models:
            parser.error(f"{opt} belongs to the --model FILE just before it")
        if opt == "--lock":
            models[-1].lock.append(str(value))
        elif models[-1].passive is not None:
            parser.error(f"--passive given twice for --model {models[-1].path}")
        else:
            models[-1].passive = () if str(value) == "none" else tuple(j for j in str(value).split(",") if j)


def run(args: argparse.Namespace) -> int:
    """:func:`underact.verify.results.run_campaign_records`, or ``bench dynamics`` and
    :func:`underact.verify.results.dynamics_record`."""
    from underact.verify.results import (
        DERIVE,
        DYNAMICS,
        check_replaceable,
        derive_record,
        dynamics_record,
        run_campaign_records,
        write_record,
    )

    out = Path(args.out) if args.out else default_out("results", args.what)
    if args.what == "campaigns":
        written = run_campaign_records(out, args.only, args.samples, args.scheduler)
    elif args.what == "derive":
        from underact.verify.bench import bench_derive

        check_replaceable(out / DERIVE)
        written = [write_record(out / DERIVE, derive_record(bench_derive()))]
    else:
        from underact.verify.dynamics_bench import Against, BenchModel, bench_dynamics, default_models

        check_replaceable(out / DYNAMICS)  # before minutes of compiling
        models = default_models(args.links)
        for entry in args.models:
            lock = tuple((parse_lock(entry.lock) or {}).items())
            models.append(BenchModel(entry.path, entry.passive, lock=lock))
        bench = bench_dynamics(models, iters=args.iters, against=Against(args.against))
        written = [write_record(out / DYNAMICS, dynamics_record(bench))]
    print("wrote " + ", ".join(map(str, written)))
    return 0
