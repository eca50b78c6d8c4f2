"""Where knowledge lives: model profiles, controller families, one source for parameter values, one namespace."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from helpers import ROOT, SEED, derived
from underact.derive import derive_model
from underact.derive.codegen.generate import default_controllers
from underact.derive.controllers import AVSCOptions, BoundingBasis, ControllerFamily, K5Term, SigmaLaw, Switching
from underact.derive.controllers.avsc import avsc
from underact.derive.controllers.lqr import lqr
from underact.derive.controllers.swingup import bang_bang, energy_swingup, spong_pfl
from underact.derive.errors import ModelError, ReferenceUnavailable
from underact.derive.models import acrobot, get, load, nlink
from underact.derive.numeric import PlantFunctions
from underact.derive.profile import AVSCDesign, DynamicsReference, EmitAVSC, EmitLQR, ModelProfile
from underact.derive.resolve import resolve
from underact.verify.closedloop.simulate import CompiledLaw
from underact.verify.properties.checks import Context
from underact.verify.reference.controllers import law_reference
from underact.verify.reference.dynamics import ChainReference, ClosedFormFuruta, reference_for


def _renamed_pendubot_file(tmp_path: Path, name: str) -> Path:
    text = (ROOT / "derive" / "models" / "pendubot.toml").read_text()
    path = tmp_path / "robot.toml"
    path.write_text(text.replace('name = "pendubot-file"', f'name = "{name}"'))
    return path


# --- profiles: what is known about a model comes from its profile, never from its name


@pytest.mark.parametrize(
    "name, emitted",
    [
        ("pendubot", ["avsc", "avsc_bl"]),  # (45°, 0) of the horizontal Pendubot is not stabilizable: no LQR
        # an LQR at every named set point that is a stabilizable equilibrium (pendubot-vertical's "paper"
        # point (45°, 0) is not an equilibrium under gravity)
        ("pendubot-vertical", ["avsc", "avsc_bl", "lqr", "lqr_hanging"]),
        # the hybrid swing-up/catch/balance first; the paper's AVSC by name only (issue 13)
        ("furuta", ["hybrid", "lqr", "lqr_hanging"]),
        ("furuta-rigid", ["avsc", "avsc_bl", "lqr", "lqr_hanging", "bangbang"]),
        ("acrobot", ["hybrid", "lqr", "lqr_hanging"]),
    ],
)
def test_builtin_controllers_come_from_the_profile(name: str, emitted: list[str]) -> None:
    model = derived(name)
    assert [law.name for law in default_controllers(model)] == emitted
    assert [law.name for law in model.profile.controllers(model)] == emitted


def test_model_file_named_like_a_builtin_gets_a_profile_from_its_own_contents(tmp_path: Path) -> None:
    """A file whose model is called "pendubot" is not the built-in: no paper gains, no AVSC in its C, RNEA."""
    model = derive_model(load(str(_renamed_pendubot_file(tmp_path, "pendubot"))))
    builtin = derived("pendubot")
    assert model.name == builtin.name and model.H == builtin.H  # same mechanics, same name
    assert model.profile == ModelProfile()  # ...but the profile of a file's contents
    assert Context(model).gains == (1.0, 1.0) and Context(builtin).gains == (0.3, 20.0)
    assert all(law.family is not ControllerFamily.AVSC for law in default_controllers(model))
    assert isinstance(reference_for(model), ChainReference)


def test_energy_model_named_furuta_is_not_judged_by_the_paper_closed_form() -> None:
    spec = dataclasses.replace(get("furuta"), profile=None)
    model = derive_model(spec)
    with pytest.raises(ReferenceUnavailable, match="no independent reference"):
        reference_for(model)
    assert isinstance(reference_for(derived("furuta")), ClosedFormFuruta)


def test_a_users_profile_chooses_design_controllers_and_gains() -> None:
    design = AVSCDesign(BoundingBasis.GENERAL, {"k1": 2.0, "k2": 3.0, "k3": 4.0}, AVSCOptions(n_root=2))
    profile = ModelProfile(avsc=design, emit=(EmitAVSC("avsc_tanh", Switching.TANH, 0.2), EmitLQR()))
    model = derive_model(dataclasses.replace(acrobot(), profile=profile))
    laws = default_controllers(model)
    assert [law.name for law in laws] == ["avsc_tanh", "lqr", "lqr_hanging"]  # an LQR at each stabilizable point
    law = laws[0]
    assert law.gains["k3"] == 4.0 and law.gains["k4"] == 1.0
    assert law.settings.options == AVSCOptions(n_root=2, switching=Switching.TANH, epsilon=0.2)  # type: ignore[union-attr]
    assert Context(model).gains == (2.0, 3.0)


def test_the_profile_is_part_of_the_cache_key() -> None:
    a = resolve(acrobot())
    b = resolve(dataclasses.replace(acrobot(), profile=ModelProfile(emit=())))
    assert a.fingerprint() != b.fingerprint()


def test_a_profile_must_be_a_profile() -> None:
    with pytest.raises(ModelError, match="profile must be a ModelProfile"):
        resolve(dataclasses.replace(acrobot(), profile={"emit": "lqr"}))  # type: ignore[arg-type]


# --- one source for parameter values


def test_with_parameter_set_changes_every_value_the_model_gives() -> None:
    model = derived("pendubot")
    small = model.with_parameter_set("table1-j2-small")
    J2 = sp.Symbol("J2")
    assert model.parameters[J2] == 0.001785 and small.parameters[J2] == 0.0001785
    assert small.parameter_values()[J2] == 0.0001785 and small.parameter_set == "table1-j2-small"
    q = [0.3, -0.4]
    H_default, H_small = PlantFunctions(model).mass_matrix(q), PlantFunctions(small).mass_matrix(q)
    assert H_default[1, 1] - H_small[1, 1] == pytest.approx(0.001785 - 0.0001785, rel=1e-12)
    # a law built on the model reads the same set as the plant
    x = [0.3, -0.4, 0.5, -0.6]
    u = CompiledLaw(spong_pfl(model, 0.0), [0.0, 0.0]).torque(x, [])[0]
    u_small = CompiledLaw(spong_pfl(small, 0.0), [0.0, 0.0]).torque(x, [])[0]
    assert abs(u - u_small) > 1e-6


def test_parameter_values_have_one_source() -> None:
    """The old way to switch sets, replace(model, parameters=…), left parameter_values() on the old set."""
    model = derived("pendubot")
    with pytest.raises(TypeError):
        dataclasses.replace(model, parameters={})  # type: ignore[call-arg]
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.H = sp.zeros(2, 2)  # type: ignore[misc]
    with pytest.raises(ModelError, match="table1-j2-small"):
        model.with_parameter_set("no-such-set")


# --- controller families: each has one batched numpy reference; it agrees with the symbolic law


def _random_inputs(model, law, rng, N=200):  # type: ignore[no-untyped-def]
    n = model.n
    x = np.hstack([rng.uniform(-np.pi, np.pi, (N, n)), rng.uniform(-2, 2, (N, n))])
    r = np.tile(np.array(law.reference), (N, 1)) + rng.uniform(-0.2, 0.2, (N, n))  # every law honours ref
    c = np.abs(rng.normal(0, 1, (N, len(law.c))))
    return x, r, c


@pytest.mark.parametrize(
    "options",
    [
        AVSCOptions(),
        AVSCOptions(k5_term=K5Term.S2, switching=Switching.SAT, epsilon=0.3, n_root=2),
        AVSCOptions(sigma_law=SigmaLaw.S1, switching=Switching.TANH, epsilon=0.5, leakage=0.1, u_max=0.7),
    ],
)
@pytest.mark.parametrize("basis", [BoundingBasis.PAPER, BoundingBasis.GENERAL])
def test_avsc_reference_equals_the_symbolic_law(options: AVSCOptions, basis: BoundingBasis) -> None:
    model = derived("pendubot")
    law = avsc(model, basis, options, {"k1": 0.7, "k2": 3.0, "k3": 1.3, "k4": 2.0, "k5": 0.4, "Gamma_b2": 0.5})
    _compare_with_law(model, law)


def test_avsc_reference_with_two_actuated_joints() -> None:
    """The general law (vector s1) on a 3-link chain with joints 1 and 2 actuated."""
    model = derive_model(nlink(3, passive=[3]))
    law = avsc(model, BoundingBasis.GENERAL, AVSCOptions(switching=Switching.SAT, epsilon=0.2), {"k2": 2.0})
    _compare_with_law(model, law)


@pytest.mark.parametrize("name", ["pendubot-vertical", "furuta", "cartpole"])
def test_lqr_and_bang_bang_references_equal_the_symbolic_laws(name: str) -> None:
    model = derived(name)
    for law in default_controllers(model):
        if law.family in (ControllerFamily.LQR, ControllerFamily.BANG_BANG):
            _compare_with_law(model, law)
    if name == "furuta":
        _compare_with_law(model, lqr(model, [0.4, 0.0], np.diag([1, 2, 3, 4]), np.eye(1) * 5, u_max=0.05))
        _compare_with_law(model, bang_bang(model, 0.03, 0.01))


def _compare_with_law(model, law) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(SEED)
    x, r, c = _random_inputs(model, law, rng)
    gains = dict(zip(law.gain_names, law.gain_vector()))
    u_ref, c_next = law_reference(law, reference_for(model)).step(x, r, c, gains, 1e-3)
    compiled = CompiledLaw(law, r[0])
    for k in range(x.shape[0]):
        compiled.fixed = list(r[k])  # the set point the law is evaluated at
        u = compiled.torque(x[k], c[k])
        np.testing.assert_allclose(u_ref[k], u, rtol=1e-10, atol=1e-12)
        if law.c:
            want = compiled.clamp(np.asarray(c[k]) + 1e-3 * compiled.state_rate(x[k], c[k]))
            np.testing.assert_allclose(c_next[k], want, rtol=1e-10, atol=1e-12)


def test_families_without_a_reference_say_so() -> None:
    model = derived("furuta")
    for law in (energy_swingup(model, {"theta1": 0.0, "theta2": 0.0}), spong_pfl(model, 0.0)):
        with pytest.raises(ReferenceUnavailable, match=law.family.value):
            law_reference(law, reference_for(model))


def test_every_law_carries_its_family_and_default_reference() -> None:
    model = derived("furuta")
    laws = default_controllers(model)
    assert [law.family for law in laws] == [ControllerFamily.HYBRID, ControllerFamily.LQR, ControllerFamily.LQR]
    by_name = {law.name: law for law in laws}
    # the model's first named set point (the first LQR's q_eq); lqr_hanging runs to its own
    assert all(law.reference == (0.4, 0.0) for name, law in by_name.items() if name != "lqr_hanging")
    assert by_name["lqr_hanging"].reference == pytest.approx((0.0, math.pi))


def test_the_profile_reference_choice_is_typed() -> None:
    assert derived("furuta").profile.reference is DynamicsReference.FURUTA_PAPER
    assert derived("pendubot").profile.closed_loop_reference is DynamicsReference.PENDUBOT_PAPER
    assert derived("acrobot").profile.closed_loop_reference is DynamicsReference.RNEA


# --- one import namespace


def test_only_the_underact_namespace_is_installed(tmp_path: Path) -> None:
    """Run from a folder outside the repository: `underact.derive` imports, a top-level `derive` does not exist."""
    code = (
        "import importlib.util, underact, underact.derive, underact.verify.cli\n"
        "print(underact.derive.__version__)\n"
        "print([importlib.util.find_spec(m) is None for m in ('derive', 'verify', 'codegen_templates')])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[1] == "[True, True, True]"


def test_every_package_folder_is_installed() -> None:
    """A non-editable install (what CI and users get) holds only the packages pyproject.toml lists: every folder
    of derive/ and verify/ with an __init__.py must be among them."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    prefixes = {"derive": "underact.derive", "verify": "underact.verify"}
    found = {"underact"}
    for top, package in prefixes.items():
        for init in (ROOT / top).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / top).parts
            if parts and parts[0] == "_top":
                continue  # verify/_top is the `underact` package itself
            found.add(".".join([package, *parts]))
    assert found - listed == set(), f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_no_module_imports_the_folders_by_their_bare_names() -> None:
    offenders = []
    for path in [*ROOT.glob("derive/**/*.py"), *ROOT.glob("verify/**/*.py"), *ROOT.glob("tests/*.py")]:
        for k, line in enumerate(path.read_text().splitlines(), 1):
            s = line.strip()
            if s.startswith(("from derive", "import derive", "from verify", "import verify")):
                offenders.append(f"{path.relative_to(ROOT)}:{k}: {s}")
    assert not offenders, offenders


def test_derive_never_imports_verify() -> None:
    offenders = [
        f"{p.relative_to(ROOT)}: {line.strip()}"
        for p in ROOT.glob("derive/**/*.py")
        for line in p.read_text().splitlines()
        if line.strip().startswith(("from underact.verify", "import underact.verify"))
    ]
    assert not offenders, offenders
