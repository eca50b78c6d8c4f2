"""The schema of a generated folder's ``manifest.json``: what ``underact generate`` writes
(:func:`underact.derive.codegen.generate`) and ``validate --folder`` reads back.

TypedDicts, so that the producer is checked against them by mypy and pydantic renders and checks their JSON
Schema (the docs' file-format reference; ``tests/test_generated.py`` validates every committed manifest).
Unknown keys are refused.
"""

from __future__ import annotations

from typing import Literal, NotRequired

from pydantic import ConfigDict, with_config
from typing_extensions import TypedDict

FORBID = ConfigDict(extra="forbid")


@with_config(FORBID)
class OriginEntry(TypedDict):
    """How to load the model again: a built-in name or a file, its planar-chain size, passive and locked joints
    (a URDF's), and the file's SHA-256 when it was read."""

    source: str
    links: int | None
    passive: list[str] | None
    lock: dict[str, float]
    file_sha256: str | None


@with_config(FORBID)
class ToolsEntry(TypedDict):
    """The versions that shaped the text: underact, CasADi, sympy, and the generator's own revision."""

    underact: str
    casadi: str
    sympy: str
    generator: int


@with_config(FORBID)
class DesignBlasEntry(TypedDict):
    """Present only when the design-time linear algebra was not pinned to a reproducible kernel: the BLAS kernel
    families found and the core type that would pin them (a pinned run's manifest is the same on every
    machine)."""

    kernels: list[str]
    pinned: str


@with_config(FORBID)
class KernelEntry(TypedDict):
    """The algorithm chosen for one kernel and each candidate's CasADi instruction count and estimated cost (in
    additions; a libm call 20, a division 4)."""

    kernel: str
    algorithm: Literal["closed form", "recursive"]
    method: str
    instructions: dict[str, int]
    cost: dict[str, int]


@with_config(FORBID)
class RequestEntry(TypedDict, total=False):
    """What the command asked for (``--controller``, ``--set-point``, ``--setting``), to build the law again."""

    controller: str | None
    set_point: str | None
    settings: dict[str, object]


@with_config(FORBID)
class ControllerEntry(TypedDict):
    """One controller: its step function, its state names (the firmware struct's ``c``), its gains' defaults and
    the request that builds it again (None: one of the profile's own laws)."""

    function: str
    states: list[str]
    gains: dict[str, float]
    request: RequestEntry | None


@with_config(FORBID)
class Manifest(TypedDict):
    """``manifest.json``: where the folder came from (model, origin, parameter set), whether the dynamics are the
    closed form, the inputs' hash (``validate --folder`` recomputes it), tools, options (precision, symbolic
    parameters), the C functions, the kernels chosen, the controllers, each file's SHA-256, the writer and the
    command that regenerates it."""

    model: str
    origin: OriginEntry | None
    parameter_set: str | None
    closed_form: bool
    inputs_hash: str
    tools: ToolsEntry
    options: dict[str, object]
    functions: list[str]
    kernels: dict[str, KernelEntry]
    controllers: dict[str, ControllerEntry]
    files: dict[str, str]
    written_by: Literal["underact generate"]
    regenerate: str | None
    design_blas: NotRequired[DesignBlasEntry]
