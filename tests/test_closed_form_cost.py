"""The closed form's cost is estimated before any expansion: small models pass, 7-joint spatial arms are not
expanded (the recursive model answers in bounded time, and says why), and locking joints brings an arm back
within reach of the closed form."""

from __future__ import annotations

import glob
import time
from pathlib import Path

import pytest

from helpers import ROOT, public_robot, run
from underact.derive import derive_model
from underact.derive.closed_form_cost import estimate
from underact.derive.errors import DerivationError
from underact.derive.lagrange import _constants, _ring, model_for
from underact.derive.model import RecursiveModel
from underact.derive.models import BUILTINS, get, load
from underact.derive.resolve import Resolved, resolve
from underact.derive.urdf_model import load_urdf

PANDA = "panda_description/urdf/panda.urdf"
XARM = "xarm_description/urdf/xarm7.urdf"


def _estimate(res: Resolved, limit: float | None = None):  # type: ignore[no-untyped-def]
    R, _, _ = _ring(res, _constants(res), False)
    return estimate(res, R, limit)


def _small_models() -> list[str]:
    files = glob.glob(str(ROOT / "tests" / "data" / "corpus" / "*")) + [
        str(ROOT / "tests" / "data" / "robots" / f) for f in ("arm3.toml", "ur5_failed_elbow.urdf")
    ]
    return sorted(f for f in files if f.endswith((".toml", ".urdf")))


@pytest.mark.parametrize("source", [*BUILTINS, "nlink10", *_small_models()])
def test_the_built_ins_and_the_corpus_are_far_below_the_limit(source: str) -> None:
    spec = (
        get("nlink", links=10)
        if source == "nlink10"
        else (get(source) if source in BUILTINS else load(source, passive=[] if source.endswith(".urdf") else None))
    )
    res = resolve(spec)
    if res.kind != "chain":
        pytest.skip("an energy model's closed form is the user's own")
    cost = _estimate(res)
    assert cost.complete and cost.seconds < 1.0, cost


@pytest.mark.parametrize("relative, lock", [(PANDA, {"panda_finger_joint1": 0.02}), (XARM, {})])
def test_seven_joint_spatial_arms_are_refused_before_any_expansion(relative: str, lock: dict[str, float]) -> None:
    res = resolve(
        load_urdf(public_robot(relative), passive=["panda_joint4" if "panda" in relative else "joint4"], lock=lock)
    )
    full = _estimate(res)
    assert full.complete and full.seconds > 3600, full  # hours: the xArm 7 ran past 15 minutes unbounded
    stopped = _estimate(res, limit=60.0)
    assert not stopped.complete and 60.0 < stopped.seconds <= full.seconds  # the kinematics stopped early
    with pytest.raises(
        DerivationError, match=r"over the limit of 60 s.*Fix: use the recursive model.*--lock the joints.*--closed-form"
    ):
        derive_model(res, time_limit=60.0)
    t0 = time.perf_counter()
    model = model_for(res, time_limit=60.0)
    assert isinstance(model, RecursiveModel) and time.perf_counter() - t0 < 30.0
    assert "over the limit of 60 s" in model.closed_form_cost and model.n == res.n


def test_locking_two_joints_brings_the_panda_within_reach() -> None:
    lock = {"panda_finger_joint1": 0.02, "panda_joint6": 0.5, "panda_joint7": 0.3}
    res = resolve(load_urdf(public_robot(PANDA), passive=["panda_joint4"], lock=lock))
    cost = _estimate(res)
    assert res.n == 5 and cost.complete and cost.seconds < 60.0, cost


@pytest.mark.slow
def test_the_command_line_offers_the_recursive_model_with_one_note_and_takes_a_limit(tmp_path: Path) -> None:
    arm = str(public_robot(XARM))
    r = run("derive", arm, "--passive", "joint4", cache=tmp_path / "cache", timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "over the limit of 60 s" in r.stderr and "recursive model" in r.stderr
    assert "no closed form" in r.stdout and "forward_dynamics: " in r.stdout, r.stdout
    ur5 = str(ROOT / "tests" / "data" / "robots" / "ur5_failed_elbow.urdf")
    r = run("derive", ur5, "--passive", "elbow_joint", "--closed-form-limit", "0.01", cache=tmp_path / "cache")
    assert r.returncode == 0 and "over the limit of 0.01 s" in r.stderr, r.stderr
    r = run(
        "derive", ur5, "--passive", "elbow_joint", "--closed-form-limit", "0.01", "--latex", str(tmp_path / "x"),
        cache=tmp_path / "cache",
    )  # fmt: skip
    assert r.returncode == 2 and "no closed form to write" in r.stderr and not (tmp_path / "x").exists(), r.stderr


def test_the_estimates_kinematics_are_reused_and_give_the_same_model() -> None:
    res = resolve(load(str(ROOT / "tests" / "data" / "robots" / "arm3.toml")))
    limited, plain = derive_model(res, time_limit=60.0), derive_model(res)
    assert limited.H == plain.H and limited.G == plain.G and limited.C == plain.C
