"""EN 50318 statistics of a run (EN 50318:2002, clause 7 / Annex A acceptance table).

The contact force is low-passed at 20 Hz (4th-order Butterworth, applied forward and backward
so it adds no phase lag: scipy.signal.sosfiltfilt) over the whole record, then evaluated over the
analysis section only: by default the two central spans of the modelled line, far from the
anchors at both ends. Statistical extremes are mean +/- 3 sigma. Loss of contact is the share of
the section's time with zero (unfiltered) contact force. The uplift at support is the largest
contact-wire uplift at any support inside the section, over the whole run.
"""
import numpy as np
import scipy.signal

from panto_msgs_py.errors import PantoInputError

STATISTIC_KEYS = ('mean_force_N', 'std_N', 'stat_max_N', 'stat_min_N', 'actual_max_N', 'actual_min_N',
                  'max_uplift_at_support_mm', 'loss_of_contact_percent')


def central_section(line_length_m, span_m, analysis_spans=2):
    """[start, end] of the ``analysis_spans`` spans centred on the line."""
    centre = 0.5 * line_length_m
    half = 0.5 * analysis_spans * span_m
    return centre - half, centre + half


def lowpass(signal, sample_rate_hz, cutoff_hz=20.0, order=4):
    """Zero-phase Butterworth low-pass (the standard's 0-20 Hz band)."""
    if cutoff_hz >= 0.5 * sample_rate_hz:
        return np.asarray(signal, dtype=float).copy()
    sos = scipy.signal.butter(order, cutoff_hz, fs=sample_rate_hz, output='sos')
    return scipy.signal.sosfiltfilt(sos, np.asarray(signal, dtype=float))


def contact_force_statistics(position_m, contact_force_N, sample_rate_hz, section, cutoff_hz=20.0):
    """Force statistics over the section: mean, sigma, mean +/- 3 sigma, actual extremes, loss of contact %."""
    position = np.asarray(position_m)
    force = np.asarray(contact_force_N, dtype=float)
    inside = (position >= section[0]) & (position <= section[1])
    if inside.sum() < 10:
        raise PantoInputError(f'the analysis section [{section[0]:g}, {section[1]:g}] m holds too few samples; '
                              'run more spans or a longer distance')
    filtered = lowpass(force, sample_rate_hz, cutoff_hz)[inside]
    mean = float(filtered.mean())
    std = float(filtered.std())
    return {
        'mean_force_N': mean,
        'std_N': std,
        'stat_max_N': mean + 3.0 * std,
        'stat_min_N': mean - 3.0 * std,
        'actual_max_N': float(filtered.max()),
        'actual_min_N': float(filtered.min()),
        'loss_of_contact_percent': float(100.0 * np.mean(force[inside] <= 0.0)),
    }


def en50318_statistics(position_m, contact_force_N, support_uplift_m, support_positions_m, sample_rate_hz, section,
                       cutoff_hz=20.0):
    """All eight EN 50318 statistics, keyed as in shared/data/en50318_2002_reference.yaml."""
    stats = contact_force_statistics(position_m, contact_force_N, sample_rate_hz, section, cutoff_hz)
    supports = np.asarray(support_positions_m)
    in_section = (supports >= section[0] - 1e-9) & (supports <= section[1] + 1e-9)
    uplift = np.asarray(support_uplift_m)[:, in_section]
    stats['max_uplift_at_support_mm'] = float(1e3 * uplift.max()) if uplift.size else float('nan')
    return {key: stats[key] for key in STATISTIC_KEYS}


def normalized(value, low, high):
    """y* of Zhang et al. 2019, Eq. (5): 0 at the lower, 1 at the upper limit of the standard's range.

    A zero-width range (loss of contact [0, 0]) gives 0.5 when the value sits on it.
    """
    if high == low:
        return 0.5 if value == low else (float('inf') if value > high else float('-inf'))
    return (value - low) / (high - low)


def std_reduction_percent(passive, active):
    """Reduction of a standard deviation, in % of the passive one (positive = better)."""
    return 100.0 * (passive - active) / passive
