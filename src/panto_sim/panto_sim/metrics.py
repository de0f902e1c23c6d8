"""Every figure of merit of a run, defined once (EN 50318:2002 clause 7 and Zhang et al. 2019, Sec. IV).

``panto simulate``, ``panto experiment``, ``panto report``, the campaigns and the plant node's
summary all call these functions, so a quantity printed under one name means one thing.

Windows (positions along the line, m):

* the **analysis section**: ``analysis_spans`` spans centred on the line (default the two central
  spans, far from the anchors at both ends; :func:`central_section`);
* the **long window**: all but the first and the last span (:func:`long_window`). A 2-span
  section lasts 1-1.2 s at 280-360 km/h; means and spectra of a control force with its energy
  near 2 Hz need more than that;
* the **2-span windows**: every window of ``analysis_spans`` whole spans inside the long window,
  one span apart (:func:`span_windows`). On one 12-span run the sigma of the contact force
  differs by 4-19 % between such windows, so ``std_N_window_range`` goes with every sigma.

Signals: the contact force and the collector acceleration are low-passed at 20 Hz (4th-order
Butterworth, forward and backward so no phase lag: scipy.signal.sosfiltfilt's numbers, computed by
panto_sim.butterworth without scipy.signal's ~0.8 s import) over the whole record
and then evaluated inside the window; statistical extremes are mean +/- 3 sigma; loss of contact
is the share of the window's samples with zero **unfiltered** contact force (a filtered force
smooths a lift-off away); the uplift at support is the largest contact-wire uplift at any
support inside the section over the whole run.
"""
import math

import numpy as np

from panto_msgs_py.errors import PantoInputError, require_range
from panto_sim.butterworth import butter_lowpass_sos, sosfiltfilt

STATISTIC_KEYS = ('mean_force_N', 'std_N', 'stat_max_N', 'stat_min_N', 'actual_max_N', 'actual_min_N',
                  'max_uplift_at_support_mm', 'loss_of_contact_percent')
#: Default analysis section: the two central spans (EN 50318 evaluates a section away from the ends).
DEFAULT_ANALYSIS_SPANS = 2
#: The standard's band for the contact force (EN 50318:2002, 0-20 Hz).
FORCE_BAND_HZ = 20.0
#: Welch segments of the control-force spectrum: 4 s resolve 0.25 Hz around the 2 Hz of Fig. 11.
SPECTRUM_SEGMENT_S = 4.0


def estimator_rmse_keys(mass_count):
    """Names of the estimator RMSE entries: x1_m, ..., xn_m, x1_dot_m_per_s, ..., xn_dot_m_per_s."""
    return tuple(f'x{i + 1}_m' for i in range(mass_count)) + tuple(
        f'x{i + 1}_dot_m_per_s' for i in range(mass_count))


# ---------------------------------------------------------------------------------------- windows

def central_section(line_length_m, span_m, analysis_spans=DEFAULT_ANALYSIS_SPANS):
    """[start, end] of the ``analysis_spans`` spans centred on the line."""
    centre = 0.5 * line_length_m
    half = 0.5 * analysis_spans * span_m
    return centre - half, centre + half


def long_window(position_m, span_m):
    """[start, end] of all but the first and the last span of the positions run."""
    return span_m, float(position_m[-1]) - 0.5 * span_m


def span_windows(position_m, span_m, analysis_spans=DEFAULT_ANALYSIS_SPANS):
    """Every window of ``analysis_spans`` whole spans inside :func:`long_window`, one span apart.

    The last position run lies up to one step short of the line's end, so a window may end up to
    1 % of a span past :func:`long_window` (one step is 0.08-0.1 m at 280-360 km/h and 1 ms).
    """
    start, end = long_window(position_m, span_m)
    first = math.ceil(start / span_m - 1e-9)
    windows = []
    k = first
    while (k + analysis_spans) * span_m <= end + 0.01 * span_m:
        windows.append((k * span_m, (k + analysis_spans) * span_m))
        k += 1
    return windows


def inside(position_m, window):
    """Mask of the samples whose position lies in ``window`` (ends included)."""
    position = np.asarray(position_m)
    return (position >= window[0]) & (position <= window[1])


def _window_mask(position_m, window, what='the analysis section'):
    mask = inside(position_m, window)
    if mask.sum() < 10:
        raise PantoInputError(f'{what} [{window[0]:g}, {window[1]:g}] m holds too few samples; '
                              'run more spans or a longer distance')
    return mask


# ---------------------------------------------------------------------------------------- signals

def lowpass(signal, sample_rate_hz, cutoff_hz=FORCE_BAND_HZ, order=4):
    """Zero-phase Butterworth low-pass (the standard's 0-20 Hz band)."""
    if cutoff_hz >= 0.5 * sample_rate_hz:
        return np.asarray(signal, dtype=float).copy()
    sos = butter_lowpass_sos(order, cutoff_hz, sample_rate_hz)
    signal = np.asarray(signal, dtype=float)
    if signal.size <= 3 * (2 * len(sos) + 1):      # sosfiltfilt's edge padding needs more samples
        raise PantoInputError(f'{signal.size} samples are too few to low-pass at {cutoff_hz:g} Hz; run longer')
    return sosfiltfilt(sos, signal)


def rms(values):
    """Root mean square (0 for no samples)."""
    values = np.asarray(values, dtype=float)
    return float(math.sqrt(np.mean(values * values))) if values.size else 0.0


def std_reduction_percent(passive, active):
    """Reduction of a standard deviation, in % of the passive one (positive = better)."""
    return 100.0 * (passive - active) / passive


def normalized(value, low, high):
    """y* of Zhang et al. 2019, Eq. (5): 0 at the lower, 1 at the upper limit of the standard's range.

    A zero-width range (loss of contact [0, 0]) gives 0.5 when the value sits on it.
    """
    if high == low:
        return 0.5 if value == low else (float('inf') if value > high else float('-inf'))
    return (value - low) / (high - low)


# ------------------------------------------------------------------------------------ EN 50318

def contact_force_statistics(position_m, contact_force_N, sample_rate_hz, section, cutoff_hz=FORCE_BAND_HZ):
    """Force statistics over the section: mean, sigma, mean +/- 3 sigma, actual extremes, loss of contact %."""
    force = np.asarray(contact_force_N, dtype=float)
    mask = _window_mask(position_m, section)
    filtered = lowpass(force, sample_rate_hz, cutoff_hz)[mask]
    mean = float(filtered.mean())
    std = float(filtered.std())
    return {
        'mean_force_N': mean,
        'std_N': std,
        'stat_max_N': mean + 3.0 * std,
        'stat_min_N': mean - 3.0 * std,
        'actual_max_N': float(filtered.max()),
        'actual_min_N': float(filtered.min()),
        'loss_of_contact_percent': float(100.0 * np.mean(force[mask] <= 0.0)),   # raw force: see the notes
    }


def en50318_statistics(position_m, contact_force_N, support_uplift_m, support_positions_m, sample_rate_hz, section,
                       cutoff_hz=FORCE_BAND_HZ):
    """All eight EN 50318 statistics, keyed as in shared/data/en50318_2002_reference.yaml.

    ``support_uplift_m``: (samples, supports) uplift histories, or (1, supports) maxima.
    """
    stats = contact_force_statistics(position_m, contact_force_N, sample_rate_hz, section, cutoff_hz)
    supports = np.asarray(support_positions_m)
    in_section = (supports >= section[0] - 1e-9) & (supports <= section[1] + 1e-9)
    uplift = np.asarray(support_uplift_m)[:, in_section]
    stats['max_uplift_at_support_mm'] = float(1e3 * uplift.max()) if uplift.size else float('nan')
    return {key: stats[key] for key in STATISTIC_KEYS}


def window_stds(position_m, signal, sample_rate_hz, windows, cutoff_hz=FORCE_BAND_HZ):
    """The 0-20 Hz sigma of ``signal`` (contact force, collector acceleration) in each of ``windows``
    (e.g. :func:`span_windows`), low-passed over the whole record first; nan for a window of < 10 samples.

    Two runs over the same positions give sigmas of the same windows, so a reduction can be taken
    window by window (the mean and spread of the 2-span reductions, not only one window's).
    """
    filtered = lowpass(signal, sample_rate_hz, cutoff_hz)
    masks = (inside(position_m, w) for w in windows)
    return [float(filtered[mask].std()) if mask.sum() >= 10 else float('nan') for mask in masks]


def window_std_range(position_m, contact_force_N, sample_rate_hz, windows, cutoff_hz=FORCE_BAND_HZ):
    """[min, max] of the 0-20 Hz contact-force sigma over ``windows`` ([nan, nan] when there are none)."""
    sigmas = [s for s in window_stds(position_m, contact_force_N, sample_rate_hz, windows, cutoff_hz)
              if not math.isnan(s)]
    return [min(sigmas), max(sigmas)] if sigmas else [float('nan'), float('nan')]


def filtered_std(signal, position_m, sample_rate_hz, window, cutoff_hz=FORCE_BAND_HZ):
    """sigma of ``signal`` low-passed like the force (0-20 Hz) over ``window`` (e.g. the collector acceleration)."""
    return float(lowpass(signal, sample_rate_hz, cutoff_hz)[_window_mask(position_m, window)].std())


def long_window_mean(position_m, contact_force_N, span_m):
    """Mean contact force over :func:`long_window` (unfiltered: a mean needs no band limit).

    The paper's "the mean value remains unchanged" is a long-run property: over the two-span
    analysis section (about 1 s at 360 km/h) the mean of a force whose control part has its
    energy near 2 Hz still moves by +/-2 N from run to run; over the long window it does not.
    """
    mask = _window_mask(position_m, long_window(position_m, span_m), 'the long window')
    return float(np.asarray(contact_force_N, dtype=float)[mask].mean())


# ----------------------------------------------------------------------------------- control force

def control_force_spectrum(commanded_force_N, position_m, span_m, dt_s):
    """Welch PSD (4 s Hann segments, mean removed) of the commanded force over the long window: (f, psd)."""
    import scipy.signal          # lazy: ~0.8 s of import that a run without a control force must not pay
    force = np.asarray(commanded_force_N, dtype=float)[inside(position_m, long_window(position_m, span_m))]
    segment = min(len(force), int(round(SPECTRUM_SEGMENT_S / dt_s)))
    if segment < 16:
        return np.zeros(0), np.zeros(0)
    return scipy.signal.welch(force - force.mean(), fs=1.0 / dt_s, nperseg=segment)


def dominant_frequency(commanded_force_N, position_m, span_m, dt_s):
    """Peak of :func:`control_force_spectrum` above 0 Hz, in Hz; None for a force without variation.

    The two-span section alone (1-1.2 s) resolves only ~1 Hz; the long window resolves 0.25 Hz.
    """
    if not np.any(commanded_force_N):      # u = 0 (passive): no spectrum, and no scipy.signal import for it
        return None
    frequencies, power = control_force_spectrum(commanded_force_N, position_m, span_m, dt_s)
    if power[1:].size == 0 or not np.max(power[1:]) > 0.0:
        return None
    return float(frequencies[1:][np.argmax(power[1:])])


def count_actions(u_star, dt):
    """(number of switches, longest time u* holds one value in s) of a processed force history (Eq. 25).

    A switch is a change of value between consecutive samples. The longest interval counts runs
    at the ends of the record as well (they are lower bounds of the true hold time).
    """
    step = require_range('count_actions.dt', dt, 0.0, low_open=True, unit='s')
    values = np.asarray(u_star, dtype=float).ravel()
    if values.size == 0:
        return 0, 0.0
    changes = np.flatnonzero(values[1:] != values[:-1]) + 1
    boundaries = np.concatenate([[0], changes, [values.size]])
    longest = int(np.max(np.diff(boundaries)))
    return int(changes.size), longest * step


# --------------------------------------------------------------------------------------- estimator

def estimator_rmse(estimated_state, true_displacement_m, true_velocity_m_per_s, mask):
    """RMSE over the rows of ``mask`` that hold an estimate, as a dict of :func:`estimator_rmse_keys`.

    ``estimated_state``: (samples, 2n) [x1, x1', ..., xn, xn'] with NaN rows where no estimate was
    made (between control instants); None or no estimate in the window gives None.
    """
    if estimated_state is None:
        return None
    estimate = np.asarray(estimated_state, dtype=float)
    rows = np.asarray(mask) & np.all(np.isfinite(estimate), axis=1)
    rows &= np.all(np.isfinite(true_displacement_m), axis=1) & np.all(np.isfinite(true_velocity_m_per_s), axis=1)
    if not rows.any():
        return None
    errors = np.column_stack([estimate[rows][:, 0::2] - np.asarray(true_displacement_m)[rows],
                              estimate[rows][:, 1::2] - np.asarray(true_velocity_m_per_s)[rows]])
    values = np.sqrt(np.mean(errors ** 2, axis=0))
    return dict(zip(estimator_rmse_keys(errors.shape[1] // 2), (float(v) for v in values)))


# ----------------------------------------------------------------------------------------- one run

def _or_none(function, *args):
    """``function(*args)``, or None when its window holds too few samples (a run stopped early)."""
    try:
        return function(*args)
    except PantoInputError:
        return None


def run_figures(run, analysis_spans=DEFAULT_ANALYSIS_SPANS):
    """Every figure of merit of one run, as the JSON of ``panto simulate`` and ``panto report`` prints it.

    ``run`` is a :class:`panto_sim.offline.RunResult` (offline) or one read back from an MCAP file:
    ``dt_s``, ``span_m``, ``section_m``, ``position_m``, ``contact_force_N``,
    ``collector_acceleration_m_per_s2``, ``commanded_force_N``, ``support_positions_m``,
    ``support_uplift_max_m``, ``estimated_state`` (or None), ``pantograph_displacement_m``,
    ``pantograph_velocity_m_per_s``. The section is clipped to the distance run (a run stopped
    early); a figure whose window then holds too few samples is None.
    """
    rate = 1.0 / run.dt_s
    section = (run.section_m[0], min(run.section_m[1], float(run.position_m[-1])))
    statistics = _or_none(en50318_statistics, run.position_m, run.contact_force_N,
                          np.asarray(run.support_uplift_max_m)[None, :], run.support_positions_m, rate, section)
    figures = statistics if statistics is not None else dict.fromkeys(STATISTIC_KEYS)
    figures['std_N_window_range'] = _or_none(window_std_range, run.position_m, run.contact_force_N, rate,
                                             span_windows(run.position_m, run.span_m, analysis_spans))
    figures['long_window_mean_force_N'] = _or_none(long_window_mean, run.position_m, run.contact_force_N, run.span_m)
    figures['collector_acceleration_std_m_per_s2'] = _or_none(filtered_std, run.collector_acceleration_m_per_s2,
                                                              run.position_m, rate, section)
    mask = inside(run.position_m, section)
    command = np.asarray(run.commanded_force_N, dtype=float)
    figures['control_force_rms_N'] = rms(command[mask])
    figures['control_force_max_abs_N'] = float(np.max(np.abs(command[mask]))) if mask.any() else 0.0
    figures['control_force_dominant_frequency_Hz'] = dominant_frequency(command, run.position_m, run.span_m,
                                                                        run.dt_s)
    switches, longest = count_actions(command[mask], run.dt_s)
    figures['actuator_switches'] = switches
    figures['actuator_longest_hold_s'] = longest
    figures['estimator_rmse'] = estimator_rmse(run.estimated_state, run.pantograph_displacement_m,
                                               run.pantograph_velocity_m_per_s, mask)
    return figures


def compare_runs(passive, active):
    """The paper's figures of merit of one controlled run against its passive twin (two :func:`run_figures`)."""
    return {
        'contact_force_std_reduction_percent': std_reduction_percent(passive['std_N'], active['std_N']),
        'collector_acceleration_std_reduction_percent': std_reduction_percent(
            passive['collector_acceleration_std_m_per_s2'], active['collector_acceleration_std_m_per_s2']),
        'mean_force_change_N': active['long_window_mean_force_N'] - passive['long_window_mean_force_N'],
        'section_mean_force_change_N': active['mean_force_N'] - passive['mean_force_N'],
        'passive_std_N': passive['std_N'], 'active_std_N': active['std_N'],
        'passive_mean_N': passive['mean_force_N'], 'active_mean_N': active['mean_force_N'],
        'passive_max_N': passive['actual_max_N'], 'active_max_N': active['actual_max_N'],
        'passive_min_N': passive['actual_min_N'], 'active_min_N': active['actual_min_N'],
        'control_force_rms_N': active['control_force_rms_N'],
    }


def passive_time_percent(passive_control_steps, control_steps):
    """Share of the control instants at which the safety supervisor held the passive force, in %."""
    return 100.0 * passive_control_steps / control_steps if control_steps else 0.0
