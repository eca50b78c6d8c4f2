"""On-disk cache of derived models, keyed by the model's content and the toolkit's versions.

Location: ``$UNDERACT_CACHE_DIR`` or ``~/.cache/underact``. Entries are pickles written
atomically (temporary file + rename); an unreadable entry is ignored and rebuilt.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path

import sympy as sp

from underact.derive.model import DerivedModel
from underact.derive.resolve import Resolved, resolve
from underact.derive.spec import ModelSpec

FORMAT = 4  # bump when DerivedModel's layout changes


def cache_dir() -> Path:
    return Path(os.environ.get("UNDERACT_CACHE_DIR") or Path.home() / ".cache" / "underact")


def cache_key(res: Resolved) -> str:
    from underact.derive.version import __version__

    h = hashlib.sha256()
    for part in (f"format={FORMAT}", f"underact={__version__}", f"sympy={sp.__version__}", res.fingerprint()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old or the new file, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def cached_derive(
    spec: ModelSpec | Resolved,
    derive: Callable[[Resolved], DerivedModel],
    *,
    use_cache: bool = True,
) -> tuple[DerivedModel, bool]:
    """Return (model, came_from_cache). ``derive`` runs on a miss or with ``use_cache=False``."""
    res = spec if isinstance(spec, Resolved) else resolve(spec)
    path = cache_dir() / f"{res.name}-{cache_key(res)[:32]}.pkl"
    if use_cache and path.exists():
        try:
            with path.open("rb") as f:
                model = pickle.load(f)
            if isinstance(model, DerivedModel):
                return model, True
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            pass  # stale or damaged entry: derive again and overwrite it
    model = derive(res)
    if use_cache:
        with contextlib.suppress(OSError):  # a read-only home must not stop a derivation
            write_atomic(path, pickle.dumps(model, protocol=pickle.HIGHEST_PROTOCOL))
    return model, False
