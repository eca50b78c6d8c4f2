"""On-disk cache of derived models, keyed by the model's content and the toolkit's versions.

Location: ``$UNDERACT_CACHE_DIR`` or ``~/.cache/underact``.

An entry is data, never code: a JSON document holding only what the derivation computed
(H, C, G, F, B, T, V and the regressor, each expression as sympy's ``srepr`` text) and
the SHA-256 of that payload bound to the entry's key. Loading reads the JSON, checks the
format, the key and the hash, and rebuilds every expression with :func:`read_srepr`, a
reader of the ``srepr`` grammar that accepts only sympy's arithmetic and the functions a
model may use, and only the model's own symbols (no ``eval``, no ``pickle``). Everything
else in the model (names, parameter sets, profile, set points) comes from the spec being
derived, so an entry cannot change it. An entry that fails any check, for any reason, is
derived again and overwritten; ``use_cache=False`` derives again and refreshes the entry.

The hash detects damage (truncation, flipped bytes, a hand edit); it is not a signature:
whoever can write the cache folder can write the user's home, and what they write there
is still only read as data.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import json
import os
import re
import stat
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import sympy as sp

from underact.derive.lagrange import derive_model, recursive_model, shell_model
from underact.derive.model import DerivedModel, Model, Regressor
from underact.derive.outdir import user_umask
from underact.derive.resolve import Resolved, resolve
from underact.derive.spec import ModelSpec

FORMAT = 5  # 5: JSON of srepr text with a content hash (was: pickle)
MAX_ENTRY_BYTES = 256 * 1024 * 1024  # larger files are not read (derived again instead)
NAME_CHARS = 40  # the model-name part of an entry's file name


def cache_dir() -> Path:
    return Path(os.environ.get("UNDERACT_CACHE_DIR") or Path.home() / ".cache" / "underact")


def cache_key(res: Resolved) -> str:
    from underact.derive.version import __version__

    h = hashlib.sha256()
    for part in (f"format={FORMAT}", f"underact={__version__}", f"sympy={sp.__version__}", res.fingerprint()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def entry_path(res: Resolved) -> Path:
    """``<name>-<key>.json`` with the name reduced to ``[A-Za-z0-9_-]`` and at most NAME_CHARS characters."""
    name = re.sub(r"[^A-Za-z0-9_-]", "_", res.name)[:NAME_CHARS] or "model"
    return cache_dir() / f"{name}-{cache_key(res)[:32]}.json"


def read_regular(path: Path, limit: int) -> bytes:
    """The bytes of ``path`` if it is a regular file (not a symlink, FIFO, device or folder) of at most ``limit``
    bytes, read without blocking and never past the limit; OSError otherwise (a cache entry that is a link to
    /dev/zero or a FIFO would otherwise fill the memory or hang)."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise OSError(f"{path} is not a regular file")
        if info.st_size > limit:
            raise OSError(f"{path} is larger than {limit} bytes")
        chunks, size = [], 0
        while chunk := os.read(fd, min(1 << 20, limit + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise OSError(f"{path} grew past {limit} bytes")
        return b"".join(chunks)
    finally:
        os.close(fd)


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old or the new file, never a part."""
    write_atomic_chunks(path, [data])


def write_atomic_chunks(path: Path, chunks: Iterable[bytes]) -> None:
    """Write ``chunks`` one after the other to ``path`` (bounded memory: a large file made as it is written)
    so that readers see the old or the new file, never a part; the file gets the user's umask."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:NAME_CHARS]}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~user_umask())  # what open() would have made (mkstemp's files are 0600)
        with os.fdopen(fd, "wb") as f:
            for chunk in chunks:
                f.write(chunk)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# --- the srepr reader -------------------------------------------------------------------

_CLASSES: dict[str, Callable[..., sp.Expr]] = {
    "Add": sp.Add,
    "Mul": sp.Mul,
    "Pow": sp.Pow,
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "exp": sp.exp,
    "log": sp.log,
    "asin": sp.asin,
    "acos": sp.acos,
    "atan": sp.atan,
    "atan2": sp.atan2,
    "sign": sp.sign,
    "Abs": sp.Abs,
    "tanh": sp.tanh,
}
_CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "E": sp.E}
MAX_DIGITS = 4000  # of an integer literal in an entry


class EntryRejected(ValueError):
    """A cache entry is not what this version writes; the caller derives again."""


def read_srepr(text: str, symbols: Mapping[str, sp.Symbol]) -> sp.Expr:
    """The expression that ``sympy.srepr`` printed as ``text``, built from the allowed classes only.

    symbols: the names a ``Symbol('…')`` may take, mapped to the model's own symbols.
    Raises EntryRejected on anything else (another call, an attribute, a keyword, a name).
    """
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError, MemoryError, RecursionError) as err:
        raise EntryRejected(f"not srepr text: {err}") from err
    return _build(tree.body, symbols)


def _literal_str(node: ast.expr) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    raise EntryRejected("expected a string literal")


def _literal_int(node: ast.expr) -> int:
    sign = 1
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        sign, node = -1, node.operand
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return sign * node.value
    raise EntryRejected("expected an integer literal")


def _build(node: ast.expr, symbols: Mapping[str, sp.Symbol]) -> sp.Expr:
    if isinstance(node, ast.Name) and node.id in _CONSTANTS:
        return _CONSTANTS[node.id]
    if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Name):
        raise EntryRejected(f"unexpected {type(node).__name__}")
    fn, args = node.func.id, node.args
    if fn == "Symbol":
        if len(args) != 1:
            raise EntryRejected("Symbol takes one name")
        name = _literal_str(args[0])
        if name not in symbols:
            raise EntryRejected(f"unknown symbol {name[:40]!r}")
        return symbols[name]
    if node.keywords:
        raise EntryRejected(f"{fn} with keywords")
    if fn == "Integer" and len(args) == 1:
        return sp.Integer(_literal_int(args[0]))
    if fn == "Rational" and len(args) == 2:
        return sp.Rational(_literal_int(args[0]), _literal_int(args[1]))
    if fn in ("Zero", "One", "NegativeOne", "Half") and not args:
        return {"Zero": sp.S.Zero, "One": sp.S.One, "NegativeOne": sp.S.NegativeOne, "Half": sp.S.Half}[fn]
    if fn in _CLASSES:
        return _CLASSES[fn](*(_build(a, symbols) for a in args))
    raise EntryRejected(f"call of {fn[:40]!r} is not allowed")


# --- entries ------------------------------------------------------------------------------


def _matrix(M: sp.Matrix) -> list[list[str]]:
    return [[sp.srepr(M[i, j]) for j in range(M.shape[1])] for i in range(M.shape[0])]


def _payload(model: DerivedModel) -> dict[str, Any]:
    reg = model.regressor
    return {
        "H": _matrix(model.H),
        "C": _matrix(model.C),
        "G": _matrix(model.G),
        "F": _matrix(model.F),
        "B": _matrix(model.B),
        "T": sp.srepr(model.T),
        "V": sp.srepr(model.V),
        "Y": _matrix(reg.Y),
        "theta": [sp.srepr(t) for t in reg.theta],
        "Y_base": _matrix(reg.Y_base),
        "theta_base": [sp.srepr(t) for t in reg.theta_base],
        "regressor_method": reg.method,
        "method": model.method,
        "seconds": model.seconds,
    }


def _digest(key: str, payload_text: str) -> str:
    return hashlib.sha256(f"{key}\0{payload_text}".encode()).hexdigest()


def dumps_entry(model: DerivedModel, key: str) -> bytes:
    """The bytes of a cache entry for ``model`` under ``key``."""
    payload = json.dumps(_payload(model), separators=(",", ":"))
    head = {"format": FORMAT, "key": key, "sha256": _digest(key, payload)}
    return (json.dumps(head) + "\n" + payload + "\n").encode()


def loads_entry(data: bytes, key: str, res: Resolved, template: DerivedModel | None = None) -> DerivedModel:
    """The model an entry holds, checked against ``key``; EntryRejected if anything is off.

    res: the spec being derived (gives every field that is not a derivation product).
    """
    try:
        text = data.decode("utf-8")
        head_text, payload_text = text.split("\n", 1)
        head = json.loads(head_text)
        payload_text = payload_text.rstrip("\n")
    except (UnicodeDecodeError, ValueError) as err:
        raise EntryRejected(f"unreadable: {err}") from err
    if not isinstance(head, dict) or head.get("format") != FORMAT or head.get("key") != key:
        raise EntryRejected("another format or key")
    if head.get("sha256") != _digest(key, payload_text):
        raise EntryRejected("content hash does not match (damaged or edited)")
    try:
        p = json.loads(payload_text)
    except ValueError as err:
        raise EntryRejected(f"unreadable payload: {err}") from err
    symbols = {str(s): s for s in list(res.parameters) + res.coordinates + res.velocities + res.accelerations}

    def expr(t: Any) -> sp.Expr:
        if not isinstance(t, str):
            raise EntryRejected("expected expression text")
        return read_srepr(t, symbols)

    def matrix(rows: Any, shape: tuple[int, int] | None = None) -> sp.Matrix:
        if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
            raise EntryRejected("expected a matrix")
        M = sp.Matrix([[expr(e) for e in r] for r in rows]) if rows and rows[0] else sp.zeros(len(rows), 0)
        if shape is not None and M.shape != shape:
            raise EntryRejected(f"matrix of shape {M.shape}, expected {shape}")
        return M

    n = len(res.coordinates)
    m = len(res.actuated)
    try:
        theta = [expr(t) for t in p["theta"]]
        theta_base = [expr(t) for t in p["theta_base"]]
        reg = Regressor(
            Y=matrix(p["Y"], (n, len(theta))),
            theta=theta,
            Y_base=matrix(p["Y_base"], (n, len(theta_base))),
            theta_base=theta_base,
            method=str(p["regressor_method"]),
        )
        products = {
            "H": matrix(p["H"], (n, n)),
            "C": matrix(p["C"], (n, n)),
            "G": matrix(p["G"], (n, 1)),
            "F": matrix(p["F"], (n, 1)),
            "B": matrix(p["B"], (n, m)),
            "T": expr(p["T"]),
            "V": expr(p["V"]),
            "method": str(p["method"]),
            "seconds": float(p["seconds"]),
        }
    except (KeyError, TypeError, ValueError, IndexError, RecursionError, sp.SympifyError) as err:
        raise EntryRejected(f"malformed payload: {err}") from err
    if template is None:
        raise EntryRejected("no model to fill")
    return replace(template, regressor=reg, **products)


def load_model(
    spec: ModelSpec | Resolved,
    *,
    use_cache: bool = True,
    time_limit: float | None = 60.0,
    progress: Callable[[str, int, int], None] | None = None,
) -> Model:
    """The model of ``spec``: its closed form from the cache, or derived (and cached) where its estimate is within
    ``time_limit`` seconds (None: no limit), else its :class:`~underact.derive.model.RecursiveModel` (whose
    ``closed_form_cost`` says why). Prints nothing; ``progress(stage, k, total)`` hears of a derivation's steps."""
    from underact.derive.errors import ClosedFormTooCostly

    res = spec if isinstance(spec, Resolved) else resolve(spec)
    try:
        model, _ = cached_derive(res, lambda r: derive_model(r, progress, time_limit), use_cache=use_cache)
    except ClosedFormTooCostly as err:
        return recursive_model(res, f"closed form estimated at {err.cost}, over the limit of {time_limit:g} s")
    return model


def cached_derive(
    spec: ModelSpec | Resolved,
    derive: Callable[[Resolved], DerivedModel],
    *,
    use_cache: bool = True,
) -> tuple[DerivedModel, bool]:
    """Return (model, came_from_cache). ``derive`` runs on a miss, on a rejected entry, or with ``use_cache=False``
    (which also refreshes the entry)."""
    res = spec if isinstance(spec, Resolved) else resolve(spec)
    key = cache_key(res)
    path = entry_path(res)
    if use_cache:
        with contextlib.suppress(OSError, EntryRejected, RecursionError, MemoryError):
            data = read_regular(path, MAX_ENTRY_BYTES)
            limit = sys.getrecursionlimit()
            try:
                sys.setrecursionlimit(max(limit, 20_000))
                return loads_entry(data, key, res, shell_model(res)), True
            finally:
                sys.setrecursionlimit(limit)
    model = derive(res)
    with contextlib.suppress(OSError):  # a read-only home must not stop a derivation
        write_atomic(path, dumps_entry(model, key))
    return model, False
