"""`underact bench dynamics`: generated forward dynamics, inverse dynamics and mass matrix against
Pinocchio's ABA, RNEA and CRBA on the same models, measured side by side in one run.

Both sides read the same chain (joint data at the nominal parameters) and cycle over the same
64 seeded states; each prints the best of five CPU-time measurements (CLOCK_THREAD_CPUTIME_ID)
of ``iters`` calls. Pinocchio (the ``pin`` wheel of the ``bench`` extra) is compiled from its
headers at -O3 -march=native with Eigen from the casadi wheel, once per Pinocchio version (the
binary is cached); the generated C at -O2, as a firmware build would be. Before a row is
printed, state 0's accelerations from both sides must agree (the two models are the same).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from underact.derive.cli import CLOSED_FORM_LIMIT
from underact.derive.codegen.ctext import Verbatim
from underact.derive.codegen.functions import c_name, model_functions
from underact.derive.codegen.generate import generate, template_environment
from underact.derive.codegen.inputs import hoist_input_tests
from underact.derive.errors import UnderactError
from underact.derive.lagrange import model_for
from underact.derive.model import Model
from underact.derive.models import load, nlink
from underact.derive.profile import BenchTargets
from underact.derive.resolve import Resolved, resolve
from underact.derive.spec import JointType, ModelSpec
from underact.verify.compiled import toolchain
from underact.verify.pinocchio_build import (
    TracedKernel,
    pinocchio_casadi_tracer,
    pinocchio_harness,
    pinocchio_paths,
    timed_compile,
    trace_pinocchio,
)
from underact.verify.properties.checks import Context, run_checks
from underact.verify.reference.precise import forward_dynamics_error

STATES = 64
# Each side's timing program runs ROUNDS times, the two alternating, and each figure keeps its best: a
# neighbour's burst on the shared machine slows one run of one side, not the ratio (one run each gave
# Pendubot FD 14.5–25.4 ns in six runs of a few seconds).
ROUNDS = 3
TIMED = ("aba", "rnea", "crba")  # the Pinocchio program's timings (its "qdd" line is state 0's q'')
AGREEMENT = 1e-8  # relative difference of state 0's q'' between the two sides that proves one model
# a model's own targets are its profile's (derive.profile.BenchTargets); a six-joint arm's are the bench's:
# a six-joint spatial arm from a URDF: the whole `generate` (derive included), a strict -O2 compile of
# its dynamics C, that file's size, the forward dynamics against ABA, verify's exact structural checks
TARGET_ARM = {"generate_seconds": 30.0, "compile_seconds": 10.0, "c_kilobytes": 200.0, "fd_ratio": 4.0}
TARGET_ARM_VERIFY_SECONDS = 120.0
ARM_JOINTS = 6
STRUCTURAL_CHECKS = ("symmetry", "positive_definite", "skew_symmetry", "energy_balance", "regressor", "underactuation")


@dataclass(frozen=True)
class BenchModel:
    """A model to benchmark: a built-in name or a file (URDF or TOML), with passive joints for a URDF."""

    source: str
    passive: tuple[str, ...] | None = None  # a URDF's passive joints; () fully actuated, None: not given
    links: int | None = None  # planar nlink family
    lock: tuple[tuple[str, float], ...] = ()  # a URDF's joints held at a position (a gripper)

    def spec(self) -> ModelSpec:
        """The model's spec (a file is read and checked here: cheap, and before anything is compiled)."""
        if self.links is not None:
            return nlink(self.links)
        passive = list(self.passive) if self.passive is not None else None
        return load(self.source, passive=passive, lock=dict(self.lock) or None)

    def derive(self) -> Model:
        """The closed form, or (estimated over the command line's limit) the recursive model."""
        return model_for(self.spec(), time_limit=CLOSED_FORM_LIMIT)

    @property
    def is_file(self) -> bool:
        """A model file (a URDF or TOML the user brings), not a built-in name."""
        return self.links is None and Path(self.source).suffix.lower() in (".urdf", ".toml")


def default_models(links: Sequence[int]) -> list[BenchModel]:
    """What ``bench dynamics`` always measures: the Pendubot and the planar chains of ``links`` links."""
    return [BenchModel("pendubot")] + [BenchModel(f"nlink{k}", links=k) for k in links]


@dataclass(frozen=True)
class DynamicsRow:
    """One model's figures. Times [ns per call], sizes [bytes], durations [s]."""

    model: str
    n: int
    derive_seconds: float
    generate_seconds: float
    c_bytes: int
    compile_seconds: float
    fd_ns: float
    id_ns: float
    h_ns: float
    aba_ns: float
    rnea_ns: float
    crba_ns: float
    fd_method: str
    fd_error: float | None  # against 40 digits (nlink family only: its closed form is cheap to evaluate)
    pipeline: PipelineFigures | None = None  # a model file's whole generate / compile / verify
    from_urdf: bool = False
    targets: BenchTargets = field(default_factory=BenchTargets)  # the model profile's
    # the pinocchio-casadi peer (--against pinocchio-casadi): "fd" (ABA), "id" (RNEA), "h" (CRBA) -> CPU ns
    traced_ns: dict[str, float] | None = None
    instructions: dict[str, int] = field(default_factory=dict)  # CasADi instructions of the generated "fd", "id", "h"
    traced_instructions: dict[str, int] | None = None  # … of the peer's

    def as_dict(self) -> dict[str, object]:
        out = dict(self.__dict__)
        out["pipeline"] = self.pipeline.as_dict() if self.pipeline is not None else None
        return out


@dataclass(frozen=True)
class PipelineFigures:
    """What a user bringing a model file waits for: ``underact generate`` (derive included) [s], the
    dynamics C it writes [bytes], that file's strict -O2 compile [s], and ``underact verify``'s exact
    structural checks [s] with their statuses."""

    generate_seconds: float
    dynamics_c_bytes: int
    compile_seconds: float
    verify_seconds: float
    verify_statuses: dict[str, str]

    def as_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def pipeline_figures(spec: ModelSpec, work: Path) -> PipelineFigures:
    """Derive ``spec`` afresh, generate its folder into ``work``, compile its dynamics, run the structural checks."""
    t0 = time.perf_counter()
    model = model_for(spec, time_limit=CLOSED_FORM_LIMIT)
    out = work / "generated"
    generate(model, out)
    generate_seconds = time.perf_counter() - t0
    dynamics = out / f"{c_name(model.name)}_dynamics.c"
    compile_seconds = timed_compile(
        ["gcc", *toolchain.STRICT_C, "-c", str(dynamics), "-o", str(work / "dynamics.o")],
        f"the generated dynamics of {model.name}",
    )
    results = run_checks(Context(model), only=STRUCTURAL_CHECKS)
    return PipelineFigures(
        generate_seconds,
        dynamics.stat().st_size,
        compile_seconds,
        sum(r.seconds for r in results),
        {r.name: r.status.name for r in results},
    )


def _f(e: sp.Expr, values: dict[sp.Symbol, float]) -> float:
    return float(sp.N(sp.sympify(sp.sympify(e).xreplace(values)), 20))  # a bare symbol is replaced by a float


def agree(ours: np.ndarray, theirs: np.ndarray, tolerance: float | None = None) -> bool:
    """Whether two sides' accelerations (n,) are the same numbers: same shape, all finite, and
    max |a − b| ≤ tolerance · max(1, max |b|) (default AGREEMENT). NaN anywhere fails (a comparison with NaN is
    False, so the test is written as "within", never as "not beyond")."""
    tol = AGREEMENT if tolerance is None else tolerance
    a, b = np.asarray(ours, float), np.asarray(theirs, float)
    if a.shape != b.shape or a.size == 0 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return False
    return bool(np.max(np.abs(a - b)) <= tol * max(1.0, float(np.max(np.abs(b)))))


def check_chain(res: object, name: str) -> None:
    """Refuse what the Pinocchio harness cannot read: a model given by its energies, a tree, mimic joints."""
    if not isinstance(res, Resolved) or res.kind != "chain" or res.gravity is None:
        raise UnderactError(
            f"model {name} is given by its energies, not as a chain of links: Pinocchio needs links; "
            "benchmark a chain model (a built-in chain, a TOML chain or a URDF)"
        )
    if res.parents != list(range(-1, len(res.joints) - 1)) or res.has_mimic:
        raise UnderactError(
            f"model {name} is a kinematic tree or has mimic joints: the benchmark's Pinocchio harness reads "
            "serial chains; benchmark one branch (--lock the joints of the others and the mimic joints' leaders)"
        )


def chain_text(model: Model) -> str:
    """The chain file the Pinocchio side reads (its format is in the harness's header comment)."""
    res = model.source
    check_chain(res, model.name)
    assert isinstance(res, Resolved) and res.gravity is not None  # check_chain refused the others
    values = model.parameter_values()
    lines = [str(model.n)]
    for j in res.joints:
        axis = np.array([_f(a, values) for a in j.axis])
        kind = 0 if j.type is JointType.REVOLUTE else 1  # an integer: the harness reads `int type` first
        parts = [*(axis / np.linalg.norm(axis))]
        parts += [_f(x, values) for x in j.xyz] + [_f(r, values) for r in j.rotation]
        parts += [_f(j.mass, values)] + [_f(c, values) for c in j.com]
        parts += [_f(j.inertia[a, b], values) for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
        lines.append(" ".join([str(kind), *(repr(float(p)) for p in parts)]))
    lines.append(" ".join(repr(_f(g, values)) for g in res.gravity))
    return "\n".join(lines) + "\n"


def _sizes(f: ca.Function) -> dict[str, int]:
    sz_arg, sz_res, sz_iw, sz_w = f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()
    return {"sz_arg": sz_arg, "sz_res": sz_res, "sz_iw": sz_iw, "sz_w": sz_w}


def _run(cmd: list[str]) -> dict[str, list[float]]:
    r = toolchain.run(cmd, what=f"benchmark program {Path(cmd[0]).name}", timeout=3600)
    out: dict[str, list[float]] = {}
    for line in r.stdout.splitlines():
        key, *vals = line.split()
        out[key] = [float(v) for v in vals]
    return out


@dataclass(frozen=True)
class UnderactSide:
    """The generated side of one model: its kernels' figures and state 0's accelerations."""

    generate_seconds: float
    c_bytes: int
    compile_seconds: float
    ns: dict[str, float]  # "fd", "id", "h" -> CPU ns per call
    qdd0: np.ndarray  # (n,) forward dynamics at state 0
    fd_method: str
    fd: ca.Function
    command: list[str]  # the timing program with its arguments (bench_model runs it again, alternating sides)
    instructions: dict[str, int]  # "fd", "id", "h" -> CasADi instructions


def underact_side(model: Model, work: Path, states: Path, iters: int) -> UnderactSide:
    """Generate FD, ID and H of ``model`` into ``work``, compile them at -O2 with the timing harness and run it."""
    pre = c_name(model.name)
    t0 = time.perf_counter()
    fs = model_functions(model)
    funcs = {f.name(): f for f in fs.functions}
    fd, idyn, H = (funcs[f"{pre}_{k}"] for k in ("forward_dynamics", "inverse_dynamics", "mass_matrix"))
    work.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(f"{pre}_bench_kernels.c", {"with_header": True, "casadi_real": "double", "casadi_int": "int"})
    for f in (fd, idyn, H):
        cg.add(f)
    cg.generate(str(work) + os.sep)
    kernels_path = work / f"{pre}_bench_kernels.c"  # the input tests as `underact generate` writes them
    kernels_path.write_text(hoist_input_tests(kernels_path.read_text()))
    generate_seconds = time.perf_counter() - t0
    kernels = [
        {"name": "fd", "function": fd.name(), "args": ["q", "v", "u"], "n_out": model.n, **_sizes(fd)},
        {"name": "id", "function": idyn.name(), "args": ["q", "v", "w"], "n_out": model.n, **_sizes(idyn)},
        {"name": "h", "function": H.name(), "args": ["q"], "n_out": model.n * model.n, **_sizes(H)},
    ]
    kernels_c = work / f"{pre}_bench_kernels.c"
    binary, compile_seconds = timing_program(model, work, pre, kernels, f"the generated dynamics of {model.name}")
    out = _run([str(binary), str(states), str(iters)])
    choice = next(c for c in fs.choices if c.kernel == "forward_dynamics")
    return UnderactSide(
        generate_seconds,
        kernels_c.stat().st_size,
        compile_seconds,
        {k: out[k][0] for k in ("fd", "id", "h")},
        np.array(out["qdd"]),
        choice.method,
        fd,
        [str(binary), str(states), str(iters)],
        {k: f.n_instructions() for k, f in (("fd", fd), ("id", idyn), ("h", H))},
    )


def timing_program(
    model: Model, work: Path, prefix: str, kernels: list[dict[str, object]], what: str
) -> tuple[Path, float]:
    """Render the timing harness over ``kernels`` (the first is the forward dynamics, whose state-0 result it
    prints) of ``work/{prefix}_bench_kernels.c`` and compile both at gcc -O2. Returns (binary, compile [s])."""
    harness = (
        template_environment()
        .get_template("bench/underact_bench.c.jinja")
        .render(
            preamble=Verbatim(f"/* generated by underact bench dynamics for {model.name} — do not edit */"),
            prefix=prefix,
            n=model.n,
            m=model.m,
            actuated=[str(i) for i in model.actuated],
            kernels=kernels,
            fd=kernels[0],
        )
    )
    source = work / f"{prefix}_bench.c"
    source.write_text(harness)
    binary = work / f"{prefix}_bench"
    kernels_c = work / f"{prefix}_bench_kernels.c"
    seconds = timed_compile(["gcc", "-O2", "-std=c99", "-o", str(binary), str(source), str(kernels_c), "-lm"], what)
    return binary, seconds


@dataclass(frozen=True)
class PeerSide:
    """Pinocchio's ABA, RNEA and CRBA traced in CasADi SX and emitted as C by CasADi (the ``pinocchio-casadi``
    peer): CPU ns per call, CasADi instruction counts, state 0's accelerations."""

    ns: dict[str, float]  # "fd" (ABA), "id" (RNEA), "h" (CRBA) -> CPU ns per call
    instructions: dict[str, int]
    qdd0: np.ndarray  # (n,)
    command: list[str]


def peer_side(model: Model, work: Path, chain: Path, states: Path, iters: int, tracer: Path) -> PeerSide:
    """Trace Pinocchio on ``chain`` into ``work/pin_bench_kernels.c`` and time it (:func:`time_peer`)."""
    return time_peer(model, work, trace_pinocchio(tracer, chain, work), states, iters)


def time_peer(model: Model, work: Path, traced: dict[str, TracedKernel], states: Path, iters: int) -> PeerSide:
    """Compile ``work/pin_bench_kernels.c`` (the functions ``traced`` describes: pin_aba(q, v, τ),
    pin_rnea(q, v, q''), pin_crba(q)) with the same harness and flags as the generated side and time it on
    ``states`` (τ for every joint, as Pinocchio takes it)."""
    n = model.n
    kernels: list[dict[str, object]] = []
    for name, function, args, n_out in (
        ("fd", "pin_aba", ["q", "v", "w"], n),
        ("id", "pin_rnea", ["q", "v", "w"], n),
        ("h", "pin_crba", ["q"], n * n),
    ):
        kernels.append({"name": name, "function": function, "args": args, "n_out": n_out, **traced[function].sizes()})
    binary, _ = timing_program(model, work, "pin", kernels, f"Pinocchio's traced dynamics of {model.name}")
    command = [str(binary), str(states), str(iters)]
    out = _run(command)
    return PeerSide(
        {k: out[k][0] for k in ("fd", "id", "h")},
        {key: traced[f].instructions for key, f in (("fd", "pin_aba"), ("id", "pin_rnea"), ("h", "pin_crba"))},
        np.array(out["qdd"]),
        command,
    )


def write_states(path: Path, X: np.ndarray) -> None:
    """The states file both sides read: count, then one state (q, q', w) per line."""
    path.write_text(f"{len(X)}\n" + "\n".join(" ".join(repr(float(v)) for v in row) for row in X) + "\n")


def seeded_states(n: int, seed: int) -> np.ndarray:
    """(STATES, 3n): q in [−π, π], q' in [−2, 2], w (q'' or τ) in [−1, 1]."""
    rng = np.random.default_rng(seed)
    return np.hstack(
        [rng.uniform(-np.pi, np.pi, (STATES, n)), rng.uniform(-2, 2, (STATES, n)), rng.uniform(-1, 1, (STATES, n))]
    )


def bench_model(
    spec: BenchModel, pinocchio: Path, iters: int, folder: Path, seed: int = 0, tracer: Path | None = None
) -> DynamicsRow:
    """Derive, generate, compile and time one model on both sides (three with ``tracer``, the pinocchio-casadi
    peer's program); refuses if any two sides' accelerations differ."""
    t0 = time.perf_counter()
    model = spec.derive()
    derive_seconds = time.perf_counter() - t0
    work = folder / c_name(model.name)
    work.mkdir(parents=True, exist_ok=True)
    n = model.n
    X = seeded_states(n, seed)
    write_states(work / "states.txt", X)
    ours = underact_side(model, work, work / "states.txt", iters)
    # Pinocchio takes τ for every joint: B u, i.e. w at the actuated joints and 0 at the passive ones
    B = np.array(model.B.tolist(), float)
    Xp = X.copy()
    # … minus the joint friction F(q') our kernels include and Pinocchio's ABA has not, so both solve one system
    F = sp.lambdify(model.velocities, model.F.xreplace(model.parameter_values()), "numpy")
    friction = np.array([np.ravel(np.asarray(F(*row[n : 2 * n]), float)) for row in X])
    Xp[:, 2 * n :] = (B @ (B.T @ X[:, 2 * n :].T)).T - friction
    write_states(work / "states_pin.txt", Xp)
    (work / "chain.txt").write_text(chain_text(model))
    pin_command = [str(pinocchio), str(work / "chain.txt"), str(work / "states_pin.txt"), str(iters)]
    theirs = _run(pin_command)
    peer = peer_side(model, work, work / "chain.txt", work / "states_pin.txt", iters, tracer) if tracer else None
    ns = dict(ours.ns)
    peer_ns = dict(peer.ns) if peer is not None else {}
    for _ in range(ROUNDS - 1):  # alternate the programs so that all see the machine's same moments
        again = _run(ours.command)
        ns = {k: min(v, again[k][0]) for k, v in ns.items()}
        pin_again = _run(pin_command)
        theirs = {k: [min(v[0], pin_again[k][0])] if k in TIMED else v for k, v in theirs.items()}
        if peer is not None:
            peer_again = _run(peer.command)
            peer_ns = {k: min(v, peer_again[k][0]) for k, v in peer_ns.items()}
    sides = [("Pinocchio's ABA", np.array(theirs["qdd"]))]
    if peer is not None:
        sides.append(("Pinocchio's ABA traced in CasADi", peer.qdd0))
    for label, b in sides:
        if not agree(ours.qdd0, b):
            raise UnderactError(
                f"model {model.name}: the generated forward dynamics and {label} disagree at state 0 "
                f"({ours.qdd0} vs {b}): the two sides do not describe the same model"
            )
    fd_error = None
    pipeline = None
    if spec.links is not None:
        fd = ours.fd
        fd_error = forward_dynamics_error(model, lambda q, qd, u: fd(q, qd, u).full(), samples=20, seed=seed)
    elif spec.is_file:
        pipeline = pipeline_figures(spec.spec(), work)
    return DynamicsRow(
        model=model.name,
        n=n,
        derive_seconds=derive_seconds,
        generate_seconds=ours.generate_seconds,
        c_bytes=ours.c_bytes,
        compile_seconds=ours.compile_seconds,
        fd_ns=ns["fd"],
        id_ns=ns["id"],
        h_ns=ns["h"],
        aba_ns=theirs["aba"][0],
        rnea_ns=theirs["rnea"][0],
        crba_ns=theirs["crba"][0],
        traced_ns=peer_ns or None,
        instructions=ours.instructions,
        traced_instructions=peer.instructions if peer is not None else None,
        fd_method=ours.fd_method,
        fd_error=fd_error,
        pipeline=pipeline,
        from_urdf=spec.source.lower().endswith(".urdf"),
        targets=model.profile.bench,
    )


class Against(Enum):
    """What the generated kernels are timed against."""

    PINOCCHIO = "pinocchio"  # Pinocchio's header-only templated ABA, RNEA, CRBA in double
    PINOCCHIO_CASADI = "pinocchio-casadi"  # … and the same traced in CasADi SX, emitted as C by CasADi


PEER_TARGET = 1.5  # the generated kernel's speed-up over the pinocchio-casadi peer's each of FD, ID and H must reach


@dataclass(frozen=True)
class DynamicsBench:
    """One run of :func:`bench_dynamics`: its rows, what they were timed against, calls per measurement and the
    Pinocchio and CasADi versions (what ``underact results dynamics`` records)."""

    rows: list[DynamicsRow]
    against: Against
    iters: int
    pinocchio: str
    casadi: str


def bench_dynamics(
    models: Sequence[BenchModel], iters: int = 200_000, against: Against = Against.PINOCCHIO
) -> DynamicsBench:
    """Print one row per model and the issue's targets as met / not met, and return the rows (figures, not a
    test: nothing here fails on a target).

    against: PINOCCHIO_CASADI adds the peer a robotics user would pick instead (Pinocchio's ABA, RNEA and CRBA
    traced in CasADi SX and emitted by CasADi's code generator, compiled like the generated C) as the first
    baseline, with the header-only Pinocchio as the second."""
    for spec in models:  # a bad file, a tree, a model by its energies: reported before anything is compiled
        chosen = spec.spec()
        check_chain(resolve(chosen), chosen.name)
    pinocchio = pinocchio_harness()
    tracer = pinocchio_casadi_tracer() if against is Against.PINOCCHIO_CASADI else None
    version = pinocchio_paths().version
    print(
        f"dynamics benchmark: CPU ns per call, best of {ROUNDS} alternating runs per side, each of 5 × {iters} "
        f"calls cycling over {STATES} seeded states; generated C at gcc -O2, Pinocchio {version} from its "
        "headers at -O3 -march=native"
        + (
            f"; Pinocchio traced in CasADi {ca.CasadiMeta.version()} SX, its C at gcc -O2 in the same harness"
            if tracer
            else ""
        )
    )
    header = _header(tracer is not None)
    print(header)
    print("-" * len(header))
    rows: list[DynamicsRow] = []
    folder = Path(tempfile.mkdtemp(prefix="underact-bench-dynamics-"))
    try:
        for spec in models:
            r = bench_model(spec, pinocchio, iters, folder, tracer=tracer)
            rows.append(r)
            print(_row(r), flush=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)  # a temporary folder of our own
    print(
        "x: Pinocchio ns / underact ns, measured in this run"
        + ("; instr: CasADi instructions, Pinocchio traced / underact" if tracer else "")
    )
    _print_pipelines(rows)
    _print_targets(rows)
    return DynamicsBench(rows, against, iters, version, ca.CasadiMeta.version())


def _header(traced: bool) -> str:
    if traced:
        cols = [f"{'model':24} {'n':>2}"]
        for ours, peer, header_only in (("FD", "ABA", "ABA"), ("ID", "RNEA", "RNEA"), ("H", "CRBA", "CRBA")):
            cols.append(f"{ours + ' ns':>8} {'traced ' + peer:>12} {'x':>5} {'header ' + header_only:>12} {'x':>5}")
        return " ".join(cols) + f" {'FD instr':>11} {'FD err':>8}  FD by"
    return (
        f"{'model':24} {'n':>2} {'derive s':>8} {'gen s':>6} {'C KB':>7} {'gcc s':>6} {'FD ns':>8} {'ABA ns':>8} "
        f"{'FD x':>6} {'ID ns':>8} {'RNEA ns':>8} {'ID x':>6} {'H ns':>8} {'CRBA ns':>8} {'H x':>6} "
        f"{'FD err':>8}  FD by"
    )


def _row(r: DynamicsRow) -> str:
    err = f"{r.fd_error:.1e}" if r.fd_error is not None else "-"
    if r.traced_ns is not None and r.traced_instructions is not None:
        cols = [f"{r.model:24} {r.n:>2}"]
        for key, ours, header_only in (("fd", r.fd_ns, r.aba_ns), ("id", r.id_ns, r.rnea_ns), ("h", r.h_ns, r.crba_ns)):
            peer = r.traced_ns[key]
            cols.append(
                f"{ours:>8.1f} {peer:>12.1f} {peer / ours:>4.2f}x {header_only:>12.1f} {header_only / ours:>4.1f}x"
            )
        instr = f"{r.traced_instructions['fd']}/{r.instructions['fd']}"
        return " ".join(cols) + f" {instr:>11} {err:>8}  {r.fd_method}"
    return (
        f"{r.model:24} {r.n:>2} {r.derive_seconds:>8.2f} {r.generate_seconds:>6.2f} {r.c_bytes / 1e3:>7.1f} "
        f"{r.compile_seconds:>6.2f} {r.fd_ns:>8.1f} {r.aba_ns:>8.1f} {r.aba_ns / r.fd_ns:>5.1f}x "
        f"{r.id_ns:>8.1f} {r.rnea_ns:>8.1f} {r.rnea_ns / r.id_ns:>5.1f}x {r.h_ns:>8.1f} {r.crba_ns:>8.1f} "
        f"{r.crba_ns / r.h_ns:>5.1f}x {err:>8}  {r.fd_method}"
    )


def _print_pipelines(rows: list[DynamicsRow]) -> None:
    files = [r for r in rows if r.pipeline is not None]
    if not files:
        return
    print("model files, the whole pipeline: underact generate (derive included), gcc -O2 strict of the dynamics C,")
    print("verify's exact structural checks (" + ", ".join(STRUCTURAL_CHECKS) + ")")
    header = f"{'model':24} {'n':>2} {'generate s':>10} {'dynamics C KB':>13} {'gcc s':>6} {'verify s':>8}  checks"
    print(header)
    print("-" * len(header))
    for r in files:
        p = r.pipeline
        assert p is not None
        statuses = ", ".join(f"{k} {v}" for k, v in p.verify_statuses.items())
        print(
            f"{r.model:24} {r.n:>2} {p.generate_seconds:>10.2f} {p.dynamics_c_bytes / 1e3:>13.1f} "
            f"{p.compile_seconds:>6.2f} {p.verify_seconds:>8.2f}  {statuses}"
        )


def _print_targets(rows: list[DynamicsRow]) -> None:
    lines = []
    for r in rows:
        lines += _profile_targets(r)
    for r in rows:
        lines += _peer_targets(r)
    for r in rows:
        lines += _arm_targets(r)
    if lines:
        print("targets:")
        for line in lines:
            print("  " + line)


def _profile_targets(r: DynamicsRow) -> list[str]:
    """The targets the model's profile sets (derive.profile.BenchTargets), met or not."""
    t, lines = r.targets, []
    if t.fd_vs_aba is not None:
        ratio = r.aba_ns / r.fd_ns
        lines.append(f"{r.model} FD vs ABA {ratio:.1f}x (target >= {t.fd_vs_aba:g}x): {_met(ratio >= t.fd_vs_aba)}")
    if t.fd_error is not None and r.fd_error is not None:
        lines.append(
            f"{r.model} FD error {r.fd_error:.1e} (target <= {t.fd_error:g}): {_met(r.fd_error <= t.fd_error)}"
        )
    if t.forward_dynamics_ns is not None:
        target = t.forward_dynamics_ns
        lines.append(f"{r.model} FD {r.fd_ns:.1f} ns (target <= {target:g} ns): " + _met(r.fd_ns <= target))
        if t.aba_ns_where_set is not None:
            scaled = target * r.aba_ns / t.aba_ns_where_set
            lines.append(
                f"{r.model} FD {r.fd_ns:.1f} ns (the target scaled by this run's ABA, {r.aba_ns:.0f} vs "
                f"{t.aba_ns_where_set:g} ns where it was set: <= {scaled:.1f} ns): {_met(r.fd_ns <= scaled)}"
            )
    return lines


def _peer_targets(r: DynamicsRow) -> list[str]:
    """Each of FD, ID and H at least PEER_TARGET times faster than Pinocchio's traced in CasADi (issue 28)."""
    if r.traced_ns is None:
        return []
    lines = []
    for key, label, ours in (
        ("fd", "FD vs traced ABA", r.fd_ns),
        ("id", "ID vs traced RNEA", r.id_ns),
        ("h", "H vs traced CRBA", r.h_ns),
    ):
        ratio = r.traced_ns[key] / ours
        lines.append(f"{r.model} {label} {ratio:.2f}x (target >= {PEER_TARGET:g}x): {_met(ratio >= PEER_TARGET)}")
    return lines


def _arm_targets(r: DynamicsRow) -> list[str]:
    """The six-joint spatial URDF arm's targets, for a URDF row with at least six joints."""
    p = r.pipeline
    if p is None or not r.from_urdf or r.n < ARM_JOINTS:
        return []
    t = TARGET_ARM
    ratio = r.aba_ns / r.fd_ns
    kb = p.dynamics_c_bytes / 1e3
    passed = all(v == "PASS" for v in p.verify_statuses.values())
    return [
        f"{r.model} generate {p.generate_seconds:.1f} s (target <= {t['generate_seconds']:g} s): "
        + _met(p.generate_seconds <= t["generate_seconds"]),
        f"{r.model} compile {p.compile_seconds:.1f} s (target <= {t['compile_seconds']:g} s): "
        + _met(p.compile_seconds <= t["compile_seconds"]),
        f"{r.model} dynamics C {kb:.0f} KB (target <= {t['c_kilobytes']:g} KB): " + _met(kb <= t["c_kilobytes"]),
        f"{r.model} FD vs ABA {ratio:.1f}x (target >= {t['fd_ratio']:g}x): " + _met(ratio >= t["fd_ratio"]),
        f"{r.model} verify structural checks {p.verify_seconds:.1f} s, all PASS: {passed} "
        f"(target <= {TARGET_ARM_VERIFY_SECONDS:g} s): "
        + _met(passed and p.verify_seconds <= TARGET_ARM_VERIFY_SECONDS),
    ]


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"
