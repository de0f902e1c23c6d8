"""The composed closed loop on the FE plant: the controller reduces sigma(F) and keeps the mean force."""
import numpy as np
import pytest

from panto_sim.closed_loop import ControlLoop, LoopSettings, run_closed_loop
from panto_sim.experiments import compare
from panto_sim.scenario import build_loop_settings, build_plant


@pytest.fixture(scope='module')
def runs():
    plant = build_plant(speed_kmh=280.0, spans=6)
    settings = build_loop_settings(plant, control=True, seed=3)
    passive = run_closed_loop(plant, settings.replace(control=False))
    active = run_closed_loop(plant, settings)
    return plant, settings, passive, active


def test_h_infinity_control_with_estimated_state_reduces_contact_force_sigma(runs):
    plant, settings, passive, active = runs
    result = compare(passive, active)
    # Paper, 280 km/h: -29.55 %. A 6-span line is shorter than the experiment's 12; a reduction below
    # 12 % would mean the loop is broken (sign, units, timing), not a tuning difference.
    assert result['contact_force_std_reduction_percent'] > 12.0
    # Mean contact force = uplift + mean(u) over a long window (impulse balance); the force washout
    # makes mean(u) -> 0. 1 N is the bound.
    assert abs(result['mean_force_change_N']) < 1.0
    assert np.max(np.abs(active.commanded_force_N)) <= settings.u_max_N + 1e-9


def test_passive_loop_runs_the_estimator_but_applies_nothing(runs):
    plant, settings, passive, active = runs
    assert np.all(passive.commanded_force_N == 0.0)
    # The estimate follows the truth within a few sigma of the filter's own error (not a tuning test:
    # 3 cm would mean the estimator is not tracking at all).
    error = passive.estimated_state[:, 0] - passive.pantograph_displacement_m[:, 0]
    assert np.sqrt(np.mean(error[500:] ** 2)) < 0.01


def test_same_seed_same_run_other_seed_other_noise():
    plant = build_plant(speed_kmh=320.0, spans=3)
    settings = build_loop_settings(plant, control=True, seed=1)
    a = run_closed_loop(plant, settings, steps=300)
    b = run_closed_loop(plant, settings, steps=300)
    c = run_closed_loop(plant, settings.replace(seed=2), steps=300)
    assert np.array_equal(a.contact_force_N, b.contact_force_N)
    assert not np.array_equal(a.measured_displacement_m, c.measured_displacement_m)


def test_multi_rate_holds_the_command_over_the_control_period():
    plant = build_plant(speed_kmh=280.0, spans=3)
    settings = build_loop_settings(plant, control=True, control_period_steps=4)
    result = run_closed_loop(plant, settings, steps=400)
    commands = result.commanded_force_N.reshape(-1, 1)[:400].reshape(100, 4)
    assert np.all(commands == commands[:, :1])
