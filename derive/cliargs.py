"""Command-line values: each option's type and range, checked by argparse before any work starts.

``argparse`` calls these as ``type=``; a value outside its range ends in
``underact: error: argument --samples: must be an integer in [1, 10000000], got 0``
(exit 2), never in a traceback later.
"""

from __future__ import annotations

import argparse
import difflib
import math
import re
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

MAX_SAMPLES = 10_000_000  # random states or inputs per check / validation
MAX_SEED = 2**63 - 1


def integer(low: int, high: int) -> Callable[[str], int]:
    """An integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text.strip()) if len(text) <= 30 else None
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low}, {high}], got {text[:30]!r}")
        return value

    parse.__name__ = "integer"
    return parse


def real(low: float, high: float, *, open_low: bool = False) -> Callable[[str], float]:
    """A finite number in [low, high] (``(low, high]`` with ``open_low``)."""

    def parse(text: str) -> float:
        try:
            value = float(text) if len(text) <= 40 else math.nan
        except ValueError:
            value = math.nan
        below = value <= low if open_low else value < low
        if not math.isfinite(value) or below or value > high:
            bracket = "(" if open_low else "["
            raise argparse.ArgumentTypeError(
                f"must be a finite number in {bracket}{low:g}, {high:g}], got {text[:30]!r}"
            )
        return value

    parse.__name__ = "number"
    return parse


SAMPLES = integer(1, MAX_SAMPLES)
SEED = integer(0, MAX_SEED)
LINKS = integer(2, 10)


def LINK_LIST(text: str) -> list[int]:
    """Comma-separated chain sizes, each as ``LINKS`` takes it: '2,4,6'."""
    if len(text) > 100:
        raise argparse.ArgumentTypeError(f"must be a few comma-separated numbers of links, got {text[:30]!r}…")
    return [LINKS(part.strip()) for part in text.split(",")]


def examples(*commands: str) -> str:
    """A command's ``epilog``: the example command lines, one per line, as ``--help`` prints them after the
    options (:class:`Parser` keeps their lines; argparse would run them together)."""
    return "examples:\n" + "\n".join(f"  {c}" for c in commands)


class Parser(argparse.ArgumentParser):
    """argparse with underact's error line: ``underact: error: …`` and the command's usage, exit 2; an unknown
    flag or command gets the nearest known one suggested (``--pasive``: did you mean --passive?); the epilog
    (:func:`examples`) printed line by line."""

    def format_help(self) -> str:
        epilog, self.epilog = self.epilog, None
        try:
            text = super().format_help()
        finally:
            self.epilog = epilog
        return text + (f"\n{epilog}\n" if epilog else "")

    def parse_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            hints = []
            known = self._option_strings(parsed)
            for item in extras:
                flag = item.split("=", 1)[0]
                close = difflib.get_close_matches(flag, known, n=1, cutoff=0.6) if flag.startswith("-") else []
                if close:
                    hints.append(f"{flag}: did you mean {close[0]}?")
            self.error(f"unrecognized arguments: {' '.join(extras)}" + "".join(f"; {h}" for h in hints))
        return parsed

    def _option_strings(self, parsed: argparse.Namespace) -> list[str]:
        """This parser's flags and those of the subcommand ``parsed`` names."""
        flags = [o for a in self._actions for o in a.option_strings]
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                sub = action.choices.get(getattr(parsed, action.dest, None) or "")
                if sub is not None:
                    flags += [o for a in sub._actions for o in a.option_strings]
        return flags

    def error(self, message: str) -> NoReturn:
        choice = re.match(r"argument (\S+): invalid choice: '([^']*)' \(choose from (.*)\)$", message)
        if choice:
            options = re.findall(r"'([^']*)'", choice.group(3))
            close = difflib.get_close_matches(choice.group(2), options, n=1, cutoff=0.6)
            if close:
                message += f"; did you mean {close[0]}?"
        self.print_usage(sys.stderr)
        self.exit(2, f"underact: error: {message} (see: {self.prog} --help)\n")
