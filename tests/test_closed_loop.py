"""The composed closed loop on the FE plant: the controller reduces sigma(F) and keeps the mean force."""
import numpy as np
import pytest

from panto_sim.workbench import Scenario, run
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.experiments import compare


@pytest.fixture(scope='module')
def runs():
    scenario = Scenario(speed_kmh=280.0, spans=6, control=True, seed=3)
    plant = build_plant(scenario)
    passive = run(scenario.replace(control=False), plant=plant, estimator=True)   # passive: the estimator when asked
    active = run(scenario, plant=plant)
    return passive, active


def test_h_infinity_control_with_estimated_state_reduces_contact_force_sigma(runs):
    passive, active = runs
    result = compare(passive, active)
    # Paper, 280 km/h: -29.55 %. A 6-span line is shorter than the experiment's 12; a reduction below
    # 12 % would mean the loop is broken (sign, units, timing), not a tuning difference.
    assert result['contact_force_std_reduction_percent'] > 12.0
    # Mean contact force = uplift + mean(u) over a long window (impulse balance); the force washout
    # makes mean(u) -> 0. 1 N is the bound.
    assert abs(result['mean_force_change_N']) < 1.0
    assert np.max(np.abs(active.series.commanded_force_N)) <= active.gain.u_max_N + 1e-9


def test_passive_loop_runs_the_estimator_but_applies_nothing(runs):
    passive, _ = runs
    assert passive.gain is None and np.all(passive.series.commanded_force_N == 0.0)
    # The filter's own steady-state error on x1 is ~2.7 mm RMS with 1 cm sensors (R = 1e-4 m^2,
    # Sec. IV-A): past the start transient (0.5 s) the RMS error must stay below 3 times that.
    error = passive.series.estimated_state[:, 0] - passive.series.pantograph_displacement_m[:, 0]
    assert np.sqrt(np.mean(error[500:] ** 2)) < 3 * 0.0027


def test_same_seed_same_run_other_seed_other_noise():
    scenario = Scenario(speed_kmh=320.0, spans=3, control=True, seed=1, distance_m=25.0)
    a, b, c = run(scenario), run(scenario), run(scenario.replace(seed=2))
    assert np.array_equal(a.series.contact_force_N, b.series.contact_force_N)
    assert not np.array_equal(a.series.measured_displacement_m, c.series.measured_displacement_m)


def test_multi_rate_holds_the_command_over_the_control_period():
    result = run(Scenario(speed_kmh=280.0, spans=3, control=True, control_period_steps=4, distance_m=31.2))
    assert result.series.steps == 401
    commands = result.series.commanded_force_N[:400].reshape(100, 4)
    assert np.all(commands == commands[:, :1])
    # estimates exist at control instants only (k % 4 == 0), NaN between
    estimated = np.isfinite(result.series.estimated_state[:, 0])
    assert np.array_equal(np.flatnonzero(estimated), np.arange(0, result.series.steps + 1, 4))
