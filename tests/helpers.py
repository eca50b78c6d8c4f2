"""Helpers shared by the test modules: one seed, cached derivations, the command line in a subprocess."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from underact.derive.model import DerivedModel

SEED = 20121214  # one seed for every randomized test
ROOT = Path(__file__).resolve().parents[1]


@cache
def derived(name: str, **options: object) -> DerivedModel:
    """Derived built-in model, computed once per test session."""
    from underact.derive import derive_model
    from underact.derive.models import get

    return derive_model(get(name, **options))


def run(
    *args: str,
    cache: Path | None = None,
    timeout: float = 300,
    env: dict[str, str] | None = None,
    cwd: Path = ROOT,
) -> subprocess.CompletedProcess[str]:
    """``underact ARGS`` in a subprocess (from the repository root unless ``cwd``); ``cache``: its derivation
    cache folder; ``env``: variables that replace the inherited ones (e.g. a PATH without compilers)."""
    env = {**os.environ, **(env or {})}
    if cache is not None:
        env["UNDERACT_CACHE_DIR"] = str(cache)
    return subprocess.run(
        [sys.executable, "-m", "underact.verify.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
        check=False,
    )


def _inertia_xml(rng: np.random.Generator) -> str:
    """A random physical inertia tensor (positive principal moments, triangle inequality) in a rotated frame."""
    a, b = rng.uniform(0.002, 0.02, 2)
    c = rng.uniform(abs(a - b) + 1e-3, a + b - 1e-4)
    d = np.diag([a, b, c])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    I = Q @ d @ Q.T
    e = [float(I[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
    return f'<inertia ixx="{e[0]!r}" ixy="{e[1]!r}" ixz="{e[2]!r}" iyy="{e[3]!r}" iyz="{e[4]!r}" izz="{e[5]!r}"/>'


def _f(v: float) -> str:
    return repr(float(v))


def random_chain_urdf(seed: int, joints: int, planar: bool) -> str:
    """A seeded random serial chain: revolute, continuous and prismatic joints, decimal origins, a fixed link."""
    rng = np.random.default_rng(seed)
    parts = [f'<robot name="chain{seed}"><link name="base"/>']
    parent = "base"
    for k in range(joints):
        kind = "revolute" if planar else str(rng.choice(["revolute", "continuous", "prismatic"]))
        axis = "0 0 1" if planar else " ".join(_f(v) for v in rng.normal(size=3))
        xyz = " ".join(_f(v) for v in (rng.uniform(0.05, 0.4), *(rng.uniform(-0.1, 0.1, 2) * (not planar))))
        rpy = "0 0 0" if planar else " ".join(_f(v) for v in rng.uniform(-math.pi, math.pi, 3))
        com_rpy = " ".join(_f(v) for v in rng.uniform(-1, 1, 3))
        child = f"link{k}"
        parts.append(
            f'<link name="{child}"><inertial><origin xyz="{_f(rng.uniform(0, 0.2))} {_f(rng.uniform(-0.05, 0.05))} '
            f'{_f(rng.uniform(-0.05, 0.05) * (not planar))}" rpy="{com_rpy if not planar else "0 0 0"}"/>'
            f'<mass value="{_f(rng.uniform(0.2, 2.0))}"/>{_inertia_xml(rng)}</inertial></link>'
        )
        limit = '<limit lower="-1" upper="1" effort="1" velocity="1"/>' if kind != "continuous" else ""
        parts.append(
            f'<joint name="j{k}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}</joint>'
        )
        parent = child
        if k == 0:  # a fixed tool plate on the first link, merged into it
            parts.append(
                '<link name="plate"><inertial><origin xyz="0.05 0 0"/><mass value="0.3"/>'
                '<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>'
                '<joint name="plate_mount" type="fixed"><parent link="link0"/><child link="plate"/>'
                '<origin xyz="0.02 0.01 0" rpy="0.3 0 0"/></joint>'
            )
    parts.append("</robot>")
    return "\n".join(parts)


def random_tree_urdf(seed: int, branch: int, world: bool = True) -> str:
    """A seeded random spatial tree: a trunk joint carrying two branches of ``branch`` joints each (a gripper's
    fingers, a two-armed torso), mounted on a root link ``world`` (declared unless ``world`` is False, as in
    Drake's files; Pinocchio's URDF parser needs it declared)."""
    rng = np.random.default_rng(seed)
    parts = [f'<robot name="tree{seed}"><link name="base"/>' + ('<link name="world"/>' if world else "")]
    parts.append('<joint name="mount" type="fixed"><parent link="world"/><child link="base"/></joint>')

    def joint(name: str, parent: str, child: str, kind: str) -> None:
        axis = " ".join(_f(v) for v in rng.normal(size=3))
        xyz = " ".join(_f(v) for v in (rng.uniform(0.05, 0.4), *rng.uniform(-0.1, 0.1, 2)))
        rpy = " ".join(_f(v) for v in rng.uniform(-math.pi, math.pi, 3))
        parts.append(
            f'<link name="{child}"><inertial><origin xyz="{_f(rng.uniform(0, 0.2))} {_f(rng.uniform(-0.05, 0.05))} '
            f'{_f(rng.uniform(-0.05, 0.05))}"/><mass value="{_f(rng.uniform(0.2, 2.0))}"/>{_inertia_xml(rng)}'
            "</inertial></link>"
        )
        parts.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        )

    joint("trunk", "base", "torso", "revolute")
    for side in ("left", "right"):
        parent = "torso"
        for k in range(branch):
            kind = "prismatic" if (side == "right" and k == branch - 1) else "revolute"
            joint(f"{side}{k}", parent, f"{side}_link{k}", kind)
            parent = f"{side}_link{k}"
    parts.append("</robot>")
    return "\n".join(parts)


ROBOT_DATA = "example-robot-data"  # the test extra's package of public robot descriptions (BSD-3-Clause)


def public_robot(relative: str) -> Path:
    """A file of the ``example-robot-data`` package, unedited (e.g. ``panda_description/urdf/panda.urdf``).

    The package (PyPI, the test extra) installs the robots' descriptions with their licences under
    ``cmeel.prefix/share/example-robot-data/robots``; a test that needs one is skipped without it.
    """
    import importlib.metadata

    import pytest

    try:
        dist = importlib.metadata.distribution(ROBOT_DATA)
    except importlib.metadata.PackageNotFoundError:
        pytest.skip(f"the {ROBOT_DATA} package (test extra) is not installed")
    path = Path(str(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{relative}")))
    if not path.is_file():
        pytest.fail(f"{ROBOT_DATA} {dist.version} has no {relative}")
    return path
