"""Robustness margins (verify.campaign.margins): each uncertain quantity of a rig widened alone, its largest
range at which the design still reaches 99 %, found by bisecting campaigns of the generated C."""

from __future__ import annotations

import copy
import math

import pytest

from underact.verify.campaign.margins import (
    BISECTIONS,
    Quantity,
    QuantityKind,
    _bisect,
    _explicit,
    design_margins,
    margins_table,
    rig_quantities,
)
from underact.verify.campaign.spec import campaign_setup, campaign_setup_data


def _edge_rate(edge: float, samples: int = 100):  # type: ignore[no-untyped-def]
    """A rig whose success falls from 100 % to 90 % past ``edge``."""
    return lambda value: (samples if value <= edge else int(0.9 * samples), samples)


@pytest.mark.parametrize("edge", [0.013, 0.31, 0.74])
def test_the_bisection_brackets_the_edge_to_a_32nd_of_the_range(edge: float) -> None:
    q = Quantity(QuantityKind.PARAMETER, "m1", 0.1, 0.9)
    m = _bisect(q, _edge_rate(edge), 100)
    assert m.fails is not None and m.fails > edge
    assert m.fails - (m.holds or 0.0) <= q.limit / 2**BISECTIONS + 1e-12
    if m.holds is not None:
        assert m.holds <= edge
    assert len(m.tries) == 1 + BISECTIONS  # the widest range, then the halvings


def test_a_range_that_holds_at_its_widest_is_reported_as_at_least_that() -> None:
    q = Quantity(QuantityKind.NOISE, "theta1", 0.0, 0.05)
    m = _bisect(q, _edge_rate(1.0), 100)
    assert m.holds == 0.05 and m.fails is None and len(m.tries) == 1 and m.text().startswith("≥ 0.05")


def test_one_failure_in_a_hundred_passes_two_do_not() -> None:
    q = Quantity(QuantityKind.NOISE, "theta1", 0.0, 0.05)
    assert _bisect(q, lambda v: (99, 100), 100).fails is None
    assert _bisect(q, lambda v: (98, 100), 100).holds is None


def test_the_delay_is_searched_in_whole_samples() -> None:
    q = Quantity(QuantityKind.DELAY, "", 1.0, 10.0)
    m = _bisect(q, _edge_rate(3.0), 100)
    assert m.holds == 3.0 and m.fails == 4.0 and all(float(v).is_integer() for v, _, _ in m.tries)
    assert "3 (fails at 4)" in m.text()


def test_the_rig_s_quantities_and_their_values() -> None:
    setup = campaign_setup("acrobot-lqr-campaign", 10)
    qs = {(q.kind, q.name): q for q in rig_quantities(setup)}
    params = [name for (kind, name) in qs if kind is QuantityKind.PARAMETER]
    assert (
        set(params) == {str(p) for p in setup.plant.parameter_symbols}
        and qs[QuantityKind.PARAMETER, "m1"].rig_value == 0.1
    )
    assert qs[QuantityKind.DELAY, ""].rig_value == 1.0
    assert qs[QuantityKind.INITIAL_VELOCITY, "theta1_dot"].rig_value == 0.0
    assert {name for (kind, name) in qs if kind is QuantityKind.NOISE} == {"theta1", "theta2"}
    assert not any(kind is QuantityKind.COULOMB for kind, _ in qs)  # no torque limit: no scale for friction


def test_widening_a_quantity_changes_only_it_in_the_campaign_that_runs() -> None:
    setup = campaign_setup("furuta-asmc-campaign", 10)
    x0 = dict(zip(setup.config.state_names, setup.config.x0))
    base = _explicit(setup)
    friction = next(q for q in rig_quantities(setup) if q.kind is QuantityKind.COULOMB and q.name == "theta1")
    assert math.isclose(friction.limit, 0.1 * 0.1)  # a tenth of the 0.1 N·m limit
    for quantity, value in ((friction, 0.004), (Quantity(QuantityKind.PARAMETER, "m2", 0.1, 0.9), 0.3)):
        campaign = copy.deepcopy(base)
        quantity.applied(campaign, value, x0)
        trial = campaign_setup_data({**setup.data, "campaign": campaign}, setup.source)
        rel = dict(zip(trial.config.parameter_names, trial.config.relative))
        values = dict(zip(trial.config.parameter_names, trial.config.parameters))
        if quantity.kind is QuantityKind.COULOMB:
            assert values["friction_coulomb_theta1"] == 0.004 and rel["friction_coulomb_theta1"] == 0.0
        else:
            assert rel["m2"] == 0.3
        assert rel["I0"] == 0.1 and rel["J1"] == 0.1  # the rest of the rig as it was


@pytest.mark.slow
def test_margins_of_a_design_on_its_rig(capsys: pytest.CaptureFixture[str]) -> None:
    """The Furuta sliding-mode design (100 % on its rig) against one sample of delay more and more: it holds a
    delay of at least its rig's, and the printed table names every quantity searched."""
    from underact.verify.campaign.run import dask_client

    setup = campaign_setup("furuta-asmc-campaign", 20, t_final=7.0)
    delay = next(q for q in rig_quantities(setup) if q.kind is QuantityKind.DELAY)
    client, cluster = dask_client(None, processes=False)
    try:
        (m,) = design_margins(setup, 20, client, [delay])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    assert m.holds is not None and m.holds >= 1.0, m
    assert all(n == 20 for _, _, n in m.tries)
    assert "delay [samples]" in margins_table([m], 20)
