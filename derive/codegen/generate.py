"""``underact generate``: CasADi kernels + Jinja2 firmware API + build files + manifest, written atomically.

Layout of the output folder (one per model, every C symbol prefixed with the model's C name):

    <m>_dynamics.c/.h      CasADi: mass_matrix, coriolis, gravity, forward/inverse_dynamics,
                           energy, regressor, rk4_step
    <m>_controllers.c/.h   CasADi: <m>_<controller>_step(x, ref, c, k, dt) -> (u, c_next)
    <m>_controller.c/.h    firmware API: state struct, init, step (saturation, NaN guard)
    <m>_params.h           nominal parameters with units
    <m>_float_math.h       force-included for single-precision builds
    CMakeLists.txt, Makefile, manifest.json
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import warnings
from collections.abc import Callable, Collection
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import casadi as ca
import jinja2
import sympy as sp

from underact.derive import outdir
from underact.derive.codegen.ctext import Verbatim, check_identifier, comment_text, interpolated
from underact.derive.codegen.functions import c_name, controller_function, model_functions
from underact.derive.codegen.inputs import hoist_input_tests
from underact.derive.codegen.kernel_docs import document_header, kernel_comment
from underact.derive.codegen.manifest import Manifest
from underact.derive.controllers.hybrid import HybridMode
from underact.derive.controllers.law import ControllerLaw, HybridSettings, StateObserver
from underact.derive.determinism import BLAS_CORETYPE, DesignNotReproducible, design_kernels
from underact.derive.errors import CodegenError, ModelError, OutputRefused, TemplatesMissing
from underact.derive.model import DerivedModel, Model

GENERATOR_VERSION = 11  # 2: precision guard; 3: library.h.in; 4: bit-pattern guard; 5: one settings check; 6: modes;
# 7: kernels chosen by operation count among the closed form and the recursive algorithms, LDLᵀ solves;
# 8: the RK4 step calls a forward-dynamics kernel of more than 1000 instructions instead of inlining four copies;
# 9: a tip-first LDLᵀ among the forward-dynamics candidates; 10: one input test per kernel entry;
# 11: single-angle closed-form candidates and H's exact tip-first LDLᵀ factors (derive.codegen.expanded)
# every dynamics kernel model_functions emits, by name (the C function is <model>_<kernel>)
DYNAMICS_KERNELS = (
    "mass_matrix", "coriolis", "gravity", "forward_dynamics", "inverse_dynamics", "energy", "regressor", "rk4_step",
)  # fmt: skip
# what a firmware image runs: the plant's forward dynamics and its RK4 step (the controllers are their own file)
FIRMWARE_KERNELS = ("forward_dynamics", "rk4_step")
CASADI_VERSION: str = ca.CasadiMeta.version()  # the casadi package's own version (pinned: it shapes the C)
FLOAT_FUNCTIONS = [
    "sin",
    "cos",
    "tan",
    "exp",
    "log",
    "sqrt",
    "fabs",
    "fmax",
    "fmin",
    "pow",
    "tanh",
    "atan",
    "atan2",
    "asin",
    "acos",
    "floor",
    "ceil",
    "fmod",
    "copysign",
]


def float_build_flags(prefix: str) -> list[str]:
    """Compiler flags of a single-precision build of a generated folder (the Makefile's PRECISION=float),
    with the warnings that catch a double that slipped in."""
    return [
        "-Dcasadi_real=float",
        "-include",
        f"{prefix}_float_math.h",
        "-fsingle-precision-constant",
        "-Wdouble-promotion",
        "-Wfloat-conversion",
    ]


def template_dir() -> Path:
    """codegen_templates/ (a data-only folder, installed as ``underact.codegen_templates``)."""
    import importlib.util

    spec = importlib.util.find_spec("underact.codegen_templates")
    for loc in (spec.submodule_search_locations or []) if spec else []:
        if (Path(loc) / "firmware").is_dir():
            return Path(loc)
    here = Path(__file__).resolve().parents[2] / "codegen_templates"
    if here.is_dir():
        return here
    raise TemplatesMissing(
        "the code-generation templates (underact.codegen_templates) are not installed: reinstall underact"
    )


def template_environment() -> jinja2.Environment:
    """Strict Jinja2: a missing variable is an error, not an empty string."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(template_dir())),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
        finalize=interpolated,  # refuses text that could leave its comment or line (derive.codegen.ctext)
    )


def _step_notes(law: ControllerLaw) -> list[str]:
    """Lines the step function's comment adds for ``law``: velocity estimate, the meaning of a mode state."""
    notes = []
    if isinstance(law.velocity_estimate, StateObserver):
        notes.append(
            "Only q is read: the whole state is estimated inside by an observer from q and the commands it sent "
            "(pass q' = 0); step every Ts."
        )
    elif law.velocity_estimate is not None:
        notes.append("Only q is read: velocities are estimated inside from successive q (pass q' = 0); step every Ts.")
    if isinstance(law.settings, HybridSettings):
        modes = ", ".join(f"{m.value} {m.name}" for m in HybridMode)
        notes.append(f"c[0] is the mode this step ran in: {modes}.")
    return notes


def default_controllers(model: Model) -> list[ControllerLaw]:
    """The controllers generated for a model: those its profile emits.

    See :class:`~underact.derive.profile.ModelProfile`.
    """
    return model.profile.controllers(model)


def _work_sizes(c_text: str, fname: str) -> dict[str, int]:
    m = re.search(rf"int {re.escape(fname)}_work\([^)]*\)\s*\{{(.*?)\n\}}", c_text, re.S)
    if not m:
        raise CodegenError(f"no {fname}_work() in the generated code")
    sizes = {k: int(v) for k, v in re.findall(r"if \((sz_\w+)\) \*\1 = (\d+);", m.group(1))}
    return sizes


def _fmt(v: float) -> str:
    return repr(float(v))


@dataclass
class Generated:
    out: Path
    files: list[str]
    manifest: Manifest


def model_parts(model: Model) -> list[str]:
    """What the generated kernels read of a model, as text: its equations (or its recursive spec), friction and
    parameter values — hashed into the inputs hash and compared by a pinned regeneration."""
    return [
        # as mutable matrices: the hash (and so the generated text) does not depend on the matrices' class
        *(
            [sp.srepr(sp.Matrix(model.H)), sp.srepr(sp.Matrix(model.C)), sp.srepr(sp.Matrix(model.G))]
            if isinstance(model, DerivedModel)
            else ["recursive", model.source.fingerprint()]
        ),
        sp.srepr(sp.Matrix(model.F)),
        json.dumps(sorted((str(k), v) for k, v in model.parameters.items())),
    ]


def _inputs_hash(model: Model, laws: list[ControllerLaw], options: dict[str, Any]) -> str:
    from underact.derive.version import __version__

    h = hashlib.sha256()
    parts = [
        f"generator={GENERATOR_VERSION}",
        f"underact={__version__}",
        f"casadi={CASADI_VERSION}",
        f"sympy={sp.__version__}",
        json.dumps(options, sort_keys=True),
        *model_parts(model),
    ]
    for law in laws:
        parts += [
            law.name,
            law.description,
            sp.srepr(law.u),
            sp.srepr(law.dc),
            json.dumps(law.gains, sort_keys=True),
            json.dumps(law.c0, sort_keys=True),
            repr(law.u_max),
            repr(law.clamps),
        ]
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()


def generate(
    model: Model,
    out: Path,
    precision: str = "double",
    symbolic_parameters: bool = False,
    source: str = "",
    laws: list[ControllerLaw] | None = None,
    force: bool = False,
    progress: Callable[[str, int, int], None] | None = None,
    kernels: Collection[str] | None = None,
) -> Generated:
    """Write the folder for ``model`` to ``out`` atomically (a failure leaves the old folder intact).

    laws: the controllers to emit (default: :func:`default_controllers`).
    kernels: the dynamics kernels to emit, by kernel name (``forward_dynamics``, ``rk4_step``, …; None: all of
    :func:`model_functions`'): a firmware image carries only those its chip runs (FIRMWARE_KERNELS).
    force: replace ``out`` even if it holds files that no previous ``generate`` wrote
    (without it such a folder, or a file at ``out``, is refused: see :mod:`derive.outdir`).
    progress: ``(stage, k, total)`` hears of each stage (the dynamics kernels, the controllers, the files).
    """
    step = progress or (lambda stage, k, total: None)
    if precision not in ("double", "float"):
        raise ModelError("precision must be double or float", field="--precision", value=precision)
    from underact.derive.version import __version__

    pre = check_identifier(c_name(model.name), "the model's name", "name")
    laws = default_controllers(model) if laws is None else laws
    for law in laws:
        check_identifier(law.name, "a controller's name", f"controllers.{law.name}")
    options: dict[str, Any] = {"precision": precision, "symbolic_parameters": symbolic_parameters}
    if kernels is not None:
        unknown = sorted(set(kernels) - set(DYNAMICS_KERNELS))
        if unknown:
            raise ModelError(
                "unknown dynamics kernel", field="kernels", value=", ".join(unknown),
                hint=f"choose among {', '.join(DYNAMICS_KERNELS)}",
            )  # fmt: skip
        options["kernels"] = sorted(set(kernels))
    digest = _inputs_hash(model, laws, options)
    # the command that writes this folder again; embedded in C and Makefile comments, so made safe for both
    origin = comment_text(source or f"underact generate {model.name}")
    preamble = Verbatim(
        f"/* generated by underact {__version__} (CasADi {CASADI_VERSION}, sympy {sp.__version__})"
        f" from model {model.name} — do not edit.\n * Regenerate with: {origin}. Inputs hash {digest[:16]}. */"
    )
    preamble_hash = Verbatim(
        f"# generated by underact {__version__} from model {model.name} — do not edit. Regenerate with: {origin}."
    )
    target = outdir.check_replaceable(out, force=force)
    try:
        tmp = outdir.make_partial(target)
    except OSError as err:
        raise OutputRefused(f"cannot write beside {target}: {err.strerror}", hint="choose a writable --out") from err
    try:
        step("dynamics kernels", 0, 3)
        fs = model_functions(model, symbolic_parameters)
        if kernels is not None:
            names = {f"{pre}_{k}" for k in kernels}
            fs = replace(fs, functions=[f for f in fs.functions if f.name() in names],
                         choices=[c for c in fs.choices if c.kernel in kernels])  # fmt: skip
        _write_casadi(tmp, f"{pre}_dynamics.c", fs.functions, precision)
        step("controllers", 1, 3)
        ctrl_funcs = [controller_function(law) for law in laws]
        _write_casadi(tmp, f"{pre}_controllers.c", ctrl_funcs, precision)
        ctx_ctrl = _controller_context(tmp, pre, laws, ctrl_funcs)
        step("files", 2, 3)
        _write_rendered(tmp, model, pre, precision, (preamble, preamble_hash), ctx_ctrl, fs, ctrl_funcs)
        _finish_kernel_files(tmp, pre, model, laws, fs, ctrl_funcs, preamble)
        files = sorted(p.name for p in tmp.iterdir() if p.name != outdir.OWNER)
        manifest = _manifest(model, laws, digest, options, fs, ctrl_funcs, ctx_ctrl, tmp, files, origin)
        blas = design_kernels()
        if not blas.reproducible:  # recorded only then: a pinned run's manifest is the same on every machine
            warnings.warn(DesignNotReproducible(blas.explain()), stacklevel=2)
            manifest["design_blas"] = {"kernels": list(blas.families), "pinned": BLAS_CORETYPE}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
        outdir.swap_in(tmp, target, force=force)
    except jinja2.TemplateError as err:
        outdir.discard(tmp)
        raise CodegenError(f"a code-generation template failed for model {model.name}: {err}") from err
    except OSError as err:
        outdir.discard(tmp)
        raise OutputRefused(f"cannot write {target}: {err}", hint="choose a writable --out with free space") from err
    except BaseException:
        outdir.discard(tmp)
        raise
    return Generated(out, files + ["manifest.json"], manifest)


def _write_casadi(tmp: Path, name: str, functions: list[ca.Function], precision: str) -> None:
    """CasADi's C of ``functions`` as ``tmp/name`` (and its header), in ``precision``."""
    cg_opts: dict[str, Any] = {
        "with_header": True,
        "casadi_real": precision,
        "casadi_int": "int",
        "verbose": False,
        "with_export": False,
        "indent": 2,
    }
    cg = ca.CodeGenerator(name, cg_opts)
    for f in functions:
        cg.add(f)
    cg.generate(str(tmp) + os.sep)


def _controller_context(
    tmp: Path, pre: str, laws: list[ControllerLaw], ctrl_funcs: list[ca.Function]
) -> list[dict[str, Any]]:
    """What the firmware templates need of each controller (names, sizes, defaults, notes)."""
    ctext = (tmp / f"{pre}_controllers.c").read_text()
    ctx_ctrl: list[dict[str, Any]] = []
    for law, f in zip(laws, ctrl_funcs):
        sizes = _work_sizes(ctext, f.name())
        ctx_ctrl.append(
            {
                "name": law.name,
                "function": f.name(),
                "description": comment_text(law.description),
                "nc": len(law.c),
                "nk": len(law.k),
                "states": law.state_names,
                "step_notes": _step_notes(law),
                "gains": law.gain_names,
                "ref": [_fmt(v) for v in law.reference],
                "c0": [_fmt(v) for v in law.initial_state()],
                "k0": [_fmt(v) for v in law.gain_vector()],
                "u_max": _fmt(law.u_max or 0.0),
                "limited": bool(law.u_max),
                "sz_arg": sizes.get("sz_arg", 5),
                "sz_res": sizes.get("sz_res", 2),
                "sz_iw": sizes.get("sz_iw", 0),
                "sz_w": sizes.get("sz_w", 0),
            }
        )
    return ctx_ctrl


def _write_rendered(
    tmp: Path,
    model: Model,
    pre: str,
    real: str,
    preambles: tuple[Verbatim, Verbatim],
    ctx_ctrl: list[dict[str, Any]],
    fs: Any,
    ctrl_funcs: list[ca.Function],
) -> None:
    """The firmware API, parameter and precision headers, CMakeLists.txt and Makefile, from the templates."""
    preamble, preamble_hash = preambles
    env = template_environment()
    common = {
        "preamble": preamble,
        "preamble_hash": preamble_hash,
        "prefix": pre,
        "model": model.name,
        "n": model.n,
        "m": model.m,
        "coordinates": [str(q) for q in model.coordinates],
        "actuated": [str(model.coordinates[i]) for i in model.actuated],
        "real": real,
    }
    rendered = {
        f"{pre}_params.h": env.get_template("firmware/params.h.jinja").render(
            **common,
            guard=f"{pre.upper()}_PARAMS_H",
            parameter_set=comment_text(model.parameter_set),
            parameters=[
                {
                    "name": str(k),
                    "value": _fmt(v),
                    "unit": comment_text(model.parameter_units.get(str(k), "")),
                    "description": "",
                }
                for k, v in model.parameters.items()
            ],
        ),
        f"{pre}_float_math.h": env.get_template("firmware/float_math.h.jinja").render(
            **common, guard=f"{pre.upper()}_FLOAT_MATH_H", functions=FLOAT_FUNCTIONS
        ),
        f"{pre}_precision.h": env.get_template("firmware/precision.h.jinja").render(
            **common,
            guard=f"{pre.upper()}_PRECISION_H",
            entry_points=[f.name() for f in fs.functions + ctrl_funcs]
            + [f"{pre}_{c['name']}_ctl_{what}" for c in ctx_ctrl for what in ("init", "step")],
        ),
        f"{pre}_library.h.in": env.get_template("firmware/library.h.in.jinja").render(
            **common, guard=f"{pre.upper()}_LIBRARY_H"
        ),
        f"{pre}_controller.h": env.get_template("firmware/controller.h.jinja").render(
            **common, guard=f"{pre.upper()}_CONTROLLER_H", controllers=ctx_ctrl
        ),
        f"{pre}_controller.c": env.get_template("firmware/controller.c.jinja").render(**common, controllers=ctx_ctrl),
    }
    sources = [f"{pre}_dynamics.c", f"{pre}_controllers.c", f"{pre}_controller.c"]
    rendered["CMakeLists.txt"] = env.get_template("build/CMakeLists.txt.jinja").render(**common, sources=sources)
    rendered["Makefile"] = env.get_template("build/Makefile.jinja").render(
        **common, sources=sources, float_flags=float_build_flags(pre)
    )
    for name, text in rendered.items():
        (tmp / name).write_text(text)


def _finish_kernel_files(
    tmp: Path,
    pre: str,
    model: Model,
    laws: list[ControllerLaw],
    fs: Any,
    ctrl_funcs: list[ca.Function],
    preamble: Verbatim,
) -> None:
    """CasADi's files headed, documented (every kernel's comment) and guarded by the precision header."""
    by_kernel = {f"{pre}_{c.kernel}": c for c in fs.choices}
    docs = {f.name(): kernel_comment(f, model, choice=by_kernel.get(f.name())) for f in fs.functions}
    docs.update({f.name(): kernel_comment(f, model, law) for law, f in zip(laws, ctrl_funcs)})
    for name in (f"{pre}_dynamics.c", f"{pre}_dynamics.h", f"{pre}_controllers.c", f"{pre}_controllers.h"):
        p = tmp / name
        # CasADi's calling convention passes iw, w and mem to every kernel, used or not
        pragma = (
            '#if defined(__GNUC__)\n#pragma GCC diagnostic ignored "-Wunused-parameter"\n#endif\n'
            if name.endswith(".c")
            else ""
        )
        body = document_header(p.read_text(), docs) if name.endswith(".h") else hoist_input_tests(p.read_text())
        guard = f'#include "{pre}_precision.h"\n'  # the entry points' symbols carry casadi_real
        p.write_text(preamble + "\n" + pragma + guard + body)


def _manifest(
    model: Model,
    laws: list[ControllerLaw],
    digest: str,
    options: dict[str, Any],
    fs: Any,
    ctrl_funcs: list[ca.Function],
    ctx_ctrl: list[dict[str, Any]],
    tmp: Path,
    files: list[str],
    origin: str,
) -> Manifest:
    """manifest.json: where the folder came from, its inputs hash, tools, kernels, controllers and file hashes."""
    from underact.derive.version import __version__

    pre = c_name(model.name)
    return {
        "model": model.name,
        # how to load the model again (None: built in code) and the parameter set its values are from
        "origin": model.origin.as_dict() if model.origin is not None else None,
        "parameter_set": model.parameter_set,
        "closed_form": model.has_closed_form,  # False: the recursive kernels (CRBA, RNEA, ABA)
        "inputs_hash": digest,
        "tools": {
            "underact": __version__,
            "casadi": CASADI_VERSION,
            "sympy": sp.__version__,
            "generator": GENERATOR_VERSION,
        },
        "options": options,
        "functions": [f.name() for f in fs.functions] + [f.name() for f in ctrl_funcs],
        "kernels": {f"{pre}_{c.kernel}": c.as_dict() for c in fs.choices},
        "controllers": {
            c["name"]: {
                "function": c["function"],
                "states": c["states"],
                "gains": dict(zip(c["gains"], map(float, c["k0"]))),
                # what builds the law again (None: one of the profile's own laws)
                "request": law.request.as_dict() if law.request is not None else None,
            }
            for c, law in zip(ctx_ctrl, laws)
        },
        "files": {name: hashlib.sha256((tmp / name).read_bytes()).hexdigest() for name in files},
        "written_by": outdir.WRITER,
        "regenerate": origin,
    }
