"""``panto report RUN.mcap [OTHER.mcap ...]``: what a recorded run says, without re-simulating.

Each run (an MCAP file written by the offline runner or the recorder node) is read back into the
same time-series type the offline runner returns (:class:`panto_sim.offline.RunResult`) on the
contact-force stamps: positions from ``plant/contact_point``, the contact force, the collector
acceleration, the commanded force (``controller/actuator_force``, held between control instants),
the support uplifts, the true pantograph state and the estimates (``estimator/state``, at the
control instants). Its figures of merit are then those of :func:`panto_sim.metrics.run_figures`,
the very function ``panto simulate`` prints, over the section recorded in the ``panto_run``
metadata (else the central ``analysis_spans`` spans of the geometry found in the file).

With two runs or more, the first passive run is the reference (passive: metadata ``control`` is
``off`` or ``passive``; without metadata, the commanded-force RMS is below 1e-9 N) and every other
run is compared with it by :func:`panto_sim.metrics.compare_runs`, the function ``panto experiment``
uses.

Figures (PNG) and a Markdown summary go to ``runs/`` (``--out-dir``); ``--json`` prints one JSON
object. Bad input (missing file, not an MCAP file, no contact force) is one line, exit status 2.
"""
import json
import math
import pathlib
import struct

import numpy as np
from mcap.exceptions import McapError

from panto_msgs_py import topics as T
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.output_files import atomic_output, prepare_output, safe_file_stem
from panto_msgs_py.recording import read_run
from panto_msgs_py.topics import resolve_topic_name
from panto_sim.metrics import (DEFAULT_ANALYSIS_SPANS, STATISTIC_KEYS, central_section, compare_runs, lowpass, rms,
                               run_figures)
from panto_sim.loop_latency import HISTOGRAM_EDGES_MS
from panto_sim.offline import RunResult
from panto_sim.params import load_line
from panto_sim.workbench.figures import pyplot, save_figure
from panto_sim.workbench.tables import markdown_table

MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFAULT_OUT_DIR = pathlib.Path('runs')
PASSIVE_COMMAND_RMS_N = 1e-9


# ----------------------------------------------------------------------------------- loading

def _read(path):
    """read_run with every failure turned into one line."""
    path = pathlib.Path(path)
    if not path.exists():
        raise PantoInputError(f'{path}: no such file')
    if not path.is_file():
        raise PantoInputError(f'{path}: is not a file')
    with open(path, 'rb') as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise PantoInputError(f'{path}: not an MCAP file')
    try:
        run = read_run(path)
    except (McapError, ValueError, KeyError, struct.error) as error:
        raise PantoInputError(f'{path}: unreadable MCAP file ({" ".join(str(error).split()) or type(error).__name__})') from None
    if not _has(run, T.CONTACT_FORCE) or run[T.CONTACT_FORCE]['count'] == 0:
        raise PantoInputError(f'{path}: no {T.CONTACT_FORCE} messages, so no panto run to report on')
    return run


def _has(data, topic):
    """Is ``topic`` (relative or absolute) in a :class:`~panto_msgs_py.recording.RunData`?"""
    return topic in data or resolve_topic_name(topic) in data


def _meta_float(meta, key):
    try:
        value = float(meta[key])
    except (KeyError, TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _meta_json(meta, key):
    try:
        return json.loads(meta[key])
    except (KeyError, TypeError, ValueError):
        return None


def _aligned(reference_t, t, values):
    """``values`` at the stamps ``reference_t`` (rows missing there are NaN)."""
    values = np.asarray(values, dtype=float)
    if len(t) == len(reference_t) and np.array_equal(t, reference_t):
        return values
    index = np.searchsorted(t, reference_t)
    index = np.clip(index, 0, max(len(t) - 1, 0))
    found = (len(t) > 0) & (np.asarray(t)[index] == reference_t) if len(t) else np.zeros(len(reference_t), bool)
    out = np.full((len(reference_t),) + values.shape[1:], np.nan)
    if len(t):
        out[found] = values[index[found]]
    return out


def _held(values):
    """NaN rows replaced by the last value before them (a command holds between control instants)."""
    values = np.asarray(values, dtype=float)
    index = np.where(np.isfinite(values), np.arange(len(values)), 0)
    np.maximum.accumulate(index, out=index)
    return values[index]


class Run:
    """One recorded run: its metadata and its time series as a RunResult on the contact-force stamps."""

    def __init__(self, path):
        self.path = str(path)
        self.name = pathlib.Path(path).stem
        self.data = data = _read(path)
        self.metadata = data.metadata or {}
        self.meta = self.metadata.get('panto_run', {})
        force = data[T.CONTACT_FORCE]
        self.t_ns = force['t_ns']
        self.contact_force_N = force['z']
        self.complete = bool(data.complete)
        self.dt_s = self._dt_s()
        self.position_m = self._series(T.CONTACT_POINT, 'x', required=True)
        self.commanded_N = self._series(T.ACTUATOR_FORCE, 'z')
        self.support_positions_m, self.support_uplift_m = self._supports()
        self.span_m = self._span_m()
        self.section_m = self._section()
        self.analysis_spans = int(_meta_float(self.meta, 'analysis_spans') or DEFAULT_ANALYSIS_SPANS)
        self.series = self._run_result()

    # -- raw series
    def _series(self, topic, field, required=False):
        if not _has(self.data, topic):
            if required:
                raise PantoInputError(f'{self.path}: no {topic} messages (needed for the positions)')
            return None
        entry = self.data[topic]
        return _aligned(self.t_ns, entry['t_ns'], entry[field])

    def _or_nan(self, values, shape=()):
        return values if values is not None else np.full((len(self.t_ns),) + shape, np.nan)

    def _run_result(self):
        masses = len(self.data[T.PANTOGRAPH_STATE].get('names', ())) if _has(self.data, T.PANTOGRAPH_STATE) else 0
        true_position = self._or_nan(self._series(T.PANTOGRAPH_STATE, 'position'), (masses,))
        true_velocity = self._or_nan(self._series(T.PANTOGRAPH_STATE, 'velocity'), (masses,))
        estimated = None
        if _has(self.data, T.ESTIMATOR_STATE) and self.data[T.ESTIMATOR_STATE]['count']:
            position = self._series(T.ESTIMATOR_STATE, 'position')
            velocity = self._series(T.ESTIMATOR_STATE, 'velocity')
            estimated = np.empty((len(self.t_ns), 2 * position.shape[1]))
            estimated[:, 0::2] = position
            estimated[:, 1::2] = velocity
        commanded = _held(self.commanded_N) if self.commanded_N is not None else np.zeros(len(self.t_ns))
        uplift = self.support_uplift_m
        return RunResult(
            dt_s=self.dt_s, speed_kmh=_meta_float(self.meta, 'speed_kmh') or float('nan'), time_s=self.t_ns / 1e9,
            position_m=self.position_m, contact_force_N=self.contact_force_N,
            collector_acceleration_m_per_s2=self._or_nan(self._series(T.COLLECTOR_ACCELERATION, 'z')),
            pantograph_displacement_m=true_position, pantograph_velocity_m_per_s=true_velocity,
            commanded_force_N=commanded, applied_force_N=self._or_nan(self._series(T.APPLIED_FORCE, 'z')),
            wire_height_m=self._or_nan(self._series(T.CONTACT_POINT, 'z')),
            support_positions_m=self.support_positions_m,
            support_uplift_max_m=uplift.max(axis=0) if uplift.shape[0] else np.full(uplift.shape[1], -np.inf),
            section_m=self.section_m, span_m=self.span_m,
            line_length_m=_meta_float(self.meta, 'line_length_m') or float('nan'),
            uplift_force_N=_meta_float(self.meta, 'uplift_force_N') or float('nan'),
            estimated_state=estimated)

    def _dt_s(self):
        dt = _meta_float(self.meta, 'dt_s')
        if dt is not None and dt > 0:
            return dt
        steps = np.diff(self.t_ns)
        steps = steps[steps > 0]
        if steps.size == 0:
            raise PantoInputError(f'{self.path}: one contact-force sample only, no time step')
        return int(np.median(steps)) / 1e9

    def _span_m(self):
        span = _meta_float(self.meta, 'span_m')
        if span is None and self.meta.get('line'):
            try:
                span = float(load_line(self.meta['line']).span_m)
            except PantoInputError:
                span = None
        if span is None and self.position_m is not None and np.isfinite(self.position_m[0]):
            span = 2.0 * float(self.position_m[0])   # the runner starts half a span into the line
        if span is None:
            raise PantoInputError(f'{self.path}: cannot tell the span length (no panto_run metadata)')
        return span

    def _supports(self):
        if not _has(self.data, T.SUPPORT_UPLIFT):
            return np.zeros(0), np.zeros((len(self.t_ns), 0))
        entry = self.data[T.SUPPORT_UPLIFT]
        uplift = _aligned(self.t_ns, entry['t_ns'], entry['position'])
        positions = _meta_json(self.meta, 'support_positions_m')
        if positions is None or len(positions) != uplift.shape[1]:
            span = self._span_m()
            names = entry.get('names', [])
            indices = [int(n.split('_')[-1]) if n.startswith('support_') else i for i, n in enumerate(names)]
            positions = [span * i for i in indices]
        uplift = np.where(np.isfinite(uplift), uplift, -np.inf)   # a missing row never sets the maximum
        return np.asarray(positions, dtype=float), uplift

    def _section(self):
        section = _meta_json(self.meta, 'analysis_section_m')
        if section is not None and len(section) == 2:
            return float(section[0]), float(section[1])
        length = _meta_float(self.meta, 'line_length_m')
        if length is None and self.support_positions_m.size:
            length = float(np.nanmax(self.support_positions_m))
        if length is None:
            raise PantoInputError(f'{self.path}: cannot tell the line geometry (no panto_run metadata, no supports)')
        spans = int(_meta_float(self.meta, 'analysis_spans') or DEFAULT_ANALYSIS_SPANS)
        return central_section(length, self.span_m, spans)

    # -- derived
    @property
    def inside(self):
        return (self.position_m >= self.section_m[0]) & (self.position_m <= self.section_m[1])

    @property
    def status(self):
        """``complete``, ``diverged: ...`` or ``interrupted`` (cut short, or fewer steps than the run planned)."""
        end = self.metadata.get('panto_run_end', {})
        if end.get('status'):
            return end['status']
        if not self.complete:
            return 'interrupted'
        planned = _meta_float(self.meta, 'total_steps')
        return 'interrupted' if planned is not None and len(self.t_ns) - 1 < planned else 'complete'

    @property
    def is_passive(self):
        control = self.meta.get('control')
        if control in ('passive', 'off'):
            return True
        if control == 'on':
            return False
        return self.commanded_N is None or rms(np.nan_to_num(self.commanded_N)) < PASSIVE_COMMAND_RMS_N

    def estimates(self):
        """(t_s, estimate positions, velocities, true positions, velocities, names) at the estimate stamps, or None."""
        if not _has(self.data, T.ESTIMATOR_STATE) or not _has(self.data, T.PANTOGRAPH_STATE):
            return None
        estimate, truth = self.data[T.ESTIMATOR_STATE], self.data[T.PANTOGRAPH_STATE]
        return (estimate['t_ns'] / 1e9, estimate['position'], estimate['velocity'],
                _aligned(estimate['t_ns'], truth['t_ns'], truth['position']),
                _aligned(estimate['t_ns'], truth['t_ns'], truth['velocity']), estimate.get('names', []))


def _welch(values, sample_rate_hz):
    """Welch PSD of a whole record for the spectra figure (the dominant frequency is metrics'), or (None, None)."""
    import scipy.signal          # lazy: only the figures need it here
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size < 16:
        return None, None
    return scipy.signal.welch(values - values.mean(), fs=sample_rate_hz, nperseg=min(values.size, 4096))


# ---------------------------------------------------------------------------------- analysis

def analyse(run):
    """The report of one run as a JSON-able dict; ``statistics`` holds what ``panto simulate --json`` prints."""
    meta = run.meta
    status = run.status
    return {
        'path': run.path, 'name': run.name, 'complete': run.complete, 'status': status,
        'skipped_chunks': [str(chunk) for chunk in run.data.skipped],
        'ignored_channels': list(run.data.foreign),
        'role': 'passive' if run.is_passive else 'active',
        'mode': meta.get('mode'), 'line': meta.get('line'), 'pantograph': meta.get('pantograph'),
        'speed_kmh': _meta_float(meta, 'speed_kmh'), 'seed': meta.get('seed'),
        'parameter_digest': meta.get('parameter_digest'),
        'steps': int(len(run.t_ns) - 1), 'dt_s': run.dt_s,
        'analysis_section_m': list(run.section_m),
        # a diverged or interrupted run gets no EN 50318 statistics: its numbers describe no run of the line
        'statistics': run_figures(run.series, run.analysis_spans) if status == 'complete' else None,
        'loop_latency': loop_latency_summary(run),
    }


def loop_latency_ms(run):
    """The recorded ``plant/loop_latency`` of a SIL run in ms (one per control instant), or None (offline run)."""
    if not _has(run.data, T.LOOP_LATENCY) or run.data[T.LOOP_LATENCY]['count'] == 0:
        return None
    values = run.data[T.LOOP_LATENCY]['position'].reshape(-1)        # batches of instants, in order
    return values[np.isfinite(values)] * 1e3


def loop_latency_summary(run):
    """samples, p50/p99/max [ms] of the recorded loop latency (panto_sim.loop_latency), or None."""
    values = loop_latency_ms(run)
    if values is None:
        return None
    return {'samples': int(values.size), 'p50_ms': float(np.percentile(values, 50)),
            'p99_ms': float(np.percentile(values, 99)), 'max_ms': float(values.max())}


def compare(passive, active):
    """``active`` against ``passive`` (two :func:`analyse` entries): :func:`panto_sim.metrics.compare_runs`."""
    out = {'passive': passive['name'], 'active': active['name']}
    out.update(compare_runs(passive['statistics'], active['statistics']))
    return out


#: What must agree for a reduction to mean anything (the metadata keys of ``panto_run``).
SCENARIO_KEYS = ('line', 'pantograph', 'speed_kmh', 'spans', 'dt_s', 'element_length_m', 'unevenness_m',
                 'analysis_section_m')


def scenario_differences(passive, active):
    """``key (passive vs active)`` for every scenario key two runs' metadata disagree on."""
    return [f'{key} ({passive.meta.get(key)} vs {active.meta.get(key)})' for key in SCENARIO_KEYS
            if key in passive.meta and key in active.meta and passive.meta[key] != active.meta[key]]


def build_report(paths):
    """Load and analyse ``paths``; returns ``(runs, report dict)``.

    Roles come from the recordings' metadata (``control``), not their order: the first complete
    passive run is the reference, and each complete active run is compared with it; a pair whose
    scenarios differ is still compared, with a note naming what differs.
    """
    runs = [Run(path) for path in paths]
    entries = [analyse(run) for run in runs]
    comparisons, notes = [], []
    complete = [i for i, e in enumerate(entries) if e['statistics'] is not None]
    for i, entry in enumerate(entries):
        if i not in complete:
            notes.append(f'{entry["name"]}: {entry["status"]}; no statistics from it')
        notes += [f'{entry["name"]}: {chunk}; the report reads what remains' for chunk in entry['skipped_chunks']]
        if entry['ignored_channels']:
            notes.append(f'{entry["name"]}: ignored channels that are not ROS 2: {", ".join(entry["ignored_channels"])}')
    reference = next((i for i in complete if entries[i]['role'] == 'passive'), None)
    if reference is not None:
        for i in complete:
            if entries[i]['role'] == 'active':
                comparison = compare(entries[reference], entries[i])
                differences = scenario_differences(runs[reference], runs[i])
                if differences:
                    comparison['note'] = 'different scenarios: ' + ', '.join(differences)
                    notes.append(f'{entries[i]["name"]} against {entries[reference]["name"]}: {comparison["note"]}')
                comparisons.append(comparison)
    elif len(entries) >= 2 and complete:
        notes.append('no complete passive run among the recordings: nothing to compare against')
    return runs, {'runs': entries, 'comparisons': comparisons, 'notes': notes}


# ----------------------------------------------------------------------------------- figures

FIGURE_KINDS = ('contact_force', 'spectra', 'estimates', 'loop_latency')


def _save(figure, path, overwrite):
    with atomic_output(path, overwrite=overwrite, what='report output') as temporary:
        save_figure(figure, temporary)
    return str(path)


def write_figures(runs, report, out_dir, stem, overwrite=False):
    """Contact force vs position, spectra, estimate vs truth of the complete runs; returns the PNG paths written."""
    plt = pyplot()
    out_dir = pathlib.Path(out_dir)
    written = []
    pairs = [(run, entry) for run, entry in zip(runs, report['runs']) if entry['statistics'] is not None]
    if not pairs:
        return written
    runs = [run for run, _ in pairs]
    report = dict(report, runs=[entry for _, entry in pairs])

    figure, axis = plt.subplots(figsize=(10, 4))
    for run, entry in zip(runs, report['runs']):
        axis.plot(run.position_m, lowpass(run.contact_force_N, 1.0 / run.dt_s), linewidth=0.8,
                  label=f'{run.name} ({"with" if entry["role"] == "active" else "without"} control)')
    section = runs[0].section_m
    axis.axvspan(section[0], section[1], color='0.9', label='analysis section')
    axis.set_xlabel('position along the line [m]')
    axis.set_ylabel('contact force, 0-20 Hz [N]')
    axis.set_title('contact force')
    axis.legend(loc='upper right', fontsize=8)
    axis.grid(True, linewidth=0.3)
    figure.tight_layout()
    written.append(_save(figure, out_dir / f'{stem}_contact_force.png', overwrite))

    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for run in runs:
        frequencies, psd = _welch(run.contact_force_N[run.inside], 1.0 / run.dt_s)
        if psd is not None:
            axes[0].semilogy(frequencies, psd, linewidth=0.8, label=run.name)
        if run.commanded_N is not None and rms(np.nan_to_num(run.commanded_N)) > PASSIVE_COMMAND_RMS_N:
            frequencies, psd = _welch(run.commanded_N, 1.0 / run.dt_s)
            if psd is not None:
                axes[1].semilogy(frequencies, psd, linewidth=0.8, label=run.name)
    for axis, title, unit in ((axes[0], 'contact force (section)', 'N^2/Hz'), (axes[1], 'control force', 'N^2/Hz')):
        axis.set_xlim(0, 50)
        axis.set_xlabel('frequency [Hz]')
        axis.set_ylabel(f'PSD [{unit}]')
        axis.set_title(title)
        axis.grid(True, linewidth=0.3)
        if axis.lines:
            axis.legend(fontsize=8)
    figure.tight_layout()
    written.append(_save(figure, out_dir / f'{stem}_spectra.png', overwrite))

    with_estimates = [(run, run.estimates()) for run in runs if run.estimates() is not None]
    if with_estimates:
        run, (t, position, velocity, true_position, true_velocity, names) = with_estimates[0]
        count = position.shape[1]
        figure, axes = plt.subplots(count, 2, figsize=(10, 2.2 * count), squeeze=False, sharex=True)
        for j in range(count):
            label = names[j] if j < len(names) else f'mass_{j + 1}'
            for column, (est, tru, unit) in enumerate(((position, true_position, 'm'), (velocity, true_velocity, 'm/s'))):
                axis = axes[j, column]
                axis.plot(t, tru[:, j], linewidth=0.8, label='truth')
                axis.plot(t, est[:, j], linewidth=0.6, label='estimate')
                axis.set_ylabel(f'{label} [{unit}]', fontsize=8)
                axis.grid(True, linewidth=0.3)
        axes[0, 0].legend(fontsize=8)
        axes[-1, 0].set_xlabel('time [s]')
        axes[-1, 1].set_xlabel('time [s]')
        figure.suptitle(f'estimate vs truth: {run.name}')
        figure.tight_layout()
        written.append(_save(figure, out_dir / f'{stem}_estimates.png', overwrite))

    with_latency = [(run, loop_latency_ms(run)) for run in runs if loop_latency_ms(run) is not None]
    if with_latency:       # SIL recordings only: the wall-clock loop latency per control instant
        figure, axes = plt.subplots(1, 2, figsize=(10, 4))
        edges = [edge for edge in HISTOGRAM_EDGES_MS if np.isfinite(edge) and edge > 0.0]
        for run, values in with_latency:
            axes[0].plot(np.arange(values.size), values, linewidth=0.5, label=run.name)
            axes[1].hist(np.clip(values, edges[0], edges[-1]), bins=np.array(edges), histtype='step', label=run.name)
        axes[0].set_xlabel('control instant (answered ones, in order)')
        axes[0].set_ylabel('state publish -> force arrival [ms]')
        axes[0].set_yscale('log')
        axes[1].set_xscale('log')
        axes[1].set_xlabel('loop latency [ms]')
        axes[1].set_ylabel('control instants')
        for axis in axes:
            axis.grid(True, linewidth=0.3)
            axis.legend(fontsize=8)
        figure.suptitle('loop latency (wall clock)')
        figure.tight_layout()
        written.append(_save(figure, out_dir / f'{stem}_loop_latency.png', overwrite))
    return written


# ------------------------------------------------------------------------------------- output

def _fmt(value, digits=3):
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}f}' if math.isfinite(value) else str(value)
    return str(value)


def format_report(report):
    """The report as Markdown lines (printed on stdout and written to the summary file)."""
    every = report['runs']
    lines = ['# panto report', '']
    rows = [[e['name'], e['role'], e['mode'] or '-', e['line'] or '-', _fmt(e['speed_kmh'], 1), e['seed'] or '-',
             e['steps'], e['status'] if e['complete'] else f'{e["status"]} (file cut short)'] for e in every]
    lines += markdown_table(rows, ['run', 'role', 'mode', 'line', 'km/h', 'seed', 'steps', 'run'])
    lines += [f'- {note}' for note in report.get('notes', [])]
    entries = [e for e in every if e['statistics'] is not None]
    if not entries:
        return lines
    names = [e['name'] for e in entries]
    section = entries[0]['analysis_section_m']
    lines += ['', f'## EN 50318 statistics (section {section[0]:g}-{section[1]:g} m, 0-20 Hz)', '']
    keys = STATISTIC_KEYS + ('collector_acceleration_std_m_per_s2', 'long_window_mean_force_N')
    rows = [[key] + [_fmt(e['statistics'][key]) for e in entries] for key in keys]
    rows.append(['std_N over every 2-span window'] + [
        f"{_fmt(e['statistics']['std_N_window_range'][0])}-{_fmt(e['statistics']['std_N_window_range'][1])}"
        for e in entries])
    lines += markdown_table(rows, ['statistic'] + names)
    for c in report['comparisons']:
        lines += ['', f'## {c["active"]} against {c["passive"]}', '']
        rows = [['contact force sigma (section)', _fmt(c['passive_std_N']), _fmt(c['active_std_N']),
                 _fmt(c['contact_force_std_reduction_percent'], 1) + ' %'],
                ['collector acceleration sigma (section, 0-20 Hz)', '', '',
                 _fmt(c['collector_acceleration_std_reduction_percent'], 1) + ' %'],
                ['mean contact force change (long window)', '', '', _fmt(c['mean_force_change_N']) + ' N'],
                ['mean contact force change (section)', _fmt(c['passive_mean_N']), _fmt(c['active_mean_N']),
                 _fmt(c['section_mean_force_change_N']) + ' N']]
        lines += markdown_table(rows, ['quantity', 'passive', 'active', 'reduction / change'])
    lines += ['', '## control force (section; dominant frequency over the long window)', '']
    rows = [[e['name'], _fmt(e['statistics']['control_force_rms_N']), _fmt(e['statistics']['control_force_max_abs_N']),
             _fmt(e['statistics']['control_force_dominant_frequency_Hz'], 2), _fmt(e['statistics']['actuator_switches']),
             _fmt(e['statistics']['actuator_longest_hold_s'])] for e in entries]
    lines += markdown_table(rows, ['run', 'u RMS [N]', 'max |u| [N]', 'dominant f [Hz]', 'switches', 'longest hold [s]'])
    with_rmse = [e for e in entries if e['statistics']['estimator_rmse']]
    if with_rmse:
        lines += ['', '## estimator RMSE (section; m, m/s)', '']
        keys = list(with_rmse[0]['statistics']['estimator_rmse'])
        rows = [[key] + [_fmt(e['statistics']['estimator_rmse'].get(key), 5) for e in with_rmse] for key in keys]
        lines += markdown_table(rows, ['state'] + [e['name'] for e in with_rmse])
    with_latency = [e for e in every if e.get('loop_latency')]
    if with_latency:
        lines += ['', '## loop latency (wall clock, state publish -> force arrival)', '']
        rows = [[e['name'], e['loop_latency']['samples'], _fmt(e['loop_latency']['p50_ms']),
                 _fmt(e['loop_latency']['p99_ms']), _fmt(e['loop_latency']['max_ms'])] for e in with_latency]
        lines += markdown_table(rows, ['run', 'control instants', 'p50 [ms]', 'p99 [ms]', 'max [ms]'])
    if report.get('figures'):
        lines += ['', '## figures', ''] + [f'![{pathlib.Path(p).stem}]({pathlib.Path(p).name})' for p in report['figures']]
    return lines


def json_clean(value):
    """``value`` with numpy scalars as Python numbers and NaN/infinities as None (strict JSON)."""
    if isinstance(value, dict):
        return {key: json_clean(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_clean(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def report_runs(paths, *, out_dir=None, name=None, figures=True, overwrite=False):
    """``panto report``: read, analyse and compare ``paths``; write the figures and the Markdown summary.

    Every output is checked first (an existing one is refused unless ``overwrite``) and written to a
    temporary name, moved into place when complete. Returns ``(report dict, Markdown lines)``;
    raises :class:`PantoInputError` (one line) on bad input.
    """
    runs, report = build_report(paths)
    out_dir = pathlib.Path(out_dir) if out_dir else DEFAULT_OUT_DIR
    stem = safe_file_stem(name, '--name') if name else 'report_' + '_vs_'.join(run.name for run in runs[:3])
    summary = out_dir / f'{stem}.md'
    targets = [summary] + ([out_dir / f'{stem}_{kind}.png' for kind in FIGURE_KINDS] if figures else [])
    for target in targets:
        prepare_output(target, overwrite=overwrite, what='report output')
    report['figures'] = write_figures(runs, report, out_dir, stem, overwrite) if figures else []
    lines = format_report(report)
    with atomic_output(summary, overwrite=overwrite, what='report output') as temporary:
        temporary.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    report['summary'] = str(summary)
    return json_clean(report), lines
