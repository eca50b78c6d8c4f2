"""``underact bench pipeline --model FILE …``: what a new user waits for, command by command, on their own model.

Runs the commands a user runs on a new robot — derive, setpoint, verify (at the set point found),
generate (an LQR there), validate (both precisions), firmware (float, on the emulated Cortex-M4F when
the toolchain is installed) — each as its own process, exactly as typed at a terminal, and prints each
one's wall time, its peak resident memory and whether it met the targets (60 s, 4 GiB per command on a
2-core machine). Beside them, the same machine's baseline run side by side: ``underact models`` (the
interpreter and the imports every command pays), so that a figure from a loaded machine reads as a ratio.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from underact.derive.errors import UnderactError
from underact.verify.compiled import toolchain

TARGET_SECONDS = 60.0
TARGET_GIB = 4.0


@dataclass(frozen=True)
class CommandFigure:
    """One command's run: wall seconds, peak resident memory [MiB] (the process and its waited-for children),
    exit status and the line it printed last (or its error)."""

    command: str
    seconds: float
    peak_mib: float
    returncode: int
    last_line: str

    @property
    def met(self) -> bool:
        return self.returncode == 0 and self.seconds <= TARGET_SECONDS and self.peak_mib <= TARGET_GIB * 1024


def _timed(args: Sequence[str], env: dict[str, str]) -> tuple[CommandFigure, str]:
    """Run ``underact ARGS`` in a process of its own (its output to files, so that nothing blocks); its figures
    (from ``wait4``: this process's own peak RSS and its children's) and its stdout."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "underact.verify.cli", *args], stdout=out, stderr=err, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here: Popen must not wait again
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    lines = [line for line in stdout.strip().splitlines() if line.strip()]
    last = (stderr.strip().splitlines() or [""])[-1] if proc.returncode else (lines[-1] if lines else "")
    peak = usage.ru_maxrss / 1024.0  # Linux: KiB
    return CommandFigure(args[0], seconds, peak, proc.returncode, last[:160]), stdout


def bench_pipeline(model_args: Sequence[str], near: str | None = None, cache: Path | None = None) -> int:
    """Every command on the model ``model_args`` (MODEL and its --passive/--lock/… options); 0 when every one
    ran, 1 otherwise. near: the pose ``setpoint --near`` starts from (None: the model's own, else zero)."""
    env = dict(os.environ)
    work = Path(tempfile.mkdtemp(prefix="underact-bench-pipeline-"))
    env["UNDERACT_CACHE_DIR"] = str(cache or work / "cache")  # a cold cache: what a new user waits for
    figures: list[CommandFigure] = []
    try:
        baseline, _ = _timed(["models"], env)
        fig, _ = _timed(["derive", *model_args], env)
        figures.append(fig)
        fig, out = _timed(["setpoint", *model_args, "--json", *(["--near", near] if near else [])], env)
        figures.append(fig)
        if fig.returncode != 0:
            raise UnderactError(f"setpoint failed: {fig.last_line}")
        point = json.loads(out)["set_point"]
        law = ["--controller", "lqr", "--set-point", point]
        runs = [
            ["verify", *model_args, "--set-point", point],
            ["generate", *model_args, *law, "--out", str(work / "generated")],
            ["validate", *model_args, *law],
        ]
        if toolchain.cross_toolchain_available():
            runs.append(["firmware", *model_args, *law, "--precision", "float", "--out", str(work / "firmware")])
        for args in runs:
            fig, _ = _timed(args, env)
            figures.append(fig)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"pipeline benchmark: {' '.join(model_args)} (cold derivation cache; targets per command: "
          f"≤ {TARGET_SECONDS:g} s, ≤ {TARGET_GIB:g} GiB)")  # fmt: skip
    print(f"baseline side by side: `underact models` {baseline.seconds:.2f} s (start-up and imports)")
    header = f"{'command':<10} {'seconds':>8} {'x baseline':>10} {'peak MiB':>9}  {'target':<7} last line"
    print(header)
    print("-" * len(header))
    for f in figures:
        ratio = f.seconds / baseline.seconds if baseline.seconds > 0 else float("nan")
        verdict = "met" if f.met else ("FAILED" if f.returncode else "NOT met")
        print(f"{f.command:<10} {f.seconds:8.1f} {ratio:10.1f} {f.peak_mib:9.0f}  {verdict:<7} {f.last_line}")
    if not any(f.command == "firmware" for f in figures):
        print("firmware: not run (arm-none-eabi-gcc or qemu-system-arm not installed)")
    return 0 if all(f.returncode == 0 for f in figures) else 1
