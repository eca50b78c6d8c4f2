"""Reproducible design numerics: the same generated C from the same inputs on every x86-64 machine.

The designs the generated C embeds (LQR and DLQR gains from Riccati solvers, cost-to-go matrices, sliding
surfaces) come out of LAPACK and BLAS. NumPy's and SciPy's OpenBLAS choose their kernels by the CPU at load
time, and the AVX-512 kernels round differently from the AVX2 ones: an ill-conditioned Riccati solution then
differs in its 12th digit, CasADi orders the controller's common subexpressions differently, and the
committed ``generated/`` folder would not be reproducible on the next machine (measured: the Furuta, acrobot,
cart-pole and Pendubot controllers all changed between an AVX2 and an AVX-512 Xeon). So underact asks
OpenBLAS for its Haswell (AVX2) kernels, which every x86-64 CPU of the last decade runs, unless the user
has chosen a core type. The request only takes effect before NumPy is first imported; ``underact``, its
command line and the test suite make it first thing. On other architectures OpenBLAS ignores it.

A script or notebook that imported NumPy before underact runs whatever kernels OpenBLAS chose:
:func:`design_kernels` reads the ones actually loaded (threadpoolctl). ``ua.generate`` (and ``ua.build``) then
write the folder from a child process on the pinned kernels, rebuilding the model and laws from their origin
and requests (underact.verify.compiled.pinned); only a model or law built in code, which cannot be rebuilt
there, is generated in the caller's process, and this module's ``generate`` warns
(:class:`DesignNotReproducible`) and records the kernels in the manifest — the folder is then right, but not
necessarily the same text as another machine's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

BLAS_CORETYPE = "Haswell"
"""The OpenBLAS kernel family the design computations run on (``OPENBLAS_CORETYPE``)."""


def pin_blas_kernels() -> None:
    """Ask OpenBLAS for :data:`BLAS_CORETYPE` kernels unless ``OPENBLAS_CORETYPE`` is set already."""
    os.environ.setdefault("OPENBLAS_CORETYPE", BLAS_CORETYPE)


class DesignNotReproducible(UserWarning):
    """The design numerics ran on other BLAS kernels than the pinned ones: the generated text may differ from
    another machine's in the last digits of its constants."""


@dataclass(frozen=True)
class DesignKernels:
    """The OpenBLAS kernel families the loaded NumPy / SciPy run (empty: no OpenBLAS, e.g. MKL or Accelerate).

    reproducible: every one is :data:`BLAS_CORETYPE`, or none is OpenBLAS's x86-64 dynamic build."""

    families: tuple[str, ...]

    @property
    def reproducible(self) -> bool:
        return all(f.lower() == BLAS_CORETYPE.lower() for f in self.families)

    def explain(self) -> str:
        """Why the generated text may differ from another machine's, and the fix."""
        set_by_user = os.environ.get("OPENBLAS_CORETYPE", BLAS_CORETYPE) != BLAS_CORETYPE
        why = (
            f"OPENBLAS_CORETYPE={os.environ['OPENBLAS_CORETYPE']} was set"
            if set_by_user
            else "NumPy was imported before underact"
        )
        other = sorted({f for f in self.families if f.lower() != BLAS_CORETYPE.lower()})
        return (
            f"the design numerics (LQR gains, Riccati solutions, sliding surfaces) ran on OpenBLAS's "
            f"{', '.join(other)} kernels, not the pinned {BLAS_CORETYPE} ones ({why}): the "
            "generated C is right, but its constants may differ in their last digits from another machine's "
            f"(fix: import underact before NumPy, or start Python with OPENBLAS_CORETYPE={BLAS_CORETYPE})"
        )


def design_kernels() -> DesignKernels:
    """The x86-64 OpenBLAS kernel families loaded in this process (threadpoolctl reads them from the libraries)."""
    from threadpoolctl import threadpool_info

    families = []
    for info in threadpool_info():
        family = info.get("architecture")
        if info.get("internal_api") == "openblas" and isinstance(family, str) and family in X86_64_FAMILIES:
            families.append(family)
    return DesignKernels(tuple(families))


# OpenBLAS's x86-64 kernel families (its DYNAMIC_ARCH core names): the pin applies among these only
X86_64_FAMILIES = frozenset(
    {
        "Prescott", "Core2", "Nehalem", "Sandybridge", "Haswell", "SkylakeX", "CooperLake", "SapphireRapids",
        "Zen", "Barcelona", "Bulldozer", "Piledriver", "Steamroller", "Excavator", "Atom", "Dunnington",
        "Penryn", "Opteron", "Opteron_SSE3", "Athlon", "Katmai", "Coppermine", "Northwood", "Banias", "Nano",
    }
)  # fmt: skip


pin_blas_kernels()  # on import: derive/__init__.py imports this module before any other
