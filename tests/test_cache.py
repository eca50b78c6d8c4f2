"""The on-disk derivation cache: keyed by content, bypassable, robust to damage."""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy as sp

from underact.derive.cache import cache_key, cached_derive
from underact.derive.lagrange import derive_model
from underact.derive.models import pendubot, pendubot_vertical
from underact.derive.resolve import resolve


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("UNDERACT_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_hit_after_miss(cache: Path) -> None:
    calls = []

    def derive(res):  # type: ignore[no-untyped-def]
        calls.append(res.name)
        return derive_model(res)

    a, hit_a = cached_derive(pendubot(), derive)
    b, hit_b = cached_derive(pendubot(), derive)
    assert (hit_a, hit_b) == (False, True) and calls == ["pendubot"]
    assert sp.expand(a.H - b.H) == sp.zeros(2, 2)
    _, hit_c = cached_derive(pendubot(), derive, use_cache=False)
    assert hit_c is False and len(calls) == 2


def test_key_depends_on_content() -> None:
    assert cache_key(resolve(pendubot())) != cache_key(resolve(pendubot_vertical()))
    assert cache_key(resolve(pendubot())) == cache_key(resolve(pendubot()))


def test_damaged_entry_is_rebuilt(cache: Path) -> None:
    cached_derive(pendubot(), derive_model)
    (entry,) = list(cache.glob("*.pkl"))
    entry.write_bytes(b"not a pickle")
    model, hit = cached_derive(pendubot(), derive_model)
    assert hit is False and model.n == 2
    assert entry.read_bytes() != b"not a pickle"
