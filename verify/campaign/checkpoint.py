"""A campaign's checkpoint: every finished sample written as it arrives, so that a stopped campaign resumes.

The file is JSON lines: a header naming the campaign and its fingerprint (the SHA-256 of the compiled library
and of the loop's numbers: what a sample's outcome depends on), then one :class:`SampleOutcome` per line,
flushed and synced batch by batch. JSON carries every float exactly (shortest round-trip repr), so a resumed
campaign's outcomes are bit for bit the ones the first run computed. A line cut by a kill mid-write is the last
one and is dropped on reading.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any

from underact.derive.errors import UnderactError
from underact.verify.campaign.loop import LibraryBlob, SampleOutcome
from underact.verify.campaign.spec import CampaignSetup

WRITER = "underact campaign checkpoint"
MAX_LINE = 1 << 20  # [bytes] a sample's line is a few KB; a longer one is not ours


def fingerprint(setup: CampaignSetup, blob: LibraryBlob) -> str:
    """What a sample's outcome depends on: underact's version, the library's digest and the loop's numbers (seed,
    ranges, sensors, timing, success rule)."""
    from underact.derive.version import __version__

    config = json.dumps(asdict(setup.config), sort_keys=True, default=str)
    # the version too: the judging of a trace (settle time, errors) is Python and may change with it
    return hashlib.sha256(f"{__version__}\n{blob.sha256}\n{config}".encode()).hexdigest()


class Checkpoint:
    """The checkpoint file of one campaign at ``path``: :meth:`open` it (fresh, or resumed), then
    :meth:`append` each batch as it arrives; ``resumed`` counts the lines a resumed file already had."""

    def __init__(self, path: Path, handle: IO[str], resumed: int) -> None:
        self.path = path
        self._handle = handle
        self.resumed = resumed

    @classmethod
    def open(
        cls,
        path: Path,
        name: str,
        fingerprint: str,
        total: int,
        resume: bool,
        sink: Callable[[SampleOutcome], None] = lambda outcome: None,
    ) -> Checkpoint:
        """A fresh checkpoint (any earlier file at ``path`` is replaced), or with ``resume`` the file's finished
        samples, each handed to ``sink`` as it is read (nothing of the file is held here), refused when it is
        another campaign's (its fingerprint differs)."""
        header = {"writer": WRITER, "campaign": name, "fingerprint": fingerprint, "samples": total}
        if resume and (path.exists() or path.is_symlink()):
            resumed, whole = _read(path, header, sink)
            handle = path.open("a", encoding="utf-8")
            handle.truncate(whole)  # a line cut by a kill goes; appends start on a line of their own
            return cls(path, handle, resumed)
        tmp = path.with_name(f".{path.name}.tmp")
        with tmp.open("w", encoding="utf-8") as f:
            f.write(json.dumps(header) + "\n")
        os.replace(tmp, path)
        return cls(path, path.open("a", encoding="utf-8"), 0)

    def append(self, outcomes: Iterable[SampleOutcome]) -> None:
        """Write ``outcomes``, one line each, and push them to the disk."""
        self._handle.write("".join(json.dumps(asdict(o)) + "\n" for o in outcomes))
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        self._handle.close()


def _read(path: Path, header: dict[str, Any], sink: Callable[[SampleOutcome], None]) -> tuple[int, int]:
    """Each finished sample of the checkpoint at ``path`` (a regular file) to ``sink``, after checking that its
    header is ``header``'s campaign; returns (lines read, the length of the whole lines [bytes]); a last line cut
    short is not counted."""
    if path.is_symlink() or not path.is_file():
        raise UnderactError(f"{path}: not a regular file, so not a checkpoint to resume from (fix: a new --out)")
    count = 0
    with path.open("rb") as f:
        first = f.readline(MAX_LINE)
        try:
            theirs = json.loads(first)
        except (json.JSONDecodeError, UnicodeDecodeError):
            theirs = None
        if not isinstance(theirs, dict) or theirs.get("writer") != WRITER:
            raise UnderactError(f"{path} is not an underact campaign checkpoint: resume refused (fix: a new --out)")
        if theirs.get("fingerprint") != header["fingerprint"] or theirs.get("samples") != header["samples"]:
            raise UnderactError(
                f"{path} is the checkpoint of another campaign (its scenario, samples, seed, rig or controller differ "
                f"from {header['campaign']!r} now): resume refused (fix: run the same scenario and --samples, or a new "
                "--out without --resume)"
            )
        whole = f.tell()
        for line in iter(lambda: f.readline(MAX_LINE), b""):
            if not line.endswith(b"\n"):
                break  # cut by a kill mid-write: that batch runs again
            try:
                outcome = SampleOutcome(**json.loads(line))
            except (json.JSONDecodeError, UnicodeDecodeError, TypeError) as err:
                raise UnderactError(f"{path}: a damaged line ({err}): resume refused (fix: a new --out)") from err
            if not 0 <= outcome.index < header["samples"]:
                raise UnderactError(f"{path}: sample {outcome.index} is outside the campaign's {header['samples']}")
            sink(outcome)
            count += 1
            whole = f.tell()
    return count, whole
