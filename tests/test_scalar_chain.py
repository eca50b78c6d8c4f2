"""The closed loops' one-state Newton–Euler (verify.reference.scalar_chain) against the batched chain reference.

Both are the verify side's own recursive Newton–Euler on the same numbers; the scalar one runs the firmware's
and the validation's long closed loops. They must agree to rounding on every kind of chain: prismatic and
revolute joints, offsets and fixed rotations, trees, mimic joints, joint friction, one and several inputs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, SEED, public_robot, random_tree_urdf
from underact.verify.api import load
from underact.verify.reference.dynamics import ChainReference, ReferenceDynamics, reference_for
from underact.verify.reference.scalar_chain import ScalarChain

CORPUS = ROOT / "tests" / "data" / "corpus"
RELATIVE = 1e-12  # both round the same operations in a different order (and H⁻¹ by one solve each)
STATES = 40


def _agreement(model_source: str | Path, **options: object) -> float:
    model = load(model_source, **options)  # type: ignore[arg-type]
    ref = reference_for(model)
    assert isinstance(ref, ChainReference), type(ref)
    batched, scalar = ReferenceDynamics(ref), ScalarChain(ref)
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for _ in range(STATES):
        q, qd = rng.uniform(-2.0, 2.0, ref.n), rng.uniform(-2.0, 2.0, ref.n)
        u = rng.uniform(-1.0, 1.0, len(ref.actuated))
        want = batched.forward_dynamics(q, qd, u)
        got = scalar.forward_dynamics(q.tolist(), qd.tolist(), u.tolist())
        worst = max(worst, float(np.max(np.abs(got - want)) / max(1.0, float(np.max(np.abs(want))))))
        x = np.concatenate([q, qd])
        step_want, step_got = batched.rk4_step(x, u, 1e-3), scalar.rk4_step(x, u, 1e-3)
        worst = max(worst, float(np.max(np.abs(step_got - step_want)) / max(1.0, float(np.max(np.abs(step_want))))))
    return worst


@pytest.mark.parametrize(
    "name, options",
    [
        ("cart_pendulum.toml", {}),  # a prismatic joint, rail friction
        ("three_link.toml", {}),  # two inputs
        ("rotary_pendulum.urdf", {"passive": ["pivot"]}),  # axes and fixed rotations of a URDF
        ("acrobot.toml", {}),
    ],
)
def test_the_scalar_chain_is_the_batched_reference_on_the_corpus(name: str, options: dict[str, object]) -> None:
    assert _agreement(CORPUS / name, **options) <= RELATIVE


def test_the_scalar_chain_is_the_batched_reference_on_a_tree(tmp_path: Path) -> None:
    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(SEED, 2))
    model = load(path, passive=["trunk"])
    ref = reference_for(model)
    assert isinstance(ref, ChainReference) and ref.parents is not None and ref.parents != list(range(-1, ref.n - 1))
    assert _agreement(path, passive=["trunk"]) <= RELATIVE


def test_the_scalar_chain_is_the_batched_reference_with_a_mimic_joint() -> None:
    path = public_robot("panda_description/urdf/panda.urdf")  # its second finger mimics the first
    model = load(path, passive=["panda_joint4"])
    ref = reference_for(model)
    assert isinstance(ref, ChainReference) and ref.coupling is not None
    assert _agreement(path, passive=["panda_joint4"]) <= RELATIVE


def test_a_wrong_inertia_is_seen() -> None:
    """The comparison can fail: the scalar chain of a reference with one inertia changed disagrees."""
    model = load(CORPUS / "three_link.toml")
    ref = reference_for(model)
    assert isinstance(ref, ChainReference)
    scalar = ScalarChain(ref)
    ref.inertia[1] = ref.inertia[1] * 1.01
    batched = ReferenceDynamics(ref)
    q, qd, u = np.full(ref.n, 0.3), np.full(ref.n, 0.2), np.zeros(len(ref.actuated))
    gap = np.max(
        np.abs(scalar.forward_dynamics(q.tolist(), qd.tolist(), u.tolist()) - batched.forward_dynamics(q, qd, u))
    )
    assert gap > 1e-6
