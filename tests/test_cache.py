"""The on-disk derivation cache: keyed by content, bypassable, robust to damage."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
import random
from pathlib import Path

import pytest
import sympy as sp

from helpers import SEED
from underact.derive.cache import NAME_CHARS, EntryRejected, cache_key, cached_derive, entry_path, read_srepr
from underact.derive.lagrange import derive_model
from underact.derive.model import DerivedModel
from underact.derive.models import BUILTINS, get, pendubot, pendubot_vertical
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


def _entry(cache: Path) -> Path:
    (entry,) = list(cache.glob("*.json"))
    return entry


def _same(a: DerivedModel, b: DerivedModel) -> bool:
    return all(getattr(a, f) == getattr(b, f) for f in ("H", "C", "G", "F", "B", "T", "V", "regressor"))


def test_entry_round_trip_is_exact_for_every_builtin(cache: Path) -> None:
    for name in BUILTINS:
        fresh, hit = cached_derive(get(name), derive_model)
        again, hit2 = cached_derive(get(name), derive_model)
        assert (hit, hit2) == (False, True) and _same(fresh, again), name
        assert again.parameters == fresh.parameters and again.profile == fresh.profile


@pytest.mark.slow
def test_every_kind_of_damage_is_rebuilt(cache: Path) -> None:
    """Truncation, flipped bytes anywhere (seeded), a hand edit, an empty file: each entry is derived again."""
    good, _ = cached_derive(pendubot(), derive_model)
    entry = _entry(cache)
    original = entry.read_bytes()
    rng = random.Random(SEED)
    damaged = [original[: len(original) // 2], b"", original.replace(b"Integer(2)", b"Integer(2000)", 1)]
    for _ in range(150):
        b = bytearray(original)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        damaged.append(bytes(b))
    rebuilt = 0
    for data in damaged:
        entry.write_bytes(data)
        model, hit = cached_derive(pendubot(), derive_model)
        assert _same(model, good)  # never a wrong model
        rebuilt += not hit
        assert cached_derive(pendubot(), derive_model)[1]  # the rebuilt entry is whole again
    assert rebuilt == len(damaged)  # every flip breaks the hash (or the JSON), so none is served


def test_a_planted_pickle_is_never_loaded(cache: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    marker = tmp_path_factory.mktemp("planted") / "ran"

    class Payload:
        def __reduce__(self):  # type: ignore[no-untyped-def]
            return (open, (str(marker), "w"))

    cached_derive(pendubot(), derive_model)
    entry = _entry(cache)
    entry.write_bytes(pickle.dumps(Payload()))
    model, hit = cached_derive(pendubot(), derive_model)
    assert not hit and model.n == 2
    entry.with_suffix(".pkl").write_bytes(pickle.dumps(Payload()))  # where the pickle cache kept it
    model, hit = cached_derive(pendubot(), derive_model)
    assert hit and model.n == 2
    assert not marker.exists()


def test_code_in_a_well_hashed_entry_is_rejected(cache: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    """An entry forged with a correct hash whose expressions are calls outside srepr's grammar is not run."""
    marker = tmp_path_factory.mktemp("planted") / "ran"
    good, _ = cached_derive(pendubot(), derive_model)
    entry = _entry(cache)
    head_text, payload_text = entry.read_text().split("\n", 1)
    head = json.loads(head_text)
    key = head["key"]
    for attack in (
        f"__import__('os').system('touch {marker}')",
        f"Symbol('theta1').__class__.__init__.__globals__['os'].system('touch {marker}')",
        "Add(*[Integer(1)] * 10)",
        "Symbol('os')",
        "lambda: 0",
        "Integer(1, evaluate=print('x'))",
    ):
        payload = json.loads(payload_text)
        payload["H"][0][0] = attack
        forged = json.dumps(payload, separators=(",", ":"))
        head["sha256"] = hashlib.sha256(f"{key}\0{forged}".encode()).hexdigest()
        entry.write_text(json.dumps(head) + "\n" + forged + "\n")
        model, hit = cached_derive(pendubot(), derive_model)
        assert not hit and _same(model, good), attack
    assert not marker.exists()
    with pytest.raises(EntryRejected, match="not allowed"):
        read_srepr("eval('1')", {})


def test_no_cache_refreshes_a_tampered_entry(cache: Path) -> None:
    good, _ = cached_derive(pendubot(), derive_model)
    entry = _entry(cache)
    entry.write_text("tampered")
    model, hit = cached_derive(pendubot(), derive_model, use_cache=False)
    assert not hit and _same(model, good)
    assert cached_derive(pendubot(), derive_model)[1] is True  # the entry was repaired


def test_entry_names_are_bounded(cache: Path) -> None:
    res = resolve(pendubot())
    res = dataclasses.replace(res, name="x/../" * 100)
    path = entry_path(res)
    assert path.parent == cache and len(path.name) <= NAME_CHARS + 38 and "/" not in path.name
