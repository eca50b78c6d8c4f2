"""`underact bench dynamics`'s two sides, short of compiling Pinocchio's headers (minutes; the benchmark
does that once and caches it): the chain file it hands Pinocchio describes the model (checked with
Pinocchio's Python bindings, the `pin` test extra, building the model exactly as the C++ harness does), and
the generated side compiles, times its kernels and returns what the kernels compute."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from helpers import ROOT, SEED, random_chain_urdf, run
from underact.derive import derive_model
from underact.derive.models import load, nlink
from underact.derive.urdf_model import load_urdf
from underact.verify.dynamics_bench import agree, chain_text, seeded_states, underact_side, write_states


def _pinocchio_model(text: str):  # type: ignore[no-untyped-def]
    """The chain file read as pinocchio_bench.cpp.jinja reads it (same joint types, placements, inertias)."""
    pin = pytest.importorskip("pinocchio")
    rows = text.split("\n")
    n = int(rows[0])
    model = pin.Model()
    parent = 0
    for k in range(n):
        tokens = rows[1 + k].split()
        assert len(tokens) == 26, tokens  # the harness reads exactly these fields, in this order
        v = [float(int(tokens[0])), *(float(t) for t in tokens[1:])]  # int(): the harness reads `int type`
        kind, axis, xyz, R = int(v[0]), np.array(v[1:4]), np.array(v[4:7]), np.array(v[7:16]).reshape(3, 3)
        mass, com, (xx, xy, xz, yy, yz, zz) = v[16], np.array(v[17:20]), v[20:26]
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        aligned = [i for i in range(3) if np.linalg.norm(axis - np.eye(3)[i]) < 1e-15]
        if kind == 0:
            joint = (
                [pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ][aligned[0]]()
                if aligned
                else pin.JointModelRevoluteUnaligned(axis)
            )
        else:
            joint = (
                [pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ][aligned[0]]()
                if aligned
                else pin.JointModelPrismaticUnaligned(axis)
            )
        parent = model.addJoint(parent, joint, pin.SE3(R, xyz), f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia(mass, com, inertia), pin.SE3.Identity())
    model.gravity.linear = np.array([float(t) for t in rows[1 + n].split()])
    return pin, model


@pytest.mark.parametrize(
    "source",
    ["pendubot", pytest.param("nlink4", marks=pytest.mark.slow), pytest.param("arm3", marks=pytest.mark.slow),
     pytest.param("random-spatial", marks=pytest.mark.slow)],
)  # fmt: skip
def test_the_chain_handed_to_pinocchio_is_the_model(source: str, tmp_path: Path) -> None:
    if source == "nlink4":
        model = derive_model(nlink(4))
    elif source == "arm3":
        model = derive_model(load(str(ROOT / "tests" / "data" / "robots" / "arm3.toml")))
    elif source == "random-spatial":
        path = tmp_path / "chain.urdf"
        path.write_text(random_chain_urdf(SEED + 7, 4, planar=False))
        model = derive_model(load_urdf(path, passive=["j2"]))
    else:
        model = derive_model(load(source))
    pin, pmodel = _pinocchio_model(chain_text(model))
    data = pmodel.createData()
    from underact.derive.codegen.functions import model_functions

    fd = next(f for f in model_functions(model).functions if f.name().endswith("_forward_dynamics"))
    B = np.array(model.B.tolist(), float)
    F = sp.lambdify(model.velocities, model.F.xreplace(model.parameter_values()), "numpy")
    X = seeded_states(model.n, SEED)
    n = model.n
    for row in X[:10]:
        q, v, w = row[:n], row[n : 2 * n], row[2 * n :]
        u = B.T @ w
        ours = fd(q, v, u).full().ravel()
        # Pinocchio's ABA has no joint friction: it gets the torque after friction, B u − F(q')
        theirs = pin.aba(pmodel, data, q, v, B @ u - np.ravel(np.asarray(F(*v), float)))
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9 * (1 + np.max(np.abs(theirs))))


def test_the_generated_side_compiles_times_and_computes_the_kernels(tmp_path: Path) -> None:
    model = derive_model(nlink(3))
    X = seeded_states(model.n, SEED)
    write_states(tmp_path / "states.txt", X)
    side = underact_side(model, tmp_path / "work", tmp_path / "states.txt", iters=2000)
    assert set(side.ns) == {"fd", "id", "h"} and all(0 < t < 1e6 for t in side.ns.values())
    n = model.n
    B = np.array(model.B.tolist(), float)
    expected = side.fd(X[0, :n], X[0, n : 2 * n], B.T @ X[0, 2 * n :]).full().ravel()
    np.testing.assert_allclose(side.qdd0, expected, rtol=1e-14, atol=1e-14)
    assert side.c_bytes > 0 and side.compile_seconds > 0
    again = subprocess.run(side.command, check=True, capture_output=True, text=True, timeout=60).stdout
    assert {line.split()[0] for line in again.splitlines()} == {"fd", "id", "h", "qdd"}  # what bench_model reruns


@pytest.mark.slow
def test_the_benchmark_says_what_is_missing_instead_of_a_traceback(tmp_path: Path) -> None:
    r = run("bench", "dynamics", "--links", "2,11", cache=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--links" in r.stderr
    r = run("bench", "dynamics", "--model", str(tmp_path / "missing.urdf"), "--links", "2", cache=tmp_path)
    assert r.returncode != 0 and "Traceback" not in r.stderr


def test_the_targets_come_from_the_models_profiles() -> None:
    """The Pendubot's 15 ns and the long chains' ratios are their profiles' data, judged per row."""
    from underact.derive.models import get
    from underact.verify.dynamics_bench import DynamicsRow, _profile_targets

    def row(name: str, targets: object, fd_ns: float, aba_ns: float, fd_error: float | None = None) -> DynamicsRow:
        return DynamicsRow(name, 2, 0, 0, 0, 0, fd_ns, 0, 0, aba_ns, 0, 0, "", fd_error, targets=targets)  # type: ignore[arg-type]

    pendubot = get("pendubot").profile.bench  # type: ignore[union-attr]
    lines = _profile_targets(row("pendubot", pendubot, fd_ns=14.0, aba_ns=834.0))
    assert lines[0] == "pendubot FD 14.0 ns (target <= 15 ns): met"
    assert "<= 30.0 ns): met" in lines[1]  # scaled by this run's ABA, twice as slow as where it was set
    chain = nlink(8).profile.bench  # type: ignore[union-attr]
    lines = _profile_targets(row("nlink8", chain, fd_ns=100.0, aba_ns=400.0, fd_error=1e-12))
    assert lines == [
        "nlink8 FD vs ABA 4.0x (target >= 5x): NOT met",
        "nlink8 FD error 1.0e-12 (target <= 1e-13): NOT met",
    ]
    assert _profile_targets(row("nlink3", nlink(3).profile.bench, 1.0, 2.0)) == []  # type: ignore[union-attr]


def test_the_agreement_check_fails_on_nan_and_on_disagreement() -> None:
    """The harness once printed `qdd -nan -nan` and `max|a − b| > tol` was False for NaN: every row passed."""
    a = np.array([1.0, -2.0])
    assert agree(a, a + 1e-12)
    assert not agree(a, np.array([np.nan, np.nan]))
    assert not agree(np.array([np.nan, 0.0]), a)
    assert not agree(a, a + 1e-3)
    assert not agree(a, np.array([1.0]))  # a short line is not agreement


def test_the_peer_is_timed_by_the_same_harness_on_every_joints_torque(tmp_path: Path) -> None:
    """The harness half of the pinocchio-casadi peer, short of compiling Pinocchio (minutes, cached by the bench):
    C named as the tracer writes it — pin_aba(q, v, τ), pin_rnea(q, v, q''), pin_crba(q) in pin_bench_kernels.c —
    here from this project's own RNEA, CRBA and ABA, timed by the harness the generated side uses. It must report
    the three kernels and state 0's q'' of τ = w (all joints: Pinocchio takes τ, not u)."""
    import casadi as ca

    from underact.derive.codegen import recursive
    from underact.verify.dynamics_bench import time_peer
    from underact.verify.pinocchio_build import TracedKernel

    model = derive_model(nlink(3))
    n = model.n
    chain = recursive.trace_chain(model.source, {}, model.parameter_values())  # type: ignore[arg-type]
    q, v, w = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("w", n)
    functions = [
        ca.Function("pin_aba", [q, v, w], [recursive.aba(chain, q, v, w)]),
        ca.Function("pin_rnea", [q, v, w], [recursive.rnea(chain, q, v, w)]),
        ca.Function("pin_crba", [q], [recursive.crba(chain, q)]),
    ]
    cg = ca.CodeGenerator("pin_bench_kernels.c", {"with_header": True, "casadi_real": "double", "casadi_int": "int"})
    for f in functions:
        cg.add(f)
    work = tmp_path / "work"
    work.mkdir()
    cg.generate(str(work) + "/")
    traced = {
        f.name(): TracedKernel(f.name(), f.n_instructions(), f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w())
        for f in functions
    }
    X = seeded_states(n, SEED)
    write_states(tmp_path / "states.txt", X)
    peer = time_peer(model, work, traced, tmp_path / "states.txt", iters=2000)
    assert set(peer.ns) == {"fd", "id", "h"} and all(0 < t < 1e6 for t in peer.ns.values())
    assert peer.instructions == {"fd": traced["pin_aba"].instructions, "id": traced["pin_rnea"].instructions,
                                 "h": traced["pin_crba"].instructions}  # fmt: skip
    expected = functions[0](X[0, :n], X[0, n : 2 * n], X[0, 2 * n :]).full().ravel()
    np.testing.assert_allclose(peer.qdd0, expected, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("template", ["bench/pinocchio_bench.cpp.jinja", "bench/pinocchio_casadi_trace.cpp.jinja"])
def test_both_pinocchio_programs_read_the_one_chain_format(template: str) -> None:
    """The chain reader is one included text: both programs render it once, with no template syntax left over."""
    from underact.derive.codegen.ctext import Verbatim
    from underact.derive.codegen.generate import template_environment

    text = template_environment().get_template(template).render(preamble=Verbatim("// test"))
    assert text.count("bool read_chain(") == 1 and "read_chain(argv[1], model)" in text
    assert "{{" not in text and "{%" not in text


def test_the_command_line_offers_exactly_the_baselines_the_benchmark_knows() -> None:
    """The parser lists them without importing the benchmark (which imports the code generator)."""
    from underact.verify.commands.bench import AGAINST
    from underact.verify.dynamics_bench import Against

    assert tuple(a.value for a in Against) == AGAINST
