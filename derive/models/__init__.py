"""Built-in manipulators. Each factory returns a spec; :func:`get` looks one up by name."""

from __future__ import annotations

from typing import Callable

from underact.derive.errors import ModelError
from underact.derive.models.acrobot import acrobot
from underact.derive.models.cartpole import cartpole
from underact.derive.models.furuta import furuta, furuta_rigid
from underact.derive.models.nlink import nlink
from underact.derive.models.pendubot import pendubot, pendubot_vertical
from underact.derive.spec import ModelSpec

BUILTINS: dict[str, Callable[[], ModelSpec]] = {
    "pendubot": pendubot,
    "pendubot-vertical": pendubot_vertical,
    "furuta": furuta,
    "furuta-rigid": furuta_rigid,
    "acrobot": acrobot,
    "cartpole": cartpole,
    "nlink": nlink,
}


def get(name: str, **options: object) -> ModelSpec:
    """The built-in model ``name``; ``options`` go to its factory (``nlink``: links, passive)."""
    if name not in BUILTINS:
        raise ModelError("unknown built-in model", field="model", value=name, hint=f"choose one of: {', '.join(BUILTINS)}")
    return BUILTINS[name](**options)  # type: ignore[call-arg]


def summary(name: str) -> str:
    """First line of the factory's docstring."""
    doc = BUILTINS[name].__doc__ or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""
