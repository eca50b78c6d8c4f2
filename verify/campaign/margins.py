"""How far a design holds: for each uncertain quantity of a rig, the largest range at which it still reaches its
target success rate (``underact campaign … --margins``).

One quantity at a time is widened, the others kept at the rig's values, and campaigns of the generated C
bisect its range on seeds of their own (disjoint from the rig's seed and from ``underact tune``'s). The
quantities (:class:`Quantity`) are every plant parameter with a non-zero value (its relative ± range), the
Coulomb friction of every joint (up to a tenth of the torque limit), the measurement noise of every coordinate,
the half-width of every initial velocity range, and the loop's delay in samples. A quantity whose widest range
still holds is reported as "at least" that range; one that fails even at the smallest range tried, as none.
Success is assumed to fall as a range widens (a bisection finds one edge, not every one).
"""

from __future__ import annotations

import copy
import enum
import math
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from underact.verify.campaign.run import run_campaign, wilson
from underact.verify.campaign.spec import CampaignSetup, campaign_setup_data

if TYPE_CHECKING:
    from distributed import Client

TARGET = 0.99  # the success rate a range must keep
BISECTIONS = 5  # halvings of a quantity's range after its widest value fails: 1/32 of the range
SEED_OFFSET = 3000  # margins run on the rig's seed + this + 100 × the quantity's index (tune uses 1000, 2000)
NOISE_LIMIT = 0.05  # [rad or m] the largest measurement noise tried
VELOCITY_LIMIT = 2.0  # [rad/s or m/s] the largest initial-velocity half-width tried
DELAY_LIMIT = 10  # [samples] the largest delay tried
RELATIVE_LIMIT = 0.9  # the largest relative ± of a parameter tried (the schema's bound is < 1)
FRICTION_FRACTION = 0.1  # the largest Coulomb friction tried, as a fraction of the torque limit


class QuantityKind(enum.Enum):
    """What a range widens: a parameter's relative ±, a joint's Coulomb friction [N·m or N], a coordinate's
    measurement noise [rad or m], an initial velocity's half-width [rad/s or m/s], the loop's delay [samples]."""

    PARAMETER = "parameter"
    COULOMB = "coulomb friction"
    NOISE = "sensor noise"
    INITIAL_VELOCITY = "initial velocity"
    DELAY = "delay"


@dataclass(frozen=True)
class Quantity:
    """One uncertain quantity: its kind, the name it applies to (parameter, joint, coordinate, velocity; "" for
    the delay), its value in the rig and the largest value searched."""

    kind: QuantityKind
    name: str
    rig_value: float
    limit: float

    @property
    def integer(self) -> bool:
        return self.kind is QuantityKind.DELAY

    @property
    def label(self) -> str:
        unit = {
            QuantityKind.PARAMETER: "±",
            QuantityKind.COULOMB: "N·m",
            QuantityKind.NOISE: "std",
            QuantityKind.INITIAL_VELOCITY: "±",
            QuantityKind.DELAY: "samples",
        }[self.kind]
        return f"{self.kind.value} {self.name} [{unit}]".replace("  ", " ")

    def applied(self, campaign: dict[str, Any], value: float, x0: Mapping[str, float]) -> None:
        """Set this quantity to ``value`` in a ``[campaign]`` table (changed in place)."""
        if self.kind is QuantityKind.PARAMETER:
            campaign.setdefault("parameters", {})[self.name] = value
        elif self.kind is QuantityKind.COULOMB:
            friction = campaign.setdefault("plant", {}).setdefault("friction", {})
            friction.setdefault(self.name, {})["coulomb"] = value
        elif self.kind is QuantityKind.NOISE:
            campaign.setdefault("sensor", {}).setdefault("noise_std", {})[self.name] = value
        elif self.kind is QuantityKind.INITIAL_VELOCITY:
            campaign.setdefault("initial_state", {})[self.name] = [x0[self.name] - value, x0[self.name] + value]
        else:
            campaign["delay_steps"] = int(value)


@dataclass(frozen=True)
class Margin:
    """A quantity's largest passing range: ``holds`` the largest value tried at which the success rate reached
    TARGET (None: not even the smallest), ``fails`` the smallest value tried at which it did not (None: the
    widest range held); ``tries`` (value, successes, samples) of every campaign run for it."""

    quantity: Quantity
    holds: float | None
    fails: float | None
    tries: tuple[tuple[float, int, int], ...]

    def text(self) -> str:
        q = self.quantity
        fmt = (lambda v: f"{int(v)}") if q.integer else (lambda v: f"{v:.3g}")
        if self.fails is None:
            return f"≥ {fmt(q.limit)} (the widest tried)"
        if self.holds is None:
            return f"< {fmt(self.fails)} (fails at the smallest tried)"
        return f"{fmt(self.holds)} (fails at {fmt(self.fails)})"

    def as_dict(self) -> dict[str, Any]:
        return {
            "quantity": self.quantity.label,
            "kind": self.quantity.kind.value,
            "name": self.quantity.name,
            "rig_value": self.quantity.rig_value,
            "limit": self.quantity.limit,
            "holds": self.holds,
            "fails": self.fails,
            "tries": [{"value": v, "successes": s, "samples": n} for v, s, n in self.tries],
        }


def rig_quantities(setup: CampaignSetup) -> list[Quantity]:
    """Every uncertain quantity of the setup's rig (module docstring), with its rig value and search limit."""
    config, table = setup.config, setup.table
    out = [
        Quantity(QuantityKind.PARAMETER, name, rel, RELATIVE_LIMIT)
        for name, value, rel in zip(config.parameter_names, config.parameters, config.relative)
        if value != 0
    ]
    u_scale = config.u_limit if config.u_limit > 0 else None  # the limit in force: the rig's, else the law's
    if u_scale is not None:
        for q in setup.model.coordinates:
            own = table.plant.friction.get(str(q))
            out.append(Quantity(QuantityKind.COULOMB, str(q), own.coulomb if own else 0.0, FRICTION_FRACTION * u_scale))
    coords = [str(q) for q in setup.model.coordinates]
    out += [Quantity(QuantityKind.NOISE, c, table.sensor.noise_std.get(c, 0.0), NOISE_LIMIT) for c in coords]
    for v, x0 in zip(config.state_names[config.n :], config.x0[config.n :]):
        low, high = table.initial_state.get(v, (x0, x0))
        out.append(Quantity(QuantityKind.INITIAL_VELOCITY, v, (high - low) / 2, VELOCITY_LIMIT))
    out.append(Quantity(QuantityKind.DELAY, "", float(table.delay_steps), float(DELAY_LIMIT)))
    return out


def design_margins(
    setup: CampaignSetup,
    samples: int,
    client: Client,
    quantities: list[Quantity] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Margin]:
    """Each quantity's margin (:class:`Margin`) for the setup's law on its rig, ``samples`` per campaign.

    progress: hears the label of each campaign before it runs."""
    given = setup.law if setup.data.get("controller") is None else None
    x0 = dict(zip(setup.config.state_names, setup.config.x0))
    base_campaign = _explicit(setup)
    margins = []
    for k, quantity in enumerate(quantities if quantities is not None else rig_quantities(setup)):
        seed = setup.table.seed + SEED_OFFSET + 100 * k

        def rate(value: float, quantity: Quantity = quantity, seed: int = seed) -> tuple[int, int]:
            campaign = copy.deepcopy(base_campaign)
            quantity.applied(campaign, value, x0)
            campaign.update(samples=samples, seed=seed)
            data = {**setup.data, "campaign": campaign}
            if progress is not None:
                progress(f"{quantity.label} = {value:.4g}")
            trial = campaign_setup_data(data, setup.source, law=given)
            result = run_campaign(trial, client=client, progress=False)
            return result.successes, len(result.outcomes)

        margins.append(_bisect(quantity, rate, samples))
    return margins


def _bisect(quantity: Quantity, rate: Callable[[float], tuple[int, int]], samples: int) -> Margin:
    tries: list[tuple[float, int, int]] = []

    def passes(value: float) -> bool:
        s, n = rate(value)
        tries.append((value, s, n))
        return n > 0 and s >= math.ceil(TARGET * n - 1e-9)

    if passes(quantity.limit):
        return Margin(quantity, quantity.limit, None, tuple(tries))
    low, high = 0.0, quantity.limit
    holds: float | None = None
    for _ in range(BISECTIONS):
        mid = (low + high) / 2
        if quantity.integer:
            mid = float(math.floor(mid))
            if mid in (low, high) and holds is not None:
                break
        if passes(mid):
            holds, low = mid, mid
        else:
            high = mid
        if quantity.integer and high - low <= 1:
            break
    return Margin(quantity, holds, high, tuple(tries))


def _explicit(setup: CampaignSetup) -> dict[str, Any]:
    """The setup's ``[campaign]`` table with ``"*"`` parameter ranges written out per parameter (so that one
    can be widened alone)."""
    table = setup.data["campaign"]
    campaign: dict[str, Any] = copy.deepcopy(dict(table)) if isinstance(table, Mapping) else {}
    campaign["parameters"] = {
        name: rel for name, rel in zip(setup.config.parameter_names, setup.config.relative) if rel > 0
    }
    return campaign


def margins_table(margins: list[Margin], samples: int) -> str:
    """The margins as printed lines: quantity, rig value, largest range reaching TARGET."""
    low, _ = wilson(math.ceil(TARGET * samples), samples)
    lines = [
        f"robustness margins: each quantity widened alone, the others at the rig's values; {samples} samples per "
        f"campaign on fresh seeds, passing at ≥ {TARGET:.0%} ({math.ceil(TARGET * samples)}/{samples}: 95 % "
        f"Wilson lower bound {low:.1%})",
        f"{'quantity':42} {'rig':>10}  largest range at ≥ {TARGET:.0%}",
    ]
    for m in margins:
        q = m.quantity
        rig = f"{int(q.rig_value)}" if q.integer else f"{q.rig_value:.3g}"
        lines.append(f"{q.label:42} {rig:>10}  {m.text()}")
    return "\n".join(lines)


def margins_data(margins: list[Margin], samples: int) -> dict[str, Any]:
    """The margins as campaign.json carries them (and the report renders): method, target, per quantity."""
    return {
        "method": margins_table(margins, samples).splitlines()[0],
        "target": TARGET,
        "samples": samples,
        "quantities": [{**m.as_dict(), "text": m.text()} for m in margins],
    }


def robustness(
    setup: CampaignSetup, samples: int, rig_rate: float, scheduler: str | None = None, client: Client | None = None
) -> dict[str, Any]:
    """The robustness margins of the setup's design: :func:`margins_data` plus the printed table under
    ``"table"``, a progress bar on a terminal; none when the design misses :data:`TARGET` on the rig itself
    (``rig_rate``: every quantity is widened beyond the rig's values). ``client``: a Dask client to use (else
    one on ``scheduler`` or a LocalCluster, closed after)."""
    import sys

    from tqdm import tqdm

    from underact.verify.campaign.run import campaign_client

    if rig_rate < TARGET:
        text = (
            f"robustness margins: not computed — the design reaches {rig_rate:.1%} on the rig itself, below "
            f"{TARGET:.0%}, and each margin widens one quantity beyond the rig's values"
        )
        return {"method": text, "target": TARGET, "samples": samples, "quantities": [], "table": text}
    quantities = rig_quantities(setup)
    clients = ExitStack()
    client = client if client is not None else clients.enter_context(campaign_client(scheduler))
    bar = tqdm(
        total=len(quantities) * (BISECTIONS + 1), desc="margins", unit="campaign", disable=not sys.stderr.isatty()
    )
    try:

        def step(label: str) -> None:
            bar.set_postfix_str(label[:40])
            bar.update(1)

        found = design_margins(setup, samples, client, quantities, progress=step)
    finally:
        bar.close()
        clients.close()
    return {**margins_data(found, samples), "table": margins_table(found, samples)}
