"""One campaign sample, run two ways: the generated C (what campaigns use) and numpy (the reference).

The C side is built once per campaign (:func:`build_library`; compiled once per process for
the same sources): the nominal controller's firmware API, the plant's RK4 kernel with the
parameters as an input, and the driver ``codegen_templates/harness/campaign.c.jinja``, compiled
into one shared library whose bytes travel to the workers (:class:`LibraryBlob`). :func:`python_sample` is the same
loop written with the numpy plant and the numeric law, so that one sample can be checked
against it. :func:`outcome` judges a trajectory against the campaign's success rule.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from underact.derive.codegen.ctext import Verbatim
from underact.derive.codegen.functions import c_name, model_functions
from underact.derive.codegen.generate import generate, template_environment
from underact.derive.errors import BuildError
from underact.derive.outdir import results_folder
from underact.verify.campaign.plant import Motor
from underact.verify.campaign.spec import CampaignSetup, LoopConfig, SampleDraw, perturbed_model
from underact.verify.compiled import toolchain


@dataclass(frozen=True)
class LibraryBlob:
    """The compiled campaign library as bytes (sent with the work to every worker), the entry point's name and the
    SHA-256 of the bytes taken when they were built: every process checks it before it loads them."""

    data: bytes
    symbol: str
    sha256: str

    @classmethod
    def of(cls, data: bytes, symbol: str) -> LibraryBlob:
        return cls(data, symbol, hashlib.sha256(data).hexdigest())

    @property
    def digest(self) -> str:
        return self.sha256


def build_library(setup: CampaignSetup, folder: Path | None = None) -> LibraryBlob:
    """Generate and compile the campaign's C (controller API, plant RK4 with parameters, driver) in ``folder``
    (kept: the sources beside the report), or in a private temporary folder removed afterwards."""
    if folder is not None:
        return _build_in(setup, results_folder(folder))
    with tempfile.TemporaryDirectory(prefix="underact-campaign-") as private:  # created 0700
        return _build_in(setup, Path(private))


def _build_in(setup: CampaignSetup, folder: Path) -> LibraryBlob:
    model, law = setup.model, setup.law
    pre = c_name(model.name)
    src = folder / pre
    generate(model, src, symbolic_parameters=True, laws=[law], force=True)
    rig = setup.rig
    dynamics = src / f"{pre}_dynamics.c"
    if rig is not model:  # the rig's dynamics (friction the design does not know); the controller stays nominal
        generate(rig, folder / "rig", symbolic_parameters=True, laws=[], force=True)
        dynamics = folder / "rig" / f"{pre}_dynamics.c"
    rk4 = next(f for f in model_functions(rig, symbolic_parameters=True).functions if f.name().endswith("rk4_step"))
    sizes = {"sz_arg": rk4.sz_arg(), "sz_res": rk4.sz_res(), "sz_iw": rk4.sz_iw(), "sz_w": rk4.sz_w()}
    driver = (
        template_environment()
        .get_template("harness/campaign.c.jinja")
        .render(
            preamble=Verbatim("/* underact campaign driver (generated per campaign) */"),
            prefix=pre,
            controller=law.name,
            n=model.n,
            m=model.m,
            np=len(rig.parameter_symbols),
            rk4=sizes,
        )
    )
    (src / "campaign.c").write_text(driver)
    lib = folder / f"lib{pre}_campaign.so"
    sources = [dynamics, src / f"{pre}_controllers.c", src / f"{pre}_controller.c", src / "campaign.c"]
    flags = [*toolchain.STRICT_C, "-shared", f"-I{src}"]
    key = _source_key(sources, [*src.glob("*.h"), *dynamics.parent.glob("*.h")], flags)
    data = _BUILT.get(key)
    if data is None:
        toolchain.compile_c(sources, lib, flags, cwd=None, link=["-lm"], what=f"the campaign library of {model.name}")
        data = lib.read_bytes()
        _BUILT[key] = data
        while len(_BUILT) > _BUILT_KEEP:
            _BUILT.pop(next(iter(_BUILT)))
    else:
        lib.write_bytes(data)  # the folder holds its library either way
    return LibraryBlob.of(data, f"{pre}_campaign_sample")


# This process's compiled campaign libraries, by the SHA-256 of everything the compiler reads (sources, headers,
# flags): a tune, design or margins run builds the same law and rig for many campaigns, and compiles it once. In
# memory only, so nothing another user can place is ever loaded from it.
_BUILT: dict[str, bytes] = {}
_BUILT_KEEP = 16  # the libraries kept (the oldest is dropped first)


def _source_key(sources: list[Path], headers: list[Path], flags: list[str]) -> str:
    """The SHA-256 of the compiler's inputs: each source's and header's name and bytes, and the flags but the
    include folder (a per-build temporary name)."""
    digest = hashlib.sha256()
    for path in [*sources, *sorted(set(headers))]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    digest.update("\0".join(f for f in flags if not f.startswith("-I")).encode())
    return digest.hexdigest()


_LOADED: dict[str, tuple[Any, int | None]] = {}  # digest -> (entry point, the memory file kept open under it)


def _load_private(data: bytes) -> tuple[ctypes.CDLL, int | None]:
    """Load ``data`` (checked bytes) so that no other user can put code under the name loaded: from an anonymous
    memory file where the system has them (Linux: nothing on disk; the descriptor stays open, so that its
    /proc/self/fd name is never reused for another library), else from a file in a private (0700) folder,
    removed once loaded. Returns (library, the memory file's descriptor or None)."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("underact-campaign", os.MFD_CLOEXEC)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            return toolchain.load_library(f"/proc/self/fd/{fd}"), fd
        except BaseException:
            os.close(fd)
            raise
    with tempfile.TemporaryDirectory(prefix="underact-campaign-") as private:
        path = Path(private) / "campaign.so"
        path.write_bytes(data)
        return toolchain.load_library(path), None


def _function(blob: LibraryBlob) -> Any:
    """The driver's entry point, loaded once per process from the blob's bytes after checking their digest."""
    if blob.sha256 not in _LOADED:
        actual = hashlib.sha256(blob.data).hexdigest()
        if actual != blob.sha256:
            raise BuildError(
                f"the campaign library's bytes (SHA-256 {actual[:16]}…, {len(blob.data)} bytes) are not the ones "
                f"built (SHA-256 {blob.sha256[:16]}…): not loaded (the library was damaged on its way to this "
                "process; run the campaign again)"
            )
        lib, fd = _load_private(blob.data)
        fn = getattr(lib, blob.symbol)
        dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        fn.argtypes = [dp, dp, ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_int, dp, dp, ctypes.c_double]
        fn.argtypes += [ctypes.c_int, ctypes.c_double, dp, dp, dp, ip, ip, dp]
        fn.restype = ctypes.c_int
        _LOADED[blob.sha256] = (fn, fd)
    return _LOADED[blob.sha256][0]


@dataclass
class SampleTrace:
    """A sample's trajectory at the sample times: t (N,), x (N, 2n), u (N−1, m); diverged: the state left
    |x| ≤ 1e6; faults: controller steps that returned a fault; c: (N−1, nc) the controller's state after each
    step (its law's ``state_names``; a hybrid's ``mode`` among them), when asked for (:func:`c_sample`)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    diverged: bool
    faults: int
    c: np.ndarray | None = None


def _ptr(a: np.ndarray) -> Any:
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _motor_vector(config: LoopConfig, sample: SampleDraw) -> list[float]:
    """(use, R, kt of the sample, gear, R, kt nominal, V_max): the driver's motor arguments."""
    if not config.motor:
        return [0.0] * 7
    R, kt, gear, v_max = config.motor
    R_sample, kt_sample = (float(v) for v in sample.parameters[config.plant_parameters :])
    return [1.0, R_sample, kt_sample, gear, R, kt, v_max]


def c_sample(blob: LibraryBlob, config: LoopConfig, sample: SampleDraw, states: int = 0) -> SampleTrace:
    """Run sample ``sample`` through the compiled loop; ``states`` > 0: also record the controller's state, that
    many entries (the law's ``len(c)``, at least 1: the firmware struct's size)."""
    fn = _function(blob)
    n2 = 2 * config.n
    X = np.zeros((config.steps + 1, n2))
    U = np.zeros((config.steps, config.m))
    C = np.zeros((config.steps, max(states, 1))) if states > 0 else None
    status = np.zeros(3, dtype=np.intc)
    count = config.plant_parameters or len(config.parameters)
    p = np.ascontiguousarray(sample.parameters[:count], dtype=float)
    act = np.ascontiguousarray(config.actuated or range(config.m), dtype=np.intc)
    motor = np.ascontiguousarray(_motor_vector(config, sample), dtype=float)
    x0 = np.ascontiguousarray(sample.x0, dtype=float)
    quant = np.ascontiguousarray(config.quantization, dtype=float)
    noise = np.ascontiguousarray(sample.noise, dtype=float)
    rc = fn(
        _ptr(p), _ptr(x0), config.steps, config.substeps, config.Ts, config.delay, _ptr(quant), _ptr(noise),
        config.filter_a, int(config.use_filter), config.u_max, _ptr(X), _ptr(U), None if C is None else _ptr(C),
        status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), act.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
        _ptr(motor),
    )  # fmt: skip
    if rc != 0:
        raise BuildError(f"the campaign driver refused its arguments (code {rc})")
    k = int(status[0])
    t = np.arange(k) * config.Ts
    kept = max(k - 1, 0)
    return SampleTrace(t, X[:k], U[:kept], bool(status[2]), int(status[1]), None if C is None else C[:kept])


def python_sample(setup: CampaignSetup, sample: SampleDraw) -> SampleTrace:
    """The same loop as the C driver, in numpy: the perturbed plant (derive.numeric) and the numeric law."""
    from underact.derive.numeric import PlantFunctions
    from underact.verify.closedloop.simulate import CompiledLaw

    config = setup.config
    plant = PlantFunctions(perturbed_model(setup.rig, config, sample))
    motor = Motor(*config.motor) if config.motor else None
    _, R_s, kt_s, gear, *_ = _motor_vector(config, sample)
    act = list(config.actuated or range(config.m))
    law = CompiledLaw(setup.law, setup.set_point)
    u_max = config.u_max if config.u_max > 0 else None
    n, m, Ts, h = config.n, config.m, config.Ts, config.Ts / config.substeps
    x = np.asarray(sample.x0, float).copy()
    c = np.asarray(setup.law.initial_state(), float)
    xm = np.zeros(2 * n)
    qm_prev = np.zeros(n)
    queue = [np.zeros(m) for _ in range(config.delay)]
    X, U, faults, states = [x.copy()], [], 0, []
    step = np.asarray(config.quantization)
    divisor = np.where(step > 0, step, 1.0)
    for k in range(config.steps):
        nk = sample.noise[k]
        q = x[:n] + nk[:n]
        qm = np.where(step > 0, step * np.floor(q / divisor + 0.5), q)
        if config.use_filter:
            xm[n:] = 0.0 if k == 0 else config.filter_a * xm[n:] + (1 - config.filter_a) * (qm - qm_prev) / Ts
        else:
            xm[n:] = x[n:] + nk[n:]
        xm[:n] = qm
        qm_prev = qm.copy()
        if np.all(np.isfinite(xm)):
            u = law.torque(xm, c)
            if c.size:
                c = law.clamp(c + Ts * law.state_rate(xm, c))
            if u_max is not None:
                u = np.clip(u, -u_max, u_max)
            if not np.all(np.isfinite(u)):
                u, faults = np.zeros(m), faults + 1
        else:
            u, faults = np.zeros(m), faults + 1
        states.append(c.copy())
        if motor is not None:  # the firmware's motor driver: torque → voltage, nominal constants
            u = np.array([motor.voltage(float(u[i]), float(xm[n + a])) for i, a in enumerate(act)])
        queue.append(np.asarray(u, float))
        applied = queue.pop(0)
        with np.errstate(all="ignore"):
            for s in range(config.substeps):
                torque = (
                    applied
                    if motor is None
                    else np.array([Motor.torque(applied[i], x[n + a], R_s, kt_s, gear) for i, a in enumerate(act)])
                )
                if s == 0:
                    U.append(torque)
                k1 = plant.xdot(x, torque)
                k2 = plant.xdot(x + h / 2 * k1, torque)
                k3 = plant.xdot(x + h / 2 * k2, torque)
                k4 = plant.xdot(x + h * k3, torque)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        X.append(x.copy())
        if not np.all(np.abs(x) <= 1e6):
            break
    Xa = np.array(X)
    C = np.array(states) if c.size else None
    return SampleTrace(np.arange(len(X)) * Ts, Xa, np.array(U), not bool(np.all(np.abs(Xa[-1]) <= 1e6)), faults, C)


@dataclass
class SampleOutcome:
    """The verdict on one sample: success (inside every band from a time ≤ within, for hold seconds),
    settle_time [s] (None: never), peak |u|, the fraction of samples at |u| = u_max, final wrapped errors."""

    index: int
    parameters: dict[str, float]
    x0: list[float]
    success: bool
    settle_time: float | None
    peak_u: float
    saturation_fraction: float
    diverged: bool
    faults: int
    final_error: list[float]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def errors(config: LoopConfig, x: np.ndarray) -> np.ndarray:
    """|q − target| per coordinate (wrapped to (−π, π] for angles), shape (N, n)."""
    d = x[:, : config.n] - np.asarray(config.target)
    wrap = np.asarray(config.wrap)
    d[:, wrap] = np.arctan2(np.sin(d[:, wrap]), np.cos(d[:, wrap]))
    return np.abs(d)


def outcome(config: LoopConfig, sample: SampleDraw, trace: SampleTrace) -> SampleOutcome:
    e = errors(config, trace.x)
    inside = np.all(e <= np.asarray(config.band), axis=1)
    hold = round(config.hold / config.Ts)
    settle = None
    if not trace.diverged and inside.size:
        # the first k from which the next `hold` samples are all inside (a run of length hold + 1), k·Ts ≤ within
        k = np.arange(inside.size)
        next_out = np.minimum.accumulate(np.where(inside, inside.size, k)[::-1])[::-1]  # first outside at ≥ k
        settled = np.flatnonzero((next_out - k >= hold + 1) & (k * config.Ts <= config.within))
        if settled.size:
            settle = int(settled[0]) * config.Ts
    u = np.abs(trace.u) if trace.u.size else np.zeros((1, config.m))
    u_limit = config.u_limit
    sat = float(np.mean(np.any(u >= u_limit * (1 - 1e-9), axis=1))) if u_limit > 0 else 0.0
    return SampleOutcome(
        index=sample.index,
        parameters=dict(zip(config.parameter_names, map(float, sample.parameters))),
        x0=[float(v) for v in sample.x0],
        success=settle is not None,
        settle_time=settle,
        peak_u=float(np.max(u)),
        saturation_fraction=sat,
        diverged=trace.diverged,
        faults=trace.faults,
        final_error=[float(v) if math.isfinite(v) else float("inf") for v in e[-1]],
    )
