"""Reading a data file a user gives (TOML, JSON, URDF text): bounded, decoded, parsed, or one clear error.

Every file underact reads from a user goes through :func:`read_text`, and TOML/JSON through
:func:`read_toml` / :func:`read_json`, which enforce the limits stated in the README:

- size at most MAX_FILE_BYTES (checked before reading);
- UTF-8 (the error names the byte offset);
- nesting at most MAX_NESTING levels of arrays/tables (JSON: also refused while parsing,
  so a 100 000-deep array costs no recursion);
- JSON: NaN, Infinity and integers beyond MAX_INT_DIGITS digits refused (JSON has no such
  numbers; Python's reader accepts them).

Errors are ModelError naming the file (``source``), what is wrong and the fix.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from underact.derive.errors import ModelError

MAX_FILE_BYTES = 16 * 1024 * 1024
MAX_NESTING = 32
MAX_INT_DIGITS = 30


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path``; ``what`` names the file's role in errors ("model file", "scenario", …)."""
    p = Path(path)
    try:
        if p.is_dir():
            raise ModelError(f"expected a {what}, found a folder", source=str(p), hint="give the file's path")
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ModelError(
                f"{what} is {size / 2**20:.1f} MiB; at most {MAX_FILE_BYTES // 2**20} MiB is read",
                source=str(p),
                hint="this is not a model description underact can use",
            )
        data = p.read_bytes()
    except OSError as err:
        reason = err.strerror or str(err)
        raise ModelError(f"cannot read {what}: {reason}", source=str(p), hint="check the path") from err
    return decode(data, str(p), what)


def decode(data: bytes, source: str, what: str) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(
            f"{what} is not UTF-8 text: byte {data[err.start]:#04x} at offset {err.start}",
            source=source,
            hint="save the file as UTF-8",
        ) from None
    return text.removeprefix("\ufeff")


def nesting(value: Any, limit: int = MAX_NESTING) -> int:
    """Depth of nested lists/dicts in ``value`` (stops counting past ``limit``), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (list, dict)):
            d += 1
            if d > limit:
                return d
            deepest = max(deepest, d)
            stack.extend((c, d) for c in (v.values() if isinstance(v, dict) else v))
    return deepest


def _bracket_depth(text: str, limit: int) -> int:
    """Upper bound of the nesting of ``[``/``{`` in ``text`` (strings counted too: it only bounds)."""
    depth = deepest = 0
    for ch in text:
        if ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > limit:
                    return deepest
        elif ch in "]}":
            depth = max(depth - 1, 0)
    return deepest


def _too_deep(source: str, what: str) -> ModelError:
    return ModelError(
        f"{what} nests arrays or tables more than {MAX_NESTING} levels deep",
        source=source,
        hint="a model description needs a few levels; check the brackets",
    )


def parse_toml(text: str, source: str, what: str) -> dict[str, Any]:
    if _bracket_depth(text, MAX_NESTING) > MAX_NESTING:
        raise _too_deep(source, what)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"not valid TOML: {err}", source=source, hint="see https://toml.io for the syntax") from err
    except RecursionError:
        raise _too_deep(source, what) from None
    if nesting(data) > MAX_NESTING:
        raise _too_deep(source, what)
    return data


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    return parse_toml(read_text(path, what), str(path), what)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number; write a finite number")


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"integer of {len(text)} digits; at most {MAX_INT_DIGITS}")
    return int(text)


def parse_json(text: str, source: str, what: str) -> Any:
    if _bracket_depth(text, MAX_NESTING) > MAX_NESTING:
        raise _too_deep(source, what)
    try:
        return json.loads(text, parse_constant=_no_constant, parse_int=_int)
    except json.JSONDecodeError as err:
        raise ModelError(f"not valid JSON: {err}", source=source, hint="check the syntax near that position") from err
    except ValueError as err:
        raise ModelError(f"not valid JSON for underact: {err}", source=source) from err
    except RecursionError:
        raise _too_deep(source, what) from None


def read_json(path: str | Path, what: str) -> Any:
    return parse_json(read_text(path, what), str(path), what)
