"""underact: symbolic models, property certificates, controllers and firmware-ready C for underactuated
manipulators. ``import underact as ua``; the functions are documented in :mod:`underact.verify.api`.

(This file is the ``underact`` package itself, kept in ``verify/_top`` because the project's top-level
layout is fixed; pyproject.toml maps it. Its subpackages are ``underact.derive`` and ``underact.verify``.)
"""

from underact.derive.model import DerivedModel, Model, RecursiveModel
from underact.derive.version import __version__
from underact.verify.api import (
    Simulation,
    VerifyReport,
    campaign,
    controller,
    firmware,
    generate,
    load,
    scenarios,
    simulate,
    validate,
    verify,
)
from underact.verify.pipeline import BuildReport, Stage, build

__all__ = [
    "BuildReport",
    "DerivedModel",
    "Model",
    "RecursiveModel",
    "Simulation",
    "Stage",
    "VerifyReport",
    "__version__",
    "build",
    "campaign",
    "controller",
    "firmware",
    "generate",
    "load",
    "scenarios",
    "simulate",
    "validate",
    "verify",
]
