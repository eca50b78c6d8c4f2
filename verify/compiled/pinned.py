"""Generation on the pinned BLAS kernels when this process runs others.

The design numerics a generated folder embeds (Riccati solutions, LQR and DLQR gains, sliding surfaces) follow
the OpenBLAS kernels the process loaded (:mod:`underact.derive.determinism`). A script or notebook that imported
NumPy before underact runs the CPU's own kernels, and its folder would differ from the command line's in the
last digits of its constants. :func:`generate_pinned` cures that: it writes the folder from a child Python that
loads OpenBLAS with the pinned kernels, rebuilding the model from its origin (built-in name or file, checked by
its digest) and each law from its request, exactly as ``validate --folder`` rebuilds them from a manifest. The
child first checks that what it rebuilt is what the caller holds (the model's equations and parameters, each
law's structure and numbers to 1e-8); when it is not, or nothing can be rebuilt (a model or a law built in
code), the caller generates in its own process and says so
(:class:`~underact.derive.determinism.DesignNotReproducible`).

Run as ``python -m underact.verify.compiled.pinned SPEC.json`` by :func:`generate_pinned` only.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from underact.derive.controllers.law import ControllerLaw
from underact.derive.determinism import BLAS_CORETYPE, design_kernels
from underact.derive.model import DerivedModel, Model

LAW_RTOL = 1e-8  # the rebuilt law's numbers against the caller's: design round-off differs in the 12th digit
MISMATCH = 3  # the child's exit code when what it rebuilt is not what the caller holds


def cure_applies() -> bool:
    """Whether this process runs other kernels than the pinned ones and the user did not choose them."""
    chosen = os.environ.get("OPENBLAS_CORETYPE", BLAS_CORETYPE)
    return chosen == BLAS_CORETYPE and not design_kernels().reproducible


def generate_reproducibly(
    model: Model, laws: Sequence[ControllerLaw] | None, out: Path, precision: str = "double", force: bool = False
) -> dict[str, Any]:
    """Write ``out`` for ``model`` and ``laws`` (None: the profile's) and return its manifest: on the pinned
    kernels, in a child process when this one runs others (:func:`generate_pinned`), else here (with the
    DesignNotReproducible warning when the kernels are not the pinned ones)."""
    from underact.derive.codegen.generate import generate

    if cure_applies():
        manifest = generate_pinned(model, laws, out, precision, force)
        if manifest is not None:
            return manifest
    done = generate(model, out, precision, laws=list(laws) if laws is not None else None, force=force)
    return dict(done.manifest)


def generate_pinned(
    model: Model, laws: Sequence[ControllerLaw] | None, out: Path, precision: str, force: bool
) -> dict[str, Any] | None:
    """The manifest of ``out`` written by a child process on the pinned kernels; None when the model or a law
    cannot be rebuilt there or the child failed (then nothing of its is left in ``out``: generate here)."""
    spec = _spec(model, laws, out, precision, force)
    if spec is None:
        return None
    env = {**os.environ, "OPENBLAS_CORETYPE": BLAS_CORETYPE}
    with tempfile.TemporaryDirectory(prefix="underact-pinned-") as private:  # created 0700
        path = Path(private) / "spec.json"
        path.write_text(json.dumps(spec))
        done = subprocess.run(
            [sys.executable, "-m", "underact.verify.compiled.pinned", str(path)],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
    if done.returncode != 0:
        return None
    data: dict[str, Any] = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    return data


def _spec(
    model: Model, laws: Sequence[ControllerLaw] | None, out: Path, precision: str, force: bool
) -> dict[str, Any] | None:
    if model.origin is None:
        return None
    controllers = None
    if laws is not None:  # a law without a request is rebuilt as the profile's law of its name, if it is one
        controllers = {
            law.name: {"request": law.request.as_dict() if law.request is not None else None} for law in laws
        }
    return {
        "origin": model.origin.as_dict(),
        "parameter_set": model.parameter_set,
        "closed_form": isinstance(model, DerivedModel),
        "controllers": controllers,
        "out": str(out),
        "precision": precision,
        "force": force,
        "model_fingerprint": model_fingerprint(model),
        "laws": [law_numbers(law) for law in laws] if laws is not None else None,
    }


def model_fingerprint(model: Model) -> str:
    """A digest of what the model's generated kernels read (derive.codegen.generate.model_parts)."""
    from underact.derive.codegen.generate import model_parts

    return hashlib.sha256("\0".join(model_parts(model)).encode()).hexdigest()


def law_numbers(law: ControllerLaw) -> dict[str, Any]:
    """A law's structure (name, family, states, gains' names) and its numbers (gains, c0, limit, set point)."""
    return {
        "name": law.name,
        "family": law.family.value,
        "states": law.state_names,
        "gains": dict(sorted(law.gains.items())),
        "c0": dict(sorted(law.c0.items())),
        "u_max": law.u_max,
        "reference": [float(v) for v in law.reference],
    }


def same_law(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two :func:`law_numbers` agree: the same structure, every number within LAW_RTOL."""
    import math

    def close(x: Any, y: Any) -> bool:
        if isinstance(x, dict) and isinstance(y, dict):
            return x.keys() == y.keys() and all(close(x[k], y[k]) for k in x)
        if isinstance(x, list) and isinstance(y, list):
            return len(x) == len(y) and all(close(u, v) for u, v in zip(x, y))
        if isinstance(x, float | int) and isinstance(y, float | int) and not isinstance(x, bool):
            return math.isclose(x, y, rel_tol=LAW_RTOL, abs_tol=1e-12)
        return bool(x == y)

    return close(a, b)


def _child(spec_path: str) -> int:
    """Rebuild, check, write: the child's side (exit 0 written, MISMATCH not what the caller holds)."""
    from underact.derive.codegen.generate import generate
    from underact.verify.compiled.folder import _laws_from, _model_from

    spec = json.loads(Path(spec_path).read_text(encoding="utf-8"))
    where = "pinned generation"
    model = _model_from(spec, where, use_cache=True)
    if model_fingerprint(model) != spec["model_fingerprint"]:
        return MISMATCH
    laws = list(_laws_from(spec, model, where)) if spec["controllers"] is not None else None
    if laws is not None and not all(same_law(law_numbers(a), b) for a, b in zip(laws, spec["laws"], strict=True)):
        return MISMATCH
    if not design_kernels().reproducible:
        return MISMATCH  # this child did not get the pinned kernels either: nothing gained
    generate(model, Path(spec["out"]), spec["precision"], laws=laws, force=spec["force"])
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1]))
