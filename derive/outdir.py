"""Replacing an output folder without losing anything the project did not write.

``underact generate --out DIR`` swaps a freshly written folder in for ``DIR`` atomically
(readers see the old folder or the new one, never a mix). Before the swap
:func:`check_replaceable` decides whether ``DIR`` may go:

- absent, or an empty folder: yes;
- a folder holding a previous output (its ``manifest.json`` says underact wrote it and
  lists its files) plus only the build products of its own Makefile/CMakeLists: yes;
- anything else (a file, a folder with other files, a manifest not ours): refused with an
  error that lists what would be lost, unless ``force`` (``--force``) is given;
- a symbolic link is followed explicitly: its target folder is the one replaced, the link
  stays; a dangling link is refused.

Temporary folders of interrupted runs (``.DIR.partial-*``, ``.DIR.old-*``) carry the PID
of the process that made them and are removed once that process is gone.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Final

from underact.derive.errors import OutputRefused

MANIFEST = "manifest.json"
WRITER: Final = "underact generate"
# what the generated Makefile / CMakeLists.txt write beside the sources when built in place
BUILD_PRODUCTS = ("*_library.h", ".precision-*", "*.o", "*.a", "build", "CMakeFiles", "CMakeCache.txt")
OWNER = ".underact-owner"  # inside a temporary folder: the PID of the process writing it
SHOWN = 8  # files named in a refusal


def user_umask() -> int:
    """The process's umask, read without changing it where the system tells (Linux), else set and restored."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def resolve_target(out: Path) -> Path:
    """The folder to replace: ``out`` made absolute, a symbolic link followed to its target."""
    out = Path(os.path.abspath(out))
    if out.is_symlink():
        target = Path(os.path.realpath(out))
        if not target.exists() and not target.is_symlink():
            raise OutputRefused(
                f"{out} is a symbolic link to {target}, which does not exist",
                hint="create the target folder, or give --out a real folder",
            )
        return target
    return out


def json_written_by(path: Path, writer: str, limit: int = 50_000_000) -> bool:
    """Whether ``path`` is a JSON object (of at most ``limit`` bytes) whose ``writer`` is ``writer``: a file a
    command of ours wrote and may replace (a tune search, a results record)."""
    try:
        if path.stat().st_size > limit:
            return False
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and data.get("writer") == writer


def _previous_output(folder: Path) -> set[str] | None:
    """The files a previous run listed in ``folder/manifest.json``, or None if it is not ours."""
    path = folder / MANIFEST
    try:
        if path.stat().st_size > 10_000_000:
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("files"), dict):
        return None
    if data.get("written_by", WRITER) != WRITER or "inputs_hash" not in data:
        return None
    files = data["files"]
    return {str(k) for k in files} | {MANIFEST}


def _is_build_product(name: str) -> bool:
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in BUILD_PRODUCTS)


def foreign_entries(folder: Path) -> list[str]:
    """Entries of ``folder`` that a replacement would delete but the project did not write."""
    entries = sorted(p.name for p in folder.iterdir())
    if not entries:
        return []
    ours = _previous_output(folder)
    if ours is None:
        return entries
    return [e for e in entries if e not in ours and not _is_build_product(e)]


def check_replaceable(out: Path, *, force: bool = False) -> Path:
    """Return the folder that will be replaced; raise OutputRefused if replacing it could lose data.

    out: the ``--out`` path as given. force: replace a folder that is not a previous output too.
    """
    target = resolve_target(out)
    if not target.exists():
        return target
    if not target.is_dir():
        raise OutputRefused(
            f"{target} is a file, not a folder: generate writes a folder of files",
            hint="give --out a new or empty folder (the file is left as it is)",
        )
    try:
        foreign = foreign_entries(target)
    except OSError as err:
        raise OutputRefused(f"cannot list {target}: {err.strerror}", hint="check its permissions") from err
    if foreign and not force:
        shown = ", ".join(foreign[:SHOWN]) + (f" and {len(foreign) - SHOWN} more" if len(foreign) > SHOWN else "")
        raise OutputRefused(
            f"{target} is not empty and is not a previous output of {WRITER} (would delete: {shown})",
            hint="give a new or empty folder, or add --force to replace the folder and everything in it",
        )
    return target


RESULTS_MARK = ".underact-results"  # in a folder that simulate / firmware write their results into


def results_folder(out: Path, *, force: bool = False) -> Path:
    """A folder to write results into (files are added or replaced; nothing else is deleted).

    Created if absent; used if empty or marked as one underact wrote before (RESULTS_MARK); a file, or
    a folder holding other things, is refused unless ``force``.
    """
    target = resolve_target(out)
    if target.exists() and not target.is_dir():
        raise OutputRefused(f"{target} is a file, not a folder", hint="give --out a new or empty folder")
    if target.is_dir() and not (target / RESULTS_MARK).exists() and not force:
        try:
            entries = sorted(p.name for p in target.iterdir())
        except OSError as err:
            raise OutputRefused(f"cannot list {target}: {err.strerror}", hint="check its permissions") from err
        if entries:
            shown = ", ".join(entries[:SHOWN]) + (f" and {len(entries) - SHOWN} more" if len(entries) > SHOWN else "")
            raise OutputRefused(
                f"{target} holds files underact did not write ({shown}); results would overwrite same-named ones",
                hint="give a new or empty folder",
            )
    try:
        target.mkdir(parents=True, exist_ok=True)
        (target / RESULTS_MARK).write_text("results written by underact; the folder may be reused by it\n")
    except OSError as err:
        raise OutputRefused(f"cannot write {target}: {err.strerror}", hint="choose a writable --out") from err
    return target


def _owner_alive(folder: Path) -> bool:
    try:
        pid = int((folder / OWNER).read_text().strip())
    except (OSError, ValueError):
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_leftovers(target: Path) -> list[Path]:
    """Remove temporary folders that interrupted runs left beside ``target``; return them."""
    removed = []
    for prefix in (f".{target.name}.old-", f".{target.name}.partial-"):
        for p in sorted(target.parent.glob(prefix + "*")):
            if not p.is_dir() or p.is_symlink() or not (p / OWNER).exists() or _owner_alive(p):
                continue
            kept = p / "folder"
            if prefix.endswith(".old-") and kept.is_dir() and not target.exists() and not target.is_symlink():
                os.replace(kept, target)  # killed between the two renames of a swap: the old folder comes back
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def make_partial(target: Path) -> Path:
    """A new temporary folder beside ``target``, marked with this process's PID."""
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(target)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    tmp.chmod(0o777 & ~user_umask())  # the output folder as mkdir would make it (mkdtemp's are 0700)
    (tmp / OWNER).write_text(str(os.getpid()))
    return tmp


def swap_in(tmp: Path, target: Path, *, force: bool = False) -> None:
    """Replace ``target`` by ``tmp`` (made by :func:`make_partial`): readers see the old folder or the new one.

    What ``target`` holds is checked again at the swap (a file added while the output was being written is not
    deleted: the swap is undone and refused, unless ``force``). A ``target`` that cannot be renamed — a mount
    point, such as a container's volume — is written in place instead (:func:`write_in_place`)."""
    (tmp / OWNER).unlink()
    if target.exists() and os.path.ismount(target):
        write_in_place(tmp, target, force=force)
        return
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        (old / OWNER).write_text(str(os.getpid()))
        moved = old / "folder"
        try:
            os.replace(target, moved)
        except OSError as err:  # a bind mount os.path.ismount does not see: busy
            shutil.rmtree(old, ignore_errors=True)
            if err.errno not in (errno.EBUSY, errno.EXDEV):
                raise
            write_in_place(tmp, target, force=force)
            return
        foreign = [] if force else foreign_entries(moved)
        if foreign:
            os.replace(moved, target)  # undone: the folder is back as it was, with the newcomer
            shutil.rmtree(old, ignore_errors=True)
            raise OutputRefused(
                f"{target} gained files while the output was being written ({', '.join(foreign[:SHOWN])}); "
                "nothing was replaced",
                hint="run again once nothing else writes there, or give another --out",
            )
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_in_place(tmp: Path, target: Path, *, force: bool = False) -> None:
    """Move ``tmp``'s files into the folder ``target`` one by one, each atomically (a rename within ``target``),
    then remove what the previous output listed and this one does not; ``tmp`` goes. Used where ``target``
    itself cannot be renamed (a mount point). Files the project did not write are refused first (``force``
    keeps them: in place, nothing of the user's is deleted)."""
    foreign = [] if force else foreign_entries(target)
    if foreign:
        raise OutputRefused(
            f"{target} is not empty and is not a previous output of {WRITER} (would mix with: "
            f"{', '.join(foreign[:SHOWN])})",
            hint="give a new or empty folder",
        )
    previous = _previous_output(target) or set()
    new = {p.name for p in tmp.iterdir()}
    for name in sorted(new - {MANIFEST}) + [MANIFEST]:  # the manifest last: it lists a complete output
        source = tmp / name
        if source.is_dir():
            staged = target / f".{name}.in-place-{os.getpid()}"
            shutil.rmtree(staged, ignore_errors=True)
            shutil.copytree(source, staged)
            if (target / name).is_dir() and not (target / name).is_symlink():
                shutil.rmtree(target / name)
            os.replace(staged, target / name)
        else:
            staged = target / f".{name}.in-place-{os.getpid()}"
            shutil.copyfile(source, staged)
            os.replace(staged, target / name)
    for name in sorted(previous - new):
        stale = target / name
        if stale.is_file() or stale.is_symlink():
            stale.unlink()
    shutil.rmtree(tmp, ignore_errors=True)


def discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        shutil.rmtree(tmp)
