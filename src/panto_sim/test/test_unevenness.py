"""Contact-wire unevenness, Zhang et al. 2019 Eq. (26): y(x) = A/2 (1 - cos(2 pi x / lambda)).

A is the peak-to-peak height of the profile (0 at x = 0, A at x = lambda/2), lambda its period,
both in metres. With A and lambda swapped (A = 10 m, lambda = 5 mm) runs end with metre-scale wire
heights and most of the contact lost; these tests pin both numbers and their units.
"""
import math

import numpy as np
import pytest

from panto_sim.catenary import Catenary
from panto_sim.offline import simulate
from panto_sim.params import PlantScenario
from panto_sim.plant import Plant
from panto_sim.workbench import Scenario

AMPLITUDE_M = 0.005
WAVELENGTH_M = 10.0


def _eq26(x, amplitude=AMPLITUDE_M, wavelength=WAVELENGTH_M):
    return 0.5 * amplitude * (1.0 - np.cos(2.0 * np.pi * np.asarray(x) / wavelength))


@pytest.fixture(scope='module')
def uneven_plant(beijing_tianjin, dsa380):
    return Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=280.0, spans=4, unevenness_amplitude_m=AMPLITUDE_M,
                                                        unevenness_wavelength_m=WAVELENGTH_M))


def test_the_plant_applies_eq_26_with_amplitude_and_wavelength_in_metres(uneven_plant):
    # Landmarks: 0 at whole wavelengths, A/2 = 2.5 mm at quarter wavelengths, A = 5 mm at half
    # wavelengths (x = 5, 15, 25 m): the amplitude and the period, each in metres.
    x = np.array([0.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0, 25.0, 97.5, 100.0])
    expected_mm = np.array([0.0, 2.5, 5.0, 2.5, 0.0, 5.0, 0.0, 5.0, 2.5, 0.0])
    got = np.array([uneven_plant.unevenness(value) for value in x])
    np.testing.assert_allclose(1e3 * got, expected_mm, rtol=0, atol=1e-9)
    # Elsewhere on the line, the closed form (not a landmark of the swapped profile either).
    x = np.array([1.3, 4.1, 33.33, 87.7, 150.05])
    np.testing.assert_allclose([uneven_plant.unevenness(value) for value in x], _eq26(x), rtol=1e-12, atol=0)
    # Its slope, which the contact-point work uses: A pi / lambda sin(2 pi x / lambda), 1.57 mm/m at 2.5 m.
    assert uneven_plant.unevenness_slope(2.5) == pytest.approx(AMPLITUDE_M * math.pi / WAVELENGTH_M, rel=1e-12)
    assert uneven_plant.unevenness_slope(5.0) == pytest.approx(0.0, abs=1e-15)


def test_the_initial_wire_height_carries_the_unevenness(beijing_tianjin, dsa380, uneven_plant):
    # The static deflection under the uplift does not depend on the profile, so at the start
    # (x = 24 m, mid first span: 2.4 wavelengths) the contact point sits y(24 m) higher than on
    # the smooth line: 2.5 mm (1 - cos(4.8 pi)) = 4.523 mm.
    smooth = Plant(beijing_tianjin, dsa380, uneven_plant.scenario.replace(unevenness_amplitude_m=0.0,
                                                                           unevenness_wavelength_m=0.0))
    start = uneven_plant.contact_position(0)
    assert start == 24.0
    rise = (uneven_plant.initial_outputs(uneven_plant.initial_state()).wire_height_m
            - smooth.initial_outputs(smooth.initial_state()).wire_height_m)
    assert 1e3 * rise == pytest.approx(2.5 * (1.0 - math.cos(4.8 * math.pi)), rel=1e-9)


def test_the_workbench_scenario_hands_amplitude_then_wavelength_to_the_plant():
    scenario = Scenario(spans=4, unevenness=(AMPLITUDE_M, WAVELENGTH_M)).plant_scenario()
    assert (scenario.unevenness_amplitude_m, scenario.unevenness_wavelength_m) == (AMPLITUDE_M, WAVELENGTH_M)
    nodes = Scenario.from_node_parameters({'spans': 4, 'control': False, 'unevenness_amplitude': AMPLITUDE_M,
                                           'unevenness_wavelength': WAVELENGTH_M})
    assert nodes.unevenness == (AMPLITUDE_M, WAVELENGTH_M)


def test_a_passive_run_on_2_mm_unevenness_moves_the_wire_by_millimetres_and_keeps_contact(beijing_tianjin, dsa380):
    # Against the same run on the smooth line, the wire height at the contact point changes by the
    # profile y(x) in [0, A] plus the wire's elastic answer to the change of contact force dF.
    # Quasi-statically that answer is at most max|dF| / k_min, k_min the softest point stiffness
    # of the contact wire (mid-span, ~3.2 kN/m): the bound is A + max|dF| / k_min (10.4 mm here;
    # measured 2.3 mm). A swapped profile (A = 10 m) moves it by metres.
    amplitude = 0.002
    scenario = PlantScenario(speed_kmh=280.0, spans=4)
    smooth = simulate(Plant(beijing_tianjin, dsa380, scenario))
    uneven_plant = Plant(beijing_tianjin, dsa380, scenario.replace(unevenness_amplitude_m=amplitude,
                                                                   unevenness_wavelength_m=WAVELENGTH_M))
    uneven = simulate(uneven_plant)
    excursion = uneven.wire_height_m - smooth.wire_height_m
    force_change = np.abs(uneven.contact_force_N - smooth.contact_force_N).max()
    positions = np.linspace(uneven_plant.start_position_m, uneven_plant.end_position_m, 201)
    softest = Catenary(beijing_tianjin, 4, scenario.element_length_m).point_load_stiffness(positions).min()
    bound_mm = 1e3 * (amplitude + force_change / softest)
    assert 1e3 * np.abs(excursion).max() <= bound_mm < 20.0
    # The profile is there: on average the wire sits ~A/2 higher (mean of y over whole wavelengths).
    assert 1e3 * excursion.mean() == pytest.approx(1e3 * amplitude / 2, abs=0.5)
    # And the collector never leaves the wire: the raw force stays above zero, so no loss of contact.
    assert uneven.contact_force_N.min() > 0.0
    assert uneven.statistics()['loss_of_contact_percent'] == 0.0
