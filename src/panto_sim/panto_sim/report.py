"""``panto report RUN.mcap [OTHER.mcap ...]``: what a recorded run says, without re-simulating.

For each run (an MCAP file written by the offline runner or the recorder node):

* the EN 50318 statistics, computed by the same :func:`panto_sim.metrics.en50318_statistics` the
  plant's runner uses, on the recorded ``plant/contact_force`` (force.z), the positions of
  ``plant/contact_point`` (point.x) and the uplift of ``plant/support_uplift``, at the sample
  rate 1/dt and over the central ``analysis_spans`` spans of the line (from the ``panto_run``
  metadata; else from the support names, the span and the first contact position), so a run's
  report equals ``RunResult.statistics()`` of the same run;
* the control force (``controller/actuator_force``): RMS and dominant frequency (peak of the
  Welch PSD, mean removed); the actuator actions (``count_actions`` on ``plant/applied_force``:
  number of switches, longest hold);
* the estimator RMSE of the 6 (2n) states when both ``plant/pantograph_state`` (truth) and
  ``estimator/state`` are present, over the whole run, matched by stamp.

With two runs or more, the first passive run is the reference (passive: metadata ``control`` is
``passive`` or ``off``; without metadata, the commanded-force RMS is below 1e-9 N) and every
other run is compared with it: sigma of the contact force (0-20 Hz, section), sigma of the
collector acceleration (unfiltered, section), both as reductions in % of the passive value, and
the change of the mean contact force.

Figures (PNG) and a Markdown summary go to ``runs/`` (``--out-dir``); ``--json`` prints one JSON
object. Bad input (missing file, not an MCAP file, no contact force) is one line, exit status 2.
"""
import argparse
import json
import math
import pathlib
import struct
import sys

import numpy as np

from panto_msgs_py import topics as T
from panto_msgs_py.errors import EXIT_BAD_INPUT, PantoInputError

MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFAULT_OUT_DIR = pathlib.Path('runs')
PASSIVE_COMMAND_RMS_N = 1e-9
DEFAULT_ANALYSIS_SPANS = 2


# ----------------------------------------------------------------------------------- loading

def _read(path):
    """read_run with every failure turned into one line."""
    from mcap.exceptions import McapError

    from panto_msgs_py.recording import read_run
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
    from panto_msgs_py.topics import resolve_topic_name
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


class Run:
    """One recorded run, as arrays on the contact-force stamps."""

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
        self.acceleration = self._series(T.COLLECTOR_ACCELERATION, 'z')
        self.commanded_N = self._series(T.ACTUATOR_FORCE, 'z')
        self.applied_N = self._series(T.APPLIED_FORCE, 'z')
        self.support_positions_m, self.support_uplift_m = self._supports()
        self.section_m = self._section()

    # -- raw series
    def _series(self, topic, field, required=False):
        if not _has(self.data, topic):
            if required:
                raise PantoInputError(f'{self.path}: no {topic} messages (needed for the positions)')
            return None
        entry = self.data[topic]
        return _aligned(self.t_ns, entry['t_ns'], entry[field])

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
                from panto_sim.params import load_line
                span = float(load_line(self.meta['line']).span_m)
            except PantoInputError:
                span = None
        if span is None and self.position_m is not None and np.isfinite(self.position_m[0]):
            span = 2.0 * float(self.position_m[0])   # the runner starts half a span into the line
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
            positions = [span * i for i in indices] if span is not None else [float('nan')] * uplift.shape[1]
        uplift = np.where(np.isfinite(uplift), uplift, -np.inf)   # a missing row never sets the maximum
        return np.asarray(positions, dtype=float), uplift

    def _section(self):
        from panto_sim.metrics import central_section
        section = _meta_json(self.meta, 'analysis_section_m')
        if section is not None and len(section) == 2:
            return float(section[0]), float(section[1])
        span = self._span_m()
        length = _meta_float(self.meta, 'line_length_m')
        if length is None and self.support_positions_m.size:
            length = float(np.nanmax(self.support_positions_m))
        if span is None or length is None:
            raise PantoInputError(f'{self.path}: cannot tell the line geometry (no panto_run metadata, no supports)')
        spans = int(_meta_float(self.meta, 'analysis_spans') or DEFAULT_ANALYSIS_SPANS)
        return central_section(length, span, spans)

    # -- derived
    @property
    def inside(self):
        return (self.position_m >= self.section_m[0]) & (self.position_m <= self.section_m[1])

    @property
    def is_passive(self):
        control = self.meta.get('control')
        if control in ('passive', 'off'):
            return True
        if control == 'on':
            return False
        return self.commanded_N is None or _rms(np.nan_to_num(self.commanded_N)) < PASSIVE_COMMAND_RMS_N

    def statistics(self):
        from panto_sim.metrics import en50318_statistics
        return en50318_statistics(self.position_m, self.contact_force_N, self.support_uplift_m,
                                  self.support_positions_m, 1.0 / self.dt_s, self.section_m)

    def acceleration_std(self):
        if self.acceleration is None:
            return None
        values = self.acceleration[self.inside]
        values = values[np.isfinite(values)]
        return float(values.std()) if values.size else None

    def control_force(self):
        if self.commanded_N is None:
            return None
        command = self.commanded_N[np.isfinite(self.commanded_N)]
        out = {'rms_N': _rms(command), 'max_abs_N': float(np.max(np.abs(command))) if command.size else 0.0,
               'dominant_frequency_Hz': None}
        frequencies, psd = _welch(command, 1.0 / self.dt_s)
        if psd is not None and psd[1:].size and np.max(psd[1:]) > 0:
            out['dominant_frequency_Hz'] = float(frequencies[1 + int(np.argmax(psd[1:]))])
        return out

    def actuator_actions(self):
        from panto_controller.actuation import count_actions
        if self.applied_N is None:
            return None
        applied = self.applied_N[np.isfinite(self.applied_N)]
        switches, longest = count_actions(applied, self.dt_s)
        return {'switches': switches, 'longest_interval_s': longest}

    def estimator_rmse(self):
        """RMSE of each state [x1, x1', ..., xn, xn'] (m, m/s) over the stamps present in both."""
        if not _has(self.data, T.ESTIMATOR_STATE) or not _has(self.data, T.PANTOGRAPH_STATE):
            return None
        estimate, truth = self.data[T.ESTIMATOR_STATE], self.data[T.PANTOGRAPH_STATE]
        if estimate['count'] == 0:
            return None
        true_position = _aligned(estimate['t_ns'], truth['t_ns'], truth['position'])
        true_velocity = _aligned(estimate['t_ns'], truth['t_ns'], truth['velocity'])
        rows = np.all(np.isfinite(true_position), axis=1) & np.all(np.isfinite(true_velocity), axis=1)
        if not rows.any():
            return None
        names = estimate.get('names') or truth.get('names')
        out = {}
        for j, name in enumerate(names):
            for label, est, tru in (('position_m', estimate['position'], true_position),
                                    ('velocity_m_per_s', estimate['velocity'], true_velocity)):
                if est.shape[1] <= j:
                    continue
                error = est[rows, j] - tru[rows, j]
                out[f'{name}.{label}'] = _rms(error)
        return out

    def estimates(self):
        """(t_s, estimate positions, velocities, true positions, velocities) or None."""
        if not _has(self.data, T.ESTIMATOR_STATE) or not _has(self.data, T.PANTOGRAPH_STATE):
            return None
        estimate, truth = self.data[T.ESTIMATOR_STATE], self.data[T.PANTOGRAPH_STATE]
        return (estimate['t_ns'] / 1e9, estimate['position'], estimate['velocity'],
                _aligned(estimate['t_ns'], truth['t_ns'], truth['position']),
                _aligned(estimate['t_ns'], truth['t_ns'], truth['velocity']), estimate.get('names', []))


def _rms(values):
    values = np.asarray(values, dtype=float)
    return float(math.sqrt(np.mean(values * values))) if values.size else 0.0


def _welch(values, sample_rate_hz):
    import scipy.signal
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size < 16:
        return None, None
    return scipy.signal.welch(values - values.mean(), fs=sample_rate_hz, nperseg=min(values.size, 4096))


# ---------------------------------------------------------------------------------- analysis

def analyse(run):
    """The report of one run as a JSON-able dict."""
    meta = run.meta
    entry = {
        'path': run.path, 'name': run.name, 'complete': run.complete,
        'role': 'passive' if run.is_passive else 'active',
        'mode': meta.get('mode'), 'line': meta.get('line'), 'pantograph': meta.get('pantograph'),
        'speed_kmh': _meta_float(meta, 'speed_kmh'), 'seed': meta.get('seed'),
        'parameter_digest': meta.get('parameter_digest'),
        'steps': int(len(run.t_ns) - 1), 'dt_s': run.dt_s,
        'analysis_section_m': list(run.section_m),
        'statistics': run.statistics(),
        'collector_acceleration_std_m_per_s2': run.acceleration_std(),
        'control_force': run.control_force(),
        'actuator_actions': run.actuator_actions(),
        'estimator_rmse': run.estimator_rmse(),
    }
    return entry


def compare(passive, active):
    """Reduction of ``active`` against ``passive`` (two :func:`analyse` entries)."""
    from panto_sim.metrics import std_reduction_percent
    p, a = passive['statistics'], active['statistics']
    out = {
        'passive': passive['name'], 'active': active['name'],
        'contact_force_std_passive_N': p['std_N'], 'contact_force_std_active_N': a['std_N'],
        'contact_force_std_reduction_percent': std_reduction_percent(p['std_N'], a['std_N']),
        'mean_force_change_N': a['mean_force_N'] - p['mean_force_N'],
        'mean_force_change_percent': 100.0 * (a['mean_force_N'] - p['mean_force_N']) / p['mean_force_N'],
    }
    pa, aa = passive['collector_acceleration_std_m_per_s2'], active['collector_acceleration_std_m_per_s2']
    out['collector_acceleration_std_passive_m_per_s2'] = pa
    out['collector_acceleration_std_active_m_per_s2'] = aa
    out['collector_acceleration_std_reduction_percent'] = (std_reduction_percent(pa, aa)
                                                           if pa is not None and aa is not None and pa > 0 else None)
    return out


def build_report(paths):
    """Load and analyse ``paths``; returns ``(runs, report dict)``."""
    runs = [Run(path) for path in paths]
    entries = [analyse(run) for run in runs]
    comparisons = []
    if len(entries) >= 2:
        reference = next((i for i, e in enumerate(entries) if e['role'] == 'passive'), 0)
        for i, entry in enumerate(entries):
            if i != reference:
                comparisons.append(compare(entries[reference], entry))
    return runs, {'runs': entries, 'comparisons': comparisons}


# ----------------------------------------------------------------------------------- figures

def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def write_figures(runs, report, out_dir, stem):
    """Contact force vs position, spectra, estimate vs truth; returns the PNG paths written."""
    from panto_sim.metrics import lowpass
    plt = _pyplot()
    out_dir = pathlib.Path(out_dir)
    written = []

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
    path = out_dir / f'{stem}_contact_force.png'
    figure.savefig(path, dpi=110)
    plt.close(figure)
    written.append(str(path))

    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for run in runs:
        frequencies, psd = _welch(run.contact_force_N[run.inside], 1.0 / run.dt_s)
        if psd is not None:
            axes[0].semilogy(frequencies, psd, linewidth=0.8, label=run.name)
        if run.commanded_N is not None and _rms(np.nan_to_num(run.commanded_N)) > PASSIVE_COMMAND_RMS_N:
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
    path = out_dir / f'{stem}_spectra.png'
    figure.savefig(path, dpi=110)
    plt.close(figure)
    written.append(str(path))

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
        path = out_dir / f'{stem}_estimates.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(str(path))
    return written


# ------------------------------------------------------------------------------------- output

def _fmt(value, digits=3):
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}f}' if math.isfinite(value) else str(value)
    return str(value)


def _table(rows, headers):
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    lines = ['| ' + ' | '.join(str(h).ljust(w) for h, w in zip(headers, widths)) + ' |',
             '|' + '|'.join('-' * (w + 2) for w in widths) + '|']
    lines += ['| ' + ' | '.join(str(c).ljust(w) for c, w in zip(row, widths)) + ' |' for row in rows]
    return lines


def format_report(report):
    """The report as Markdown lines (printed on stdout and written to the summary file)."""
    from panto_sim.metrics import STATISTIC_KEYS
    entries = report['runs']
    names = [e['name'] for e in entries]
    lines = ['# panto report', '']
    rows = [[e['name'], e['role'], e['mode'] or '-', e['line'] or '-', _fmt(e['speed_kmh'], 1), e['seed'] or '-',
             e['steps'], 'yes' if e['complete'] else 'cut short'] for e in entries]
    lines += _table(rows, ['run', 'role', 'mode', 'line', 'km/h', 'seed', 'steps', 'file'])
    section = entries[0]['analysis_section_m']
    lines += ['', f'## EN 50318 statistics (section {section[0]:g}-{section[1]:g} m, 0-20 Hz)', '']
    rows = [[key] + [_fmt(e['statistics'][key]) for e in entries] for key in STATISTIC_KEYS]
    rows.append(['collector_acceleration_std_m_per_s2'] + [_fmt(e['collector_acceleration_std_m_per_s2']) for e in entries])
    lines += _table(rows, ['statistic'] + names)
    for c in report['comparisons']:
        lines += ['', f'## {c["active"]} against {c["passive"]}', '']
        rows = [['contact force sigma', _fmt(c['contact_force_std_passive_N']), _fmt(c['contact_force_std_active_N']),
                 _fmt(c['contact_force_std_reduction_percent'], 1) + ' %'],
                ['collector acceleration sigma', _fmt(c['collector_acceleration_std_passive_m_per_s2']),
                 _fmt(c['collector_acceleration_std_active_m_per_s2']),
                 _fmt(c['collector_acceleration_std_reduction_percent'], 1) + ' %'],
                ['mean contact force change', '', _fmt(c['mean_force_change_N']) + ' N',
                 _fmt(c['mean_force_change_percent'], 2) + ' %']]
        lines += _table(rows, ['quantity', 'passive', 'active', 'reduction / change'])
    lines += ['', '## control and actuator', '']
    rows = []
    for e in entries:
        control, actions = e['control_force'] or {}, e['actuator_actions'] or {}
        rows.append([e['name'], _fmt(control.get('rms_N')), _fmt(control.get('max_abs_N')),
                     _fmt(control.get('dominant_frequency_Hz'), 2), _fmt(actions.get('switches')),
                     _fmt(actions.get('longest_interval_s'))])
    lines += _table(rows, ['run', 'u RMS [N]', 'max |u| [N]', 'dominant f [Hz]', 'actuator switches',
                           'longest hold [s]'])
    with_rmse = [e for e in entries if e['estimator_rmse']]
    if with_rmse:
        lines += ['', '## estimator RMSE (whole run; m, m/s)', '']
        keys = list(with_rmse[0]['estimator_rmse'])
        rows = [[key] + [_fmt(e['estimator_rmse'].get(key), 5) for e in with_rmse] for key in keys]
        lines += _table(rows, ['state'] + [e['name'] for e in with_rmse])
    if report.get('figures'):
        lines += ['', '## figures', ''] + [f'![{pathlib.Path(p).stem}]({pathlib.Path(p).name})' for p in report['figures']]
    return lines


def _clean(value):
    if isinstance(value, dict):
        return {key: _clean(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# ---------------------------------------------------------------------------------------- CLI

def add_report_parser(subparsers):
    """Add ``report`` to the ``panto`` sub-commands; returns the sub-parser (handler: :func:`run_report`)."""
    parser = subparsers.add_parser('report', help='statistics, reductions and figures of recorded runs (.mcap)')
    parser.add_argument('runs', nargs='+', metavar='RUN.mcap', help='recorded runs; the first passive one is the reference')
    parser.add_argument('--out-dir', default=None, help=f'where the PNG figures and the Markdown go (default {DEFAULT_OUT_DIR}/)')
    parser.add_argument('--name', default=None, help='file name stem of the outputs (default report_<first run>)')
    parser.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    parser.add_argument('--no-figures', action='store_true', help='do not write the PNG figures')
    parser.set_defaults(handler=run_report)
    return parser


def run_report(args):
    """Run ``panto report``; raises :class:`PantoInputError` (one line) on bad input, else returns 0."""
    runs, report = build_report(args.runs)
    out_dir = pathlib.Path(args.out_dir) if args.out_dir else DEFAULT_OUT_DIR
    stem = args.name or ('report_' + '_vs_'.join(run.name for run in runs[:3]))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PantoInputError(f'--out-dir {out_dir}: {error.strerror}') from None
    report['figures'] = [] if args.no_figures else write_figures(runs, report, out_dir, stem)
    summary = out_dir / f'{stem}.md'
    lines = format_report(report)
    summary.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    report['summary'] = str(summary)
    if args.json:
        print(json.dumps(_clean(report), indent=2, allow_nan=False))
    else:
        print('\n'.join(lines))
        print(f'\nsummary: {summary}')
    return 0


def main(argv=None):
    """``python -m panto_sim.report RUN.mcap ...``: the same as ``panto report``."""
    from panto_sim.cli import _Parser
    parser = _Parser(prog='panto', description='panto report')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    add_report_parser(commands)
    args = parser.parse_args(['report', *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.handler(args)
    except PantoInputError as error:
        print(f'panto report: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == '__main__':
    sys.exit(main())
