"""The command line, one module per command: each ``register``s its parser and ``run``s it as a thin layer
over the library (:mod:`underact.verify.api` and the modules it documents)."""

from __future__ import annotations

from types import ModuleType

from underact.verify.commands import (
    bench,
    build,
    campaign,
    design,
    firmware,
    generate,
    results,
    scenarios,
    simulate,
    tune,
    validate,
    verify,
)

COMMANDS: tuple[ModuleType, ...] = (
    verify,
    scenarios,
    simulate,
    campaign,
    tune,
    design,
    generate,
    validate,
    firmware,
    build,
    bench,
    results,
)
"""In the order ``underact --help`` lists them (after ``models`` and ``derive``)."""
