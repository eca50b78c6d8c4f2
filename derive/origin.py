"""Where a model came from — enough to load it again (a generated folder's manifest records it).

``underact.load(source, links=…, passive=…, lock=…)`` and every command's MODEL argument record a
:class:`ModelOrigin` on the model they return; ``underact generate`` writes it into the manifest,
and ``underact validate --folder`` / ``ua.validate(folder)`` read it back to judge the folder's C.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from underact.derive.errors import ModelError

if TYPE_CHECKING:
    from underact.derive.codegen.manifest import OriginEntry


@dataclass(frozen=True)
class ModelOrigin:
    """How a model was asked for.

    source: a built-in model's name, or a model file's absolute path (.toml, .urdf); links: the nlink
    family's number of links; passive: a URDF's passive joints (nlink: joint numbers); lock: URDF joints held
    at a position [rad or m]; file_sha256: the model file's digest when it was read (None: a built-in).
    """

    source: str
    links: int | None = None
    passive: tuple[str, ...] | None = None
    lock: tuple[tuple[str, float], ...] = ()
    file_sha256: str | None = None

    @classmethod
    def of(
        cls,
        source: str | Path,
        links: int | None = None,
        passive: Sequence[str] | None = None,
        lock: Mapping[str, float] | None = None,
    ) -> ModelOrigin:
        """The origin of a model loaded from ``source`` with these options (a file's path made absolute)."""
        text = str(source)
        path = Path(text)
        digest = None
        if path.suffix in (".toml", ".urdf") and path.is_file():
            text = str(path.resolve())
            digest = file_digest(path)
        return cls(
            text,
            links,
            tuple(str(p) for p in passive) if passive is not None else None,
            tuple(sorted((str(k), float(v)) for k, v in (lock or {}).items())),
            digest,
        )

    def as_dict(self) -> OriginEntry:
        """Its JSON form (the manifest's ``origin``)."""
        return {
            "source": self.source,
            "links": self.links,
            "passive": list(self.passive) if self.passive is not None else None,
            "lock": dict(self.lock),
            "file_sha256": self.file_sha256,
        }

    @classmethod
    def from_dict(cls, data: object, where: str) -> ModelOrigin:
        """Read back :meth:`as_dict`'s form; ``where`` (a manifest's path) is named in errors."""
        if not isinstance(data, Mapping) or not isinstance(data.get("source"), str):
            raise ModelError("not a model origin", field=f"{where}: origin", value=data, hint="regenerate the folder")
        links, passive, lock = data.get("links"), data.get("passive"), data.get("lock") or {}
        if links is not None and not isinstance(links, int):
            raise ModelError("links must be an integer", field=f"{where}: origin.links", value=links)
        if passive is not None and not (isinstance(passive, list) and all(isinstance(p, str) for p in passive)):
            raise ModelError("passive must be a list of joint names", field=f"{where}: origin.passive", value=passive)
        if not isinstance(lock, Mapping) or not all(isinstance(v, (int, float)) for v in lock.values()):
            raise ModelError("lock must map joints to numbers", field=f"{where}: origin.lock", value=lock)
        digest = data.get("file_sha256")
        return cls(
            data["source"],
            links,
            tuple(passive) if passive is not None else None,
            tuple(sorted((str(k), float(v)) for k, v in lock.items())),
            digest if isinstance(digest, str) else None,
        )


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()
