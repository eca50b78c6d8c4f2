"""``underact bench``: benchmarks printing their figures side by side with a baseline."""

from __future__ import annotations

import argparse

from underact.derive.cli import add_lock_argument, parse_lock
from underact.derive.cliargs import LINK_LIST, LINKS, examples, integer, real
from underact.derive.errors import UnderactError
from underact.verify.commands.common import SubParsers

# dynamics_bench.Against's values (that module imports the code generator: not at the command line's start)
AGAINST = ("pinocchio", "pinocchio-casadi")


def register(sub: SubParsers) -> None:
    """Add ``underact bench`` and its options to the command line."""
    p = sub.add_parser(
        "bench",
        epilog=examples(
            "underact bench dynamics --against pinocchio-casadi",
            "underact bench pipeline --model arm.urdf --passive elbow",
            "underact bench derive --max-links 6",
        ),
        help="run a benchmark and print its figures",
        description="Benchmarks printing figures measured side by side.",
    )
    p.add_argument(
        "what",
        choices=["derive", "verify", "codegen", "campaign", "dynamics", "pipeline"],
        help=(
            "derive: planar chains N = 2…10 against sympy.physics.mechanics; verify: time of every check per model; "
            "codegen: ns per call of the generated C vs the numpy reference; campaign: 1000 samples × 10 s of the "
            "generated closed loop on Dask vs the numpy loop; dynamics: generated FD, ID, H vs Pinocchio's ABA, RNEA, "
            "CRBA (the bench extra) on the Pendubot, planar chains and the models given with --model; pipeline: every "
            "command a new user runs (derive, setpoint, verify, generate, validate, firmware) on one --model, each "
            "one's seconds and peak memory against the targets (60 s, 4 GiB)"
        ),
    )
    p.add_argument(
        "--links",
        type=LINK_LIST,
        default=[2, 4, 6, 8, 10],
        help="dynamics: planar chain sizes, comma-separated (default 2,4,6,8,10)",
    )
    p.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="FILE",
        help="dynamics: also a model file (URDF or TOML); codegen: the models measured (built-in names or files; "
        "default: the built-ins whose profile asks for it)",
    )
    p.add_argument("--passive", action="append", metavar="JOINT", help="dynamics: a passive joint of a URDF --model")
    p.add_argument(
        "--against",
        choices=AGAINST,
        default=AGAINST[0],
        help="dynamics: the baseline: pinocchio (its header-only templated ABA, RNEA, CRBA; default) or "
        "pinocchio-casadi (also the same traced in CasADi SX and emitted as C by CasADi, compiled like ours: "
        "the peer a robotics user would pick; links against the casadi wheel's libcasadi)",
    )
    add_lock_argument(p)
    p.add_argument("--near", metavar="Q", help="pipeline: the pose `setpoint --near` starts from (default: zero)")
    p.add_argument("--iters", type=integer(1000, 100_000_000), default=200_000, help="dynamics: calls per measurement")
    p.add_argument("--min-links", type=LINKS, default=2, help="derive: the smallest planar chain (default 2)")
    p.add_argument("--max-links", type=LINKS, default=10, help="derive: the largest planar chain (default 10)")
    p.add_argument(
        "--cap", type=real(0, 86400, open_low=True), default=120.0, help="time cap per sympy.physics.mechanics run [s]"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from underact.verify.bench import bench_derive

    if args.what == "derive":
        bench_derive(max_links=args.max_links, cap=args.cap, min_links=args.min_links)
        return 0
    if args.what == "verify":
        from underact.verify.bench import bench_verify

        return bench_verify()
    if args.what == "codegen":
        from underact.verify.bench import bench_codegen

        return bench_codegen(args.model)
    if args.what == "campaign":
        from underact.verify.bench import bench_campaign

        return bench_campaign()
    if args.what == "pipeline":
        from underact.verify.pipeline_bench import bench_pipeline

        if not args.model or len(args.model) != 1:
            raise UnderactError("bench pipeline takes one --model FILE (with its --passive and --lock options)")
        extra = ["--passive", ",".join(args.passive)] if args.passive else []
        for item in args.lock or ():
            extra += ["--lock", item]
        return bench_pipeline([args.model[0], *extra], near=args.near)
    if args.what == "dynamics":
        from underact.verify.dynamics_bench import Against, BenchModel, bench_dynamics, default_models

        models = default_models(args.links)
        lock = tuple((parse_lock(args.lock) or {}).items())
        passive = tuple(args.passive) if args.passive else None
        models += [BenchModel(path, passive, lock=lock) for path in args.model]
        bench_dynamics(models, iters=args.iters, against=Against(args.against))
        return 0
    raise UnderactError(f"unknown benchmark {args.what!r}")  # argparse's choices keep this unreachable
