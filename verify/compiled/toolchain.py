"""Every call of a compiler, binutils or the emulator, the flag sets and the loading of compiled libraries.

``validate``, ``firmware``, the campaign loop, the dynamics benchmark and the sanitizer run go through
here, so that a missing tool is named once (with the Debian package that has it), a failing tool
reports its command and the tail of its output, and every run is bounded in time.

The flag sets of a generated folder's own build (its Makefile's float build) are the generator's
(:func:`underact.derive.codegen.generate.float_build_flags`); this module adds the checking builds'.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

from underact.derive.errors import BuildError, ToolchainMissing

# the kernels on the host: strict C99, every warning an error
STRICT_C = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC"]
# the harnesses the project writes around them (they use POSIX and C99 freely)
HARNESS_C = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-fPIC"]
# AddressSanitizer + UndefinedBehaviorSanitizer, halting on the first finding
SANITIZERS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer", "-g", "-O1"]
# the Cortex-M4F with its single-precision FPU, hard-float ABI
CORTEX_M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]
# the kernels on the M4F: strict C99, the stack usage of every function written beside its object
FIRMWARE_C = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fstack-usage", "-ffunction-sections"]

DEFAULT_TIMEOUT = 600.0  # [s] no tool call of the project takes longer on a loaded 2-core machine


class Tool(Enum):
    """A program the checks call, by its command name."""

    GCC = "gcc"
    GXX = "g++"
    NM = "nm"
    ARM_GCC = "arm-none-eabi-gcc"
    ARM_SIZE = "arm-none-eabi-size"
    ARM_NM = "arm-none-eabi-nm"
    QEMU_ARM = "qemu-system-arm"

    @property
    def package(self) -> str:
        """The Debian package that installs it."""
        return _PACKAGES[self]


_PACKAGES = {
    Tool.GCC: "gcc",
    Tool.GXX: "g++",
    Tool.NM: "binutils",
    Tool.ARM_GCC: "gcc-arm-none-eabi picolibc-arm-none-eabi",
    Tool.ARM_SIZE: "binutils-arm-none-eabi",
    Tool.ARM_NM: "binutils-arm-none-eabi",
    Tool.QEMU_ARM: "qemu-system-arm",
}
CROSS = (Tool.ARM_GCC, Tool.ARM_SIZE, Tool.ARM_NM, Tool.QEMU_ARM)


def available(*tools: Tool | str) -> bool:
    """Whether every one of ``tools`` is on the PATH."""
    return all(shutil.which(t.value if isinstance(t, Tool) else t) for t in tools)


def cross_toolchain_available() -> bool:
    """arm-none-eabi-gcc, -size, -nm and qemu-system-arm are all installed (``underact firmware`` needs them)."""
    return available(*CROSS)


def require(*tools: Tool | str, purpose: str) -> None:
    """ToolchainMissing naming the first missing tool, what needs it and the package that installs it."""
    for t in tools:
        name = t.value if isinstance(t, Tool) else t
        if shutil.which(name) is None:
            package = t.package if isinstance(t, Tool) else _package_of(name)
            raise ToolchainMissing(f"{name} is not installed: {purpose} (Debian: apt-get install {package})")


def _package_of(command: str) -> str:
    for tool in Tool:
        if command == tool.value or command.endswith(tool.value):
            return tool.package
    return f"the package that provides {command}"


@dataclass(frozen=True)
class ToolOutput:
    """A finished run: its exit status and what it printed."""

    returncode: int
    stdout: str
    stderr: str


def run(
    cmd: Sequence[str | Path],
    *,
    cwd: Path | None = None,
    what: str | None = None,
    timeout: float = DEFAULT_TIMEOUT,
    env: Mapping[str, str] | None = None,
    check: bool = True,
) -> ToolOutput:
    """Run ``cmd`` (no shell) within ``timeout`` seconds.

    what: what the command does, for its errors (default: the command itself). check: a non-zero exit is a
    BuildError carrying the tails of its output; else the caller judges the returned status.
    A missing program is ToolchainMissing; a run over the timeout is a BuildError.
    """
    args = [str(c) for c in cmd]
    label = what or " ".join(args[:3]) + (" …" if len(args) > 3 else "")
    full_env = dict(os.environ, **env) if env is not None else None
    try:
        r = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=full_env, check=False)
    except FileNotFoundError:
        require(args[0], purpose=label)
        raise  # on the PATH, yet not runnable: the system's own error
    except subprocess.TimeoutExpired as err:
        raise BuildError(f"{label} did not finish within {timeout:g} s ({' '.join(args)})") from err
    if check and r.returncode != 0:
        raise BuildError(
            f"{label} failed (exit {r.returncode}): {' '.join(args)}\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}".rstrip()
        )
    return ToolOutput(r.returncode, r.stdout, r.stderr)


def compile_c(
    sources: Sequence[str | Path],
    output: str | Path,
    flags: Sequence[str],
    *,
    cwd: Path | None,
    compiler: str = Tool.GCC.value,
    link: Sequence[str] = (),
    what: str | None = None,
) -> None:
    """``compiler flags sources -o output link`` in ``cwd`` (None: here); ``-c`` among the flags for an object."""
    run([compiler, *flags, *map(str, sources), "-o", str(output), *link], cwd=cwd, what=what)


def undefined_symbols(obj: str | Path, *, cwd: Path, nm: str = Tool.NM.value) -> list[str]:
    """The symbols an object file needs from elsewhere (``nm -u``), sorted."""
    require(nm, purpose="listing the kernels' undefined symbols")
    out = run([nm, "-u", str(obj)], cwd=cwd, what=f"{nm} -u {obj}").stdout
    return sorted(line.split()[-1] for line in out.splitlines() if line.strip())


@dataclass(frozen=True)
class SectionSizes:
    """An object's or image's sizes [bytes] as ``size`` reports them (Berkeley format)."""

    text_bytes: int
    data_bytes: int
    bss_bytes: int


def section_sizes(path: str | Path, *, cwd: Path, size: str = Tool.ARM_SIZE.value) -> SectionSizes:
    """text, data and bss of an object or image."""
    columns = run([size, str(path)], cwd=cwd).stdout.splitlines()[1].split()
    return SectionSizes(int(columns[0]), int(columns[1]), int(columns[2]))


def emulate(image: str | Path, *, board: str, cwd: Path, timeout: float = 120.0) -> ToolOutput:
    """Run a semihosting Cortex-M4 image on QEMU's ``board`` with one instruction per virtual tick
    (``-icount shift=0``: the SysTick counts instructions); the caller reads its output and status."""
    require(Tool.QEMU_ARM, purpose="running the firmware image")
    cmd = [Tool.QEMU_ARM.value, "-M", board, "-cpu", "cortex-m4", "-nographic", "-monitor", "none"]
    cmd += ["-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel", str(image)]
    return run(cmd, cwd=cwd, what=f"the image {image} under QEMU", timeout=timeout, check=False)


def load_library(path: str | Path) -> ctypes.CDLL:
    """A compiled shared library, loaded into this process (BuildError naming it if the loader refuses it)."""
    try:
        return ctypes.CDLL(str(path))
    except OSError as err:
        raise BuildError(f"the compiled library {path} could not be loaded: {err}") from err
