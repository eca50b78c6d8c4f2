"""Run the generated C under AddressSanitizer + UndefinedBehaviorSanitizer on random and extreme inputs.

A standalone executable (codegen_templates/harness/sanitize_main.c.jinja) calls every
kernel with random inputs of which a quarter are extreme (NaN, ±Inf, ±1e300, denormals),
and the controller API with non-finite states, checking that its NaN guard fires and no
non-finite torque leaves it. Sanitizers halt on the first finding.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from underact.derive.codegen.ctext import Verbatim
from underact.derive.codegen.functions import c_name
from underact.derive.codegen.generate import template_environment
from underact.derive.model import Model
from underact.verify.compiled import toolchain
from underact.verify.compiled.validate import build


@dataclass
class SanitizerReport:
    """One ASan + UBSan run of every kernel and the firmware API; ``clean``: no finding and the harness completed."""

    model: str
    returncode: int
    stdout: str
    stderr: str  # its last 3000 characters
    clean: bool

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def sanitize(model: Model, samples: int = 20_000, folder: Path | None = None) -> SanitizerReport:
    """Build the model's C with ASan + UBSan, run it on random and extreme inputs (NaN, ±Inf, ±1e300, denormals)."""
    folder = folder or Path(tempfile.mkdtemp(prefix="underact-san-"))
    L = build(model, "double", folder, sanitize=True)
    pre = c_name(model.name)
    env = template_environment()
    main = env.get_template("harness/sanitize_main.c.jinja").render(
        preamble=Verbatim("/* underact sanitizer run (generated per run) */"),
        prefix=pre,
        n=model.n,
        m=model.m,
        samples=samples,
        functions=[{k: v for k, v in s.items() if k != "function"} for s in L.funcs.values()],
        controllers=L.controllers,
    )
    d = L.folder
    (d / f"{pre}_sanitize_main.c").write_text(main)
    objs = [f"{pre}_dynamics.o", f"{pre}_controllers.o", f"{pre}_controller.o", f"{pre}_harness.o"]
    program = f"{pre}_sanitize"
    toolchain.compile_c(
        [f"{pre}_sanitize_main.c", *objs], program, ["-std=c99", *toolchain.SANITIZERS], cwd=d, link=["-lm"]
    )
    sanitizer_options = {
        "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
    }
    r = toolchain.run([d / program], cwd=d, what="the sanitized harness", env=sanitizer_options, check=False)
    clean = r.returncode == 0 and "sanitizers: clean" in r.stdout
    return SanitizerReport(model.name, r.returncode, r.stdout, r.stderr[-3000:], clean)
