"""Fixtures. Randomness is seeded in one place (helpers.SEED); helpers live in tests/helpers.py."""

from __future__ import annotations

import os

# isort: off
import underact.derive.determinism  # noqa: F401  pins OpenBLAS's kernels before NumPy loads (generated/ on any CPU)

# isort: on
import numpy as np
import pytest

from helpers import SEED

# keep the on-disk derivation cache of test runs away from the user's own
os.environ.setdefault("UNDERACT_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", "build", "test-cache"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)
