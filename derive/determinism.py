"""Reproducible design numerics: the same generated C from the same inputs on every x86-64 machine.

The designs the generated C embeds (LQR and DLQR gains from Riccati solvers, cost-to-go matrices, sliding
surfaces) come out of LAPACK and BLAS. NumPy's and SciPy's OpenBLAS choose their kernels by the CPU at load
time, and the AVX-512 kernels round differently from the AVX2 ones: an ill-conditioned Riccati solution then
differs in its 12th digit, CasADi orders the controller's common subexpressions differently, and the
committed ``generated/`` folder would not be reproducible on the next machine (measured: the Furuta, acrobot,
cart-pole and Pendubot controllers all changed between an AVX2 and an AVX-512 Xeon). So underact asks
OpenBLAS for its Haswell (AVX2) kernels, which every x86-64 CPU of the last decade runs, unless the user
has chosen a core type. The request only takes effect before NumPy is first imported; ``underact`` and the
test suite make it first thing. On other architectures OpenBLAS ignores it.
"""

from __future__ import annotations

import os

BLAS_CORETYPE = "Haswell"
"""The OpenBLAS kernel family the design computations run on (``OPENBLAS_CORETYPE``)."""


def pin_blas_kernels() -> None:
    """Ask OpenBLAS for :data:`BLAS_CORETYPE` kernels unless ``OPENBLAS_CORETYPE`` is set already."""
    os.environ.setdefault("OPENBLAS_CORETYPE", BLAS_CORETYPE)


pin_blas_kernels()  # on import: derive/__init__.py imports this module before any other
