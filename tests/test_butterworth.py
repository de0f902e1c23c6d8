"""panto_sim.butterworth gives scipy.signal's numbers bit for bit (the figures of merit must not move)."""
import numpy as np
import pytest
import scipy.signal

from panto_sim import butterworth
from panto_sim.metrics import lowpass
from panto_sim.workbench import Scenario, run

RATES_HZ = (100.0, 1000.0, 2000.0, 1.0 / 3e-4, 1.0 / 7e-4, 10000.0)


@pytest.mark.parametrize('order', range(1, 11))
def test_the_sections_are_scipys(order):
    for rate in RATES_HZ:
        for cutoff in (0.5, 5.0, 20.0, 33.3, 0.4 * rate, 0.49 * rate):
            expected = scipy.signal.butter(order, cutoff, fs=rate, output='sos')
            np.testing.assert_array_equal(butterworth.butter_lowpass_sos(order, cutoff, rate), expected,
                                          err_msg=f'order {order}, {cutoff} Hz at {rate} Hz')


@pytest.mark.parametrize('order', (1, 2, 3, 4, 6, 9))
def test_the_forward_backward_filter_is_scipys(order):
    generator = np.random.default_rng(order)
    sos = scipy.signal.butter(order, 20.0, fs=1000.0, output='sos')
    for size in (3 * (2 * len(sos) + 1) + 1, 100, 5941):
        signal = 140.0 + 30.0 * generator.standard_normal(size) + np.linspace(0.0, 50.0, size)
        np.testing.assert_array_equal(butterworth.sosfiltfilt(sos, signal), scipy.signal.sosfiltfilt(sos, signal))
    # a first-order filter's section has b2 = a2 = 0: fewer taps, a shorter pad (scipy's rule)
    too_short = np.ones(3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())))
    for implementation in (butterworth.sosfiltfilt, scipy.signal.sosfiltfilt):
        with pytest.raises(ValueError, match='greater than padlen'):
            implementation(sos, too_short)


def test_the_contact_force_band_of_a_run_is_scipys():
    series = run(Scenario(speed_kmh=320.0, spans=4)).series
    for cutoff in (20.0, 5.0):
        expected = scipy.signal.sosfiltfilt(scipy.signal.butter(4, cutoff, fs=1.0 / series.dt_s, output='sos'),
                                            series.contact_force_N)
        np.testing.assert_array_equal(lowpass(series.contact_force_N, 1.0 / series.dt_s, cutoff), expected)
