"""validate's reference: evaluated in bounded chunks (the same numbers as one batch), samples scaled to the model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import underact as ua
from helpers import SEED, derived
from underact.verify.compiled import validate as V
from underact.verify.reference.dynamics import reference_for


def test_the_reference_in_chunks_equals_one_batch(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    model = derived("nlink", links=3)
    ref = reference_for(model, dtype=np.longdouble)
    I = V._inputs(model, np.random.default_rng(SEED), 50)
    wide = {k: v.astype(np.longdouble) for k, v in I.items()}
    whole, whole_scales = V._reference(ref, wide, "x")
    monkeypatch.setattr(V, "REFERENCE_CHUNK", 7)
    parts, parts_scales = V._reference(ref, wide, "x")
    assert set(whole) == set(parts) and "x_coriolis" in whole
    for k in whole:
        assert parts[k].shape == whole[k].shape
        np.testing.assert_allclose(parts[k], whole[k], rtol=1e-17, atol=1e-17)
    for k in whole_scales:
        np.testing.assert_allclose(parts_scales[k], whole_scales[k], rtol=1e-17, atol=0)


def test_default_samples_keep_the_built_ins_and_bound_large_arms() -> None:
    assert V.default_samples(2) == 100_000  # every two-joint built-in as before
    counts = [V.default_samples(n) for n in range(2, 13)]
    assert counts == sorted(counts, reverse=True) and min(counts) == 2_000
    assert all(V.default_samples(n) * n**3 <= 1_600_000 for n in range(3, 10))  # the reference's work, bounded


@pytest.mark.slow
def test_validate_tells_its_progress_stage_by_stage(tmp_path) -> None:  # type: ignore[no-untyped-def]
    heard: list[tuple[str, int, int]] = []
    report = V.validate(derived("pendubot"), "double", 500, folder=tmp_path, progress=lambda *a: heard.append(a))
    assert report.passed and report.samples == 500
    stages = list(dict.fromkeys(stage for stage, _, _ in heard))
    assert stages == ["compile", "reference", "compare", "forward dynamics at 40 digits"]
    compare = [k for stage, k, _ in heard if stage == "compare"]
    assert compare == list(range(len(compare))) and len(compare) == 7  # one step per dynamics kernel


def test_every_reference_a_profile_can_name_has_its_code(tmp_path: Path) -> None:
    """A profile names its references by enum (derive cannot import verify); each one but NONE maps to code here,
    and NONE is refused with the reason, not silently judged by another reference."""
    from underact.derive.errors import ReferenceUnavailable
    from underact.derive.profile import DynamicsReference
    from underact.verify.reference.dynamics import DYNAMICS_REFERENCES, LOOP_REFERENCES, reference_for

    for member in DynamicsReference:
        assert (member in DYNAMICS_REFERENCES or member in LOOP_REFERENCES) == (member is not DynamicsReference.NONE)
    path = tmp_path / "energy_wheel.toml"
    path.write_text(ENERGY_CART)
    energy_model = ua.load(path, cache=False)
    assert energy_model.profile.reference is DynamicsReference.NONE
    with pytest.raises(ReferenceUnavailable, match="no independent reference"):
        reference_for(energy_model)


ENERGY_CART = """name = "energy_wheel"
kind = "energy"
actuated = ["wheel"]

[parameters]
J = 0.01
j = 0.002
m = 0.3
l = 0.2
g = 9.81

[[coordinates]]
name = "body"

[[coordinates]]
name = "wheel"

[energy]
kinetic = "J/2*body_dot**2 + j/2*(body_dot + wheel_dot)**2"
potential = "m*g*l*cos(body)"
"""
