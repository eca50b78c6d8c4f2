"""A newcomer's manipulators through every command: derive, verify, generate, validate, firmware, simulate.

tests/data/corpus holds model files as users write them (TOML chains, URDF files used
directly and wrapped in TOML; with and without set points; prismatic joints; friction,
Coulomb included; joint limits; one and two inputs), plus tests/data/robots/arm3 (spatial,
decimal origins, a failed elbow). Each goes through the command line as a user would run
it; what a command cannot do for a model (an LQR where no set point is stabilizable, an
AVSC whose bounding basis ``verify`` cannot certify) must be one clear error, never a
traceback.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import pytest

from helpers import ROOT, run

CORPUS = ROOT / "tests" / "data" / "corpus"


@dataclass(frozen=True)
class Case:
    file: Path
    passive: str | None  # --passive for a URDF used directly
    lqr: bool  # it has a named set point that is a stabilizable equilibrium
    avsc_certified: bool  # verify certifies the general AVSC basis for it
    inputs: int
    zero_is_equilibrium: bool = True  # q = 0 is a stabilizable equilibrium (asked for where no set point is named)
    firmware: bool = False  # also through `underact firmware` (one model per structure: suite time)
    offset: float = 0.02  # simulate's start off the set point [rad or m]; its claim's band is ±offset / 2
    settles: bool = True  # the LQR brings the passive joints inside that band

    @property
    def args(self) -> list[str]:
        return [str(self.file)] + (["--passive", self.passive] if self.passive else [])

    @property
    def id(self) -> str:
        return self.file.name


CASES = [
    Case(CORPUS / "acrobot.toml", None, True, True, 1),
    Case(CORPUS / "cart_pendulum.toml", None, True, True, 1, firmware=True),  # prismatic, limits, viscous rail
    Case(CORPUS / "reaction_wheel.toml", None, True, True, 1),  # Coulomb friction on the passive joint
    Case(CORPUS / "telescope.toml", None, False, False, 1, zero_is_equilibrium=False),  # no set point; prismatic
    Case(CORPUS / "three_link.toml", None, True, True, 2),  # two inputs, two set points
    Case(CORPUS / "rotary_pendulum.toml", None, True, True, 1, firmware=True),  # URDF wrapped in TOML
    Case(CORPUS / "rotary_pendulum.urdf", "pivot", False, True, 1),  # URDF directly, no set point
    Case(CORPUS / "planar_urdf_arm.urdf", "wrist", False, True, 1),
    # spatial, two inputs, Coulomb, limits
    # its LQR loses the arm from 0.015 off; from 0.001 off Coulomb friction holds the elbow 0.007 rad away: it
    # never comes inside ±0.0005 (a band of 0.02 around a start inside it had passed with a settling time of 0 s)
    Case(
        ROOT / "tests" / "data" / "robots" / "arm3.toml",
        None,
        True,
        True,
        2,
        firmware=True,
        offset=0.001,
        settles=False,
    ),
]


def test_the_corpus_is_what_the_issue_asks_for() -> None:
    assert len(CASES) >= 8
    assert any(c.file.suffix == ".urdf" for c in CASES) and any(c.file.suffix == ".toml" for c in CASES)
    assert any(c.lqr for c in CASES) and any(not c.lqr for c in CASES)
    assert any(c.inputs > 1 for c in CASES)
    firmware = [c for c in CASES if c.firmware]
    assert any(c.inputs > 1 for c in firmware) and any("urdf" in c.file.read_text() for c in firmware)
    texts = [c.file.read_text() for c in CASES]
    assert any('"prismatic"' in t for t in texts) and any("coulomb" in t for t in texts)
    assert any("limits" in t or "<limit" in t for t in texts)


def _clean(r: object) -> None:
    out = getattr(r, "stdout", "") + getattr(r, "stderr", "")
    assert "Traceback" not in out, out


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_every_command(case: Case, tmp_path: Path) -> None:
    from underact.derive import derive_model
    from underact.derive.models import load
    from underact.verify.compiled.firmware import toolchain_available
    from underact.verify.compiled.validate import validate

    cache = tmp_path / "cache"
    r = run("derive", *case.args, cache=cache)
    assert r.returncode == 0, r.stderr
    assert "actuated: " in r.stdout

    r = run("verify", *case.args, "--samples", "500", cache=cache)
    _clean(r)
    assert "uncertainty_bounds" in r.stdout and "set_point" in r.stdout
    assert ("[FAIL] uncertainty_bounds" in r.stdout) is (not case.avsc_certified), r.stdout[-3000:]

    out = tmp_path / "c"
    r = run("generate", *case.args, "--out", str(out), cache=cache)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert any(f.endswith("_forward_dynamics") for f in manifest["functions"])
    assert ("lqr" in manifest["controllers"]) is case.lqr

    model = derive_model(load(str(case.file), passive=[case.passive] if case.passive else None))
    assert model.m == case.inputs
    for precision in ("double", "float"):
        rep = validate(model, precision, samples=1000, seed=1, folder=tmp_path / f"v-{precision}")
        assert rep.passed and rep.libm_only, [f for f in rep.functions if not f.passed]

    # the LQR at the model's set point, and the general AVSC with a boundary layer
    lqr = ["--controller", "lqr"] if case.lqr else ["--controller", "lqr", "--set-point", _rest_point(model)]
    # from case.offset off the set point (arm3's LQR has a small region of attraction, README)
    r = run("simulate", *case.args, *lqr, "--t-final", "3", "--offset", str(case.offset), cache=cache)
    _clean(r)
    # at the named set point, or (none named) at q = 0 asked for on the command line
    if (case.lqr or case.zero_is_equilibrium) and case.settles:
        assert r.returncode == 0 and "[PASS]" in r.stdout, r.stdout[-2000:] + r.stderr
    elif case.lqr or case.zero_is_equilibrium:  # held near the set point, outside the band: a finding (exit 0: the
        # run converged; a claim that fails is not a failed command), and no divergence
        assert r.returncode == 0 and "[FAIL]" in r.stdout and "DIVERGED" not in r.stdout, r.stdout[-2000:] + r.stderr
    else:  # q = 0 is no equilibrium: one clear error saying so
        assert r.returncode != 0 and "LQR needs an equilibrium" in r.stderr, r.stderr
    r = run("simulate", *case.args, "--controller", "avsc_bl", "--t-final", "1", cache=cache)
    _clean(r)
    if case.avsc_certified:
        assert "trajectory converged" in r.stdout or "DIVERGED" in r.stdout, r.stdout[-2000:] + r.stderr
    else:
        assert r.returncode != 0 and "cannot bound" in r.stderr and "counterexample" in r.stderr, r.stderr

    if toolchain_available() and case.lqr and case.firmware:
        r = run(
            "firmware", *case.args, "--controller", "lqr", "--precision", "float", "--loop-offset", "0.001",
            "--out", str(tmp_path / "fw"), cache=cache, timeout=600,
        )  # fmt: skip
        _clean(r)
        report = json.loads((tmp_path / "fw" / "report.json").read_text())
        assert report["passed"], report
        assert report["soft_double"] is False


def _rest_point(model: object) -> str:
    """'q1=0,q2=0,…': a coordinate set for --set-point (an LQR there may or may not exist)."""
    return ",".join(f"{q}=0" for q in model.coordinates)  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("source", "basis"),
    [("tests/data/corpus/telescope.toml", "general"), ("acrobot", "paper")],  # a cubic term; a missing e²
)
def test_an_uncertifiable_avsc_is_refused_with_a_counterexample_that_grows(source: str, basis: str) -> None:
    """generate/firmware/simulate refuse an AVSC whose basis cannot bound the model's terms; the
    counterexample is a family of states along which ‖W‖ / Σ basis grows without bound."""
    from underact.derive import derive_model
    from underact.derive.controllers.avsc import AVSCOptions, BoundingBasis, avsc
    from underact.derive.errors import NotCertified
    from underact.derive.models import get, load
    from underact.verify.properties.bounds import certify_avsc, certify_group, w_phi

    spec = load(str(ROOT / source)) if source.endswith(".toml") else get(source)
    model = derive_model(spec)
    law = avsc(model, BoundingBasis(basis), AVSCOptions(), {})
    with pytest.raises(NotCertified, match=r"cannot bound .* counterexample"):
        certify_avsc(law)
    point = {str(q): v for q, v in zip(model.coordinates, law.reference)}
    W = w_phi(model, 1.0, 1.0, point)
    found = False
    for rows, Q in zip(
        ([W[i] for i in model.actuated], [W[i] for i in model.passive]), law.settings.basis.functions(model)
    ):
        cert = certify_group("g", rows, Q, model, model.parameter_values(), 0.0)
        if cert.constants is None and cert.counterexample and "family" in cert.counterexample:
            ratios = [f["ratio_to_sum_of_basis"] for f in cert.counterexample["family"]]
            assert all(b > 10 * a for a, b in itertools.pairwise(ratios)), ratios
            found = True
    assert found
