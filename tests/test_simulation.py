"""Closed-loop simulation: energy pumping, the boundary layer, the convergence check, reproducibility."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import TypeAdapter

from helpers import ROOT, derived
from underact.derive.controllers import AVSCOptions, Switching, designed_avsc
from underact.derive.controllers.swingup import energy_swingup, passive_energy
from underact.derive.iosys import model_iosys
from underact.derive.numeric import PlantFunctions, linearization
from underact.verify.closedloop.simulate import (
    ClosedLoop,
    CompiledLaw,
    SolverConfig,
    convergence_check,
    simulate,
    simulate_zoh,
)
from underact.verify.outputs import VerdictsFile


def _pendubot_loop(eps: float = 0.01):  # type: ignore[no-untyped-def]
    model = derived("pendubot")
    law = designed_avsc(model, AVSCOptions(switching=Switching.SAT, epsilon=eps))
    return model, law, ClosedLoop(PlantFunctions(model), CompiledLaw(law, [math.pi / 4, 0.0]))


@pytest.mark.slow
def test_energy_swingup_raises_pendulum_energy_toward_upright() -> None:
    model = derived("furuta")
    up = {"theta1": 0.0, "theta2": 0.0}
    law = energy_swingup(model, up, k_energy=5.0, u_max=0.03)
    loop = ClosedLoop(PlantFunctions(model), CompiledLaw(law, [0.0, 0.0]))
    tr = simulate(loop, [0.0, math.pi - 0.05, 0.0, 0.0], [], 8.0, SolverConfig(rtol=1e-8, atol=1e-10, max_step=0.005))
    import sympy as sp

    E = sp.lambdify(
        list(model.coordinates) + list(model.velocities), passive_energy(model, up).xreplace(model.parameter_values())
    )
    e = np.array([E(*x) for x in tr.x])
    assert e[0] < -0.03  # hanging: 2 m g l below upright
    assert e[-1] > 0.1 * e[0]  # at least 90 % of the deficit removed
    assert np.max(e) < 0.2 * abs(e[0])  # and no large overshoot above the upright energy


def test_boundary_layer_s1_enters_and_stays() -> None:
    eps = 0.01
    _, law, loop = _pendubot_loop(eps)
    tr = simulate(loop, [0, 0, 0, 0], law.initial_state({"z": 1.0}), 10.0, SolverConfig(rtol=1e-8, atol=1e-10))
    s1 = np.abs(tr.outputs["s1_1"])
    inside = s1 <= eps
    first = int(np.argmax(inside))
    assert inside.any() and tr.t[first] < 5.0
    assert np.all(s1[first:] <= eps * (1 + 1e-6))


@pytest.mark.slow
def test_convergence_check_detects_coarse_run() -> None:
    model, law, loop = _pendubot_loop()
    c0 = law.initial_state({"z": 1.0})
    coarse = simulate(loop, [0, 0, 0, 0], c0, 5.0, SolverConfig(method="RK23", rtol=1e-1, atol=1e-1, max_step=1.0))
    fine = simulate(loop, [0, 0, 0, 0], c0, 5.0, SolverConfig(rtol=1e-9, atol=1e-11))
    finer = simulate(loop, [0, 0, 0, 0], c0, 5.0, SolverConfig(rtol=1e-11, atol=1e-13))
    assert not convergence_check(coarse, fine, model.n).converged
    good = convergence_check(fine, finer, model.n)
    assert good.converged and good.max_angle_change < 1e-6


@pytest.mark.slow
def test_zoh_approaches_continuous_time_as_ts_shrinks() -> None:
    """A smooth loop (LQR on the upright vertical Pendubot): the sampled loop's error is O(Ts).

    (The AVSC's boundary layer is far stiffer — its gain inside the layer is ~(k5‖s2‖ + …)/ε
    on an inertia of 1e-3 kg·m² — so its sampled loop is a different system even at 10 kHz.)
    """
    from underact.derive.controllers.lqr import lqr

    model = derived("pendubot-vertical")
    law = lqr(model, [math.pi / 2, 0.0])
    loop = ClosedLoop(PlantFunctions(model), CompiledLaw(law, [math.pi / 2, 0.0]))
    x0 = [math.pi / 2 + 0.05, -0.05, 0.0, 0.0]
    ref = simulate(loop, x0, [], 1.0, SolverConfig(rtol=1e-11, atol=1e-13))
    errs = []
    for Ts in (2e-3, 1e-3, 5e-4):
        z = simulate_zoh(loop, x0, [], 1.0, Ts=Ts)
        assert z.diverged_at is None
        errs.append(float(np.max(np.abs(z.x[-1] - ref.x[-1]))))
    assert 1.6 < errs[0] / errs[1] < 2.5 and 1.6 < errs[1] / errs[2] < 2.5, errs  # first order in Ts (ZOH)


@pytest.mark.slow
def test_scenario_rerun_reproduces_trajectory(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from underact.verify.closedloop.scenario import run_scenario

    a = run_scenario("paper-pendubot", tmp_path / "a", say=lambda s: None)
    b = run_scenario("paper-pendubot", tmp_path / "b", say=lambda s: None)
    assert np.array_equal(a.trajectory.x, b.trajectory.x)
    assert (tmp_path / "a" / "trajectory.csv").read_bytes() == (tmp_path / "b" / "trajectory.csv").read_bytes()


def test_iosys_works_with_python_control_tools() -> None:
    import control

    model = derived("pendubot-vertical")
    sys = model_iosys(model)
    assert sys.nstates == 4 and sys.ninputs == 1
    xeq, _ueq = control.find_eqpt(sys, [1.5, 0.1, 0, 0], [0.0])
    # with u = 0 both rows must balance: θ1 + θ2 = π/2 (g2 = 0) and cos θ1 = 0 (g1 = 0)
    assert abs(xeq[0] - math.pi / 2) < 1e-6 and abs(xeq[1]) < 1e-6
    A, B, _ = linearization(model, [math.pi / 2, 0.0])
    lin = control.linearize(sys, [math.pi / 2, 0, 0, 0], [0.0])
    assert np.allclose(lin.A, A, atol=1e-6) and np.allclose(lin.B, B, atol=1e-8)
    resp = control.input_output_response(sys, np.linspace(0, 0.5, 51), 0.0, [math.pi / 2 - 0.01, 0, 0, 0])
    assert resp.states.shape == (4, 51) and resp.states[0, -1] < math.pi / 2 - 0.01  # falls


@pytest.mark.slow
def test_cli_simulate_writes_outputs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from helpers import run

    r = run("simulate", "paper-pendubot", "--out", str(tmp_path / "out"), cache=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "theta1", "theta2", "theta1_dot", "theta2_dot", "u"]
    assert len(set(header)) == len(header), header  # one column per name
    for name in ("delta1_hat", "sigma3_hat", "z", "xi", "V"):
        assert name in header
    verdicts = json.loads((out / "verdicts.json").read_text())
    TypeAdapter(VerdictsFile).validate_python(verdicts)  # the documented format (docs/reference/files.md)
    assert len(verdicts["claims"]) == 4 and all(c["status"] in ("pass", "fail") for c in verdicts["claims"])
    for png in ("angle_theta1.png", "angle_theta2.png", "estimates.png", "xi.png", "input.png", "lyapunov.png"):
        assert (out / png).stat().st_size > 1000
    assert "k5 = 1" in r.stdout and "z = 1" in r.stdout  # the open choices are printed


GENERAL_AVSC = """
name = "acrobot-avsc"
model = "acrobot"
t_final = 0.5
initial_state = { theta1 = 3.0, theta2 = 0.1, theta1_dot = 0.0, theta2_dot = 0.0 }
set_point = { theta1 = 3.141592653589793, theta2 = 0.0 }
[controller]
type = "avsc"
gains = { k1 = 2.0, k2 = 2.0, k3 = 1.0 }
options = { switching = "sat", epsilon = 0.1 }
[solver]
rtol = 1e-6
atol = 1e-8
"""


def test_scenarios_run_the_general_avsc_on_any_model(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from underact.verify.closedloop.scenario import run_scenario

    path = tmp_path / "s.toml"
    path.write_text(GENERAL_AVSC)
    run = run_scenario(str(path), None, say=lambda s: None)
    assert run.law.family.value == "avsc" and run.law.settings.basis.value == "general"  # type: ignore[union-attr]
    assert run.law.gains["k1"] == 2.0 and np.all(np.isfinite(run.trajectory.x))


def _as_lqr(text: str) -> str:
    """GENERAL_AVSC's scenario with the model's LQR instead of the AVSC (a campaign runs an emittable law)."""
    avsc = 'type = "avsc"\ngains = { k1 = 2.0, k2 = 2.0, k3 = 1.0 }\noptions = { switching = "sat", epsilon = 0.1 }\n'
    assert text.count(avsc) == 1
    return text.replace(avsc, 'type = "lqr"\n')


def test_a_scenario_names_one_of_its_models_set_points(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """``set_point = "upright"`` is the model's [set_points.upright], in simulate and in a campaign; an unknown name
    is refused naming the field, the value and the model's names; a newcomer's file's own names work too."""
    from underact.derive.errors import ModelError
    from underact.verify.campaign.spec import campaign_setup
    from underact.verify.closedloop.scenario import run_scenario

    table = "set_point = { theta1 = 3.141592653589793, theta2 = 0.0 }"
    assert GENERAL_AVSC.count(table) == 1
    named = GENERAL_AVSC.replace(table, 'set_point = "upright"')
    by_table, by_name = tmp_path / "table.toml", tmp_path / "name.toml"
    by_table.write_text(GENERAL_AVSC)
    by_name.write_text(named)
    a, b = (run_scenario(str(p), None, say=lambda s: None) for p in (by_table, by_name))
    assert a.law.reference == b.law.reference == (math.pi, 0.0)
    np.testing.assert_array_equal(a.trajectory.x, b.trajectory.x)
    campaign = _as_lqr(named) + "[campaign]\nsamples = 4\nsuccess = { band = { theta2 = 0.1 }, within = 0.5 }\n"
    (tmp_path / "campaign.toml").write_text(campaign)
    setup = campaign_setup(str(tmp_path / "campaign.toml"))
    assert setup.set_point == [math.pi, 0.0] and setup.config.target == (math.pi, 0.0)
    by_name.write_text(GENERAL_AVSC.replace(table, 'set_point = "uprite"'))
    with pytest.raises(ModelError, match=r"set_point = 'uprite': unknown set point of model acrobot") as err:
        run_scenario(str(by_name), None, say=lambda s: None)
    assert "upright, hanging" in str(err.value) and str(by_name) in str(err.value)
    start = "initial_state = { theta1 = 3.0, theta2 = 0.1, theta1_dot = 0.0, theta2_dot = 0.0 }"
    user = (
        _as_lqr(GENERAL_AVSC)
        .replace('model = "acrobot"', f'model = "{ROOT / "tests/data/corpus/three_link.toml"}"')
        .replace(table, 'set_point = "bent"')
        .replace(start, "initial_state = { q1 = 1.2, q2 = 0.37, q3 = 0.0, q1_dot = 0.0, q2_dot = 0.0, q3_dot = 0.0 }")
    )
    (tmp_path / "user.toml").write_text(user)
    run = run_scenario(str(tmp_path / "user.toml"), None, say=lambda s: None)
    assert run.law.reference == (1.2, 0.3707963267948966, 0.0)  # the file's [set_points.bent]


@pytest.mark.parametrize(
    "change, match",
    [
        (("[solver]", "[solver]\nrtoll = 1e-6"), "solver.rtoll: unknown key"),
        (('type = "avsc"', 'type = "avsc"\nq_weight = [1]'), "controller.q_weight: unknown key"),
        (("t_final = 0.5", "t_finale = 0.5"), "t_finale: unknown key"),
        (('type = "avsc"', 'type = "avsc2"'), "controller.type = 'avsc2': Input should be 'avsc', 'lqr'"),
    ],
)
def test_scenario_files_reject_misspelled_keys(change, match, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from underact.derive.errors import ModelError
    from underact.verify.closedloop.scenario import run_scenario

    path = tmp_path / "s.toml"
    path.write_text(GENERAL_AVSC.replace(*change, 1))
    with pytest.raises(ModelError, match=match) as err:
        run_scenario(str(path), None, say=lambda s: None)
    assert str(path) in str(err.value)


@pytest.mark.slow
def test_coulomb_friction_sticks_and_slips_and_the_run_converges() -> None:
    """arm3's yaw joint has Coulomb friction 0.01 N·m: the run finishes (stick/slip located as events), the joint
    is exactly at rest while the friction it needs is within ±c, and moves only when that is exceeded."""
    from underact.verify.closedloop.scenario import run_scenario

    run = run_scenario(str(ROOT / "tests" / "data" / "robots" / "arm3-lqr.toml"), say=lambda _s: None)
    assert run.convergence.converged, run.convergence
    tr, model = run.fine, run.model
    plant = PlantFunctions(model)
    c = float(plant.coulomb[0])
    assert c == pytest.approx(0.01)
    n = model.n
    law = CompiledLaw(run.law, [0.0, 0.3, 1.2707963267948966])

    def holding(k: int) -> float:
        x = tr.x[k]
        return float(plant.holding_forces(x, law.torque(x, []), frozenset({0}))[1][0])

    at_rest = tr.x[:, n] == 0.0
    assert abs(holding(0)) > c  # pushed harder than static friction holds: it slips at once
    held = np.flatnonzero(at_rest[1:]) + 1
    assert held.size > 100, "the yaw joint never sticks"
    stick, release = held[0], held[-1]
    assert np.array_equal(held, np.arange(stick, release + 1))  # one stuck interval, exactly at rest
    for k in held[::25]:
        assert abs(holding(k)) <= c * (1 + 1e-6), (tr.t[k], holding(k))
    assert abs(holding(release)) == pytest.approx(c, rel=1e-2)  # it breaks away where static friction runs out
    assert (~at_rest[release + 1 :]).all()


@pytest.mark.slow
def test_a_sampled_law_is_simulated_at_its_sample_rate() -> None:
    """A law that estimates its velocities every Ts is stepped as the firmware steps it (zero-order hold, plant
    RK4 between samples), not by an adaptive solver restarted at every sample (that took over 15 min for one
    10 s run); the run equals simulate_zoh's, balances from off the set point, and its convergence rerun refines
    the plant's steps."""
    from underact.verify.closedloop.scenario import ZOH_REFINE, ZOH_SUBSTEPS, load_scenario, run_scenario_data

    data, source = load_scenario("furuta-asmc-campaign")
    start = {**data["initial_state"], "theta2": 0.05}
    claim = {"text": "up", "kind": "settles", "coordinate": "theta2", "target": 0.0, "band": 0.02, "within": 5.0}
    data = {**data, "t_final": 5.0, "initial_state": start, "claims": [claim]}
    data.pop("campaign")
    said: list[str] = []
    run = run_scenario_data(data, source, say=said.append)
    assert any("zero-order hold" in line for line in said)
    assert [v.status for v in run.verdicts] == ["pass"] and run.verdicts[0].converged
    x0 = [start[str(s)] for s in (*run.model.coordinates, *run.model.velocities)]
    loop = ClosedLoop(PlantFunctions(run.model), CompiledLaw(run.law, list(run.law.reference)))
    zoh = simulate_zoh(loop, x0, run.law.initial_state(), 5.0, 1e-3, ZOH_SUBSTEPS * ZOH_REFINE)  # the reported run
    np.testing.assert_allclose(run.trajectory.x[-1], zoh.x[-1], rtol=0, atol=1e-9)


def test_plots_are_in_radians_and_metres_like_everything_else(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """An angle's plot is in rad (wrapped within ±π of its set point), a prismatic coordinate's in m: no degrees."""
    import numpy as np

    from underact.verify.closedloop import plots
    from underact.verify.closedloop.simulate import Trajectory

    seen: dict[str, tuple[str, tuple[float, float]]] = {}

    def keep(fig, path):  # type: ignore[no-untyped-def]
        ax = fig.axes[0]
        seen[path.name] = (ax.get_ylabel(), ax.get_ylim())
        return path

    monkeypatch.setattr(plots, "_save", keep)
    t = np.linspace(0, 1, 50)
    x = np.column_stack([0.1 * t, np.pi + 0.2 * np.cos(t), 0 * t, 0 * t])
    tr = Trajectory(t, x, np.zeros((50, 0)), np.zeros((50, 1)), np.zeros(50), {}, 0.0, 50)
    plots.write_plots(tr, tmp_path, ["cart", "pendulum"], [0.0, np.pi], [], None, "t", angles=[False, True])
    assert seen["angle_cart.png"][0] == "cart [m]" and seen["angle_pendulum.png"][0] == "pendulum [rad]"
    lo, hi = seen["angle_pendulum.png"][1]
    assert 2.5 < lo < hi < 4.0, (lo, hi)  # radians about π, not degrees about 180
