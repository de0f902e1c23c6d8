"""Every figure of merit of panto_sim.metrics against a value known in closed form.

The synthetic line: 12 spans of 50 m (600 m), the contact point running from mid first span (25 m)
to mid last span (575 m) at 100 m/s, sampled at 1 kHz, i.e. one sample every 0.1 m. Positions are
built as integers / 10 so that span ends (50 m, 550 m, ...) are exact samples. A 2 Hz sine then
makes exactly one period per span (500 samples) and crosses zero at every span end, so a window of
two spans, ends included, holds 1001 samples: two whole periods and a closing sample where the sine
is 0. Over it the discrete sums are exact: sum(sin) = 0 and sum(sin^2) = 500 per period (N/2 for
N > 2 samples per period), so sigma^2 = 2 * 500 * A^2 / 2 / 1001 = 500 A^2 / 1001, not A^2 / 2.

The 20 Hz low-pass (scipy.signal.butter, 4th order, bilinear with the cutoff pre-warped) has the
digital gain |H(f)|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^8); run forward and backward
(sosfiltfilt) a sine of frequency f is scaled by |H(f)|^2 and not shifted.
"""
import math
import types

import numpy as np
import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim import metrics

SPAN_M = 50.0
SPANS = 12
SPEED_M_PER_S = 100.0
DT_S = 1e-3
RATE_HZ = 1.0 / DT_S
POSITION_M = np.arange(250, 5751) / 10.0            # 25.0, 25.1, ..., 575.0 m, exact at every span end
TIME_S = np.arange(POSITION_M.size) * DT_S           # x = 25 m + v t
SECTION_M = (250.0, 350.0)                           # the two central spans of 600 m
SAMPLES_PER_WINDOW = 1001                            # 2 spans of 500 samples, ends included


def _butterworth_gain(frequency_hz, cutoff_hz=metrics.FORCE_BAND_HZ, order=4, rate_hz=RATE_HZ):
    """Amplitude gain of the forward-backward Butterworth: |H(f)|^2 of the bilinear design."""
    ratio = math.tan(math.pi * frequency_hz / rate_hz) / math.tan(math.pi * cutoff_hz / rate_hz)
    return 1.0 / (1.0 + ratio ** (2 * order))


def _sine(amplitude, frequency_hz):
    return amplitude * np.sin(2.0 * np.pi * frequency_hz * TIME_S)


def test_the_butterworth_gain_used_below():
    # 2 Hz is a tenth of the band: (0.1)^8 = 1e-8, the sine keeps all but 1e-8 of its amplitude.
    # 40 Hz is twice the cutoff: (2.008)^8 = 264 (2^8 = 256 in the analogue prototype), so forward-
    # backward leaves 1/265 = 0.38 % of it.
    assert 1.0 - _butterworth_gain(2.0) == pytest.approx(1e-8, rel=2e-2)      # tan warping: 0.99e-8
    assert _butterworth_gain(40.0) == pytest.approx(1.0 / 265.3, rel=1e-3)


# ----------------------------------------------------------------------------------- windows

def test_central_section_is_the_two_central_spans():
    assert metrics.central_section(SPANS * SPAN_M, SPAN_M) == (250.0, 350.0)
    assert metrics.central_section(SPANS * SPAN_M, SPAN_M, analysis_spans=4) == (200.0, 400.0)
    assert metrics.central_section(SPANS * SPAN_M, SPAN_M, analysis_spans=3) == (225.0, 375.0)


def test_long_window_drops_the_first_span_and_the_last_half_span_run():
    # The run starts at mid first span (25 m) and ends at mid last span (575 m): the long window
    # starts at the end of the first span and stops where the last span begins (575 - 25 m).
    assert metrics.long_window(POSITION_M, SPAN_M) == (50.0, 550.0)


def test_span_windows_on_a_twelve_span_line():
    # Whole-span windows inside [50, 550] m, one span apart: spans 1..10 are inside, so there are
    # 10 - 2 + 1 = 9 windows of two spans and 10 - 4 + 1 = 7 of four.
    two = metrics.span_windows(POSITION_M, SPAN_M)
    assert two == [(50.0 * k, 50.0 * (k + 2)) for k in range(1, 10)]
    assert len(two) == 9 and two[0] == (50.0, 150.0) and two[-1] == (450.0, 550.0)
    assert metrics.central_section(SPANS * SPAN_M, SPAN_M) in two
    four = metrics.span_windows(POSITION_M, SPAN_M, analysis_spans=4)
    assert len(four) == 7 and four[0] == (50.0, 250.0) and four[-1] == (350.0, 550.0)


def test_inside_includes_both_ends():
    assert metrics.inside(POSITION_M, SECTION_M).sum() == SAMPLES_PER_WINDOW


# ----------------------------------------------------------------------------------- signals

def test_lowpass_keeps_a_2_hz_sine_and_removes_a_40_hz_one():
    slow, fast = _sine(30.0, 2.0), _sine(10.0, 40.0)
    filtered = metrics.lowpass(100.0 + slow + fast, RATE_HZ)
    mask = metrics.inside(POSITION_M, metrics.long_window(POSITION_M, SPAN_M))
    # Expected: the mean untouched, the 2 Hz sine scaled by 1 - 1e-8, the 40 Hz one by 1/265.
    expected = 100.0 + _butterworth_gain(2.0) * slow + _butterworth_gain(40.0) * fast
    # 1e-5 N: the start-up transient of the filter (1 N at the first samples; poles damped at
    # >= 48 1/s) has decayed by e^-12 0.25 s into the record, where the long window starts (7e-6 N).
    np.testing.assert_allclose(filtered[mask], expected[mask], rtol=0, atol=1e-5)
    residual_40_hz = filtered[mask] - 100.0 - _butterworth_gain(2.0) * slow[mask]
    assert np.max(np.abs(residual_40_hz)) == pytest.approx(10.0 / 265.3, rel=2e-3)


def test_lowpass_above_the_nyquist_frequency_is_a_copy():
    signal = np.array([1.0, -2.0, 3.0, 0.5] * 10)
    out = metrics.lowpass(signal, sample_rate_hz=30.0)         # 20 Hz >= 15 Hz Nyquist: nothing to cut
    assert np.array_equal(out, signal) and out is not signal


def test_rms():
    assert metrics.rms([3.0, -3.0, 3.0, -3.0]) == 3.0
    assert metrics.rms([3.0, 4.0]) == pytest.approx(math.sqrt(12.5), rel=1e-15)
    assert metrics.rms([]) == 0.0
    # A sine over whole periods (500 samples each): sum(sin^2) = N/2 exactly, so A / sqrt(2).
    assert metrics.rms(_sine(40.0, 2.0)[:5000]) == pytest.approx(40.0 / math.sqrt(2.0), rel=1e-12)


def test_std_reduction_percent_is_relative_to_the_passive_sigma():
    assert metrics.std_reduction_percent(20.0, 15.0) == 25.0
    assert metrics.std_reduction_percent(20.0, 25.0) == -25.0           # worse than passive: negative
    assert metrics.std_reduction_percent(8.0, 8.0) == 0.0


def test_normalized_is_eq_5_with_a_zero_width_range():
    assert metrics.normalized(150.0, 100.0, 200.0) == 0.5
    assert metrics.normalized(100.0, 100.0, 200.0) == 0.0
    assert metrics.normalized(200.0, 100.0, 200.0) == 1.0
    assert metrics.normalized(75.0, 100.0, 200.0) == -0.25
    # Loss of contact has the range [0, 0] %: on it 0.5, off it +/- infinity.
    assert metrics.normalized(0.0, 0.0, 0.0) == 0.5
    assert metrics.normalized(0.2, 0.0, 0.0) == math.inf
    assert metrics.normalized(-0.2, 0.0, 0.0) == -math.inf


# ------------------------------------------------------------------------------------ EN 50318

def test_contact_force_statistics_of_a_2_hz_sine():
    force = 120.0 + _sine(30.0, 2.0)
    stats = metrics.contact_force_statistics(POSITION_M, force, RATE_HZ, SECTION_M)
    sigma = 30.0 * _butterworth_gain(2.0) * math.sqrt(500.0 / SAMPLES_PER_WINDOW)   # see the module notes
    # rel 1e-9: what is left of the filter transient (1e-5 N at 0.25 s) is e^-(48 * 2.25) at 250 m.
    assert stats['mean_force_N'] == pytest.approx(120.0, rel=1e-9)
    assert stats['std_N'] == pytest.approx(sigma, rel=1e-9)
    assert stats['stat_max_N'] == pytest.approx(120.0 + 3.0 * sigma, rel=1e-9)
    assert stats['stat_min_N'] == pytest.approx(120.0 - 3.0 * sigma, rel=1e-9)
    # The sine peaks on a sample (x = 287.5 m and 312.5 m in the section).
    assert stats['actual_max_N'] == pytest.approx(120.0 + 30.0 * _butterworth_gain(2.0), rel=1e-9)
    assert stats['actual_min_N'] == pytest.approx(120.0 - 30.0 * _butterworth_gain(2.0), rel=1e-9)
    assert stats['loss_of_contact_percent'] == 0.0


def test_loss_of_contact_is_counted_on_the_raw_force():
    # A force that is exactly 0 (unilateral contact lost) on 4 samples out of every 10 and 150 N on
    # the others: a 100 Hz pattern with mean 90 N. Its harmonics (100, 200, ... Hz) are cut by
    # >= 5e5 (|H(100 Hz)|^2 = 1 / (1 + 5.16^8)), so the 20 Hz force is 90 N +/- 1e-3 N and never
    # reaches zero. The share of lost contact is 40 % of the raw samples; on the filtered force it
    # would be 0 %.
    pattern = np.array([150.0] * 6 + [0.0] * 4)
    force = np.tile(pattern, POSITION_M.size // 10 + 1)[:POSITION_M.size]
    section = (250.0, 349.9)                          # exactly 1000 samples: 100 whole patterns
    assert metrics.inside(POSITION_M, section).sum() == 1000
    stats = metrics.contact_force_statistics(POSITION_M, force, RATE_HZ, section)
    assert stats['loss_of_contact_percent'] == pytest.approx(40.0, abs=1e-12)
    assert stats['actual_min_N'] == pytest.approx(90.0, abs=1e-3)       # the filtered force stays up
    assert stats['mean_force_N'] == pytest.approx(90.0, abs=1e-6)
    assert _butterworth_gain(100.0) < 2.1e-6                          # the cut quoted above


def test_too_short_a_section_is_a_one_line_error():
    with pytest.raises(PantoInputError, match=r'^the analysis section \[100, 100.5\] m holds too few samples'):
        metrics.contact_force_statistics(POSITION_M, np.ones_like(POSITION_M), RATE_HZ, (100.0, 100.5))


def test_en50318_statistics_takes_the_uplift_of_the_supports_in_the_section_only():
    supports = np.arange(0.0, 601.0, 50.0)                       # 13 supports, 250, 300, 350 in the section
    uplift_max = 0.020 + 0.002 * np.arange(supports.size)         # grows along the line: largest at the end
    force = 120.0 + _sine(30.0, 2.0)
    stats = metrics.en50318_statistics(POSITION_M, force, uplift_max[None, :], supports, RATE_HZ, SECTION_M)
    assert tuple(stats) == metrics.STATISTIC_KEYS
    assert stats['max_uplift_at_support_mm'] == pytest.approx(1e3 * (0.020 + 0.002 * 7), rel=1e-12)   # 34 mm at 350 m
    # A full history gives the same as its maxima.
    history = np.outer(np.linspace(0.0, 1.0, 11), uplift_max)
    assert metrics.en50318_statistics(POSITION_M, force, history, supports, RATE_HZ, SECTION_M) == stats
    assert stats['std_N'] == metrics.contact_force_statistics(POSITION_M, force, RATE_HZ, SECTION_M)['std_N']


def _span_amplitudes():
    """A 2 Hz sine (one period per span, zero at span ends) of amplitude 10 + 2 j N in span j."""
    span = np.minimum((POSITION_M // SPAN_M).astype(int), SPANS - 1)
    amplitude = 10.0 + 2.0 * span
    return amplitude, 100.0 + amplitude * np.sin(2.0 * np.pi * 2.0 * TIME_S)


def test_window_std_range_over_windows_of_known_sigma():
    # Window k covers spans k and k+1 (k = 1..9): sigma^2 = 250 (a_k^2 + a_{k+1}^2) / 1001 with
    # a_j = 10 + 2 j. The smallest is window 1 (12, 14 N), the largest window 9 (28, 30 N); the
    # first and last spans (10 and 32 N) are in none. A 40 Hz component of 20 N adds
    # (20 g40)^2 500 / 1001 after the low-pass (g40 = 1/265); unfiltered it would add 100 N^2.
    _, force = _span_amplitudes()
    force = force + _sine(20.0, 40.0)
    g40 = _butterworth_gain(40.0)

    def sigma(a, b):
        return math.sqrt((250.0 * (a * a + b * b) + (20.0 * g40) ** 2 * 500.0) / SAMPLES_PER_WINDOW)

    low, high = metrics.window_std_range(POSITION_M, force, RATE_HZ, metrics.span_windows(POSITION_M, SPAN_M))
    # rel 2e-6: the amplitude steps at the span ends are kinks (slope jump 2 N * 2 pi * 2 Hz) whose
    # content above 20 Hz the filter removes; measured effect on sigma 3.4e-7. The next-nearest
    # wrong answers (another window, or the unfiltered 40 Hz) are >= 3 % away.
    assert low == pytest.approx(sigma(12.0, 14.0), rel=2e-6)
    assert high == pytest.approx(sigma(28.0, 30.0), rel=2e-6)
    assert all(math.isnan(v) for v in metrics.window_std_range(POSITION_M, force, RATE_HZ, []))   # no window


def test_window_stds_gives_each_windows_sigma_in_order():
    # the same construction: window k (spans k, k+1, k = 1..9) has sigma^2 = 250 (a_k^2 + a_{k+1}^2) / 1001
    _, force = _span_amplitudes()
    windows = metrics.span_windows(POSITION_M, SPAN_M)
    sigmas = metrics.window_stds(POSITION_M, force, RATE_HZ, windows + [(1e4, 1e4 + SPAN_M)])
    expected = [math.sqrt(250.0 * ((10.0 + 2 * k) ** 2 + (12.0 + 2 * k) ** 2) / SAMPLES_PER_WINDOW)
                for k in range(1, 10)]
    assert len(windows) == 9
    assert sigmas[:9] == pytest.approx(expected, rel=2e-6) and math.isnan(sigmas[9])   # a window past the end


def test_filtered_std_is_the_sigma_of_the_20_hz_signal():
    acceleration = _sine(5.0, 2.0) + _sine(3.0, 40.0)
    expected = math.sqrt((25.0 * _butterworth_gain(2.0) ** 2 + 9.0 * _butterworth_gain(40.0) ** 2) * 500.0
                         / SAMPLES_PER_WINDOW)
    assert metrics.filtered_std(acceleration, POSITION_M, RATE_HZ, SECTION_M) == pytest.approx(expected, rel=1e-9)


def test_long_window_mean_is_the_unfiltered_mean_over_the_long_window():
    # 100 N + a 2 Hz sine over [50, 550] m (10 whole periods + the closing zero), 1000 N outside.
    mask = metrics.inside(POSITION_M, (50.0, 550.0))
    force = np.where(mask, 100.0 + _sine(30.0, 2.0), 1000.0)
    assert metrics.long_window_mean(POSITION_M, force, SPAN_M) == pytest.approx(100.0, rel=1e-12)
    # Unfiltered: a spike of 5001 N on one sample moves the mean by exactly 5000 / 5001 N.
    force[3000] += 5000.0
    assert metrics.long_window_mean(POSITION_M, force, SPAN_M) == pytest.approx(100.0 + 5000.0 / 5001, rel=1e-12)


# ----------------------------------------------------------------------------------- control force

def test_control_force_spectrum_resolves_a_quarter_hertz_and_holds_the_variance():
    frequencies, power = metrics.control_force_spectrum(_sine(40.0, 2.0), POSITION_M, SPAN_M, DT_S)
    assert frequencies[1] - frequencies[0] == pytest.approx(0.25, rel=1e-12)      # 4 s segments
    # Parseval for a sine on a bin of a Hann-windowed segment: the PSD integrates to A^2 / 2.
    assert np.sum(power) * 0.25 == pytest.approx(40.0 ** 2 / 2.0, rel=1e-6)


@pytest.mark.parametrize('frequency_hz', [2.0, 1.75, 0.75])
def test_dominant_frequency_of_a_sine(frequency_hz):
    # 2 Hz is a bin at 0.25 Hz resolution; 1.75 and 0.75 Hz are bins only there (a 1 s segment,
    # the two-span section alone, would give 2 and 1 Hz).
    force = _sine(40.0, frequency_hz)
    assert metrics.dominant_frequency(force, POSITION_M, SPAN_M, DT_S) == frequency_hz


def test_dominant_frequency_of_a_constant_force_is_none():
    assert metrics.dominant_frequency(np.full(POSITION_M.size, 12.5), POSITION_M, SPAN_M, DT_S) is None
    assert metrics.dominant_frequency(np.zeros(POSITION_M.size), POSITION_M, SPAN_M, DT_S) is None


def test_count_actions_counts_switches_and_the_longest_hold():
    u_star = [0.0, 0.0, 0.0, 5.0, 5.0, -5.0, -5.0, -5.0, -5.0, 0.0]
    switches, longest = metrics.count_actions(u_star, 0.01)
    assert switches == 3
    assert longest == pytest.approx(0.04, rel=1e-12)               # the four samples at -5 N
    assert metrics.count_actions([7.0] * 20, 0.5) == (0, 10.0)    # never switches: the whole record
    assert metrics.count_actions([], 0.01) == (0, 0.0)
    with pytest.raises(PantoInputError, match='count_actions.dt'):
        metrics.count_actions(u_star, 0.0)


# --------------------------------------------------------------------------------------- estimator

def test_estimator_rmse_skips_the_rows_between_control_instants():
    samples, masses = 200, 3
    rng = np.random.default_rng(7)
    displacement = rng.normal(0.0, 0.01, (samples, masses))
    velocity = rng.normal(0.0, 0.1, (samples, masses))
    errors = np.array([1e-3, 2e-3, 3e-3, 1e-2, 2e-2, 3e-2])       # [x1, x2, x3, x1', x2', x3']
    sign = np.where(np.arange(samples) % 20 < 10, 1.0, -1.0)[:, None]   # +/- e: the RMSE is |e|
    estimate = np.full((samples, 2 * masses), np.nan)
    control = np.arange(samples) % 5 == 0                          # an estimate every 5th step
    interleaved = np.empty((samples, 2 * masses))
    interleaved[:, 0::2] = displacement + sign * errors[:masses]
    interleaved[:, 1::2] = velocity + sign * errors[masses:]
    estimate[control] = interleaved[control]
    mask = np.arange(samples) < 160
    estimate[180] = 10.0                                           # outside the mask: must not count
    rmse = metrics.estimator_rmse(estimate, displacement, velocity, mask)
    assert tuple(rmse) == ('x1_m', 'x2_m', 'x3_m', 'x1_dot_m_per_s', 'x2_dot_m_per_s', 'x3_dot_m_per_s')
    np.testing.assert_allclose(list(rmse.values()), errors, rtol=1e-9)   # (x + e) - x = e to round-off
    assert metrics.estimator_rmse(None, displacement, velocity, mask) is None
    assert metrics.estimator_rmse(estimate, displacement, velocity, ~control) is None   # no estimate there


# ----------------------------------------------------------------------------------------- one run

def _synthetic_run(estimated=True):
    """A RunResult-like run whose every figure is known (see test_run_figures_...)."""
    count = POSITION_M.size
    index = np.arange(count)
    supports = np.arange(0.0, 601.0, 50.0)
    displacement = np.column_stack([0.01 * np.sin(0.01 * index + j) for j in range(3)])
    velocity = np.column_stack([0.1 * np.cos(0.01 * index + j) for j in range(3)])
    estimate = None
    if estimated:
        sign = np.where(index % 20 < 10, 1.0, -1.0)[:, None]
        estimate = np.full((count, 6), np.nan)
        estimate[:, 0::2] = displacement + sign * 1e-3
        estimate[:, 1::2] = velocity + sign * 2e-2
        estimate[index % 10 != 0] = np.nan                         # an estimate every 10th step
        estimate[10] = 5.0                                         # outside the section: must not count
    return types.SimpleNamespace(
        dt_s=DT_S, span_m=SPAN_M, section_m=SECTION_M, position_m=POSITION_M,
        contact_force_N=120.0 + _sine(30.0, 2.0),
        collector_acceleration_m_per_s2=_sine(5.0, 2.0) + _sine(3.0, 40.0),
        # A 2 Hz square wave of 40 N: blocks of 250 samples, +40 first.
        commanded_force_N=np.where((index // 250) % 2 == 0, 40.0, -40.0),
        support_positions_m=supports, support_uplift_max_m=0.020 + 0.002 * np.arange(supports.size),
        estimated_state=estimate, pantograph_displacement_m=displacement, pantograph_velocity_m_per_s=velocity)


def test_run_figures_of_a_synthetic_run():
    figures = metrics.run_figures(_synthetic_run())
    assert set(figures) == set(metrics.STATISTIC_KEYS) | {
        'std_N_window_range', 'long_window_mean_force_N', 'collector_acceleration_std_m_per_s2',
        'control_force_rms_N', 'control_force_max_abs_N', 'control_force_dominant_frequency_Hz',
        'actuator_switches', 'actuator_longest_hold_s', 'estimator_rmse'}
    sigma = 30.0 * math.sqrt(500.0 / SAMPLES_PER_WINDOW)          # 2 Hz gain 1 - 1e-8: inside rel 1e-7
    assert figures['mean_force_N'] == pytest.approx(120.0, rel=1e-9)
    assert figures['std_N'] == pytest.approx(sigma, rel=1e-7)
    assert figures['stat_max_N'] == pytest.approx(120.0 + 3 * sigma, rel=1e-7)
    assert figures['stat_min_N'] == pytest.approx(120.0 - 3 * sigma, rel=1e-7)
    assert figures['actual_max_N'] == pytest.approx(150.0, rel=1e-7)
    assert figures['actual_min_N'] == pytest.approx(90.0, rel=1e-7)
    assert figures['loss_of_contact_percent'] == 0.0
    assert figures['max_uplift_at_support_mm'] == pytest.approx(34.0, rel=1e-12)     # support at 350 m
    # Every two-span window holds the same two whole periods: the range is one value.
    np.testing.assert_allclose(figures['std_N_window_range'], [sigma, sigma], rtol=1e-7)
    assert figures['long_window_mean_force_N'] == pytest.approx(120.0, rel=1e-12)
    # Filtered acceleration: 5 m/s^2 at 2 Hz kept, 3 m/s^2 at 40 Hz cut to 3/265 (unfiltered: 17 % more sigma).
    g40 = _butterworth_gain(40.0)
    assert figures['collector_acceleration_std_m_per_s2'] == pytest.approx(
        math.sqrt((25.0 + 9.0 * g40 ** 2) * 500.0 / SAMPLES_PER_WINDOW), rel=1e-7)
    # The square wave in the section (samples 2250..3250): blocks 9, 10, 11, 12 whole and one sample
    # of block 13; |u| = 40 N everywhere, 4 switches, the longest hold one block of 250 ms.
    assert figures['control_force_rms_N'] == pytest.approx(40.0, rel=1e-15)
    assert figures['control_force_max_abs_N'] == 40.0
    assert figures['control_force_dominant_frequency_Hz'] == 2.0
    assert figures['actuator_switches'] == 4
    assert figures['actuator_longest_hold_s'] == pytest.approx(0.25, rel=1e-12)
    rmse = figures['estimator_rmse']
    assert rmse == pytest.approx({'x1_m': 1e-3, 'x2_m': 1e-3, 'x3_m': 1e-3, 'x1_dot_m_per_s': 2e-2,
                                  'x2_dot_m_per_s': 2e-2, 'x3_dot_m_per_s': 2e-2}, rel=1e-9)
    assert metrics.run_figures(_synthetic_run(estimated=False))['estimator_rmse'] is None


def test_run_figures_analysis_spans_sets_the_window_range():
    # Four-span windows of a force with one amplitude everywhere: 4 whole periods + the closing zero.
    figures = metrics.run_figures(_synthetic_run(), analysis_spans=4)
    sigma = 30.0 * math.sqrt(1000.0 / 2001.0)
    np.testing.assert_allclose(figures['std_N_window_range'], [sigma, sigma], rtol=1e-7)


def _figures(std_N, acceleration_std, long_mean, section_mean, **others):
    figures = {'std_N': std_N, 'collector_acceleration_std_m_per_s2': acceleration_std,
               'long_window_mean_force_N': long_mean, 'mean_force_N': section_mean,
               'actual_max_N': 200.0, 'actual_min_N': 60.0, 'control_force_rms_N': 0.0}
    figures.update(others)
    return figures


def test_compare_runs_reduces_against_the_passive_run():
    passive = _figures(30.0, 4.0, 120.0, 118.0)
    active = _figures(21.0, 3.0, 121.5, 123.0, actual_max_N=180.0, actual_min_N=75.0, control_force_rms_N=12.5)
    comparison = metrics.compare_runs(passive, active)
    assert comparison['contact_force_std_reduction_percent'] == pytest.approx(30.0, rel=1e-12)
    # (4 - 3) / 4 = 25 %; against the active run it would be 33.3 %, with the roles swapped -33.3 %.
    assert comparison['collector_acceleration_std_reduction_percent'] == pytest.approx(25.0, rel=1e-12)
    assert comparison['mean_force_change_N'] == pytest.approx(1.5, rel=1e-12)       # long window
    assert comparison['section_mean_force_change_N'] == pytest.approx(5.0, rel=1e-12)
    assert (comparison['passive_std_N'], comparison['active_std_N']) == (30.0, 21.0)
    assert (comparison['passive_mean_N'], comparison['active_mean_N']) == (118.0, 123.0)
    assert (comparison['passive_max_N'], comparison['active_max_N']) == (200.0, 180.0)
    assert (comparison['passive_min_N'], comparison['active_min_N']) == (60.0, 75.0)
    assert comparison['control_force_rms_N'] == 12.5
    # A controller that worsens the acceleration gives a negative reduction.
    worse = metrics.compare_runs(passive, _figures(21.0, 5.0, 120.0, 118.0))
    assert worse['collector_acceleration_std_reduction_percent'] == pytest.approx(-25.0, rel=1e-12)


def test_estimator_rmse_keys():
    assert metrics.estimator_rmse_keys(2) == ('x1_m', 'x2_m', 'x1_dot_m_per_s', 'x2_dot_m_per_s')
