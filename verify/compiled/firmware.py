"""``underact firmware``: the generated controller cross-compiled for a Cortex-M4F and run under QEMU.

The test image (codegen_templates/harness/firmware_main.c.jinja) checks stored reference
vectors computed on the host by :mod:`underact.verify.reference.dynamics`, runs a short closed loop (the
firmware API + the RK4 kernel) against the host reference trajectory, paints the stack
around one controller step and counts its instructions: QEMU runs with ``-icount shift=0``
(one instruction per virtual nanosecond), SysTick is read around 200 steps and calibrated
by a loop of known length in the same run.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from underact.derive.cache import write_atomic
from underact.derive.codegen.ctext import Verbatim
from underact.derive.codegen.functions import c_name, model_functions
from underact.derive.codegen.generate import (
    FIRMWARE_KERNELS,
    default_controllers,
    float_build_flags,
    generate,
    template_environment,
)
from underact.derive.controllers.law import AVSCSettings, ControllerFamily, ControllerLaw, Switching
from underact.derive.errors import BuildError, ModelError
from underact.derive.model import Model
from underact.derive.outdir import results_folder
from underact.verify.compiled import toolchain
from underact.verify.compiled.validate import reference_loop
from underact.verify.reference.controllers import law_reference
from underact.verify.reference.dynamics import ReferenceDynamics, reference_for

BOARDS = {"mps2-an386": {"flash": 0x0, "flash_size": 0x400000, "ram": 0x20000000, "ram_size": 0x400000}}
SOFT_DOUBLE = re.compile(
    r"^(__aeabi_d\w+|__aeabi_[fi]2d|__aeabi_d2\w+|sin|cos|tan|exp|log|sqrt|fabs|fmax|fmin|pow|tanh|atan|atan2|sincos)$"
)
# closed-loop tolerance on the angles [rad] after the short run, by precision (see README)
LOOP_TOL = {"double": 1e-6, "float": 1e-2}  # [rad or m]
LOOP_VELOCITY_TOL = {"double": 1e-5, "float": 1e-1}  # [rad/s or m/s]
VECTOR_TOL = {"double": 1e-9, "float": 1e-4}
# A float build's controller vectors are judged against the same C built in float on the host: the target must be
# within this factor of the host's own float error (different FMA contraction and libm round differently, by the
# same conditioning), or within VECTOR_TOL. A law whose host float build is off by more than FLOAT_UNSAFE (as a
# fraction of its command) is not float-safe, whatever the target does.
HOST_FLOAT_FACTOR = 4.0
FLOAT_UNSAFE = 1e-2


@dataclass
class StackUse:
    """Stack of one controller step [bytes]: painted on the target, and the -fstack-usage chain."""

    painted: int
    stack_usage_su: int
    su_frames: dict[str, int]


@dataclass
class LoopComparison:
    """The short closed loop on the target against the host reference trajectory."""

    seconds: float
    dt: float
    max_angle_difference_rad: float
    tolerance_rad: float
    max_velocity_difference: float  # [rad/s or m/s]
    velocity_tolerance: float
    final_state_target: list[float]
    final_state_host: list[float]


@dataclass
class FirmwareReport:
    """``underact firmware`` for one model, controller and precision; ``as_dict()`` is report.json.

    text/data/bss bytes: controller + dynamics objects; image: the whole test image's sizes;
    max_rel_error: stored vectors against the host double reference; soft_double: a software
    double routine is linked into a float build (None for double builds). The controller vectors' error (relative to
    the largest command of the vector, at least 1e-3) passes within ``controller_tolerance``: VECTOR_TOL, or for a
    float build HOST_FLOAT_FACTOR × the error of the same C built in float on the host when that is larger (the
    law's own float conditioning, which the target cannot beat), unless that error exceeds FLOAT_UNSAFE (a law that
    is not float-safe gets no allowance).
    """

    model: str
    controller: str
    precision: str
    board: str
    text_bytes: int
    data_bytes: int
    bss_bytes: int
    image: dict[str, int]
    objects: dict[str, dict[str, int]]
    stack_bytes: StackUse
    instructions_per_step: float
    instruction_count_method: str
    forward_dynamics_instructions: float  # one call of the plant's <model>_forward_dynamics, same method
    soft_double: bool | None
    nm_undefined: dict[str, list[str]]
    max_rel_error: float
    forward_dynamics_max_rel_error: float
    controller_max_rel_error: float
    # the same controller C built in float on the host, on the same vectors, against the same double reference
    # (None: a double build); the controller vectors pass within controller_tolerance
    controller_host_float_rel_error: float | None
    controller_tolerance: float
    closed_loop: LoopComparison
    code_bytes: int
    passed: bool

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def toolchain_available() -> bool:
    """arm-none-eabi-gcc, -size, -nm and qemu-system-arm are installed."""
    return toolchain.cross_toolchain_available()


def _fmt(v: float) -> str:
    return repr(float(v))


def firmware(
    model: Model,
    out: Path,
    controller: str | None = None,
    precision: str = "float",
    board: str = "mps2-an386",
    loop_seconds: float = 2.0,
    dt: float = 1e-3,
    seed: int = 0,
    loop_offset: float | None = None,
    laws: list[ControllerLaw] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> FirmwareReport:
    """Cross-compile, run under QEMU and measure; returns (and writes out/report.json) the figures.

    loop_offset: the closed loop starts this far [rad or m] from the law's set point (+ on the first
    coordinate, − on the others); None: 0.05, or from rest for an AVSC (the paper's scenario).
    progress: ``(stage, k, total)`` hears of each stage (generate, reference loop, cross-compile, QEMU).
    """
    step = progress or (lambda stage, k, total: None)
    if board not in BOARDS:
        raise ModelError("unknown board", field="--board", value=board, hint=f"known: {', '.join(BOARDS)}")
    chosen, law = _chosen_law(model, controller, laws)
    toolchain.require(*toolchain.CROSS, purpose="underact firmware cross-compiles and emulates the Cortex-M4F")
    out = results_folder(out)
    src = out / "src"
    step("generate", 0, 4)
    # src lies in a results folder of ours (its build products go too); only the kernels the chip runs
    generate(model, src, laws=chosen, force=True, kernels=FIRMWARE_KERNELS)
    vectors = _test_vectors(model, law, precision, seed, dt)
    host_float = (
        _host_float_error(model, chosen, law, vectors, dt, out / "host-float") if precision == "float" else None
    )
    step("reference loop", 1, 4)
    loop = _host_loop(model, law, loop_offset, loop_seconds, dt)
    _write_image_source(src, model, law, board, dt, vectors, loop)
    step("cross-compile", 2, 4)
    build = _cross_compile(src, c_name(model.name), law.name, precision, board)
    step("QEMU", 3, 4)
    vals = _emulate(src, board)
    report = _report(model, law, precision, board, build, vals, loop, loop_seconds, dt, host_float)
    write_atomic(out / "report.json", json.dumps(report.as_dict(), indent=2).encode())
    return report


def _chosen_law(
    model: Model, controller: str | None, laws: list[ControllerLaw] | None
) -> tuple[list[ControllerLaw], ControllerLaw]:
    """The laws the image's C carries and the one it runs (default: an AVSC with a boundary layer, what a
    sampled loop can run, else the first)."""
    chosen = default_controllers(model) if laws is None else laws
    by_name = {law.name: law for law in chosen}
    if not by_name:
        raise ModelError(
            "the model's generated C carries no controller",
            field="model",
            value=model.name,
            hint="give the model a named set point that is a stabilizable equilibrium (an LQR is emitted there)",
        )
    sampled = [
        law.name
        for law in by_name.values()
        if isinstance(law.settings, AVSCSettings) and law.settings.options.switching is not Switching.SIGN
    ]
    name = controller or (sampled[0] if sampled else next(iter(by_name)))
    if name not in by_name:
        raise ModelError(
            "unknown controller", field="--controller", value=name, hint=f"the model's C carries: {', '.join(by_name)}"
        )
    return chosen, by_name[name]


@dataclass(frozen=True)
class _Vectors:
    """Reference vectors the image checks itself against: forward dynamics and controller steps, inputs rounded
    to the build's precision, outputs from the host reference."""

    fd_in: np.ndarray
    fd_out: np.ndarray
    ctl_in: np.ndarray
    ctl_out: np.ndarray


VECTORS = 64  # reference vectors per kernel in the image


def _command_errors(got: np.ndarray, want: np.ndarray) -> float:
    """max over vectors of max_i |got_i − want_i| / max(1e-3, max_i |want_i|): the image's own measure."""
    scale = np.maximum(1e-3, np.max(np.abs(want), axis=1, keepdims=True))
    return float(np.max(np.abs(got - want) / scale))


def _host_float_error(
    model: Model, laws: list[ControllerLaw], law: ControllerLaw, v: _Vectors, dt: float, folder: Path
) -> float:
    """The controller vectors' error of the same C compiled in float on the host (the step function on the state
    the image's ``ctl_init`` gives, the inputs and gains rounded to float as the image's are)."""
    from underact.verify.compiled.validate import build, call_batch

    lib = build(model, "float", folder, laws=laws)
    rows = v.ctl_in.shape[0]
    f32 = lambda a: np.asarray(a, np.float32).astype(np.float64)  # noqa: E731
    X = np.hstack(
        [
            v.ctl_in,
            np.tile(f32(law.reference), (rows, 1)),
            np.tile(f32(law.initial_state()), (rows, 1)).reshape(rows, -1),
            np.tile(f32(law.gain_vector()), (rows, 1)),
            np.full((rows, 1), float(f32(dt))),
        ]
    )
    got = call_batch(lib, f"{c_name(model.name)}_{law.name}_step", X)[:, : model.m]
    return _command_errors(got, v.ctl_out)


def _test_vectors(model: Model, law: ControllerLaw, precision: str, seed: int, dt: float) -> _Vectors:
    n, m = model.n, model.m
    dyn = reference_for(model)
    rng = np.random.default_rng(seed)
    R = ReferenceDynamics(dyn)
    quant = (
        (lambda a: np.asarray(a, np.float32).astype(np.float64))
        if precision == "float"
        else (lambda a: np.asarray(a, np.float64))
    )
    q = rng.uniform(-math.pi, math.pi, (VECTORS, n))
    fd_in = quant(np.hstack([q, rng.uniform(-2, 2, (VECTORS, n)), rng.uniform(-0.02, 0.02, (VECTORS, m))]))
    fd_out = R.forward_dynamics(fd_in[:, :n], fd_in[:, n : 2 * n], fd_in[:, 2 * n :])
    ref = np.array(law.reference, float)
    ctl_in = quant(np.hstack([ref + rng.uniform(-0.3, 0.3, (VECTORS, n)), rng.uniform(-1, 1, (VECTORS, n))]))
    gains = dict(zip(law.gain_names, [float(quant(v)) for v in law.gain_vector()]))
    c_init = np.tile(np.array(law.initial_state(), float), (VECTORS, 1))
    ctl_out, _ = law_reference(law, dyn).step(ctl_in, np.tile(quant(ref), (VECTORS, 1)), c_init, gains, dt)
    return _Vectors(fd_in, fd_out, ctl_in, ctl_out)


@dataclass(frozen=True)
class _HostLoop:
    """The closed loop on the host reference: its start (x0, c0) and states (steps + 1, 2n)."""

    x0: np.ndarray
    c0: np.ndarray
    states: np.ndarray
    steps: int


def _host_loop(
    model: Model, law: ControllerLaw, loop_offset: float | None, loop_seconds: float, dt: float
) -> _HostLoop:
    """The reference closed loop the image must reproduce; a ModelError if it diverges (nothing to compare)."""
    n = model.n
    ref = np.array(law.reference, float)
    c0 = np.array(law.exercised_state(), float)
    # the AVSC runs the paper's scenario from rest; a balance law starts loop_offset from its set point
    offset = (0.05 if loop_offset is None else loop_offset) * np.array([1.0] + [-1.0] * (n - 1))
    from_rest = law.family is ControllerFamily.AVSC and loop_offset is None
    x0 = np.zeros(2 * n) if from_rest else np.concatenate([ref + offset, np.zeros(n)])
    steps = round(loop_seconds / dt)
    host = reference_loop(model, law, x0, c0, dt, steps)[0][:, : 2 * n]
    bad = np.nonzero(~np.all(np.isfinite(host), axis=1) | (np.max(np.abs(host[:, :n] - ref), axis=1) > 50.0))[0]
    if bad.size:
        raise ModelError(
            f"the reference closed loop of {law.name} diverges from x0 = {[round(float(v), 6) for v in x0]} "
            f"(|q − ref| > 50 rad or not finite at t = {bad[0] * dt:.4g} s): "
            "a comparison of a diverging loop shows nothing",
            field="--loop-offset",
            value=loop_offset,
            hint="start nearer the set point (e.g. --loop-offset 0.001) or give a controller that holds it",
        )
    return _HostLoop(x0, c0, host, steps)


LOOP_STRIDE = 10  # the image compares every 10th step of the loop with the host's


def _write_image_source(
    src: Path, model: Model, law: ControllerLaw, board: str, dt: float, v: _Vectors, loop: _HostLoop
) -> None:
    """fw_main.c: the test image (reference vectors, the loop to reproduce, the timing runs)."""
    pre = c_name(model.name)
    fs = {f.name(): f for f in model_functions(model).functions}
    fd, rk = fs[f"{pre}_forward_dynamics"], fs[f"{pre}_rk4_step"]
    rows = lambda a: [[_fmt(x) for x in r] for r in a]  # noqa: E731
    sizes = {f"{tag}_sz_{what}": getattr(f, f"sz_{what}")() for tag, f in (("fd", fd), ("rk", rk)) for what in _SZ}
    main = template_environment().get_template("harness/firmware_main.c.jinja").render(
        preamble=Verbatim("/* underact firmware test image (generated per run) */"),
        board=board, prefix=pre, n=model.n, m=model.m, controller=law.name, dt=_fmt(dt), nvec=VECTORS,
        fd_in=rows(v.fd_in), fd_out=rows(v.fd_out), ctl_in=rows(v.ctl_in), ctl_out=rows(v.ctl_out),
        loop_ref=rows(loop.states[::LOOP_STRIDE]), loop_rows=len(loop.states[::LOOP_STRIDE]), stride=LOOP_STRIDE,
        loop_steps=loop.steps, x0=[_fmt(x) for x in loop.x0], c0=[_fmt(x) for x in loop.c0], **sizes,
    )  # fmt: skip
    (src / "fw_main.c").write_text(main)


_SZ = ("arg", "res", "iw", "w")


@dataclass(frozen=True)
class _CrossBuild:
    """The cross-compiled objects and image: sizes [bytes], undefined symbols, soft-double calls, stack use."""

    objects: list[str]
    sizes: dict[str, dict[str, int]]
    undefined: dict[str, list[str]]
    soft_double: bool | None
    stack_su: int  # [bytes] the -fstack-usage chain of one controller step
    frames: dict[str, int]  # [bytes] the frames it sums


def _cross_compile(src: Path, pre: str, name: str, precision: str, board: str) -> _CrossBuild:
    """The kernels strictly for the M4F (float: with the float mapping), the image linked for ``board``."""
    b = BOARDS[board]
    common = [*toolchain.CORTEX_M4F, "-O2", "--specs=picolibc.specs"]
    kflags = list(toolchain.FIRMWARE_C) + (float_build_flags(pre) if precision == "float" else [])
    arm = toolchain.Tool.ARM_GCC.value
    objs = []
    for source in (f"{pre}_dynamics.c", f"{pre}_controllers.c", f"{pre}_controller.c"):
        obj = source[:-2] + ".o"
        toolchain.compile_c([source], obj, [*common, *kflags, "-c"], cwd=src, compiler=arm)
        objs.append(obj)
    main_flags = [*common, "-std=c99", *(["-Dcasadi_real=float"] if precision == "float" else []), "-c"]
    toolchain.compile_c(["fw_main.c"], "fw_main.o", main_flags, cwd=src, compiler=arm)
    memory = f"--defsym=__flash={b['flash']:#x},--defsym=__flash_size={b['flash_size']:#x}"
    memory += f",--defsym=__ram={b['ram']:#x},--defsym=__ram_size={b['ram_size']:#x}"
    link = [*common, "--oslib=semihost", "--crt0=semihost", f"-Wl,{memory}", "-Wl,--gc-sections"]
    toolchain.compile_c(["fw_main.o", *objs], "image.elf", link, cwd=src, compiler=arm, link=["-lm"])
    sizes = {f: asdict(toolchain.section_sizes(f, cwd=src)) for f in [*objs, "image.elf"]}
    undef = {o: toolchain.undefined_symbols(o, cwd=src, nm=toolchain.Tool.ARM_NM.value) for o in objs}
    soft = any(SOFT_DOUBLE.match(s) for syms in undef.values() for s in syms) if precision == "float" else None
    su: dict[str, int] = {}
    for f in (f"{pre}_controllers.su", f"{pre}_controller.su", f"{pre}_dynamics.su"):
        for line in (src / f).read_text().splitlines():
            parts = line.split("\t")
            su[parts[0].split(":")[-1]] = int(parts[1])
    # the entry points' symbols carry the precision (<prefix>_precision.h): ..._ctl_step_float
    chain = [k for k in su if k.endswith((f"{name}_ctl_step_{precision}", f"{pre}_{name}_step_{precision}"))]
    kernels = [k for k in su if k.startswith("casadi_f")]
    stack_su = sum(su[k] for k in chain) + (max(su[k] for k in kernels) if kernels else 0)
    return _CrossBuild(objs, sizes, undef, soft, stack_su, {k: su[k] for k in chain + kernels})


def _emulate(src: Path, board: str) -> dict[str, list[str]]:
    """Run the image under QEMU; what it printed, by the first word of each line (BuildError if it did not end)."""
    r = toolchain.emulate("image.elf", board=board, cwd=src, timeout=120.0)
    vals: dict[str, list[str]] = {}
    for line in (r.stdout + "\n" + r.stderr).splitlines():  # semihosting writes to QEMU's stdio
        parts = line.split()
        if parts:
            vals[parts[0]] = parts[1:]
    if "DONE" not in vals:
        raise BuildError(
            f"the image did not finish under QEMU (exit {r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        )
    return vals


def _report(
    model: Model,
    law: ControllerLaw,
    precision: str,
    board: str,
    build: _CrossBuild,
    vals: dict[str, list[str]],
    loop: _HostLoop,
    loop_seconds: float,
    dt: float,
    host_float: float | None = None,
) -> FirmwareReport:
    """The figures of the run and its verdict: the dynamics vectors within VECTOR_TOL, the controller's within
    :func:`controller_tolerance`, the loop within LOOP_TOL, no soft double."""
    objs, sizes = build.objects, build.sizes
    cal_instr = 10000 * 12  # 10 nops + subs + bne per iteration (the loop that -O2 emits)
    instr = float(vals["STEP_TICKS_200"][0]) / 200 * cal_instr / float(vals["CAL_TICKS"][0])
    fd_instr = float(vals["FD_TICKS_200"][0]) / 200 * cal_instr / float(vals["CAL_TICKS"][0])
    fd_rel, ctl_rel = float(vals["FD_MAX_REL_ERROR"][0]), float(vals["CTL_MAX_REL_ERROR"][0])
    max_rel = max(fd_rel, ctl_rel)
    ctl_tol = controller_tolerance(precision, host_float)
    loop_diff = float(vals["LOOP_MAX_ANGLE_DIFF"][0])
    velocity_diff = float(vals["LOOP_MAX_VELOCITY_DIFF"][0])
    return FirmwareReport(
        model=model.name,
        controller=law.name,
        precision=precision,
        board=board,
        text_bytes=sum(sizes[o]["text_bytes"] for o in objs),
        data_bytes=sum(sizes[o]["data_bytes"] for o in objs),
        bss_bytes=sum(sizes[o]["bss_bytes"] for o in objs),
        image=sizes["image.elf"],
        objects={o: sizes[o] for o in objs},
        stack_bytes=StackUse(int(vals["STACK_PAINTED"][0]), build.stack_su, build.frames),
        instructions_per_step=round(instr, 1),
        forward_dynamics_instructions=round(fd_instr, 1),
        instruction_count_method="QEMU -icount shift=0, SysTick around 200 steps, calibrated in the same run by "
        "10 000 iterations of a 12-instruction loop",
        soft_double=build.soft_double,
        nm_undefined=build.undefined,
        max_rel_error=max_rel,
        forward_dynamics_max_rel_error=fd_rel,
        controller_max_rel_error=ctl_rel,
        controller_host_float_rel_error=host_float,
        controller_tolerance=ctl_tol,
        closed_loop=LoopComparison(
            seconds=loop_seconds,
            dt=dt,
            max_angle_difference_rad=loop_diff,
            tolerance_rad=LOOP_TOL[precision],
            max_velocity_difference=velocity_diff,
            velocity_tolerance=LOOP_VELOCITY_TOL[precision],
            final_state_target=[float(v) for v in vals["LOOP_FINAL"]],
            final_state_host=loop.states[-1].tolist(),
        ),
        code_bytes=sum(sizes[o]["text_bytes"] + sizes[o]["data_bytes"] for o in objs),
        passed=bool(
            fd_rel <= VECTOR_TOL[precision]
            and ctl_rel <= ctl_tol
            and loop_diff <= LOOP_TOL[precision]
            and velocity_diff <= LOOP_VELOCITY_TOL[precision]
            and not build.soft_double
        ),
    )


def controller_tolerance(precision: str, host_float: float | None) -> float:
    """What the target's controller vectors are judged against: VECTOR_TOL[precision], or for a float build
    HOST_FLOAT_FACTOR × ``host_float`` (the same C's error in float on the host) when that is larger. A law whose
    host float error exceeds FLOAT_UNSAFE is not float-safe: it keeps the flat VECTOR_TOL (and fails it)."""
    base = VECTOR_TOL[precision]
    if host_float is None or host_float > FLOAT_UNSAFE:
        return base
    return max(base, HOST_FLOAT_FACTOR * host_float)
