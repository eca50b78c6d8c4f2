"""underact — symbolic models, property certificates, controllers and C code for underactuated manipulators.

The command line lives in ``verify`` because it runs the whole pipeline (derive → verify
→ generate → validate); ``derive`` never imports ``verify``. Each command is a module of
:mod:`underact.verify.commands`; this one parses, limits memory and turns errors into exit codes.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from underact.derive.cli import add_commands as add_derive_commands
from underact.derive.cliargs import Parser
from underact.derive.errors import UnderactError
from underact.derive.version import __version__
from underact.verify.commands import COMMANDS

DESCRIPTION = (
    "underact — symbolic models, property certificates, controllers and firmware-ready C for underactuated "
    "manipulators. `underact COMMAND --help` shows a command's options; `underact build` runs the main job."
)


def build_parser() -> argparse.ArgumentParser:
    """The ``underact`` parser: ``models`` and ``derive`` (derive's own), then one module's per command."""
    parser = Parser(prog="underact", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"underact {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="on an error, show the Python traceback too (for bug reports)"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_derive_commands(sub)
    for command in COMMANDS:
        command.register(sub)
    return parser


MEMORY_LIMIT_GIB = 8.0  # address space of a command (and the compilers it runs); UNDERACT_MEMORY_GIB overrides


def limit_memory() -> tuple[int, int]:
    """Cap the address space so that an input that slipped past the limits ends in MemoryError, not a swapping
    machine. Only lowers an unlimited soft limit; UNDERACT_MEMORY_GIB=0 leaves it alone. Returns the limits it
    found, for :func:`main` to restore (a caller running commands in its own process, a test or a notebook, is
    not left capped: AddressSanitizer's shadow memory alone needs more)."""
    import os
    import resource

    gib = float(os.environ.get("UNDERACT_MEMORY_GIB", MEMORY_LIMIT_GIB))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if gib > 0 and soft == resource.RLIM_INFINITY:
        cap = int(gib * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY else min(cap, hard), hard))
    return soft, hard


DASK_LOGGERS = ("distributed", "tornado", "bokeh")


def quiet_dask() -> None:
    """Dask's own log lines (a lost scheduler's reconnection tracebacks, shutdown heartbeats) off a command's
    output: underact says what happened in its own words; ``--debug`` keeps them. Worker processes the command
    starts inherit it through Dask's configuration in the environment."""
    import logging
    import os

    names = ("distributed", "distributed.client", "distributed.gc", "bokeh", "tornado", "tornado.application")
    os.environ.setdefault("DASK_LOGGING", repr(dict.fromkeys(names, "critical")))
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)
    for name in DASK_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; exit 0 (done), 1 (a check or claim failed), 2 (a usage or input error, one line),
    3 (a defect of underact: one line, the traceback with --debug), 130 (interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = limit_memory()
    if not args.debug:
        quiet_dask()
    from underact.verify.campaign.keep import keeping_local_cluster

    try:
        with keeping_local_cluster():  # a command's campaigns share one LocalCluster, closed as it ends
            return int(args.func(args))
    except UnderactError as err:
        if args.debug:
            traceback.print_exc()
        print(f"underact: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("underact: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`underact derive … | head`): nothing left to say to it
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (MemoryError, RecursionError) as err:
        if args.debug:
            traceback.print_exc()
        print(
            f"underact: error: the input needs more {'memory' if isinstance(err, MemoryError) else 'recursion'} than "
            "underact allows; simplify it (docs/commands.md, limits), or rerun with --debug and report it",
            file=sys.stderr,
        )
        return 3
    except Exception as err:
        if args.debug:
            raise
        print(
            f"underact: internal error: {type(err).__name__}: {str(err)[:300]} — a defect of underact, not of your "
            "input; rerun with --debug for the traceback and report it",
            file=sys.stderr,
        )
        return 3
    finally:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, previous)


def run() -> None:
    sys.exit(main())


if __name__ == "__main__":
    run()
