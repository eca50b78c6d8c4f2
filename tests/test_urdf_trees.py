"""Real robots' URDF files: kinematic trees, locked and mimic joints, an undeclared ``world`` root.

Checked against Pinocchio (the `pin` test extra) on public descriptions taken unedited from the
`example-robot-data` package (the test extra, BSD-3-Clause, licences installed with it) and on
seeded random trees: the independent numpy reference (verify) and the recursive algorithms
traced in CasADi that the code generator emits (derive) must both equal Pinocchio's RNEA, CRBA
and ABA to 1e-12 relative on 1000 random states within the file's joint limits.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import underact as ua
from helpers import SEED, public_robot, random_tree_urdf
from underact.derive import derive_model
from underact.derive.codegen import recursive
from underact.derive.errors import ModelError
from underact.derive.numeric import PlantFunctions
from underact.derive.resolve import Resolved, exact, resolve
from underact.derive.spec import BASE, JointType, Mimic
from underact.derive.urdf_model import identifier, load_urdf
from underact.verify.reference.dynamics import ChainReference

SAMPLES = 1000
RELATIVE = 1e-12

# (file in example-robot-data, a passive joint, locked joints): 6 and 7 joint arms, a gripper dropped by a lock
# (its second finger mimics the first), a four-fingered hand as a tree with two fingers moving
ALLEGRO_LOCKS = {f"joint_{k}.0": 0.3 + 0.05 * (k % 3) for k in (4, 5, 6, 7, 8, 9, 10, 11, 12, 13)}
PUBLIC = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_joint4", {"panda_finger_joint1": 0.02}),
    "panda with its gripper": ("panda_description/urdf/panda.urdf", "panda_joint4", {}),  # a mimic finger
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "elbow_joint", {}),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "wrist_2_joint", {}),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "joint4", {}),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_joint_3", {}),
    "allegro": ("allegro_hand_description/urdf/allegro_right_hand.urdf", "joint_1.0", ALLEGRO_LOCKS),
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", "joint2", {}),
}


# --- Pinocchio, on its own reading of the same file


def _pinocchio(path: Path, lock: dict[str, float]):  # type: ignore[no-untyped-def]
    """Pinocchio's model of ``path`` (mimic joints as Pinocchio's ``mimic=True`` reads them); joints in ``lock``
    (and mimic joints following them, read from the file here with yourdfpy) held by ``buildReducedModel``."""
    pin = pytest.importorskip("pinocchio")
    import yourdfpy

    if not lock:
        return pin.buildModelFromUrdf(str(path), mimic=True)
    model = pin.buildModelFromUrdf(str(path))
    held = dict(lock)
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False).robot
    for j in robot.joints:
        if j.mimic is not None and j.mimic.joint in held:
            held[j.name] = (j.mimic.multiplier or 1.0) * held[j.mimic.joint] + (j.mimic.offset or 0.0)
    q0 = pin.neutral(model)
    for name, value in held.items():
        joint = model.joints[model.getJointId(name)]
        assert joint.nq == 1, name
        q0[joint.idx_q] = value
    return pin.buildReducedModel(model, [model.getJointId(name) for name in held], q0)


class _PinState:
    """Our coordinates (the file's joints in our order) -> Pinocchio's configuration and velocity vectors."""

    def __init__(self, pmodel, names: list[str]) -> None:  # type: ignore[no-untyped-def]
        by_id = {identifier(pmodel.names[i]): i for i in range(1, pmodel.njoints)}
        assert set(names) <= set(by_id) and len(names) == pmodel.nv, (sorted(by_id), sorted(names))
        self.joints = [pmodel.joints[by_id[n]] for n in names]
        self.nq, self.nv = pmodel.nq, pmodel.nv

    def q(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros(self.nq)
        for k, joint in enumerate(self.joints):
            if joint.nq == 2:  # continuous: (cos θ, sin θ)
                out[joint.idx_q : joint.idx_q + 2] = (math.cos(q[k]), math.sin(q[k]))
            else:
                out[joint.idx_q] = q[k]
        return out

    def v(self, v: np.ndarray) -> np.ndarray:
        out = np.zeros(self.nv)
        out[[j.idx_v for j in self.joints]] = v
        return out

    def back(self, v: np.ndarray) -> np.ndarray:
        return v[[j.idx_v for j in self.joints]]


def _states(res: Resolved, rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q within the joint limits (continuous joints: ±π), q' and q'' in ±2."""
    lower = np.array([lim[0] if lim else -math.pi for lim in res.limits])
    upper = np.array([lim[1] if lim else math.pi for lim in res.limits])
    n = res.n
    return rng.uniform(lower, upper, (count, n)), rng.uniform(-2, 2, (count, n)), rng.uniform(-2, 2, (count, n))


def _traced(res: Resolved) -> dict[str, ca.Function]:
    """CRBA, RNEA and ABA traced in CasADi SX from the resolved tree (parameters at their values)."""
    values = {s: exact(v) for s, v in res.parameters.items()}
    chain = recursive.trace_chain(res, {}, values)
    n = res.n
    q, qd, x = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("x", n)
    if chain.has_mimic:  # no articulated-body recursion for coupled joints: H q'' = τ − RNEA(q, q', 0)
        fd = recursive.ldl_solve(recursive.crba(chain, q), x - recursive.rnea(chain, q, qd, ca.SX.zeros(n, 1)))
    else:
        fd = recursive.aba(chain, q, qd, x)
    return {
        "H": ca.Function("H", [q], [recursive.crba(chain, q)]).map(SAMPLES),
        "ID": ca.Function("ID", [q, qd, x], [recursive.rnea(chain, q, qd, x)]).map(SAMPLES),
        "FD": ca.Function("FD", [q, qd, x], [fd]).map(SAMPLES),
    }


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| / max(|b|, 1e-300), over one sample's entries."""
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _compare(path: Path, passive: list[str], lock: dict[str, float]) -> dict[str, float]:
    """Worst relative difference of H, ID and FD (numpy reference and traced kernels) from Pinocchio."""
    pin = pytest.importorskip("pinocchio")
    res = resolve(load_urdf(path, passive=passive, lock=lock))
    pmodel = _pinocchio(path, lock)
    pdata = pmodel.createData()
    state = _PinState(pmodel, [str(c) for c in res.coordinates])
    ref = ChainReference.from_resolved(res, res.parameters)
    traced = _traced(res)
    rng = np.random.default_rng(SEED)
    q, qd, qdd = _states(res, rng, SAMPLES)
    tau = rng.uniform(-5, 5, q.shape)
    ours = {
        "H numpy": ref.mass_matrix(q),
        "ID numpy": ref.rnea(q, qd, qdd),
        "H traced": np.array(traced["H"](q.T)).T.reshape(SAMPLES, res.n, res.n),
        "ID traced": np.array(traced["ID"](q.T, qd.T, qdd.T)).T,
        "FD traced": np.array(traced["FD"](q.T, qd.T, tau.T)).T,
    }
    worst = dict.fromkeys(ours, 0.0)
    for k in range(SAMPLES):
        qp, vp = state.q(q[k]), state.v(qd[k])
        H = pin.crba(pmodel, pdata, qp)
        H = np.triu(H) + np.triu(H, 1).T
        idx = [j.idx_v for j in state.joints]
        theirs = {
            "H": H[np.ix_(idx, idx)],
            "ID": state.back(pin.rnea(pmodel, pdata, qp, vp, state.v(qdd[k]))),
            "FD": (
                np.linalg.solve(H[np.ix_(idx, idx)], tau[k] - state.back(pin.rnea(pmodel, pdata, qp, vp, 0 * vp)))
                if res.has_mimic  # Pinocchio's ABA has no mimic joints: its CRBA and RNEA, solved
                else state.back(pin.aba(pmodel, pdata, qp, vp, state.v(tau[k])))
            ),
        }
        for label, values in ours.items():
            worst[label] = max(worst[label], _relative(values[k], theirs[label.split()[0]]))
    return worst


@pytest.mark.parametrize("robot", list(PUBLIC))
def test_public_robot_descriptions_equal_pinocchio(robot: str) -> None:
    relative, passive, lock = PUBLIC[robot]
    worst = _compare(public_robot(relative), [passive], lock)
    assert max(worst.values()) <= RELATIVE, worst


def test_the_panda_is_a_tree_of_seven_joints_once_its_gripper_is_locked() -> None:
    path = public_robot("panda_description/urdf/panda.urdf")
    spec = load_urdf(path, passive=["panda_joint4"], lock={"panda_finger_joint1": 0.03})
    assert [j.name for j in spec.joints] == [f"panda_joint{k}" for k in range(1, 8)]
    assert spec.actuated == [f"panda_joint{k}" for k in (1, 2, 3, 5, 6, 7)]
    assert "locked: panda_finger_joint1=0.03, panda_finger_joint2=0.03" in spec.description  # the mimic follows
    # link 7 carries what is fixed or locked to it: link 8, the hand, its TCP frame and both fingers
    import yourdfpy

    links = {link.name: link for link in yourdfpy.URDF.load(str(path), load_meshes=False).robot.links}
    carried = ["panda_link7", "panda_link8", "panda_hand", "panda_hand_tcp", "panda_leftfinger", "panda_rightfinger"]
    mass = sum(links[n].inertial.mass for n in carried if links[n].inertial is not None)
    assert float(sp.sympify(spec.joints[-1].link.mass)) == pytest.approx(mass, rel=1e-15)
    unlocked = load_urdf(path, passive=["panda_joint4"])  # the second finger follows the first: 8 coordinates
    assert [j.name for j in unlocked.joints][7:] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert (
        unlocked.joints[8].mimic == Mimic("panda_finger_joint1", 1.0, 0.0)
        and unlocked.joints[8].parent == "panda_joint7"
    )
    assert resolve(unlocked).n == 8


def test_trees_keep_parents_first_and_derive_the_closed_form_pinocchio_has(tmp_path: Path) -> None:
    """A random spatial tree (a trunk and two branches) through the closed-form derivation as well."""
    pin = pytest.importorskip("pinocchio")
    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(SEED, 1))
    (tmp_path / "undeclared.urdf").write_text(random_tree_urdf(SEED, 1, world=False))
    spec = load_urdf(path, passive=["right0"])
    assert spec == load_urdf(tmp_path / "undeclared.urdf", passive=["right0"])
    assert [(j.name, j.parent) for j in spec.joints] == [("trunk", BASE), ("left0", "trunk"), ("right0", "trunk")]
    res = resolve(spec)
    assert res.parents == [-1, 0, 0] and res.support(2) == [2, 0]
    assert res.joint_types == [JointType.REVOLUTE, JointType.REVOLUTE, JointType.PRISMATIC]
    model = derive_model(spec)
    assert model.H[1, 2] == 0  # two branches couple only through the trunk
    plant = PlantFunctions(model)
    pmodel = pin.buildModelFromUrdf(str(path))
    pdata = pmodel.createData()
    state = _PinState(pmodel, [str(c) for c in model.coordinates])
    rng = np.random.default_rng(SEED + 1)
    for _ in range(50):
        q, qd, u = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 2)
        H = pin.crba(pmodel, pdata, state.q(q))
        np.testing.assert_allclose(plant.mass_matrix(q), np.triu(H) + np.triu(H, 1).T, rtol=1e-12, atol=1e-13)
        tau = np.array(model.B.tolist(), float) @ u
        qdd = state.back(pin.aba(pmodel, pdata, state.q(q), state.v(qd), state.v(tau)))
        np.testing.assert_allclose(plant.xdot(np.concatenate([q, qd]), u)[3:], qdd, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", range(4))
def test_random_trees_equal_pinocchio(seed: int, tmp_path: Path) -> None:
    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(SEED + seed, 3))
    worst = _compare(path, ["left1"], {})
    assert max(worst.values()) <= RELATIVE, worst


@pytest.mark.slow
def test_the_generated_c_of_a_tree_equals_pinocchio(tmp_path: Path) -> None:
    from test_urdf import _compare_with_pinocchio

    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(SEED + 7, 1))
    _compare_with_pinocchio(path, ["left0"], tmp_path / "build")


# --- locks and mimic joints on a small gripper of our own


GRIPPER = """<robot name="gripper">
  <link name="world"/>
  <link name="arm"><inertial><mass value="1.0"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="palm"><inertial><mass value="0.5"/><origin xyz="0.05 0 0"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="finger_a"><inertial><mass value="0.1"/><origin xyz="0.02 0 0"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <link name="finger_b"><inertial><mass value="0.1"/><origin xyz="0.02 0 0"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="world"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="5" velocity="1"/></joint>
  <joint name="wrist" type="revolute"><parent link="arm"/><child link="palm"/><origin xyz="0.4 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="5" velocity="1"/></joint>
  <joint name="slide_a" type="prismatic"><parent link="palm"/><child link="finger_a"/><origin xyz="0.1 0 0.02"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.04" effort="5" velocity="1"/></joint>
  <joint name="slide_b" type="prismatic"><parent link="palm"/><child link="finger_b"/><origin xyz="0.1 0 -0.02"/>
    <axis xyz="0 0 -1"/><limit lower="0" upper="0.08" effort="5" velocity="1"/>
    <mimic joint="slide_a" multiplier="2" offset="0.01"/></joint>
</robot>
"""


def test_a_locked_gripper_equals_the_same_arm_with_its_fingers_fixed_there(tmp_path: Path) -> None:
    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER)
    locked = derive_model(load_urdf(path, passive=["wrist"], lock={"slide_a": 0.03}))
    # by hand: the fingers fixed at 0.03 and 2 * 0.03 + 0.01 (the mimic's multiplier and offset)
    fixed = GRIPPER.replace('origin xyz="0.1 0 0.02"/>', 'origin xyz="0.1 0 0.05"/>')
    fixed = fixed.replace('origin xyz="0.1 0 -0.02"/>', 'origin xyz="0.1 0 -0.09"/>')
    fixed = fixed.replace('type="prismatic"', 'type="fixed"')
    (tmp_path / "fixed.urdf").write_text(fixed)
    by_hand = derive_model(load_urdf(tmp_path / "fixed.urdf", passive=["wrist"]))
    assert locked.n == by_hand.n == 2
    diff = (locked.H - by_hand.H).applyfunc(sp.nsimplify)
    assert all(abs(float(e)) < 1e-15 for e in diff.subs(dict.fromkeys(locked.coordinates, 0.4)))
    gdiff = (locked.G - by_hand.G).xreplace(locked.parameters).subs(dict.fromkeys(locked.coordinates, 0.7))
    assert all(abs(float(e)) < 1e-14 for e in gdiff)


@pytest.mark.parametrize(
    "lock, match",
    [
        ({"slide_b": 0.02}, "a mimic joint follows its leader: lock the leader instead.*fix: lock slide_a"),
        ({"slide_a": 0.05}, r"lock.slide_a = 0.05: the locked position is outside the joint's limits.*\[0, 0.04\]"),
        ({"elbow": 0.0}, "lock = 'elbow': unknown moving joint.*moving joints: shoulder, wrist, slide_a, slide_b"),
    ],
)
def test_bad_locks_and_moving_mimic_leaders_are_named(lock: dict[str, float], match: str, tmp_path: Path) -> None:
    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER)
    with pytest.raises(ModelError, match=match) as err:
        load_urdf(path, lock=lock)
    assert str(path) in str(err.value)


_TWO_LINKS = (
    '<link name="a"><inertial><mass value="1"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>'
    '</inertial></link><link name="b"><inertial><mass value="1"/>'
    '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>'
)


@pytest.mark.parametrize(
    "joints, match",
    [
        (
            '<joint name="free" type="floating"><parent link="a"/><child link="b"/></joint>',
            "joint free.type = 'floating': floating joints are not supported: underact models fixed-base.*fix: fix "
            "the base: make joint free `fixed`",
        ),
        (
            '<joint name="slide" type="planar"><parent link="a"/><child link="b"/></joint>',
            "joint slide.type = 'planar': planar joints are not supported",
        ),
        (
            '<joint name="j1" type="revolute"><parent link="world"/><child link="a"/><axis xyz="0 0 1"/></joint>'
            '<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>'
            '<joint name="j3" type="revolute"><parent link="world"/><child link="b"/><axis xyz="0 0 1"/></joint>',
            "link b is the child of two joints \\(j2 and j3\\): a closed kinematic loop",
        ),
        (
            '<joint name="j1" type="revolute"><parent link="world"/><child link="a"/><axis xyz="0 0 1"/></joint>'
            '<joint name="j2" type="revolute"><parent link="ground"/><child link="b"/><axis xyz="0 0 1"/></joint>',
            "joints = \\['ground', 'world'\\]: joints name parent links the file does not define",
        ),
    ],
)
def test_unsupported_structures_name_the_joint_and_the_fix(joints: str, match: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(f'<robot name="r">{_TWO_LINKS}{joints}</robot>')
    with pytest.raises(ModelError, match=match) as err:
        load_urdf(path)
    assert str(path) in str(err.value)


def test_an_undeclared_world_root_is_the_base(tmp_path: Path) -> None:
    """Drake's acrobot names its root joint's parent `world` without declaring it: accepted as the base."""
    joints = (
        '<joint name="shoulder" type="continuous"><parent link="world"/><child link="a"/><axis xyz="0 1 0"/></joint>'
        '<joint name="elbow" type="continuous"><parent link="a"/><child link="b"/><origin xyz="0 0 -1"/>'
        '<axis xyz="0 1 0"/></joint></robot>'
    )
    path = tmp_path / "acrobot.urdf"
    path.write_text(f'<robot name="acrobot">{_TWO_LINKS}{joints}')
    declared = tmp_path / "declared.urdf"  # Pinocchio's parser (urdfdom) wants the world link declared
    declared.write_text(f'<robot name="acrobot"><link name="world"/>{_TWO_LINKS}{joints}')
    spec = load_urdf(path, passive=["shoulder"])
    assert [(j.name, j.parent) for j in spec.joints] == [("shoulder", BASE), ("elbow", "shoulder")]
    assert resolve(spec).fingerprint() == resolve(load_urdf(declared, passive=["shoulder"])).fingerprint()
    worst = _compare(declared, ["shoulder"], {})
    assert max(worst.values()) <= RELATIVE, worst


@pytest.mark.slow
def test_lock_on_the_command_line_and_in_a_model_file(tmp_path: Path) -> None:
    from helpers import run
    from underact.derive.cli import parse_lock
    from underact.derive.toml_model import load_model

    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER)
    r = run("derive", str(path), "--passive", "wrist", "--lock", "slide_a=0.02", cache=tmp_path / "cache")
    assert r.returncode == 0, r.stderr
    assert "locked: slide_a=0.02, slide_b=0.05" in r.stdout
    bad = run("derive", str(path), "--lock", "slide_a", cache=tmp_path / "cache")
    assert bad.returncode == 2 and "--lock = 'slide_a': expected JOINT=VALUE" in bad.stderr
    assert "Traceback" not in bad.stderr
    assert parse_lock(["a=0.5,b=-1", "c=2"]) == {"a": 0.5, "b": -1.0, "c": 2.0}
    for text in ("a=inf", "=1", "a=one"):
        with pytest.raises(ModelError, match="expected JOINT=VALUE"):
            parse_lock([text])
    (tmp_path / "gripper.toml").write_text(
        'name = "my_gripper"\nkind = "urdf"\nfile = "gripper.urdf"\npassive = ["wrist"]\nlock = { slide_a = 0.02 }\n'
    )
    assert "locked: slide_a=0.02" in load_model(tmp_path / "gripper.toml").description
    (tmp_path / "bad.toml").write_text('kind = "urdf"\nfile = "gripper.urdf"\nlock = { slide_a = "open" }\n')
    with pytest.raises(ModelError, match=r"lock\.slide_a = 'open'"):
        load_model(tmp_path / "bad.toml")


def _chain_toml(name: str, actuated: list[str], com: float, joints: list[str]) -> str:
    """A TOML chain under gravity −z whose joints (their tables' lines) each carry one like link."""
    link = f"link = {{ mass = 0.5, com = [{com}, 0, 0], inertia = {{ ixx = 0.001, iyy = 0.001, izz = 0.001 }} }}"
    head = f'name = "{name}"\nactuated = {actuated!r}\ngravity = [0, 0, "-g"]\n[parameters]\ng = {{ value = 9.81 }}\n'
    return head.replace("'", '"') + "".join(f"[[joints]]\n{j}\n{link}\n" for j in joints)


def test_a_toml_chain_with_a_parent_is_a_tree_and_bad_parents_are_named(tmp_path: Path) -> None:
    from underact.derive.toml_model import load_model

    text = _chain_toml(
        "two_fingers",
        ["palm", "left"],
        0.2,
        [
            'name = "palm"\ntype = "revolute"\naxis = [0, 1, 0]',
            'name = "left"\ntype = "revolute"\naxis = [0, 1, 0]\norigin = { xyz = [0.4, 0, 0.05] }',
            'name = "right"\ntype = "revolute"\nparent = "palm"\naxis = [0, 1, 0]\norigin = { xyz = [0.4, 0, -0.05] }',
        ],
    )
    (tmp_path / "tree.toml").write_text(text)
    res = resolve(load_model(tmp_path / "tree.toml"))
    assert res.parents == [-1, 0, 0]
    model = derive_model(res)
    assert model.H[1, 2] == 0 and model.H[0, 1] != 0
    (tmp_path / "bad.toml").write_text(text.replace('parent = "palm"', 'parent = "thumb"'))
    with pytest.raises(ModelError, match=r"joints\[2\].parent = 'thumb': unknown parent joint.*palm, left"):
        resolve(load_model(tmp_path / "bad.toml"))
    (tmp_path / "order.toml").write_text(text.replace('parent = "palm"', 'parent = "right"'))
    with pytest.raises(ModelError, match="a parent joint must be listed before its children"):
        resolve(load_model(tmp_path / "order.toml"))


def test_the_dynamics_bench_refuses_a_tree_it_cannot_feed_pinocchio(tmp_path: Path) -> None:
    from underact.derive.errors import UnderactError
    from underact.verify.dynamics_bench import chain_text

    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(SEED, 1))
    with pytest.raises(UnderactError, match="is a kinematic tree or has mimic joints: the benchmark"):
        chain_text(derive_model(load_urdf(path, passive=["right0"])))


# --- public files through the compiled C and every command


@pytest.mark.slow
@pytest.mark.parametrize(
    "relative, passive",
    [("ur_description/urdf/ur10_robot.urdf", "elbow_joint"), ("ur_description/urdf/ur5_robot.urdf", "wrist_1_joint")],
)
def test_the_generated_c_of_public_arms_equals_pinocchio(relative: str, passive: str, tmp_path: Path) -> None:
    """FD, ID and H of the compiled C (double) against Pinocchio's ABA, RNEA and CRBA on 1000 states within the
    file's joint limits, to 1e-12 relative."""
    pin = pytest.importorskip("pinocchio")
    from underact.verify.compiled.validate import build, call_batch

    path = public_robot(relative)
    model = derive_model(load_urdf(path, passive=[passive]))
    res = model.source
    assert isinstance(res, Resolved)
    L = build(model, "double", tmp_path)
    pre = identifier(model.name)
    pmodel = pin.buildModelFromUrdf(str(path))
    pdata = pmodel.createData()
    state = _PinState(pmodel, [str(c) for c in model.coordinates])
    n, m = model.n, model.m
    q, qd, qdd = _states(res, np.random.default_rng(SEED), SAMPLES)
    u = np.random.default_rng(SEED + 1).uniform(-5, 5, (SAMPLES, m))
    H_c = call_batch(L, f"{pre}_mass_matrix", q).reshape(SAMPLES, n, n).transpose(0, 2, 1)
    tau_c = call_batch(L, f"{pre}_inverse_dynamics", np.hstack([q, qd, qdd]))
    qdd_c = call_batch(L, f"{pre}_forward_dynamics", np.hstack([q, qd, u]))
    B = np.array(model.B.tolist(), float)
    assert all(f == 0 for f in model.F)  # these files declare no friction: Pinocchio's ABA sees the same plant
    worst = {"H": 0.0, "ID": 0.0, "FD": 0.0}
    idx = [j.idx_v for j in state.joints]
    for k in range(SAMPLES):
        qp, vp = state.q(q[k]), state.v(qd[k])
        H = pin.crba(pmodel, pdata, qp)
        H = (np.triu(H) + np.triu(H, 1).T)[np.ix_(idx, idx)]
        worst["H"] = max(worst["H"], _relative(H_c[k], H))
        worst["ID"] = max(
            worst["ID"], _relative(tau_c[k], state.back(pin.rnea(pmodel, pdata, qp, vp, state.v(qdd[k]))))
        )
        fd = state.back(pin.aba(pmodel, pdata, qp, vp, state.v(B @ u[k])))
        worst["FD"] = max(worst["FD"], _relative(qdd_c[k], fd))
    assert max(worst.values()) <= RELATIVE, worst


@pytest.mark.slow
def test_the_kinova_arm_builds_in_float_and_its_float_kernels_hold(tmp_path: Path) -> None:
    """Issue 28's float-safety case: the Kinova Jaco2 (example-robot-data, unedited; its closed form estimated
    far beyond any limit, so the recursive kernels) generates float C with no constant outside float's range,
    compiles under the strict flags (-Werror: an out-of-range constant is an error there), and its float H and
    FD agree with Pinocchio to float accuracy over 200 states within the joint limits."""
    pin = pytest.importorskip("pinocchio")
    from underact.derive.model import RecursiveModel
    from underact.verify.compiled.validate import build, call_batch

    path = public_robot("kinova_description/robots/kinova.urdf")
    model = ua.load(str(path), passive=["j2s6s200_joint_3"])  # the default closed-form limit: refused, recursive
    assert isinstance(model, RecursiveModel)
    L = build(model, "float", tmp_path)
    pre = identifier(model.name)
    text = (tmp_path / pre / f"{pre}_dynamics.c").read_text()
    constants = [abs(float(x)) for x in re.findall(r"(?<![\w.])\d+\.\d*(?:[eE][+-]?\d+)?", text)]
    assert constants and max(constants) < 3.4e38, max(constants)
    res = model.source
    assert isinstance(res, Resolved)
    count = 200
    q, qd, _ = _states(res, np.random.default_rng(SEED), count)
    u = np.random.default_rng(SEED + 1).uniform(-5, 5, (count, model.m))
    H_c = call_batch(L, f"{pre}_mass_matrix", q).reshape(count, model.n, model.n).transpose(0, 2, 1)
    qdd_c = call_batch(L, f"{pre}_forward_dynamics", np.hstack([q, qd, u]))
    pmodel = pin.buildModelFromUrdf(str(path))
    pdata = pmodel.createData()
    state = _PinState(pmodel, [str(c) for c in model.coordinates])
    idx = [j.idx_v for j in state.joints]
    B = np.array(model.B.tolist(), float)
    worst = {"H": 0.0, "FD": 0.0}
    for k in range(count):
        qp, vp = state.q(q[k]), state.v(qd[k])
        H = pin.crba(pmodel, pdata, qp)
        worst["H"] = max(worst["H"], _relative(H_c[k], (np.triu(H) + np.triu(H, 1).T)[np.ix_(idx, idx)]))
        worst["FD"] = max(
            worst["FD"], _relative(qdd_c[k], state.back(pin.aba(pmodel, pdata, qp, vp, state.v(B @ u[k]))))
        )
    # float, not double (its error is above 1e-9), to float accuracy: 6e-8 per operation, FD through H⁻¹
    assert 1e-9 < worst["H"] <= 1e-5 and worst["FD"] <= 1e-3, worst


@pytest.mark.slow
def test_a_public_double_pendulum_goes_through_every_command(tmp_path: Path) -> None:
    """example-robot-data's double pendulum, unedited, as an acrobot: verify (deriving it), setpoint, generate (an
    LQR at the set point found), validate in both precisions, and the float firmware when the toolchain is there."""
    from helpers import run
    from underact.verify.compiled.firmware import toolchain_available

    path = str(public_robot("double_pendulum_description/urdf/double_pendulum.urdf"))
    cache = tmp_path / "cache"
    model = ["--passive", "joint2"]
    r = run("verify", path, *model, "--samples", "10000", cache=cache)  # derives it first
    assert r.returncode == 0 and "[PASS] positive_definite" in r.stdout and "[PASS] skew_symmetry" in r.stdout, r
    r = run("setpoint", path, *model, "--near", "joint1=3.1,joint2=0.1", cache=cache)
    assert r.returncode == 0, r.stderr
    set_point = r.stdout.split("use: --set-point '")[1].split("'")[0]
    laws = ["--controller", "lqr", "--set-point", set_point]
    r = run("generate", path, *model, *laws, "--out", str(tmp_path / "c"), cache=cache)
    assert r.returncode == 0, r.stderr
    r = run("validate", path, *model, "--samples", "5000", cache=cache, timeout=600)
    assert r.returncode == 0 and "FAIL" not in r.stdout, r.stdout[-3000:]
    if toolchain_available():
        fw = run("firmware", path, *model, *laws, "--precision", "float", "--out", str(tmp_path / "fw"), cache=cache)
        assert fw.returncode == 0 and "passed True" in fw.stdout, fw.stdout[-2000:] + fw.stderr[-2000:]


# --- mimic joints as one coordinate


def test_a_mimic_gripper_derives_in_closed_form_and_equals_pinocchios_mimic_model(tmp_path: Path) -> None:
    """slide_b = 2·slide_a + 0.01: one coordinate; the closed form, the numpy reference and the traced kernels
    against Pinocchio's ``mimic=True`` model."""
    pin = pytest.importorskip("pinocchio")
    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER)
    spec = load_urdf(path, passive=["wrist"])
    assert [str(c) for c in resolve(spec).coordinates] == ["shoulder", "wrist", "slide_a"]
    worst = _compare(path, ["wrist"], {})
    assert max(worst.values()) <= RELATIVE, worst
    model = derive_model(spec)
    plant = PlantFunctions(model)
    pmodel = pin.buildModelFromUrdf(str(path), mimic=True)
    pdata = pmodel.createData()
    state = _PinState(pmodel, [str(c) for c in model.coordinates])
    rng = np.random.default_rng(SEED + 2)
    B = np.array(model.B.tolist(), float)
    for _ in range(50):
        q, qd, u = rng.uniform([-1, -1, 0], [1, 1, 0.035]), rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 2)
        H = pin.crba(pmodel, pdata, state.q(q))
        np.testing.assert_allclose(plant.mass_matrix(q), np.triu(H) + np.triu(H, 1).T, rtol=1e-12, atol=1e-14)
        nle = state.back(pin.rnea(pmodel, pdata, state.q(q), state.v(qd), np.zeros(pmodel.nv)))
        qdd = np.linalg.solve(np.triu(H) + np.triu(H, 1).T, B @ u - nle)  # Pinocchio's ABA has no mimic joints
        np.testing.assert_allclose(plant.xdot(np.concatenate([q, qd]), u)[3:], qdd, rtol=1e-10, atol=1e-10)


def test_a_revolute_mimic_with_another_ratio_is_exact_in_the_recursive_kernels_only(tmp_path: Path) -> None:
    from underact.derive.errors import DerivationError

    coupled = GRIPPER.replace(
        'type="prismatic"><parent link="palm"/><child link="finger_b"/>',
        'type="revolute"><parent link="palm"/><child link="finger_b"/>',
    )
    coupled = coupled.replace(
        'type="prismatic"><parent link="palm"/><child link="finger_a"/>',
        'type="revolute"><parent link="palm"/><child link="finger_a"/>',
    )
    path = tmp_path / "coupled.urdf"
    path.write_text(coupled.replace('multiplier="2" offset="0.01"', 'multiplier="-0.5" offset="0.2"'))
    worst = _compare(path, ["wrist"], {})
    assert max(worst.values()) <= RELATIVE, worst
    with pytest.raises(DerivationError, match="turns by -1/2·slide_a \\+ 1/5: the closed form takes revolute mimic"):
        derive_model(load_urdf(path, passive=["wrist"]))
    path.write_text(coupled.replace('multiplier="2" offset="0.01"', 'multiplier="-1" offset="0"'))
    model = derive_model(load_urdf(path, passive=["wrist"]))  # −1: sin(−q), cos(−q) stay in the algebra
    worst = _compare(path, ["wrist"], {})
    assert max(worst.values()) <= RELATIVE, worst
    ref = ChainReference.from_resolved(model.source, model.source.parameters)  # type: ignore[arg-type]
    q = np.random.default_rng(SEED).uniform(-1, 1, (20, 3))
    np.testing.assert_allclose(
        np.array([PlantFunctions(model).mass_matrix(x) for x in q]), ref.mass_matrix(q), rtol=1e-12, atol=1e-15
    )


@pytest.mark.slow
def test_the_generated_c_of_a_mimic_gripper_equals_pinocchio_and_validates(tmp_path: Path) -> None:
    """The forward dynamics kernel of the gripper (slide_b = 2·slide_a + 0.01), compiled, against Pinocchio's
    mimic model (its CRBA and RNEA, solved: its ABA has no mimic joints); then `underact validate` on the file."""
    pin = pytest.importorskip("pinocchio")
    from helpers import run
    from underact.verify.compiled.validate import build, call_batch

    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER)
    model = derive_model(load_urdf(path, passive=["wrist"]))
    L = build(model, "double", tmp_path / "build")
    pmodel = pin.buildModelFromUrdf(str(path), mimic=True)
    pdata = pmodel.createData()
    state = _PinState(pmodel, [str(c) for c in model.coordinates])
    rng = np.random.default_rng(SEED + 3)
    N = 200
    q = rng.uniform([-1, -1, 0], [1, 1, 0.035], (N, 3))
    qd, u = rng.uniform(-2, 2, (N, 3)), rng.uniform(-1, 1, (N, 2))
    qdd_c = call_batch(L, "gripper_forward_dynamics", np.hstack([q, qd, u]))
    B = np.array(model.B.tolist(), float)
    for k in range(N):
        H = pin.crba(pmodel, pdata, state.q(q[k]))
        nle = pin.rnea(pmodel, pdata, state.q(q[k]), state.v(qd[k]), np.zeros(3))
        expected = np.linalg.solve(np.triu(H) + np.triu(H, 1).T, B @ u[k] - nle)
        assert _relative(qdd_c[k], expected) <= RELATIVE
    r = run("validate", str(path), "--passive", "wrist", "--samples", "3000", cache=tmp_path / "cache", timeout=600)
    assert r.returncode == 0 and "stable" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]


def test_a_toml_chain_takes_mimic_joints(tmp_path: Path) -> None:
    from underact.derive.toml_model import load_model

    text = _chain_toml(
        "pinch",
        ["arm"],
        0.05,
        [
            'name = "arm"\ntype = "revolute"\naxis = [0, 1, 0]',
            'name = "a"\ntype = "prismatic"\naxis = [0, 0, 1]\norigin = { xyz = [0.3, 0, 0] }\n'
            "friction = { viscous = 0.5 }",
            'name = "b"\ntype = "prismatic"\nparent = "arm"\naxis = [0, 0, -1]\norigin = { xyz = [0.3, 0, 0] }\n'
            'mimic = { leader = "a", multiplier = 3 }\nfriction = { viscous = 0.1 }',
        ],
    )
    (tmp_path / "pinch.toml").write_text(text)
    res = resolve(load_model(tmp_path / "pinch.toml"))
    assert [str(c) for c in res.coordinates] == ["arm", "a"] and res.parents == [-1, 0, 0]
    assert res.viscous[1] == sp.Rational(1, 2) + 9 * sp.Rational(1, 10)  # b's friction, times 3², on a
    model = derive_model(res)
    ref = ChainReference.from_resolved(res, res.parameters)
    q = np.random.default_rng(SEED).uniform(-1, 1, (20, 2))
    np.testing.assert_allclose(
        np.array([PlantFunctions(model).mass_matrix(x) for x in q]), ref.mass_matrix(q), rtol=1e-12, atol=1e-15
    )
    for bad, match in (
        ('leader = "a", multiplier = 3', 'leader = "nobody"'),
        ('leader = "a", multiplier = 3', 'leader = "a", multiplier = 0'),
        ('leader = "a", multiplier = 3', 'leader = "arm"'),
    ):
        (tmp_path / "bad.toml").write_text(text.replace(bad, match))
        with pytest.raises(ModelError, match=r"joints\[2\]\.mimic"):
            resolve(load_model(tmp_path / "bad.toml"))
