"""underact as a library: ``import underact as ua``.

The pipeline a control engineer scripts — load a model, verify it, design a controller, simulate,
generate and validate C, run a campaign, run the firmware — as functions. Nothing here prints;
the command line (:mod:`underact.verify.cli`) is a layer over the same code that does.

Example (the vertical Pendubot)::

    import underact as ua

    model = ua.load("pendubot-vertical")
    report = ua.verify(model, set_point="upright")
    sys = model.linearize("upright")            # a control.StateSpace, sys.holding_input = u*
    law = ua.controller(model, "lqr", set_point="upright")
    run = ua.simulate(model, law, offset=0.01, t_final=3.0)
    manifest = ua.generate(model, [law], "pendubot_c")
    check = ua.validate(model, [law], precision="double", samples=2000)
    result = ua.campaign("pendubot-vertical-asmc-campaign", law=law, samples=50)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.derive.cache import load_model
from underact.derive.controllers.law import ControllerLaw
from underact.derive.errors import ModelError
from underact.derive.model import Model, require_closed_form
from underact.derive.models import load as load_spec
from underact.derive.origin import ModelOrigin
from underact.verify.properties.checks import CheckResult
from underact.verify.status import Status

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from underact.verify.campaign.run import CampaignResult
    from underact.verify.closedloop.scenario import ScenarioInfo
    from underact.verify.closedloop.simulate import Trajectory
    from underact.verify.compiled.firmware import FirmwareReport
    from underact.verify.compiled.validate import ValidationReport

SetPoint = str | Mapping[str, float] | Sequence[float]


def load(
    source: str | Path,
    *,
    links: int | None = None,
    passive: Sequence[str] | None = None,
    lock: Mapping[str, float] | None = None,
    parameter_set: str | None = None,
    cache: bool = True,
    closed_form_limit: float | None = 60.0,
) -> Model:
    """A model: a built-in name (``ua.load("acrobot")``), a model file (.toml) or a URDF.

    Parameters
    ----------
    source : a built-in model's name (``underact models``) or a path to a .toml or .urdf file.
    links : the number of links of the planar ``nlink`` family (2…10).
    passive : a URDF's passive joints by name (nlink: joint numbers as strings).
    lock : URDF joints held at a position {joint: value [rad or m]}.
    parameter_set : one of the model's named parameter sets (default: its default set).
    cache : read and write the on-disk derivation cache, as the command line does.
    closed_form_limit : [s] a chain whose closed form is estimated to take longer is not derived:
        its :class:`~underact.derive.model.RecursiveModel` is returned instead (None: no limit).

    Returns
    -------
    A :class:`~underact.derive.model.DerivedModel` (symbolic H, C, G) or a RecursiveModel.
    """
    passive_names = [str(p) for p in passive] if passive is not None else None
    spec = load_spec(str(source), links, passive_names, dict(lock) if lock else None)
    model = replace(
        load_model(spec, use_cache=cache, time_limit=closed_form_limit),
        origin=ModelOrigin.of(source, links, passive_names, lock),
    )
    return model.with_parameter_set(parameter_set) if parameter_set is not None else model


@dataclass(frozen=True)
class VerifyReport:
    """The checks of :func:`verify`: ``checks`` in order; ``passed`` when none failed (a WARN is a property
    not established either way, said in its detail)."""

    model: str
    checks: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        return not any(c.status is Status.FAIL for c in self.checks)

    def __getitem__(self, name: str) -> CheckResult:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check {name!r}: {', '.join(c.name for c in self.checks)}")

    def as_dict(self) -> dict[str, Any]:
        return {"model": self.model, "passed": self.passed, "checks": [c.as_dict() for c in self.checks]}

    def _repr_html_(self) -> str:
        """The checks as a table for notebooks (status, method, detail; escaped)."""
        import html

        rows = "".join(
            f"<tr><td>{html.escape(c.name)}</td><td>{c.status.value.upper()}</td><td>{html.escape(c.method)}</td>"
            f"<td>{html.escape(c.detail)}</td></tr>"
            for c in self.checks
        )
        return (
            f"<b>verify {html.escape(self.model)}</b><table><tr><th>check</th><th>status</th><th>method</th>"
            f"<th>detail</th></tr>{rows}</table>"
        )

    def __repr__(self) -> str:
        counts = {s.value: sum(c.status is s for c in self.checks) for s in Status}
        return f"VerifyReport({self.model}: " + ", ".join(f"{v} {k}" for k, v in counts.items() if v) + ")"


def verify(
    model: Model,
    *,
    set_point: SetPoint | None = None,
    only: Sequence[str] | None = None,
    samples: int = 100_000,
    seed: int = 0,
    parameter_box: float = 0.2,
) -> VerifyReport:
    """Certify the properties control proofs assume (``underact verify``).

    Parameters
    ----------
    model : from :func:`load`.
    set_point : the set point to judge (a name, {coordinate: value} or the n values); default: the model's.
    only : the checks to run, by name (default: all).
    samples : random states the sampled checks and the bound searches use.
    seed : their seed.
    parameter_box : ± relative parameter box of the uncertainty bounds.

    Returns
    -------
    A :class:`VerifyReport` of every check's status, method and detail.
    """
    from underact.verify.properties.checks import Context, run_checks, select_checks

    ctx = Context(model, parameter_box=parameter_box, samples=samples, seed=seed)
    if set_point is not None:
        ctx.set_points = {"given": dict(zip((str(q) for q in model.coordinates), model.point(set_point)))}
        ctx.explicit_set_point = True
    chosen = select_checks(",".join(only)) if only else None
    return VerifyReport(model.name, tuple(run_checks(ctx, only=chosen)))


def controller(
    model: Model, family: str = "lqr", *, set_point: SetPoint | None = None, **settings: object
) -> ControllerLaw:
    """A controller law for ``model``, certified where its family has a certificate.

    Parameters
    ----------
    model : from :func:`load`.
    family : one of the model's own laws (its profile's or its file's ``[controllers.NAME]``, e.g. ``avsc_bl``),
        or a family any model can ask for: lqr, dlqr, avsc, avsc_bl, bangbang, hybrid, asmc, energy, pfl.
    set_point : a named set point, {coordinate: value} or the n values [rad or m]; default: the family's
        (the model's first named set point; a hybrid design's own).
    **settings : keys of the family's controller table, as a model file's ``[controllers.NAME]`` writes them
        (e.g. ``r_weight=10.0``, ``q_weights=[10, 10, 1, 1]``, ``gains={"k_s": 2.0}``, ``u_max=0.1``); given,
        the law is built from that table (absent keys keep the table's defaults, a hybrid table the model's
        design) and the settings are recorded in the generated folder's manifest.

    Returns
    -------
    The :class:`~underact.derive.controllers.law.ControllerLaw`; an AVSC's bounding basis is certified to bound
    the model's uncertainty (NotCertified otherwise). Bad settings raise ModelError naming the key and the fix.
    """
    from underact.derive.controllers.request import requested_laws, settings_request
    from underact.verify.properties.bounds import certify_avsc

    if set_point is None or (isinstance(set_point, str) and set_point in model.set_points):
        text = set_point
    else:  # a point (a name that is none of the model's is refused here, naming them)
        point = model.point(set_point)
        text = ",".join(f"{q}={v!r}" for q, v in zip(model.coordinates, point))
    laws = requested_laws(model, settings_request(family, text, settings, source="ua.controller settings"))
    for law in laws:
        certify_avsc(law)
    return laws[0]


@dataclass(frozen=True)
class Simulation:
    """A closed-loop run: t (N,) [s]; q, qd (N, n); u (N, m); c (N, nc) the controller's states; ``law`` and
    ``set_point`` (n,) it ran to; ``trajectory`` the solver's record."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    c: np.ndarray
    set_point: tuple[float, ...]
    law: str
    trajectory: Trajectory

    def final_error(self) -> np.ndarray:
        """|q(t_final) − q*| per coordinate (n,), angles not wrapped."""
        return np.abs(self.q[-1] - np.array(self.set_point))

    def plot(self) -> Figure:
        """q, q' and u against t, one axis each (matplotlib; radians and SI units)."""
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
        for ax, data, label in ((axes[0], self.q, "q"), (axes[1], self.qd, "q'"), (axes[2], self.u, "u")):
            ax.plot(self.t, data)
            ax.set_ylabel(label)
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title(f"{self.law}")
        fig.tight_layout()
        return fig

    def __repr__(self) -> str:
        return f"Simulation({self.law}: {self.t[-1]:g} s, final |q − q*| max {float(self.final_error().max()):.3g})"


def simulate(
    model: Model,
    law: ControllerLaw,
    *,
    x0: Sequence[float] | None = None,
    offset: float = 0.01,
    t_final: float = 5.0,
) -> Simulation:
    """The continuous-time closed loop of ``law`` on ``model`` (variable-step solver, friction set-valued).

    Parameters
    ----------
    x0 : the initial state (q, q'), (2n,); default: the law's set point moved by ``offset`` [rad or m]
        (+ on the first coordinate, − on the others), at rest.
    t_final : [s].
    """
    from underact.verify.closedloop.simulate import ClosedLoop, CompiledLaw, PlantFunctions
    from underact.verify.closedloop.simulate import simulate as run

    derived = require_closed_form(model, "simulate (its plant is the closed form)")
    n = model.n
    ref = np.array(law.reference, float)
    if x0 is None:
        start = np.concatenate([ref + offset * np.array([1.0] + [-1.0] * (n - 1)), np.zeros(n)])
    else:
        start = np.asarray(x0, float)
        if start.shape != (2 * n,):
            raise ModelError(f"x0 has {2 * n} values (q then q')", field="x0", value=list(start))
    loop = ClosedLoop(PlantFunctions(derived), CompiledLaw(law, ref))
    tr = run(loop, start, law.initial_state(), t_final)
    return Simulation(tr.t, tr.x[:, :n], tr.x[:, n:], tr.u, tr.c, tuple(ref), law.name, tr)


def generate(
    model: Model,
    laws: Sequence[ControllerLaw] | None,
    out: str | Path,
    *,
    precision: str = "double",
    force: bool = False,
) -> dict[str, Any]:
    """Write the C folder (kernels, controllers, firmware API) for ``model`` and ``laws`` (None: the profile's)
    to ``out`` atomically; returns its manifest (files, their hashes, kernels chosen, controllers).

    The same text as ``underact generate`` on every x86-64 machine, also when NumPy was imported before
    underact: the folder is then written by a child process on the pinned BLAS kernels, from the model's origin
    and the laws' requests (:mod:`underact.verify.compiled.pinned`); a model or law built in code is generated
    here, with a DesignNotReproducible warning."""
    from underact.verify.compiled.pinned import generate_reproducibly

    return generate_reproducibly(model, laws, Path(out), precision, force)


def validate(
    target: Model | str | Path,
    laws: Sequence[ControllerLaw] | None = None,
    *,
    model: Model | None = None,
    precision: str | None = None,
    samples: int | None = None,
    seed: int = 0,
) -> ValidationReport:
    """Compile generated C strictly and compare every function with the independent numpy reference
    (``underact validate``).

    Parameters
    ----------
    target : a model (its C is generated afresh for ``laws``) or a generated folder (its own C is compiled
        as it is, in a build folder of the project's; its model and laws are rebuilt from its manifest).
    laws : the controllers (a model: None emits its profile's; a folder: None rebuilds the manifest's).
    model : for a folder whose model was built in code: the model it was generated from.
    precision : "double" or "float" (default: double for a model, the folder's own for a folder).
    samples, seed : seeded states per function (None: ``default_samples(n)``) and their seed.

    Returns
    -------
    A :class:`~underact.verify.compiled.validate.ValidationReport`: ``passed`` when every function is within
    its running rounding bound at every sample, calls only libm, and the forward dynamics is backward stable
    at 40 digits; a folder's ``edited_files`` lists the files changed since generation.
    """
    from underact.verify.compiled.folder import validate_folder
    from underact.verify.compiled.validate import validate as run

    chosen = list(laws) if laws is not None else None
    if isinstance(target, (str, Path)):
        return validate_folder(target, model=model, laws=chosen, precision=precision, samples=samples, seed=seed)
    return run(target, precision or "double", samples, seed, laws=chosen)


def scenarios() -> list[ScenarioInfo]:
    """The built-in scenarios (``underact scenarios``): each one's name, kind (a simulation whose claims
    :func:`simulate`'s command measures, or a campaign for :func:`campaign`), model, controller, description,
    number of claims and the command that runs it."""
    from underact.verify.closedloop.scenario import scenario_infos

    return scenario_infos()


def campaign(
    scenario: str | Path | Mapping[str, Any],
    *,
    law: ControllerLaw | None = None,
    samples: int | None = None,
    t_final: float | None = None,
    seed: int | None = None,
    scheduler: str | None = None,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    connect_timeout: float = 30.0,
) -> CampaignResult:
    """A Monte Carlo campaign of the generated C closed loop on Dask (``underact campaign``).

    Parameters
    ----------
    scenario : a built-in scenario's name, a scenario file with a ``[campaign]`` table, or such a scenario
        as data (a dict as the TOML file reads); with ``law``, just the rig: ``{"campaign": {…}}`` (parameter
        box, sensors, rate, delay, success criterion), no ``model`` or ``[controller]`` needed.
    law : run this law on its own model instead of the scenario's ``[controller]`` (its model loaded with
        :func:`load`, whose origin gives the plant; the rig stays the scenario's).
    samples, t_final [s], seed : override the scenario's.
    scheduler : a Dask scheduler's address, ``tcp://HOST:PORT`` (default: a LocalCluster of one worker per core,
        closed after); connect_timeout [s] bounds reaching it.
    checkpoint : a file every finished sample is written to as it arrives; with ``resume``, the samples it holds
        are reused bit for bit and only the others run. A campaign that stops early raises
        :class:`~underact.derive.errors.CampaignStopped` naming what finished.

    Returns
    -------
    The result: ``success_rate``, ``totals()`` (Wilson interval, settle-time percentiles…), ``outcomes``.
    """
    from underact.verify.campaign.run import run_campaign
    from underact.verify.campaign.spec import campaign_setup_data
    from underact.verify.closedloop.scenario import load_scenario

    if isinstance(scenario, Mapping):
        data, source = dict(scenario), "<scenario data>"
    else:
        data, source = load_scenario(str(scenario))
    setup = campaign_setup_data(data, source, samples, t_final, seed, law=law)
    # worker threads, not processes: a script without a __main__ guard would be re-run by each worker process
    return run_campaign(
        setup,
        scheduler=scheduler,
        progress=False,
        processes=False,
        checkpoint=Path(checkpoint) if checkpoint is not None else None,
        resume=resume,
        connect_timeout=connect_timeout,
    )


def firmware(
    model: Model,
    law: ControllerLaw,
    out: str | Path,
    *,
    precision: str = "float",
    loop_offset: float | None = None,
) -> FirmwareReport:
    """Cross-compile ``law`` and the dynamics for the Cortex-M4F, run them under QEMU against the host reference
    (``underact firmware``): instructions per step, stack, agreement, a closed loop."""
    from underact.verify.compiled.firmware import firmware as run

    return run(model, Path(out), law.name, precision, loop_offset=loop_offset, laws=[law])
