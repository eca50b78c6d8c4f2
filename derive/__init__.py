"""underact.derive — model specification, symbolic Lagrangian derivation, controllers, code generation.

The producer side of underact: a manipulator described in Python or TOML becomes a
:class:`~underact.derive.model.DerivedModel` holding H(q), C(q, q'), G(q), friction, the input
matrix, the actuated/unactuated partition and the linear-in-parameters regressor.
"""

# first, before anything imports NumPy: OpenBLAS's kernels pinned, the generated C the same on every x86-64 CPU
from underact.derive.determinism import BLAS_CORETYPE
from underact.derive.errors import ExpressionError, ModelError, UnderactError
from underact.derive.lagrange import derive_model
from underact.derive.model import DerivedModel
from underact.derive.spec import BASE, ChainModel, EnergyModel, Joint, Link, Mimic, Origin, Parameter
from underact.derive.version import __version__

__all__ = [
    "BASE",
    "BLAS_CORETYPE",
    "ChainModel",
    "DerivedModel",
    "EnergyModel",
    "ExpressionError",
    "Joint",
    "Link",
    "Mimic",
    "ModelError",
    "Origin",
    "Parameter",
    "UnderactError",
    "__version__",
    "derive_model",
]
