"""Property tests of the parser and the loaders: whatever the input, only UnderactError escapes, in bounded time.

Seeded (derandomized) and bounded, so CI runs the same examples every time.
"""

from __future__ import annotations

import contextlib
import copy
import math
import tomllib
from typing import Any

import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import ROOT
from underact.derive.datafile import parse_json, parse_toml
from underact.derive.errors import UnderactError
from underact.derive.expr import parse_expression
from underact.derive.lagrange import derive_model
from underact.derive.resolve import resolve
from underact.derive.toml_model import spec_from_dict
from underact.verify.closedloop.schema import validate_scenario

FUZZ = settings(
    derandomize=True,
    max_examples=300,
    deadline=2000,  # ms per example: a hang or a blow-up fails the test
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)
NAMES = {n: sp.Symbol(n) for n in ("m1", "l1", "q", "q_dot")}
TOKENS = "m1 l1 q q_dot pi sin( cos( sqrt( atan2( exp( ( ) , + - * / ^ ** 0 1 2.5 1e3 1e-400 0/0 1/0 sqrt(-1) . e __ '"
GRAMMAR = st.sampled_from([*TOKENS.split(), " ", "9" * 50])


@FUZZ
@given(st.lists(GRAMMAR, max_size=60).map("".join))
def test_expression_parser_returns_an_expression_or_its_own_error(text: str) -> None:
    try:
        e = parse_expression(text, NAMES, field="f")
    except UnderactError:
        return
    assert isinstance(e, sp.Expr)
    assert not e.has(sp.nan, sp.zoo, sp.oo, -sp.oo, sp.I)


@FUZZ
@given(st.text(max_size=300))
def test_expression_parser_on_any_text(text: str) -> None:
    with contextlib.suppress(UnderactError):
        parse_expression(text, NAMES, field="f")


@FUZZ
@given(st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_toml_and_json_readers_on_any_bytes(data: bytes) -> None:
    from underact.derive.datafile import decode

    for parse in (parse_toml, parse_json):
        with contextlib.suppress(UnderactError):
            parse(decode(data, "x", "file"), "x", "file")


BASE_MODEL = tomllib.loads((ROOT / "tests" / "data" / "corpus" / "acrobot.toml").read_text())
BASE_SCENARIO = tomllib.loads((ROOT / "tests" / "data" / "robots" / "arm3-lqr.toml").read_text())
VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.sampled_from(["m1", "-g", "sqrt(-1)", "1/0", "9^9^9", "(" * 100, "theta", "elbow", "inf", "nan"]),
    st.lists(st.integers(min_value=-3, max_value=3), max_size=4),
    st.dictionaries(st.text(max_size=8), st.integers(), max_size=3),
)


def _paths(tree: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _paths(v, (*prefix, i))
    return out


def _mutated(base: dict[str, Any], draw: st.DrawFn) -> dict[str, Any]:
    tree = copy.deepcopy(base)
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        paths = [p for p in _paths(tree) if p]
        path = draw(st.sampled_from(paths))
        parent = tree
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "delete" and isinstance(parent, dict):
            parent.pop(path[-1], None)
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=10))] = draw(VALUES)
        else:
            parent[path[-1]] = draw(VALUES)
    return tree


@st.composite
def mutated_models(draw: st.DrawFn) -> dict[str, Any]:
    return _mutated(BASE_MODEL, draw)


@st.composite
def mutated_scenarios(draw: st.DrawFn) -> dict[str, Any]:
    return _mutated(BASE_SCENARIO, draw)


@FUZZ
@given(mutated_models())
def test_model_loader_on_mutated_files(data: dict[str, Any]) -> None:
    try:
        res = resolve(spec_from_dict(data, ROOT))
        model = derive_model(res)
    except UnderactError:
        return
    for value in res.parameters.values():  # what loads is finite
        assert math.isfinite(value)
    assert model.H.shape == (model.n, model.n)


@FUZZ
@given(mutated_scenarios())
def test_scenario_schema_on_mutated_files(data: dict[str, Any]) -> None:
    try:
        s = validate_scenario(data, "fuzz.toml")
    except UnderactError:
        return
    assert 0 < s.t_final <= 3600 and all(math.isfinite(v) for v in s.initial_state.values())
