"""Shared fixtures. Randomness is seeded here, in one place."""

from __future__ import annotations

import os
from functools import lru_cache

import numpy as np
import pytest

SEED = 20121214  # one seed for every randomized test

# keep the on-disk derivation cache of test runs away from the user's own
os.environ.setdefault("UNDERACT_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", "build", "test-cache"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


@lru_cache(maxsize=None)
def derived(name: str, **options: object):  # type: ignore[no-untyped-def]
    """Derived built-in model, computed once per test session."""
    from underact.derive import derive_model
    from underact.derive.models import get

    return derive_model(get(name, **options))
