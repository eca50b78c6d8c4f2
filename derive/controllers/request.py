"""What the command line asks of a model's controllers: ``--controller KIND|NAME`` and ``--set-point NAME|q=…``.

Used by ``underact generate``, ``firmware`` and ``simulate`` alike, so that a newcomer's
model file gets the same controllers from every command. Without a request, the model's
profile decides (:meth:`~underact.derive.profile.ModelProfile.controllers`).
"""

from __future__ import annotations

import difflib
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import replace

from underact.derive.controllers.law import ControllerLaw, ControllerRequest, Switching
from underact.derive.controllers.tables import ASMCTable
from underact.derive.errors import ModelError
from underact.derive.expr import parse_expression
from underact.derive.model import Model, RecursiveModel, require_closed_form
from underact.derive.profile import AVSCDesign, Emit, EmitAVSC, EmitBangBang, EmitHybrid, EmitLQR, EmitTable

# controller kinds that any model can ask for, besides the names its profile emits
KINDS: dict[str, Emit] = {
    "lqr": EmitLQR(),
    "avsc": EmitAVSC(),
    "avsc_bl": EmitAVSC(name="avsc_bl", switching=Switching.SAT, epsilon=0.05),
    "bangbang": EmitBangBang(),
    "hybrid": EmitHybrid(),  # the profile's hybrid design (swing-up, catch, balance)
    "asmc": EmitTable("asmc", ASMCTable(type="asmc")),  # the adaptive sliding-mode balance law's defaults
}


def _emitted_name(recipe: Emit) -> str:
    return "bangbang" if isinstance(recipe, EmitBangBang) else recipe.name


def requested_laws(model: Model, request: ControllerRequest) -> list[ControllerLaw]:
    """The laws a request selects for ``model`` (ModelError naming the option and the choices otherwise)."""
    profile = model.profile
    if request.empty:
        return profile.controllers(model)
    if request.settings:
        return [replace(law, request=request) for law in _table_laws(model, request)]
    own = {_emitted_name(r): r for r in profile.emit}
    name = request.controller or next(iter(own), "lqr")
    recipe = own.get(name) or (profile.sliding_mode if name == "asmc" else KINDS.get(name))
    if recipe is None:
        raise ModelError(
            "unknown controller",
            field="--controller",
            value=name,
            hint=f"this model's profile emits {', '.join(own) or 'none'}; any model: {', '.join(KINDS)}",
        )
    if isinstance(model, RecursiveModel) and not isinstance(recipe, EmitLQR):
        raise ModelError(
            f"controller {name} is built from the model's closed form H, C, G, which this model does not have "
            f"({model.closed_form_cost})",
            field="--controller",
            value=name,
            hint="--controller lqr (designed from the recursive dynamics) works on it; for the others derive the "
            "closed form: --lock joints the task does not move, or raise --closed-form-limit",
        )
    if isinstance(recipe, EmitAVSC) and recipe.design is None and profile.avsc is None:
        # the general AVSC (2.11)–(2.16) for a model without an AVSC design: the general basis, unit gains
        recipe = replace(recipe, design=AVSCDesign())
    if isinstance(recipe, (EmitAVSC, EmitLQR, EmitTable)) and request.set_point is not None:
        if request.set_point in model.set_points:
            recipe = replace(recipe, set_point=request.set_point, point=None)
        else:
            values = parse_set_point(request.set_point, model)
            recipe = replace(recipe, point=tuple(values[str(q)] for q in model.coordinates))
    elif request.set_point is not None:
        raise ModelError(
            f"controller {name} takes no set point (its design fixes where it balances)",
            field="--set-point",
            value=request.set_point,
            hint="leave --set-point out, or choose a controller that takes one (lqr, avsc, avsc_bl)",
        )
    if isinstance(recipe, EmitAVSC) and not model.passive:
        raise ModelError(
            "the AVSC needs a passive joint", field="--controller", value=name, hint="this model is fully actuated"
        )
    design = profile.hybrid
    wanted_set = design.parameter_set if design is not None else None
    if isinstance(recipe, EmitHybrid) and design is not None and wanted_set not in (None, model.parameter_set):
        raise ModelError(
            f"this model's hybrid design is for its parameter set {wanted_set}, not {model.parameter_set}",
            field="--controller",
            value=name,
            hint=f"add --parameter-set {wanted_set}",
        )
    laws = (
        recipe.build(model, profile)
        if isinstance(recipe, EmitLQR)
        else recipe.build(require_closed_form(model, f"controller {name}"), profile)
    )
    if not laws:
        raise ModelError(
            "no controller of this kind applies",
            field="--controller",
            value=name,
            hint="an LQR needs a set point that is a stabilizable equilibrium: give one with --set-point",
        )
    wanted = [law for law in laws if law.name == name] or laws[:1]
    asked = ControllerRequest(name, request.set_point)
    return [replace(law, request=asked) for law in wanted]


def settings_request(
    controller: str | None, set_point: str | None, settings: Mapping[str, object], source: str = "--setting"
) -> ControllerRequest:
    """A request whose law is built from ``controller``'s family table with ``settings`` (nested keys as a model
    file's ``[controllers.NAME]`` writes them); the values must be JSON data (numbers, strings, lists, tables).

    source: where the settings came from, named in errors."""
    try:
        canonical = json.loads(json.dumps(dict(settings), sort_keys=True, allow_nan=False))
    except (TypeError, ValueError) as err:
        raise ModelError(
            f"controller settings must be numbers, strings, lists or tables: {err}",
            field=source,
            value=repr(dict(settings))[:200],
            hint="pass plain values, e.g. r_weight=10.0, gains={'k_s': 2.0}, q_weights=[10, 10, 1, 1]",
        ) from None
    return ControllerRequest(controller, set_point, tuple(sorted(canonical.items())))


def parse_settings(texts: Sequence[str], option: str = "--setting") -> dict[str, object]:
    """``["r_weight=10", "gains.k_s=2", "q_weights=[10,10,1,1]", "options.switching=sat"]`` -> a nested table.

    Each value is a TOML value (a bare word is taken as a string); dotted keys name nested tables, as in a
    model file's ``[controllers.NAME]``."""
    out: dict[str, object] = {}
    for text in texts:
        key, sep, value = text.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key or not value:
            raise ModelError("expected KEY=VALUE", field=option, value=text, hint="e.g. --setting gains.k_s=2.0")
        if not _KEY.fullmatch(key):
            raise ModelError(
                "a setting's key is names joined by dots", field=option, value=key, hint="e.g. gains.k_s, r_weight"
            )
        if _WORD.fullmatch(value) and value not in ("true", "false", "inf", "nan"):
            value = f'"{value}"'
        try:
            parsed = tomllib.loads(f"{key} = {value}")
        except tomllib.TOMLDecodeError as err:
            raise ModelError(
                f"not a TOML value: {err}", field=f"{option} {key}", value=value, hint='numbers, [lists], "strings"'
            ) from None
        _merge(out, parsed, f"{option} {key}")
    return out


_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _merge(into: dict[str, object], new: Mapping[str, object], field: str) -> None:
    for k, v in new.items():
        old = into.get(k)
        if isinstance(old, dict) and isinstance(v, Mapping):
            _merge(old, v, field)
        elif k in into:
            raise ModelError("a setting given twice", field=field, value=k, hint="give each key once")
        else:
            into[k] = v


def _table_laws(model: Model, request: ControllerRequest) -> list[ControllerLaw]:
    """The law of the requested family's table with the request's settings, at its set point."""
    from underact.derive.controllers.tables import FAMILY_TABLES, controller_table

    family = request.controller or "lqr"
    if family not in FAMILY_TABLES:
        raise ModelError(
            "settings build a controller family's table, and this is none",
            field="--controller",
            value=family,
            hint=f"families: {', '.join(FAMILY_TABLES)} (a profile's own law, e.g. avsc_bl, keeps its design: "
            "ask for its family, e.g. --controller avsc --setting options.switching=sat)",
        )
    if "type" in request.table:
        raise ModelError("the family is --controller's", field="--setting type", hint=f"--controller {family}")
    table = controller_table({"type": family, **request.table}, "the controller settings", "settings")
    label = request.set_point or table.default_set_point(model)
    if label is None:
        raise ModelError(f"controller {family} needs a set point", field="--set-point", hint="name one, or q1=…,q2=…")
    values = parse_set_point(label, model)  # a named set point, or every coordinate's value
    point = [values[str(q)] for q in model.coordinates]
    if table.needs_closed_form:
        model = require_closed_form(model, f"controller {family}")
    return [table.build(model, point, "settings")]  # type: ignore[arg-type]


def parse_set_point(text: str, model: Model, option: str = "--set-point") -> dict[str, float]:
    """'theta1=0.785398,theta2=pi/2-0.3' -> dict; every coordinate must be given (numbers or number expressions);
    or the name of one of the model's set points ('upright') -> its values.

    option: the command-line option the text came from, named in errors."""
    out: dict[str, float] = {}
    names = [str(q) for q in model.coordinates]
    if "=" not in text:
        if text.strip() in model.set_points:
            return {str(q): float(model.set_points[text.strip()][str(q)]) for q in model.coordinates}
        near = difflib.get_close_matches(text.strip(), list(model.set_points), n=1)
        named = f"its named set points: {', '.join(model.set_points)}; or " if model.set_points else ""
        named = (f"did you mean {near[0]!r}? " if near else "") + named
        raise ModelError(
            f"neither a named set point of model {model.name} nor name=value pairs",
            field=option,
            value=text,
            hint=f"{named}every coordinate's value, e.g. {','.join(f'{n}=0' for n in names)}",
        )
    for part in text.split(","):
        if "=" not in part:
            raise ModelError(
                "expected name=value pairs separated by commas",
                field=option,
                value=text,
                hint=f"e.g. {names[0]}=0.5",
            )
        k, v = (x.strip() for x in part.split("=", 1))
        if k not in names:
            raise ModelError("unknown coordinate", field=option, value=k, hint=f"coordinates: {', '.join(names)}")
        try:
            out[k] = float(v)
        except ValueError:
            # an expression of numbers: pi/2 - 0.3, atan2(1, 2), …
            value = parse_expression(v, {}, field=f"{option} {k}")
            if value.free_symbols or not value.is_real:
                raise ModelError("value is not a real number", field=f"{option} {k}", value=v) from None
            out[k] = float(value)
        if not math.isfinite(out[k]):
            raise ModelError("value must be finite", field=f"{option} {k}", value=v)
    missing = [n for n in names if n not in out]
    if missing:
        raise ModelError(f"missing coordinates {', '.join(missing)}", field=option, value=text)
    return out
