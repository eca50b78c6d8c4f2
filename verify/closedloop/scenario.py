"""Scenario files (TOML): model, controllers, initial state, solver, the paper's claims.

A scenario writes down every choice the paper leaves open; :func:`run_scenario` prints
them, simulates the continuous-time closed loop to convergence (and at the firmware rate
if asked), measures every claim and, where one fails, says what the toolkit can show
about why (closed-loop linearization, controllability, the behaviour of V, the laws).
"""

from __future__ import annotations

import csv
import difflib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.derive.controllers.law import (
    AVSCSettings,
    ControllerFamily,
    ControllerLaw,
)
from underact.derive.controllers.supervisor import BALANCE, Supervisor
from underact.derive.controllers.tables import AVSCTable, FamilyTable, HybridTable, controller_table
from underact.derive.datafile import parse_toml, read_text
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel
from underact.derive.models import load as load_model_source
from underact.derive.numeric import PlantFunctions
from underact.derive.profile import HybridDesign
from underact.verify.closedloop.claims import ClaimKind, Verdict, agree, checked_claim, measure
from underact.verify.closedloop.schema import ClaimTable, ScenarioFile, validate_scenario
from underact.verify.closedloop.simulate import (
    DIVERGED_SPEED,
    ClosedLoop,
    CompiledLaw,
    Convergence,
    SolverConfig,
    Trajectory,
    convergence_check,
    simulate,
    simulate_zoh,
)
from underact.verify.status import Status

if TYPE_CHECKING:
    from underact.verify.outputs import VerdictsFile

ZOH_SUBSTEPS = 4
ZOH_REFINE = 4
"""RK4 steps of the plant per sample when a scenario's law is sampled, and the factor of the convergence rerun."""


def builtin_scenarios() -> list[str]:
    return sorted(
        p.name[:-5]
        for p in resources.files("underact.verify.closedloop.scenarios").iterdir()
        if p.name.endswith(".toml")
    )


class ScenarioKind(Enum):
    """What a scenario file judges."""

    CLAIMS = "claims"  # a simulation and the claims measured on it (``underact simulate``)
    CAMPAIGN = "campaign"  # a Monte Carlo campaign of the generated C (``underact campaign``)


@dataclass(frozen=True)
class ScenarioInfo:
    """One built-in scenario as ``underact scenarios`` lists it."""

    name: str
    kind: ScenarioKind
    model: str
    controller: str  # its [controller] table's type ("" when it has none)
    description: str
    claims: int  # how many claims it makes

    def command(self) -> str:
        """The command that runs it."""
        return f"underact {'simulate' if self.kind is ScenarioKind.CLAIMS else 'campaign'} {self.name}"


def scenario_infos() -> list[ScenarioInfo]:
    """Every built-in scenario, by name: what it runs and how (``underact scenarios``)."""
    out = []
    for name in builtin_scenarios():
        data, _ = load_scenario(name)
        out.append(
            ScenarioInfo(
                name,
                ScenarioKind.CAMPAIGN if "campaign" in data else ScenarioKind.CLAIMS,
                str(data.get("model", "")),
                str((data.get("controller") or {}).get("type", "")),
                str(data.get("description", "")),
                len(data.get("claims") or ()),
            )
        )
    return out


def load_scenario(name: str) -> tuple[dict[str, Any], str]:
    """A built-in scenario by name or a TOML file by path -> (data, source)."""
    path = Path(name)
    if name.endswith(".toml") or path.is_file():
        source = str(path)
        text = read_text(path, "scenario")
    else:
        if name not in builtin_scenarios():
            close = difflib.get_close_matches(name, builtin_scenarios(), n=1, cutoff=0.6)
            raise ModelError(
                "unknown scenario",
                field="scenario",
                value=name,
                hint=(f"did you mean {close[0]}? " if close else "")
                + "`underact scenarios` lists the built-in ones; a scenario file ends in .toml",
            )
        source = f"scenario {name}"
        text = (
            resources.files("underact.verify.closedloop.scenarios").joinpath(f"{name}.toml").read_text(encoding="utf-8")
        )
    data = parse_toml(text, source, "scenario")
    if "model" not in data and "extends" not in data and ("kind" in data or "joints" in data):
        raise ModelError(
            "this is a model file, not a scenario",
            field="scenario",
            value=name,
            source=source,
            hint='a scenario file names its model (model = "path/to/model.toml") and adds a [campaign] or '
            "[[claims]] (docs/campaigns.md); `underact design MODEL --set-point NAME` writes one for a model file, "
            "`underact simulate MODEL` simulates the model itself",
        )
    return _extended(data, source), source


def _extended(data: dict[str, Any], source: str) -> dict[str, Any]:
    """``extends = "<built-in scenario>"``: that scenario's tables, each replaced by this file's table of the
    same name (a table is replaced whole, so no key of the base survives unseen inside it)."""
    base_name = data.get("extends")
    if base_name is None:
        return data
    if not isinstance(base_name, str) or base_name not in builtin_scenarios():
        raise ModelError(
            "extends names no built-in scenario",
            field="extends",
            value=base_name,
            source=source,
            hint=f"built-in scenarios: {', '.join(builtin_scenarios())}",
        )
    base, _ = load_scenario(base_name)  # a built-in: it extends nothing
    return {**base, **{k: v for k, v in data.items() if k != "extends"}}


def build_controller(
    model: DerivedModel, spec: Mapping[str, Any] | FamilyTable, set_point: list[float], where: str = "controller"
) -> ControllerLaw:
    """The law a scenario's ``[controller]`` (or ``[swing_up]``) table describes (its family's table,
    :mod:`underact.derive.controllers.tables`, checked first if given as parsed data)."""
    table = spec if isinstance(spec, FamilyTable) else controller_table(spec, "scenario", where)
    return table.build(model, set_point, where)


def hybrid_design(
    model: DerivedModel, spec: Mapping[str, Any] | HybridTable, where: str = "controller"
) -> HybridDesign:
    """The hybrid design a ``[controller]`` table of type hybrid gives: the model profile's design with the
    table's keys replacing its fields (:meth:`HybridTable.design`)."""
    table = spec if isinstance(spec, HybridTable) else controller_table(spec, "scenario", where)
    if not isinstance(table, HybridTable):
        raise ModelError("not a hybrid controller", field=f"{where}.type", value=spec.get("type"))  # type: ignore[union-attr]
    return table.design(model, where)  # type: ignore[no-any-return]


@dataclass
class ScenarioRun:
    name: str
    choices: list[str]
    model: DerivedModel
    law: ControllerLaw
    trajectory: Trajectory
    fine: Trajectory
    convergence: Convergence
    verdicts: list[Verdict]
    V: np.ndarray | None
    firmware: dict[str, Any] | None = None
    files: list[str] = field(default_factory=list)


def set_point_vector(model: DerivedModel, raw: Mapping[str, Any] | str) -> list[float]:
    """A scenario's ``set_point`` (n,) [rad or m]: its table {coordinate: value}, or the name of one of the
    model's own set points (``[set_points.NAME]`` in a model file, ``underact models`` for the built-ins)."""
    if isinstance(raw, str):
        if raw not in model.set_points:
            known = ", ".join(model.set_points) or "none"
            raise ModelError(
                f"unknown set point of model {model.name}",
                field="set_point",
                value=raw,
                hint=f"the model's set points: {known}; or give the table {{ coordinate = value, … }}",
            )
        named: Mapping[str, Any] = model.set_points[raw]
        return _vector(model, named, [str(q) for q in model.coordinates], "set_point")
    return _vector(model, raw, [str(q) for q in model.coordinates], "set_point")


def _vector(model: DerivedModel, raw: Mapping[str, Any], names: list[str], field_: str) -> list[float]:
    out = []
    for n in names:
        if n not in raw:
            raise ModelError("missing entry", field=f"{field_}.{n}", hint=f"give all of {', '.join(names)}")
        out.append(float(raw[n]))
    for k in raw:
        if k not in names:
            raise ModelError("unknown entry", field=f"{field_}.{k}", hint=f"entries: {', '.join(names)}")
    return out


def lyapunov(model: DerivedModel, law: ControllerLaw, tr: Trajectory, set_point: list[float]) -> np.ndarray | None:
    """V of (2.17) along ``tr`` with δ, σ taken as the certified admissible constants δ*, σ*."""
    from underact.verify.properties.bounds import certify_group, w_phi

    if not isinstance(law.settings, AVSCSettings):
        return None
    g = dict(zip(law.gain_names, law.gain_vector()))
    k1, k2 = g["k1"], g["k2"]
    sp_map = {str(q): v for q, v in zip(model.coordinates, set_point)}
    W = w_phi(model, k1, k2, sp_map)
    values = model.parameter_values()
    nd, ns = law.settings.deltas, law.settings.sigmas
    B1, B2 = law.settings.basis.functions(model)
    d_star = certify_group("W1", [W[i] for i in model.actuated], B1, model, values).constants
    s_star = certify_group("W2", [W[i] for i in model.passive], B2, model, values).constants
    if d_star is None or s_star is None:
        return None
    plant = PlantFunctions(model)
    K = np.array([k1 if i in model.actuated else k2 for i in range(model.n)])
    Ga = np.array([g[f"Gamma_a{i + 1}"] for i in range(nd)])
    Gb = np.array([g[f"Gamma_b{j + 1}"] for j in range(ns)])
    n_root = law.settings.options.n_root
    n = model.n
    out = np.empty(tr.t.size)
    for k in range(tr.t.size):
        x, c = tr.x[k], tr.c[k]
        S = x[n:] + K * (x[:n] - np.asarray(set_point))
        H = plant.mass_matrix(x[:n])
        out[k] = (
            0.5 * S @ H @ S
            + 0.5 * np.sum((np.array(d_star) - c[:nd]) ** 2 / Ga)
            + 0.5 * np.sum((np.array(s_star) - c[nd : nd + ns]) ** 2 / Gb)
            + (2 * n_root + 1) / (2 * n_root) * max(c[-1], 0.0)
        )
    return out


def _explain(run: ScenarioRun, v: Verdict, set_point: list[float], loop: ClosedLoop) -> str:
    model, tr = run.model, run.trajectory
    parts = []
    if v.kind in (ClaimKind.SETTLES, ClaimKind.CONVERGES) and v.status is Status.FAIL:
        from underact.verify.properties.equilibria import linearize

        L = (
            linearize(model, {str(q): s for q, s in zip(model.coordinates, set_point)})
            if _admissible(model, set_point)
            else None
        )
        if L is not None and not L.controllable:
            parts.append(
                "the plant's linearization at the set point is uncontrollable (PBH: modes at λ = "
                + ", ".join(f"{z.real:.3g}" for z in L.uncontrollable_eigenvalues)
                + "): no restoring action reaches those modes near the target"
            )
        lam = _closed_loop_eigenvalues(loop, tr, set_point)
        slow = [z for z in lam if z.real > -1e-6]
        parts.append(
            "closed-loop linearization at the target (controller states frozen at their final values) has eigenvalues "
            + ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in sorted(lam, key=lambda z: -z.real)[:4])
            + (f"; {len(slow)} of them with Re ≥ 0: the error does not decay there" if slow else "")
        )
    if v.kind is ClaimKind.ESTIMATES_CONVERGE and v.status is Status.FAIL:
        worst = v.measured.get("worst", "")
        k = run.law.state_names.index(worst) if worst in run.law.state_names else 0
        rate = (tr.c[-1, k] - tr.c[int(0.8 * tr.t.size), k]) / max(tr.t[-1] - tr.t[int(0.8 * tr.t.size)], 1e-12)
        s2 = [float(tr.outputs[o][-1]) for o in tr.outputs if o.startswith("s2")]
        parts.append(
            f"{worst} still grows at {rate:.3g}/s at the end: its law integrates Γ‖s‖Q ≥ 0, and s2 does not vanish "
            f"(final s2 = {', '.join(f'{x:.3g}' for x in s2)})"
        )
    if (
        v.kind is ClaimKind.PEAK
        and v.status is Status.FAIL
        and v.measured.get("max", 0) <= v.measured.get("initial", 0) + 1e-12
    ):
        parts.append(
            "by (2.12) ξ' = ξ^(1/(2n+1))·[−k4‖s2‖² − ‖s2‖Σσ^Q] ≤ 0 for ξ ≥ 0 (and ≥ 0 for ξ ≤ 0): ξ can only move "
            "toward 0, never rise above |ξ(0)| = " + f"{abs(v.measured['initial']):.3g}"
        )
    if tr.switches and v.status is Status.FAIL:
        last = tr.switches[-1]
        parts.append(
            f"the supervisor switched {len(tr.switches)} times (at t = "
            + ", ".join(f"{t:.3g}" for t in tr.switches[:8])
            + (" …" if len(tr.switches) > 8 else "")
            + f" s); the last switch, into {'balance' if tr.mode[-1] == BALANCE else 'swing-up'}, at t = {last:.3g} s"
        )
    if run.V is not None and v.status is Status.FAIL:
        dV = np.diff(run.V)
        if dV.size and dV.max() > 1e-12 * max(1.0, float(run.V.max())):
            i = int(np.argmax(dV))
            parts.append(
                f"V (2.17) is not non-increasing: it rises by {dV.max():.3g} near t = {tr.t[i]:.3g} s (the proof needs "
                "V' ≤ 0)"
            )
    return "; ".join(parts)


def _admissible(model: DerivedModel, set_point: list[float]) -> bool:
    from underact.verify.properties.equilibria import check_set_point

    return check_set_point(model, {str(q): v for q, v in zip(model.coordinates, set_point)}).admissible


def _closed_loop_eigenvalues(loop: ClosedLoop, tr: Trajectory, set_point: list[float]) -> list[complex]:
    n = loop.plant.n
    x0 = np.concatenate([np.asarray(set_point, float), np.zeros(n)])
    c = tr.c[-1]
    f = lambda x: loop.plant.xdot(x, loop.torque(x, c, BALANCE))  # noqa: E731
    J = np.zeros((2 * n, 2 * n))
    for j in range(2 * n):
        h = 1e-6 * max(1.0, abs(x0[j]))
        d = np.zeros(2 * n)
        d[j] = h
        J[:, j] = (f(x0 + d) - f(x0 - d)) / (2 * h)
    return [complex(z) for z in np.linalg.eigvals(J)]


def run_scenario(name: str, out: Path | None = None, say: Callable[[str], None] = print) -> ScenarioRun:
    """A built-in scenario by name or a scenario file by path, simulated to convergence and judged."""
    data, source = load_scenario(name)
    return run_scenario_data(data, source, name, out, say)


def model_scenario(
    model: DerivedModel, source: str, law: ControllerLaw, offset: float = 0.01, t_final: float = 5.0
) -> dict[str, Any]:
    """The scenario ``underact simulate MODEL`` runs: ``law`` from its set point displaced by ``offset``
    (+ on the first coordinate, − on the others) [rad or m], judged on whether every passive
    coordinate settles to the set point within a band of ±min(0.02, offset / 2) by ``t_final``: the start lies
    outside the band, so a pass says the law brought the coordinate in (a band of 0.02 around a start 0.01 off
    passed with a settling time of 0 s)."""
    coords = [str(q) for q in model.coordinates]
    band = min(0.02, abs(offset) / 2) if offset else 0.02
    point = dict(zip(coords, map(float, law.reference)))
    start = {q: v + (offset if i == 0 else -offset) for i, (q, v) in enumerate(point.items())}
    start.update({str(v): 0.0 for v in model.velocities})
    return {
        "name": f"{model.name}-{law.name}",
        "description": f"{law.name} from {offset:g} off its set point",
        "model": source,
        "parameter_set": model.parameter_set,
        "t_final": t_final,
        "initial_state": start,
        "set_point": point,
        "claims": [
            {
                "text": f"{coords[i]} settles to its set point (±{band:g}) within {t_final:g} s",
                "kind": "settles",
                "coordinate": coords[i],
                "target": point[coords[i]],
                "band": band,
                "within": t_final,
            }
            for i in model.passive
        ],
    }


def run_scenario_data(
    data: Mapping[str, Any],
    source: str,
    name: str = "",
    out: Path | None = None,
    say: Callable[[str], None] = print,
    law: ControllerLaw | None = None,
    model: DerivedModel | None = None,
) -> ScenarioRun:
    """Run a scenario given as data (a parsed scenario file); law: the balance controller, instead of
    the one ``[controller]`` describes; model: the derived model, instead of the one ``model`` names
    (e.g. a URDF with its passive joints from the command line). ``say`` hears every line of the account."""
    if out is not None:
        from underact.derive.outdir import results_folder

        out = results_folder(out)  # refused before the run, not after it
    checked = validate_scenario(data, source)  # keys, types, ranges and sizes (verify.closedloop.schema)
    setup = _setup(checked, data, source, law, model)
    choices = _choices(setup, data, name, source)
    for c in choices:
        say(c)
    tr, fine, conv = _integrate(setup)
    if fine.diverged_at is not None:
        say(f"the loop DIVERGED: |q'| passed {DIVERGED_SPEED:g} at t = {fine.diverged_at:.4g} s; the run stops there")
    say(
        f"simulated {float(tr.t[-1]):g} s of {setup.t_final:g} s in {tr.seconds:.2f} s ({tr.steps} steps); "
        "rerun at tighter tolerance moved angles by "
        f"{conv.max_angle_change:.2e} rad, controller states by {conv.max_state_change:.2e} (relative): "
        + (
            "trajectory converged"
            if conv.converged
            else "trajectory NOT converged to 1e-3 rad (each claim says whether its measurement is)"
        )
    )
    model, law = setup.model, setup.law
    run = ScenarioRun(data.get("name", name), choices, model, law, fine, fine, conv, [], None)
    run.V = lyapunov(model, law, fine, setup.set_point)
    _judge_claims(run, setup, checked.claims, tr, source, say)
    if checked.firmware is not None:
        _firmware_rate(run, setup, checked, say)
    if out is not None:
        run.files = write_outputs(run, out, setup.state_names, setup.set_point, data)
    return run


@dataclass(frozen=True)
class _ScenarioSetup:
    """What a scenario runs, read once from its checked tables."""

    model: DerivedModel
    table: FamilyTable | None  # [controller] (None: the law was given)
    law: ControllerLaw
    x0: list[float]
    c0: list[float]
    set_point: list[float]
    state_names: list[str]
    loop: ClosedLoop
    solver: SolverConfig
    t_final: float

    @property
    def coordinates(self) -> list[str]:
        return self.state_names[: self.model.n]


def _setup(
    checked: ScenarioFile,
    data: Mapping[str, Any],
    source: str,
    law: ControllerLaw | None,
    model: DerivedModel | None,
) -> _ScenarioSetup:
    try:
        if model is None:
            model = _derive(data, Path(source).parent if Path(source).is_file() else None)
        coords = [str(q) for q in model.coordinates]
        state_names = coords + [str(v) for v in model.velocities]
        x0 = _vector(model, checked.initial_state, state_names, "initial_state")
        set_point = set_point_vector(model, checked.set_point)
        table = checked.controller
        if law is None:
            if table is None:
                raise ModelError(
                    "the scenario has no [controller]", field="controller", hint="add one (docs/campaigns.md)"
                )
            law = table.build(model, set_point)
        c0 = law.initial_state(dict(getattr(table, "initial_state", None) or {}))
        swing = sup = None
        if checked.swing_up is not None:
            swing = checked.swing_up.build(model, set_point, "swing_up")
            sup = _supervisor(model, checked)
        solver = SolverConfig(**checked.solver.model_dump())
    except ModelError as err:
        raise err.with_source(source) from None
    plant = PlantFunctions(model)
    loop = ClosedLoop(plant, CompiledLaw(law, set_point), CompiledLaw(swing, set_point) if swing else None, sup)
    return _ScenarioSetup(model, table, law, x0, c0, set_point, state_names, loop, solver, checked.t_final)


def _supervisor(model: DerivedModel, checked: ScenarioFile) -> Supervisor:
    """The switch from the swing-up to the balance law (``[supervisor]``)."""
    coords = [str(q) for q in model.coordinates]
    sv = checked.supervisor
    watch = sv.watch if sv.watch is not None else coords[model.passive[0]]
    if watch not in coords:
        raise ModelError("unknown coordinate", field="supervisor.watch", value=watch, hint=", ".join(coords))
    return Supervisor(
        coords.index(watch),
        sv.upright if sv.upright is not None else 0.0,
        sv.threshold if sv.threshold is not None else 0.8,
        sv.hysteresis if sv.hysteresis is not None else 0.0,
    )


def _choices(setup: _ScenarioSetup, data: Mapping[str, Any], name: str, source: str) -> list[str]:
    """Every choice the run makes, in words (the account's first lines and the report's)."""
    law, model, coords = setup.law, setup.model, setup.coordinates
    choices = [
        f"scenario {data.get('name', name)} ({source}): {data.get('description', '')}",
        f"model {model.name}, parameter set {model.parameter_set}",
        f"initial state {dict(zip(setup.state_names, setup.x0))}; set point {dict(zip(coords, setup.set_point))}",
        f"controller: {law.description}",
        "gains: " + ", ".join(f"{k} = {v:g}" for k, v in zip(law.gain_names, law.gain_vector())),
        "initial controller state: " + (", ".join(f"{k} = {v:g}" for k, v in zip(law.state_names, setup.c0)) or "none"),
    ]
    swing, sup = setup.loop.swing, setup.loop.supervisor
    if swing is not None and sup is not None:
        choices.append(
            f"swing-up: {swing.law.description}; gains "
            + ", ".join(f"{k} = {v:g}" for k, v in zip(swing.law.gain_names, swing.law.gain_vector()))
        )
        choices.append(
            f"supervisor: balance while |{coords[sup.passive_index]} − {sup.upright:g}| ≤ {sup.threshold:g} rad, "
            f"hysteresis {sup.hysteresis:g} rad"
        )
    sampled, solver = law.velocity_estimate, setup.solver
    if sampled is not None:
        choices.append(
            f"solver: the law is sampled (it estimates its velocities or state every Ts = {sampled.Ts:g} s): "
            "zero-order hold at "
            f"that rate, plant RK4 with {ZOH_SUBSTEPS} steps per sample, t_final {setup.t_final:g} s; convergence "
            f"rerun with {ZOH_SUBSTEPS * ZOH_REFINE}"
        )
    else:
        choices.append(
            f"solver: {solver.method}, rtol {solver.rtol:g}, atol {solver.atol:g}, max step {solver.max_step:g} s, "
            f"t_final {setup.t_final:g} s; convergence rerun with tolerances / {solver.convergence_factor:g}"
        )
    return choices


def _integrate(setup: _ScenarioSetup) -> tuple[Trajectory, Trajectory, Convergence]:
    """The run and its rerun at tighter tolerance (a sampled law: at a finer plant step), and their agreement."""
    loop, x0, c0, t_final, solver = setup.loop, setup.x0, setup.c0, setup.t_final, setup.solver
    sampled = setup.law.velocity_estimate
    if sampled is not None:  # the loop the firmware runs; an adaptive solver would restart at every sample
        tr = simulate_zoh(loop, x0, c0, t_final, sampled.Ts, ZOH_SUBSTEPS)
        fine = simulate_zoh(loop, x0, c0, t_final, sampled.Ts, ZOH_SUBSTEPS * ZOH_REFINE)
    else:
        tr = simulate(loop, x0, c0, t_final, solver)
        factor = solver.convergence_factor
        fine = simulate(loop, x0, c0, t_final, replace(solver, rtol=solver.rtol / factor, atol=solver.atol / factor))
    return tr, fine, convergence_check(tr, fine, setup.model.n)


def _judge_claims(
    run: ScenarioRun,
    setup: _ScenarioSetup,
    claims: Sequence[ClaimTable],
    coarse: Trajectory,
    source: str,
    say: Callable[[str], None],
) -> None:
    """Each claim measured on the run and its rerun (converged when both agree), with why it fails."""
    fine = run.fine
    estimates = list(setup.law.adaptive_states)
    for k, claim in enumerate(claims):
        try:
            coarse_v = measure(claim, coarse, setup.state_names, estimates, True)
            v = measure(claim, fine, setup.state_names, estimates, True)
        except ModelError as err:
            raise err.under(f"claims[{k}]").with_source(source) from None
        v.converged = agree(coarse_v, v)
        if fine.diverged_at is not None:
            v.status = Status.FAIL
            v.why = f"the loop diverged: |q'| passed {DIVERGED_SPEED:g} at t = {fine.diverged_at:.4g} s"
        else:
            v.why = _explain(run, v, setup.set_point, setup.loop) if v.status is Status.FAIL else ""
        run.verdicts.append(v)
        say(
            f"[{v.status.upper()}] {v.claim}: {json.dumps(v.measured, default=float)}"
            + ("" if v.converged else " (measurement NOT converged: it moved in the tighter rerun)")
            + (f" — why: {v.why}" if v.why else "")
        )


def _firmware_rate(
    run: ScenarioRun,
    setup: _ScenarioSetup,
    checked: ScenarioFile,
    say: Callable[[str], None],
) -> None:
    """``[firmware]``: the loop sampled at the firmware's Ts (zero-order hold), its claims judged again."""
    fw, claims = checked.firmware, checked.claims
    assert fw is not None
    fw_law, table = setup.law, setup.table
    switching = fw.switching if "switching" in fw.model_fields_set else None
    if switching is not None and isinstance(table, AVSCTable) and setup.law.family is ControllerFamily.AVSC:
        options = table.options.model_copy(update={"switching": switching.value})
        fw_law = table.model_copy(update={"options": options}).build(setup.model, setup.set_point)
    loop = setup.loop
    fw_loop = ClosedLoop(loop.plant, CompiledLaw(fw_law, setup.set_point), loop.swing, loop.supervisor)
    ztr = simulate_zoh(fw_loop, setup.x0, setup.c0, setup.t_final, fw.Ts)
    names = setup.state_names
    run.firmware = {
        "Ts": fw.Ts,
        "switching": switching.value if switching is not None else "as controller",
        "diverged_at_s": ztr.diverged_at,
        "final_state": dict(zip(names, map(float, ztr.x[-1]))),
    }
    if ztr.diverged_at is not None:
        run.firmware["verdicts"] = [
            {
                "claim": c.text or c.kind.value,
                "status": Status.FAIL,
                "why": f"the sampled loop diverged at t = {ztr.diverged_at:.4g} s",
            }
            for c in claims
        ]
        say(
            f"firmware-rate run (ZOH, Ts = {fw.Ts:g} s, {run.firmware['switching']}): DIVERGED at t = "
            f"{ztr.diverged_at:.4g} s (last state {run.firmware['final_state']})"
        )
        return
    estimates = list(setup.law.adaptive_states)
    fw_verdicts = [measure(c, ztr, names, estimates, True) for c in claims]
    run.firmware["verdicts"] = [v.as_dict() for v in fw_verdicts]
    say(
        f"firmware-rate run (ZOH, Ts = {fw.Ts:g} s, {run.firmware['switching']}): "
        + "; ".join(f"{v.claim}: {v.status}" for v in fw_verdicts)
    )


def model_source(data: Mapping[str, Any], folder: Path | None = None) -> str:
    """The scenario's ``model``: a built-in name or a model file (relative names from the scenario's folder)."""
    name = data.get("model")
    if not isinstance(name, str):
        raise ModelError("scenario needs a model name or model file", field="model", value=name)
    if folder is not None and not Path(name).is_absolute() and (folder / name).is_file():
        name = str(folder / name)  # a model file named relative to the scenario file
    return name


def _derive(data: Mapping[str, Any], folder: Path | None = None) -> DerivedModel:
    from underact.derive.cache import cached_derive
    from underact.derive.lagrange import derive_model

    model, _ = cached_derive(load_model_source(model_source(data, folder)), derive_model)
    ps = data.get("parameter_set")
    return model.with_parameter_set(ps) if ps is not None else model


def write_outputs(
    run: ScenarioRun, out: Path, state_names: list[str], set_point: list[float], data: Mapping[str, Any]
) -> list[str]:
    from underact.derive.cache import write_atomic
    from underact.derive.outdir import results_folder
    from underact.derive.spec import JointType
    from underact.verify.closedloop.plots import ClaimBand, write_plots

    out = results_folder(out)
    tr = run.trajectory
    header = (
        ["t"]
        + state_names
        + (["u"] if tr.u.shape[1] == 1 else [f"u{i + 1}" for i in range(tr.u.shape[1])])
        + run.law.state_names
        + list(tr.outputs)
        + (["supervisor_mode"] if "swing_up" in data else [])  # swing-up / balance (a law may have a "mode" state)
        + (["V"] if run.V is not None else [])
    )
    rows = [header]
    for k in range(tr.t.size):
        row = [tr.t[k], *tr.x[k], *tr.u[k], *tr.c[k], *[tr.outputs[o][k] for o in tr.outputs]]
        if "swing_up" in data:
            row.append(int(tr.mode[k]))
        if run.V is not None:
            row.append(run.V[k])
        rows.append([f"{v:.10g}" if isinstance(v, float) else str(v) for v in row])
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    write_atomic(out / "trajectory.csv", buf.getvalue().encode())
    coords = [str(q) for q in run.model.coordinates]
    estimates = list(run.law.adaptive_states)
    bands: dict[str, list[ClaimBand]] = {}
    for claim, verdict in zip((checked_claim(c) for c in data.get("claims", [])), run.verdicts):
        banded = claim.kind in (ClaimKind.SETTLES, ClaimKind.CONVERGES)
        if banded and claim.coordinate in coords and claim.target is not None and claim.band is not None:
            bands.setdefault(claim.coordinate, []).append(
                ClaimBand(claim.target, claim.band, verdict.claim, verdict.status == Status.PASS)
            )
    angles = [t is JointType.REVOLUTE for t in run.model.joint_types]
    plots = write_plots(tr, out, coords, set_point, estimates, run.V, run.name, angles=angles, bands=bands)
    c = run.convergence
    verdicts: VerdictsFile = {
        "scenario": run.name,
        "choices": run.choices,
        "converged": c.converged,
        "convergence": {
            "converged": c.converged,
            "max_angle_change": c.max_angle_change,
            "max_state_change": c.max_state_change,
            "tolerance": c.tolerance,
            "reference": c.reference,
        },
        "claims": [v.as_dict() for v in run.verdicts],
        "firmware_rate": run.firmware,
    }
    write_atomic(out / "verdicts.json", json.dumps(verdicts, indent=2, default=float).encode())
    return [str(out / "trajectory.csv"), str(out / "verdicts.json")] + [str(p) for p in plots]
