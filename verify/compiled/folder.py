"""Judge a generated folder as it is: ``underact validate --folder DIR`` and ``ua.validate(folder)``.

The folder's ``manifest.json`` (written by ``underact generate``) says where the model came from
(``origin``), its parameter set and what built each controller (``request``). The model and laws are
rebuilt from them (or given), the inputs hash must match the manifest's — the folder was generated from
exactly these inputs by this version of the generator — and the folder's own C files, copied to a
build folder of the project's (nothing is written into DIR), are compiled and judged like
:func:`~underact.verify.compiled.validate.validate`'s. Files changed since generation are listed.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from underact.derive.cache import load_model
from underact.derive.codegen.functions import c_name
from underact.derive.codegen.generate import _inputs_hash
from underact.derive.controllers.law import ControllerLaw
from underact.derive.controllers.request import requested_laws, settings_request
from underact.derive.errors import ModelError
from underact.derive.lagrange import recursive_model
from underact.derive.model import Model
from underact.derive.models import load as load_spec
from underact.derive.origin import ModelOrigin, file_digest
from underact.derive.outdir import MANIFEST, WRITER, results_folder
from underact.derive.resolve import resolve
from underact.verify.compiled.validate import ValidationReport, compile_folder, judge_library

MAX_MANIFEST_BYTES = 10_000_000


@dataclass(frozen=True)
class GeneratedFolder:
    """A generated folder with the model and laws it was generated from.

    path: the folder; manifest: its manifest.json; edited: the files whose bytes differ from the manifest's
    hashes (changed by hand since generation); missing: files the manifest lists that are gone.
    """

    path: Path
    manifest: dict[str, Any]
    model: Model
    laws: tuple[ControllerLaw, ...]
    edited: tuple[str, ...]
    missing: tuple[str, ...]

    @property
    def precision(self) -> str:
        return str(self.manifest.get("options", {}).get("precision", "double"))


def read_manifest(folder: Path) -> dict[str, Any]:
    """``folder/manifest.json`` as written by ``underact generate`` (ModelError naming the file otherwise)."""
    path = folder / MANIFEST
    if not folder.is_dir():
        raise ModelError(
            "no such folder", field="folder", value=str(folder), hint="give a folder underact generate wrote"
        )
    try:
        if path.stat().st_size > MAX_MANIFEST_BYTES:
            raise ModelError("manifest larger than 10 MB: not one of ours", source=str(path))
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelError(
            "not a generated folder: it has no manifest.json",
            field="folder",
            value=str(folder),
            hint="give a folder written by underact generate (or ua.generate)",
        ) from None
    except (OSError, ValueError) as err:
        raise ModelError(f"unreadable manifest: {err}", source=str(path), hint="regenerate the folder") from None
    required = ("model", "inputs_hash", "files", "options", "controllers")
    if not isinstance(data, dict) or data.get("written_by") != WRITER or any(k not in data for k in required):
        raise ModelError(
            "not a manifest written by underact generate",
            source=str(path),
            hint="regenerate the folder with underact generate",
        )
    return data


def _model_from(manifest: dict[str, Any], where: str, use_cache: bool) -> Model:
    """The model a manifest's ``origin`` names, with its parameter set, closed form or recursive as generated."""
    if manifest.get("origin") is None:
        raise ModelError(
            "the folder's model was built in code, not loaded from a name or a file: it cannot be loaded again",
            source=where,
            field="origin",
            hint="pass the model: ua.validate(folder, model=…)",
        )
    origin = ModelOrigin.from_dict(manifest["origin"], where)
    if origin.file_sha256 is not None:
        path = Path(origin.source)
        if not path.is_file():
            raise ModelError(
                "the model file the folder was generated from is gone",
                source=where,
                field="origin.source",
                value=origin.source,
                hint="pass the model: ua.validate(folder, model=ua.load(FILE)) or --model FILE",
            )
        if file_digest(path) != origin.file_sha256:
            raise ModelError(
                "the model file changed since the folder was generated: the folder is not its C any more",
                source=where,
                field="origin.source",
                value=origin.source,
                hint=f"regenerate: {manifest.get('regenerate', 'underact generate')}",
            )
    spec = load_spec(origin.source, origin.links, origin.passive, dict(origin.lock) or None)
    if manifest.get("closed_form", True):
        model = load_model(spec, use_cache=use_cache, time_limit=None)
    else:
        model = recursive_model(resolve(spec), "generated with the recursive kernels")
    model = model.with_parameter_set(str(manifest.get("parameter_set") or model.parameter_set))
    return replace(model, origin=origin)


def _laws_from(manifest: dict[str, Any], model: Model, where: str) -> tuple[ControllerLaw, ...]:
    """The laws the manifest's controllers were built by, rebuilt on ``model``: each by its ``request``, or
    (none recorded) as one of the model's profile's own laws."""
    laws = []
    defaults: dict[str, ControllerLaw] | None = None
    for name, entry in manifest["controllers"].items():
        asked = entry.get("request") if isinstance(entry, dict) else None
        if asked is None:
            defaults = defaults if defaults is not None else {law.name: law for law in model.profile.controllers(model)}
            if name not in defaults:
                raise ModelError(
                    f"controller {name} is none of the model's own laws ({', '.join(defaults) or 'none'}) and the "
                    "manifest does not say what built it",
                    source=where,
                    field=f"controllers.{name}",
                    hint="pass the laws: ua.validate(folder, laws=[…])",
                )
            laws.append(defaults[name])
            continue
        if not isinstance(asked, dict):
            raise ModelError("not a controller request", source=where, field=f"controllers.{name}.request", value=asked)
        try:
            request = settings_request(asked.get("controller"), asked.get("set_point"), asked.get("settings") or {})
            rebuilt = requested_laws(model, request)
        except ModelError as err:
            raise ModelError(
                f"controller {name} cannot be rebuilt from the manifest: {err.reason}",
                source=where,
                field=f"controllers.{name}.request",
                value=asked,
                hint="pass the laws: ua.validate(folder, laws=[…])",
            ) from None
        laws += [law for law in rebuilt if law.name == name] or rebuilt[:1]
    return tuple(laws)


def _file_changes(folder: Path, manifest: dict[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    edited, missing = [], []
    for name, digest in sorted(manifest["files"].items()):
        path = folder / name
        if not path.is_file():
            missing.append(name)
        elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            edited.append(name)
    return tuple(edited), tuple(missing)


def open_folder(
    folder: str | Path,
    *,
    model: Model | None = None,
    laws: Sequence[ControllerLaw] | None = None,
    use_cache: bool = True,
) -> GeneratedFolder:
    """A generated folder with its model and laws, checked to be what it says it is.

    Parameters
    ----------
    folder : a folder written by ``underact generate`` / ``ua.generate``.
    model, laws : the model and laws it was generated from (None: rebuilt from the manifest's ``origin``,
        ``parameter_set`` and each controller's ``request``).

    Raises
    ------
    ModelError : no manifest, a model or law that cannot be rebuilt, or inputs other than the folder's
        (the inputs hash differs: the model, the laws, the options or the generator's version changed).
    """
    path = Path(folder)
    manifest = read_manifest(path)
    where = str(path / MANIFEST)
    model = model if model is not None else _model_from(manifest, where, use_cache)
    law_list = tuple(laws) if laws is not None else _laws_from(manifest, model, where)
    options = manifest["options"]
    if not isinstance(options, dict):
        raise ModelError("options must be a table", source=where, field="options", value=options)
    if _inputs_hash(model, list(law_list), options) != manifest["inputs_hash"]:
        raise ModelError(
            "the folder was not generated from these inputs (model, controllers, options or generator version "
            "differ): its C cannot be judged against them",
            source=where,
            field="inputs_hash",
            value=str(manifest["inputs_hash"])[:16],
            hint=f"regenerate it ({manifest.get('regenerate', 'underact generate')}) or pass the model and laws "
            "it was generated from",
        )
    edited, missing = _file_changes(path, manifest)
    pre = c_name(model.name)
    needed = [f"{pre}_{part}" for part in ("dynamics.c", "controllers.c", "controller.c")]
    if gone := [f for f in needed if f in missing or not (path / f).is_file()]:
        raise ModelError("the folder's C sources are missing", source=str(path), value=gone, hint="regenerate it")
    return GeneratedFolder(path, manifest, model, law_list, edited, missing)


def validate_folder(
    folder: str | Path,
    *,
    model: Model | None = None,
    laws: Sequence[ControllerLaw] | None = None,
    precision: str | None = None,
    samples: int | None = None,
    seed: int = 0,
    progress: Callable[[str, int, int], None] | None = None,
    use_cache: bool = True,
) -> ValidationReport:
    """Compile a generated folder's own C strictly (a copy, in a build folder of the project's) and judge every
    function against the independent reference, as ``underact validate`` does for freshly generated C.

    precision : "double" or "float" (None: the folder's own); a double folder also builds in float.
    Returns the :class:`ValidationReport`; its ``edited_files`` lists files changed since generation.
    """
    t0 = time.perf_counter()
    g = open_folder(folder, model=model, laws=laws, use_cache=use_cache)
    precision = precision or g.precision
    if g.precision == "float" and precision == "double":
        raise ModelError(
            "a float folder has no double build",
            field="precision",
            value=precision,
            hint="validate it in float",
        )
    step = progress or (lambda stage, k, total: None)
    step("compile", 0, 1)
    build = results_folder(Path(tempfile.mkdtemp(prefix=f"underact-folder-{c_name(g.model.name)}-")))
    work = build / c_name(g.model.name)
    work.mkdir()
    for name in g.manifest["files"]:
        if (g.path / name).is_file() and "/" not in name and not name.startswith("."):
            shutil.copyfile(g.path / name, work / name)
    library = compile_folder(g.model, list(g.laws), work, precision)
    report = judge_library(g.model, library, samples, seed, progress=progress, started=t0)
    report.edited_files = list(g.edited)
    report.source_folder = str(g.path)
    return report
