"""What a campaign runs: the scenario's controller against perturbed plants, sensors and timing.

:func:`campaign_setup` reads a scenario with a ``[campaign]`` table (schema:
:class:`~underact.verify.closedloop.schema.CampaignTable`) and derives what every sample
shares. :class:`LoopConfig` is that in plain numbers (what a Dask worker receives; no
sympy), and :func:`draw` makes sample k's perturbation from ``(seed, k)`` alone, so that a
sample is the same on any worker, in any order, on any cluster.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from underact.derive.controllers.law import ControllerFamily, ControllerLaw
from underact.derive.errors import ModelError
from underact.derive.model import DerivedModel, require_closed_form
from underact.derive.spec import JointType
from underact.verify.closedloop.schema import CampaignTable, ScenarioFile, validate_scenario

EMITTABLE = (
    ControllerFamily.LQR,
    ControllerFamily.DLQR,
    ControllerFamily.HYBRID,
    ControllerFamily.ASMC,
    ControllerFamily.AVSC,
)  # the families the generated C holds a step for


@dataclass(frozen=True)
class LoopConfig:
    """One campaign's sampled loop in numbers. Shapes: n coordinates, m inputs, 2n states.

    parameters: nominal values in the model's order; relative: their ± range (fraction);
    x0: nominal initial state (2n); x0_low/x0_high: its per-entry range (equal where not drawn);
    noise_std: (2n) on q and on the velocity estimate [rad, m, rad/s, m/s]; quantization: (n)
    [rad or m]; filter_a: exp(−2π f Ts) (use_filter False: true velocities + noise); Ts [s];
    steps = round(t_final / Ts); u_max [N·m or N] (0: the controller's own limit); u_limit: the limit in force
    (u_max, else the controller's, else 0: none), for judging saturation;
    band: (n) success band per coordinate (inf: not judged); wrap: (n) whether the error is an
    angle (wrapped to (−π, π]); target: (n) set point; within, hold [s]. plant_parameters: how many of the
    parameters are the plant's (the rest: the motor's R, kt); motor: (R, kt, gear, V_max) nominal, () for none;
    actuated: (m) indices of the actuated coordinates.
    """

    name: str
    seed: int
    parameter_names: tuple[str, ...]
    parameters: tuple[float, ...]
    relative: tuple[float, ...]
    x0: tuple[float, ...]
    x0_low: tuple[float, ...]
    x0_high: tuple[float, ...]
    noise_std: tuple[float, ...]
    quantization: tuple[float, ...]
    use_filter: bool
    filter_a: float
    Ts: float
    substeps: int
    steps: int
    delay: int
    u_max: float
    u_limit: float
    n: int
    m: int
    state_names: tuple[str, ...]
    target: tuple[float, ...]
    band: tuple[float, ...]
    wrap: tuple[bool, ...]
    within: float
    hold: float
    plant_parameters: int = 0
    motor: tuple[float, ...] = ()
    actuated: tuple[int, ...] = ()


@dataclass(frozen=True)
class CampaignSetup:
    """A scenario's campaign: the nominal model and controller (the design), the rig's model (plant: the
    model plus the joint friction of ``[campaign.plant]``), and the loop's numbers."""

    name: str
    source: str
    model: DerivedModel
    law: ControllerLaw
    set_point: list[float]
    table: CampaignTable
    config: LoopConfig
    data: dict[str, object] = field(default_factory=dict)
    plant: DerivedModel | None = None

    @property
    def rig(self) -> DerivedModel:
        return self.plant or self.model


@dataclass(frozen=True)
class SampleDraw:
    """Sample k: the plant's parameters, the initial state (2n) and the sensor noise (steps, 2n)."""

    index: int
    parameters: np.ndarray
    x0: np.ndarray
    noise: np.ndarray


def draw(config: LoopConfig, index: int) -> SampleDraw:
    """Sample ``index`` of the campaign, from ``(seed, index)`` alone (numpy's SeedSequence)."""
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, index]))
    nominal = np.asarray(config.parameters)
    rel = np.asarray(config.relative)
    parameters = nominal * (1 + rel * rng.uniform(-1.0, 1.0, nominal.size))
    low, high = np.asarray(config.x0_low), np.asarray(config.x0_high)
    x0 = low + (high - low) * rng.uniform(0.0, 1.0, low.size)
    noise = rng.standard_normal((config.steps, 2 * config.n)) * np.asarray(config.noise_std)
    return SampleDraw(index, parameters, x0, noise)


def _names_known(table: Mapping[str, object], known: list[str], what: str, source: str, wildcard: bool = False) -> None:
    for name in table:
        if name not in known and not (wildcard and name == "*"):
            raise ModelError(
                f"names no {what}",
                field=f"campaign.{what}.{name}" if what != "parameter" else f"campaign.parameters.{name}",
                source=source,
                hint=f"known: {', '.join(known)}" + (' or "*" for all' if wildcard else ""),
            )


def campaign_setup(scenario: str, samples: int | None = None, t_final: float | None = None) -> CampaignSetup:
    """The campaign of ``scenario`` (a built-in name or a TOML file with a ``[campaign]`` table); ``samples`` and
    ``t_final`` [s] override the file's."""
    from underact.verify.closedloop.scenario import load_scenario

    data, source = load_scenario(scenario)
    return campaign_setup_data(data, source, samples, t_final)


def campaign_setup_data(
    data: Mapping[str, Any],
    source: str,
    samples: int | None = None,
    t_final: float | None = None,
    seed: int | None = None,
    law: ControllerLaw | None = None,
) -> CampaignSetup:
    """The campaign of a scenario's parsed ``data`` (``source``: its file or built-in name, for messages and
    relative model paths); ``samples``, ``t_final`` [s] and ``seed`` override the data's. law: run this law
    instead of the scenario's ``[controller]``, on its own model (whose parameters the campaign perturbs; the
    scenario's ``model`` may be left out and its ``parameter_set`` is not used), to the scenario's set point
    (default: the law's)."""
    from underact.derive.models import load as load_model_source
    from underact.verify.campaign.plant import MOTOR_PARAMETERS, plant_model
    from underact.verify.closedloop.scenario import model_source

    data = dict(data) if t_final is None else {**data, "t_final": t_final}
    checked = validate_scenario(data, source)
    if checked.campaign is None:
        raise ModelError(
            "scenario has no [campaign] table",
            source=source,
            hint="add [campaign] with samples, parameters, initial_state, sensor and success (docs/campaigns.md)",
        )
    if checked.controller is None and law is None:
        raise ModelError(
            "a campaign needs the controller it judges",
            field="controller",
            source=source,
            hint="add a [controller] table to the scenario, or give the law: ua.campaign(rig, law=…)",
        )
    if checked.swing_up is not None:
        raise ModelError(
            "a campaign runs one generated controller ([controller]); swing-up with a supervisor is not in the "
            "generated C yet",
            field="controller",
            source=source,
        )
    overrides = {k: v for k, v in (("samples", samples), ("seed", seed)) if v is not None}
    table = checked.campaign.model_copy(update=overrides)
    folder = Path(source).parent if Path(source).is_file() else None
    given_law = law is not None
    model, law, x0, set_point = _campaign_law(checked, data, source, folder, law)
    try:
        spec = _law_spec(law, source) if given_law else load_model_source(model_source(data, folder))
        plant = plant_model(model, spec, table.plant, source)
    except ModelError as err:
        raise err.with_source(source) from None
    motor = table.plant.motor
    pnames = [str(s) for s in plant.parameter_symbols] + (list(MOTOR_PARAMETERS) if motor else [])
    coords = [str(q) for q in model.coordinates]
    names = coords + [str(v) for v in model.velocities]
    _names_known(table.parameters, pnames, "parameter", source, wildcard=True)
    _names_known(table.initial_state, names, "initial_state", source)
    _names_known(table.sensor.quantization, coords, "sensor.quantization", source)
    _names_known(table.sensor.noise_std, names, "sensor.noise_std", source)
    _names_known(table.success.band, coords, "success.band", source)
    values = {str(k): v for k, v in plant.parameter_values().items()}
    if motor:
        values.update({"motor_resistance": motor.resistance, "motor_torque_constant": motor.torque_constant})
    name = checked.name or Path(source).stem
    plant_parameters = len(plant.parameter_symbols)
    config = _loop_config(name, table, model, law, (pnames, values, plant_parameters), x0, set_point, checked.t_final)
    return CampaignSetup(config.name, source, model, law, set_point, table, config, dict(data), plant)


def _law_spec(law: ControllerLaw, source: str) -> Any:
    """The spec of the given law's model (the plant the campaign perturbs), loaded again from its origin."""
    from underact.derive.models import load as load_spec

    origin = law.model.origin
    if origin is None:
        raise ModelError(
            f"law {law.name}'s model was built in code: the campaign's plant is built from the model's source",
            source=source,
            field="law",
            hint="load the model with ua.load(NAME or FILE), then build the law on it",
        )
    return load_spec(origin.source, origin.links, origin.passive, dict(origin.lock) or None)


def _campaign_law(
    checked: ScenarioFile,
    data: Mapping[str, Any],
    source: str,
    folder: Path | None,
    law: ControllerLaw | None,
) -> tuple[DerivedModel, ControllerLaw, list[float], list[float]]:
    """The model, the law (the given one, or the scenario's [controller] built), x0 and the set point."""
    from underact.verify.closedloop.scenario import _derive, _vector, build_controller, set_point_vector

    try:
        model = _derive(data, folder) if law is None else require_closed_form(law.model, "a campaign")
        names = [str(q) for q in model.coordinates] + [str(v) for v in model.velocities]
        if law is None or "set_point" in checked.model_fields_set:
            set_point = set_point_vector(model, checked.set_point)
        else:
            set_point = [float(v) for v in law.reference]
        if law is not None and not checked.initial_state:  # a rig for a given law: start at its set point, at rest
            x0 = [*set_point, *([0.0] * model.n)]
        else:
            x0 = _vector(model, checked.initial_state, names, "initial_state")
        if law is None:
            assert checked.controller is not None  # refused before otherwise
            law = build_controller(model, checked.controller, set_point)
    except ModelError as err:
        raise err.with_source(source) from None
    if law.family not in EMITTABLE:
        raise ModelError(
            f"a campaign runs the generated C, which holds {', '.join(f.value for f in EMITTABLE)} laws",
            field="controller.type",
            value=law.family.value,
            source=source,
        )
    return model, law, x0, set_point


def _loop_config(
    name: str,
    table: CampaignTable,
    model: DerivedModel,
    law: ControllerLaw,
    parameters: tuple[list[str], Mapping[str, float], int],
    x0: list[float],
    set_point: list[float],
    t_final: float,
) -> LoopConfig:
    """What every sample's loop shares: the nominal parameters and their boxes, the sensor, timing, success rule.

    parameters: the perturbed parameters' names, their nominal values, and how many of them are the plant's
    (the motor's follow)."""
    pnames, values, plant_parameters = parameters
    coords = [str(q) for q in model.coordinates]
    names = coords + [str(v) for v in model.velocities]
    motor = table.plant.motor
    Ts = 1.0 / table.sample_rate_hz
    f = table.sensor.velocity_filter_hz
    low = [table.initial_state[s][0] if s in table.initial_state else v for s, v in zip(names, x0)]
    high = [table.initial_state[s][1] if s in table.initial_state else v for s, v in zip(names, x0)]
    return LoopConfig(
        name=name,
        seed=table.seed,
        parameter_names=tuple(pnames),
        parameters=tuple(float(values[s]) for s in pnames),
        relative=tuple(float(table.parameters.get(p, table.parameters.get("*", 0.0))) for p in pnames),
        x0=tuple(x0),
        x0_low=tuple(low),
        x0_high=tuple(high),
        noise_std=tuple(float(table.sensor.noise_std.get(s, 0.0)) for s in names),
        quantization=tuple(float(table.sensor.quantization.get(q, 0.0)) for q in coords),
        use_filter=f > 0,
        filter_a=math.exp(-2 * math.pi * f * Ts) if f > 0 else 0.0,
        Ts=Ts,
        substeps=table.substeps,
        steps=round(t_final / Ts),
        delay=table.delay_steps,
        u_max=float(table.u_max or 0.0),
        u_limit=float(table.u_max or law.u_max or 0.0),
        n=model.n,
        m=model.m,
        state_names=tuple(names),
        target=tuple(set_point),
        band=tuple(float(table.success.band.get(q, math.inf)) for q in coords),
        wrap=tuple(table.success.wrap and t is JointType.REVOLUTE for t in model.joint_types),
        within=table.success.within,
        hold=table.success.hold,
        plant_parameters=plant_parameters,
        motor=(motor.resistance, motor.torque_constant, motor.gear, motor.voltage_max) if motor else (),
        actuated=tuple(model.actuated),
    )


def perturbed_model(model: DerivedModel, config: LoopConfig, sample: SampleDraw) -> DerivedModel:
    """The plant of ``sample``: ``model`` with the sample's parameter values as its active set."""
    count = config.plant_parameters or len(config.parameter_names)
    values = dict(zip(config.parameter_names[:count], map(float, sample.parameters[:count])))
    return replace(
        model, parameter_sets={**model.parameter_sets, "campaign-sample": values}, active_set="campaign-sample"
    )
