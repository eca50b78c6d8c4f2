"""Built-in manipulators and the loader of "a built-in name or a model file".

Each built-in lives in its own module: the spec factory and its profile (what the project
knows about it besides its mechanics). :func:`load` turns what a user typed into a spec.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from underact.derive.errors import ModelError
from underact.derive.models.acrobot import acrobot
from underact.derive.models.cartpole import cartpole
from underact.derive.models.furuta import furuta, furuta_rigid
from underact.derive.models.nlink import nlink
from underact.derive.models.pendubot import pendubot, pendubot_vertical
from underact.derive.spec import ModelSpec

BUILTINS: dict[str, Callable[..., ModelSpec]] = {
    "pendubot": pendubot,
    "pendubot-vertical": pendubot_vertical,
    "furuta": furuta,
    "furuta-rigid": furuta_rigid,
    "acrobot": acrobot,
    "cartpole": cartpole,
    "nlink": nlink,
}

# factories that take options: name -> the options they accept
FACTORY_OPTIONS: dict[str, tuple[str, ...]] = {"nlink": ("links", "passive")}


def get(name: str, **options: object) -> ModelSpec:
    """The built-in model ``name``; ``options`` go to its factory (``nlink``: links, passive)."""
    if name not in BUILTINS:
        if "/" in name or "\\" in name or Path(name).suffix:  # a path, not a name: say so, not "unknown model"
            raise ModelError(
                "no such model file",
                field="model",
                value=name,
                hint="a model file is a .toml or .urdf file that exists; a built-in model is one of: "
                + ", ".join(BUILTINS),
            )
        close = difflib.get_close_matches(name, list(BUILTINS), n=1, cutoff=0.6)
        raise ModelError(
            "unknown built-in model",
            field="model",
            value=name,
            hint=(f"did you mean {close[0]}? " if close else "") + f"choose one of: {', '.join(BUILTINS)}",
        )
    accepted = FACTORY_OPTIONS.get(name, ())
    for key, value in options.items():
        if key not in accepted:
            takers = " or ".join(n for n, o in FACTORY_OPTIONS.items() if key in o)
            raise ModelError(
                f"--{key} applies only to the {takers} model",
                field=f"--{key}",
                value=value,
                hint=f"leave --{key} out for model {name}",
            )
    return BUILTINS[name](**options)


def is_model_file(source: str) -> bool:
    """Whether ``source`` names a model file (TOML or URDF) rather than a built-in."""
    if source.endswith((".toml", ".urdf")):
        return True
    try:
        return Path(source).is_file()
    except (OSError, ValueError):  # a name too long for a path, or with a NUL: not a file, so a built-in's name
        return False


def load(
    source: str,
    links: int | None = None,
    passive: Sequence[str] | None = None,
    lock: Mapping[str, float] | None = None,
) -> ModelSpec:
    """A built-in model by name, or a model file by path: TOML (``.toml``) or URDF (``.urdf``).

    passive: nlink: joint numbers (1-based); a URDF: names of the moving joints without an actuator.
    lock: a URDF: joint name -> the position [rad or m] it is held at (a gripper dropped; see
        :func:`underact.derive.urdf_model.load_urdf`).
    """
    if lock and not (is_model_file(source) and source.endswith(".urdf")):
        raise ModelError(
            "--lock applies to URDF files",
            field="--lock",
            value=",".join(lock),
            hint='a model file of kind "urdf" takes `lock = { joint = value }`; a chain lists only its moving joints',
        )
    if is_model_file(source):
        if links is not None:
            raise ModelError(
                "--links applies only to the nlink model",
                field="--links",
                value=links,
                hint="describe the model's joints in the file",
            )
        if source.endswith(".urdf"):
            from underact.derive.urdf_model import load_urdf

            spec = load_urdf(source, passive=list(passive or ()), lock=lock)
            if passive is None:  # a URDF says nothing of which joints have motors: never guess "all of them"
                joints = ", ".join(j.name for j in spec.joints)
                raise ModelError(
                    "a URDF does not say which joints have no actuator",
                    source=source,
                    field="--passive",
                    hint=f"name them: --passive JOINT[,JOINT…] (its moving joints: {joints}); "
                    "--passive none for a fully actuated arm",
                )
            return spec
        if passive is not None:
            raise ModelError(
                "--passive applies to nlink and URDF files",
                field="--passive",
                value=",".join(passive),
                hint="a TOML model file lists its actuated joints in `actuated`",
            )
        from underact.derive.toml_model import load_model

        return load_model(source)
    options: dict[str, object] = {}
    if links is not None:
        options["links"] = links
    if passive is not None:
        try:
            options["passive"] = [int(p) for p in passive]
        except ValueError:
            raise ModelError(
                "expected joint numbers", field="--passive", value=",".join(passive), hint="e.g. --passive 2,3"
            ) from None
    return get(source, **options)


def summary(name: str) -> str:
    """First line of the factory's docstring."""
    doc = BUILTINS[name].__doc__ or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""
