"""Limits checked before a run: the contact wire's wave speed (EN 50119) and the run's memory."""
import math

import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim.params import PlantScenario, check_speed_against_wave_speed, contact_wire_wave_speed_kmh, load_line
from panto_sim.plant import Plant
from panto_sim.resources import check_run_memory, estimate_run_bytes, machine_memory_bytes, run_size


@pytest.fixture(scope='module')
def en50318():
    return load_line('en50318_2002')


def test_wave_speeds_of_the_shipped_lines(en50318, beijing_tianjin):
    # c = sqrt(T / rho): 20 kN on 1.35 kg/m and 27 kN on 1.083 kg/m (config/lines)
    assert contact_wire_wave_speed_kmh(en50318) == pytest.approx(3.6 * math.sqrt(20000.0 / 1.35), rel=1e-12)
    assert contact_wire_wave_speed_kmh(en50318) == pytest.approx(438.18, abs=0.01)
    assert contact_wire_wave_speed_kmh(beijing_tianjin) == pytest.approx(568.42, abs=0.01)


def test_below_70_percent_no_warning(en50318, beijing_tianjin):
    assert check_speed_against_wave_speed(en50318, 300.0) is None           # 68.5 %
    assert check_speed_against_wave_speed(beijing_tianjin, 360.0) is None   # the paper's top speed, 63 %


def test_above_70_percent_warns_naming_both_speeds(en50318):
    warning = check_speed_against_wave_speed(en50318, 350.0)
    assert warning == ("speed=350 km/h is 80 % of the contact wire's wave speed 438.2 km/h (sqrt(T/rho)) of line "
                       'en50318_2002; EN 50119 asks for at most 70 % (306.7 km/h)')


@pytest.mark.parametrize('speed', [438.2, 450.0, 499.0])
def test_at_or_above_the_wave_speed_is_refused_unless_allowed(en50318, speed):
    with pytest.raises(PantoInputError) as caught:
        check_speed_against_wave_speed(en50318, speed)
    assert str(caught.value) == (f"speed={speed:g} km/h is at or above the contact wire's wave speed 438.2 km/h "
                                 '(sqrt(T/rho)) of line en50318_2002; pass --allow-supercritical to run it anyway')
    assert 'EN 50119' in check_speed_against_wave_speed(en50318, speed, allow_supercritical=True)


def test_just_below_the_wave_speed_runs_with_a_warning(en50318):
    assert check_speed_against_wave_speed(en50318, 438.1).startswith('speed=438.1 km/h is 100 %')


def test_run_size_matches_the_plant(beijing_tianjin, dsa380):
    scenario = PlantScenario(spans=4, speed_kmh=300.0)
    plant = Plant(beijing_tianjin, dsa380, scenario)
    steps, dofs, supports = run_size(beijing_tianjin, scenario)
    assert steps == plant.total_steps
    assert supports == len(plant.support_positions_m)
    assert plant.catenary.dof_count <= dofs <= 1.15 * plant.catenary.dof_count    # an upper bound, close


def test_machine_memory_is_mem_available():
    with open('/proc/meminfo') as stream:
        fields = dict(row.split(':', 1) for row in stream)
    reported = int(fields['MemAvailable'].split()[0]) * 1024
    assert abs(machine_memory_bytes() - reported) < 0.2 * reported + 64 * 2 ** 20


def test_estimate_of_a_12_span_run_is_the_measured_size(beijing_tianjin):
    # Measured (VmRSS, /proc/self/status): a 12-span, 280 km/h, 1 ms run adds 11.6 MB to the process.
    steps, dofs, supports = run_size(beijing_tianjin, PlantScenario())
    assert (steps, supports) == (6788, 13)
    estimate = estimate_run_bytes(steps, dofs, 3, supports)
    assert 10e6 < estimate < 20e6
    assert check_run_memory(estimate, available=4 * 2 ** 30) == estimate        # allowed on a 4 GiB machine


def test_support_history_adds_one_float_per_support_and_step():
    without = estimate_run_bytes(1000, 100, 3, 13)
    assert estimate_run_bytes(1000, 100, 3, 13, record_support_history=True) - without == pytest.approx(
        2.0 * 8 * 13 * 1001, abs=1)


def test_speed_1_400_spans_dt_1e5_is_refused_before_allocating(beijing_tianjin):
    scenario = PlantScenario(speed_kmh=1.0, spans=400, dt_s=1e-5)       # each value in range
    steps, dofs, supports = run_size(beijing_tianjin, scenario)
    assert steps == math.floor(399 * 48.0 / (1.0 / 3.6 * 1e-5))           # 6.9e9 steps
    estimate = estimate_run_bytes(steps, dofs, 3, supports)
    # histories alone: 6.9e9 steps x (7 + 5 x 3 masses) float64 x 2 (allocation overhead) = 2.21 TiB
    assert estimate == pytest.approx(steps * 8 * 22 * 2.0, rel=0.01)
    with pytest.raises(PantoInputError) as caught:
        check_run_memory(estimate, share=0.5, what='speed=1 km/h, spans=400, dt=1e-05 s', available=64 * 2 ** 30)
    assert str(caught.value) == ('speed=1 km/h, spans=400, dt=1e-05 s needs about 2.2 TiB of memory, more than 50 % '
                                 'of the 64.0 GiB available; use fewer spans, a larger dt or a higher speed')
