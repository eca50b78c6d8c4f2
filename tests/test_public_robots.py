"""Unedited public robot descriptions (tests/data/robots/public) through the whole toolkit, judged by Pinocchio.

Each file goes the new user's way: the path (closed form or recursive) is chosen by the estimate, the
generated kernels are compared with Pinocchio's ABA / RNEA / CRBA on the same file at 1000 seeded states
within the URDF's joint limits, and (slow) every command runs on it from the command line: derive,
verify, setpoint, generate with an LQR at the set point found, validate, and the float firmware on the
emulated Cortex-M4F.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, SEED, run
from underact.derive.codegen.functions import model_functions
from underact.derive.lagrange import model_for
from underact.derive.model import DerivedModel, Model, RecursiveModel
from underact.derive.urdf_model import load_urdf

pin = pytest.importorskip("pinocchio")

PUBLIC = ROOT / "tests" / "data" / "robots" / "public"
AGREEMENT = 1e-12  # relative, the target for FD, ID and H against Pinocchio
STATES = 1000


@dataclass(frozen=True)
class Robot:
    file: str
    passive: tuple[str, ...]
    lock: tuple[tuple[str, float], ...] = ()
    recursive: bool = False  # the estimate sends it down the recursive path (no closed form)
    near: str = ""  # the pose `setpoint --near` starts from ("": the zero pose)
    loop_offset: str = ""  # firmware's closed loop starts this far off the set point ("": its default, 0.05 rad)

    @property
    def path(self) -> Path:
        return PUBLIC / self.file

    def cli_options(self) -> list[str]:
        out = [str(self.path), "--passive", ",".join(self.passive)]
        for name, value in self.lock:
            out += ["--lock", f"{name}={value!r}"]
        return out


ROBOTS = {
    "panda": Robot("panda.urdf", ("panda_joint4",), recursive=True),  # the fingers: one mimic coordinate
    "panda-no-gripper": Robot("panda.urdf", ("panda_joint4",), (("panda_finger_joint1", 0.02),), recursive=True),
    "iiwa14": Robot("iiwa14_no_collision.urdf", ("iiwa_joint_4",), recursive=True),
    "ur5": Robot("ur5_robot.urdf", ("elbow_joint",)),
    # two passive joints, the arm straight up (at the zero pose the wrist's passive joint would be uncontrollable)
    "ur10": Robot(
        "ur10_robot.urdf",
        ("elbow_joint", "wrist_1_joint"),
        near="shoulder_pan_joint=0,shoulder_lift_joint=-pi/2,elbow_joint=0,wrist_1_joint=0,wrist_2_joint=0,"
        "wrist_3_joint=0",
        loop_offset="0.001",  # the LQR of Q = I, R = I does not recover from 0.05 rad on both passive joints
    ),
    "acrobot": Robot("Acrobot.urdf", ("shoulder",)),
}

CHECKSUMS = {
    "Acrobot.urdf": "eaa018b4532b852e269eb3060bf8383969f49933f5a6c2ab0605d91e01ea62ea",
    "iiwa14_no_collision.urdf": "e9f934b402dc71dcd3de1f216272250ece58e755e59c0d64b48121c2bc8b1f6f",
    "panda.urdf": "63792d2679f22c4e41cda2c4d9d903644e628970ad0656b9eec8485113941555",
    "ur10_robot.urdf": "16e4d9c85f01d2533fa219d28e2e5a2ce93836be7afaf243b46be4ba76e0d4ea",
    "ur5_robot.urdf": "cede880fc2a987ef9dd23bbcda3e0ad1e7b1df8b58d638d100cfbff8ebc806cb",
}


def test_the_public_files_are_unedited_and_carry_their_licences() -> None:
    for name, digest in CHECKSUMS.items():
        assert hashlib.sha256((PUBLIC / name).read_bytes()).hexdigest() == digest, name
    readme = (PUBLIC / "README.md").read_text()
    for name in CHECKSUMS:
        assert name in readme and CHECKSUMS[name] in readme
    for licence in ("LICENSE-drake.txt", "LICENSE-franka_description.txt", "LICENSE-example-robot-data.txt"):
        assert (PUBLIC / licence).stat().st_size > 1000 and licence in readme


def _model(robot: Robot) -> Model:
    return model_for(load_urdf(robot.path, passive=list(robot.passive), lock=dict(robot.lock)), time_limit=60.0)


def _pinocchio(robot: Robot) -> tuple[object, object]:
    """Pinocchio's model of the same file, the locked joints removed (buildReducedModel), and its data."""
    text = robot.path.read_text()
    if '<link name="world"' not in text and '<parent link="world"' in text:
        # urdfdom refuses an undeclared world link (underact, and Drake, accept it): Pinocchio gets it declared
        text = text.replace("</robot>", '<link name="world"/></robot>')
    full = pin.buildModelFromXML(text, mimic=True)
    if robot.lock:
        q0 = pin.neutral(full)
        ids = []
        for name, value in robot.lock:
            for joint in (name, name.replace("joint1", "joint2")):  # a mimic follower is held with its leader
                jid = full.getJointId(joint)
                if jid < full.njoints and jid not in ids:
                    q0[full.joints[jid].idx_q] = value
                    ids.append(jid)
        full = pin.buildReducedModel(full, ids, q0)
    return full, full.createData()


@pytest.mark.parametrize("name", list(ROBOTS))
def test_the_generated_kernels_equal_pinocchio_on_the_unedited_file(name: str) -> None:
    robot = ROBOTS[name]
    model = _model(robot)
    assert isinstance(model, RecursiveModel if robot.recursive else DerivedModel), model.method
    pm, pd = _pinocchio(robot)
    # our coordinates are URDF joint names: Pinocchio's joint of each (a mimic follower has none of its own)
    joints = [pm.joints[pm.getJointId(str(c))] for c in model.coordinates]
    index = [j.idx_v for j in joints]
    assert pm.nv == len(index), (pm.nv, len(index))
    fs = {f.name().removeprefix(f"{model.name}_"): f for f in model_functions(model).functions}
    rng = np.random.default_rng(SEED)
    B = np.array(model.B.tolist(), float)
    viscous = np.array([float(v) for v in model.F.jacobian(model.velocities).diagonal()])
    worst = dict.fromkeys(("H", "ID", "FD"), 0.0)
    # within the URDF's limits (and a turn): a continuous joint has none
    span = [(max(lim[0], -np.pi), min(lim[1], np.pi)) if lim else (-np.pi, np.pi) for lim in model.limits]
    for _ in range(STATES):
        q = np.array([rng.uniform(a, b) for a, b in span])
        qd, qdd, u = rng.uniform(-2, 2, model.n), rng.uniform(-5, 5, model.n), rng.uniform(-1, 1, model.m)
        qp, vp, ap = np.zeros(pm.nq), np.zeros(pm.nv), np.zeros(pm.nv)
        for j, value in zip(joints, q):
            if j.nq == 2:  # a continuous joint: Pinocchio keeps (cos q, sin q)
                qp[j.idx_q : j.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                qp[j.idx_q] = value
        vp[index], ap[index] = qd, qdd
        H = np.array(fs["mass_matrix"](q))
        Hp = pin.crba(pm, pd, qp)
        Hp = np.triu(Hp) + np.triu(Hp, 1).T
        tau = np.array(fs["inverse_dynamics"](q, qd, qdd)).ravel()
        tau_p = pin.rnea(pm, pd, qp, vp, ap)[index] + viscous * qd
        fd = np.array(fs["forward_dynamics"](q, qd, u)).ravel()
        rhs = np.zeros(pm.nv)
        rhs[index] = B @ u - viscous * qd
        if model.source.has_mimic:  # Pinocchio's ABA refuses mimic joints: its CRBA and RNEA, solved
            fd_p = np.linalg.solve(Hp, rhs - pin.nonLinearEffects(pm, pd, qp, vp))[index]
        else:
            fd_p = pin.aba(pm, pd, qp, vp, rhs)[index]
        for key, got, want in (("H", H, Hp[np.ix_(index, index)]), ("ID", tau, tau_p), ("FD", fd, fd_p)):
            worst[key] = max(worst[key], float(np.max(np.abs(got - want)) / max(1.0, float(np.max(np.abs(want))))))
    assert max(worst.values()) <= AGREEMENT, worst


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda", "iiwa14", "ur5", "ur10", "acrobot"])
def test_every_command_runs_on_the_unedited_file(name: str, tmp_path: Path) -> None:
    """derive, verify, setpoint, generate (LQR at the set point found), validate, firmware --precision float."""
    robot = ROBOTS[name]
    opts = robot.cli_options()
    cache = tmp_path / "cache"
    r = run("derive", *opts, cache=cache, timeout=120)
    assert r.returncode == 0, r.stderr
    assert ("no closed form" in r.stdout) is robot.recursive, r.stdout[:400]
    r = run("setpoint", *opts, "--json", *(["--near", robot.near] if robot.near else []), cache=cache, timeout=120)
    assert r.returncode == 0, r.stderr
    found = json.loads(r.stdout)
    assert found["residual"] <= 1e-9, found
    point = found["set_point"]
    # 5 000 states for the uncertainty bounds (100 000 by default: 14 of the UR5's 32 s): the checks asserted are exact
    r = run("verify", *opts, "--set-point", point, "--json", "--samples", "5000", cache=cache, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr
    checks = {c["name"]: c for c in json.loads(r.stdout)["checks"]}
    for must in ("skew_symmetry", "energy_balance", "regressor", "set_point"):
        assert checks[must]["status"] == "pass", checks[must]
    law = ["--controller", "lqr", "--set-point", point]
    r = run("generate", *opts, *law, "--out", str(tmp_path / "gen"), cache=cache, timeout=300)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((tmp_path / "gen" / "manifest.json").read_text())
    assert "lqr" in manifest["controllers"]
    r = run("validate", *opts, *law, "--precision", "double", "--samples", "500", cache=cache, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        pytest.skip("no Cortex-M toolchain or QEMU here")
    out = tmp_path / "fw"
    offset = ["--loop-offset", robot.loop_offset] if robot.loop_offset else []
    r = run("firmware", *opts, *law, *offset, "--precision", "float", "--out", str(out), cache=cache, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] and report["instructions_per_step"] > 0 and report["stack_bytes"]["painted"] > 0, report
