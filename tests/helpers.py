"""Helpers shared by the test modules: one seed, cached derivations, the command line in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from underact.derive.model import DerivedModel

SEED = 20121214  # one seed for every randomized test
ROOT = Path(__file__).resolve().parents[1]


@cache
def derived(name: str, **options: object) -> DerivedModel:
    """Derived built-in model, computed once per test session."""
    from underact.derive import derive_model
    from underact.derive.models import get

    return derive_model(get(name, **options))


def run(
    *args: str,
    cache: Path | None = None,
    timeout: float = 300,
    env: dict[str, str] | None = None,
    cwd: Path = ROOT,
) -> subprocess.CompletedProcess[str]:
    """``underact ARGS`` in a subprocess (from the repository root unless ``cwd``); ``cache``: its derivation
    cache folder; ``env``: variables that replace the inherited ones (e.g. a PATH without compilers)."""
    env = {**os.environ, **(env or {})}
    if cache is not None:
        env["UNDERACT_CACHE_DIR"] = str(cache)
    return subprocess.run(
        [sys.executable, "-m", "underact.verify.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
        check=False,
    )
