"""``panto experiment controllers``: every built-in controller on the same plant, sensors, estimator and seeds.

For each speed (280/320/360 km/h) the passive run (seed-independent: the plant is deterministic
and u = 0) is the reference of every controlled run of every seed. Each figure of merit comes
from panto_sim.metrics. Every sigma reduction is given

* over the long window (all but the first and the last span: ``long_window``), mean ± spread
  over the seeds, and
* over every 2-span window of the long window (``span_windows``) window by window against the
  passive run's same window, mean ± spread over all windows and seeds: on one 12-span run the
  passive sigma alone differs by 4-19 % between such windows, so a one-window reduction carries
  that much noise.

Mean-force change is over the long window; max/min force, control-force RMS / max |u| and the
estimator RMSE are over the analysis section (the two central spans), as ``panto simulate`` gives
them. The paper's numbers (Sec. IV-B, one 2-span window) stand beside ``hinf``.

Sensor sets (``hinf``, every speed and seed): the estimator on the displacements only (the paper)
and on the displacements plus a contact-force load cell of noise sigma ``load_cell_noise_N``
(Scenario.load_cell_noise_N), estimator RMSE over the analysis section against the paper's
0.0006 m and 0.0186 / 0.0346 / 0.0268 m/s (360 km/h).
"""
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np

from panto_controller.baselines import BUILTINS
from panto_sim.metrics import (compare_runs, estimator_rmse_keys, filtered_std, long_window, lowpass, span_windows,
                               std_reduction_percent, window_stds)
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.figures import pyplot, save_figure
from panto_sim.workbench.loop import run
from panto_sim.workbench.scenario import Scenario
from panto_sim.workbench.tables import markdown_table, mean_and_spread

SPEEDS = (280.0, 320.0, 360.0)
CONTROLLERS = tuple(name for name in BUILTINS if name != 'passive')
PAPER_HINF = {'280': {'contact_force_std_reduction_percent': 29.55, 'collector_acceleration_std_reduction_percent': 23.20},
              '320': {'contact_force_std_reduction_percent': 25.26, 'collector_acceleration_std_reduction_percent': 15.20},
              '360': {'contact_force_std_reduction_percent': 20.86, 'collector_acceleration_std_reduction_percent': 12.60}}
PAPER_ESTIMATOR_RMSE_360 = [0.0006, 0.0006, 0.0006, 0.0186, 0.0346, 0.0268]


@dataclasses.dataclass
class ControllersOptions:
    spans: int = 12
    seeds: int = 3
    controllers: tuple = CONTROLLERS
    speeds: tuple = SPEEDS
    out_dir: pathlib.Path = pathlib.Path('runs') / 'experiment_controllers'
    load_cell_noise_N: float = 5.0       # sigma of the contact-force load cell of the second sensor set
    figures: bool = True
    progress: bool = True


def _mean_spread(values):
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float('nan'), float('nan')
    return float(values.mean()), float(values.std(ddof=1)) if values.size > 1 else 0.0


def _signals(result):
    series = result.series
    return series.position_m, series.contact_force_N, series.collector_acceleration_m_per_s2, 1.0 / series.dt_s


def _reductions(passive, active):
    """Long-window and per-2-span-window sigma reductions (%) of the contact force and the collector acceleration."""
    position, force_p, accel_p, rate = _signals(passive)
    _, force_a, accel_a, _ = _signals(active)
    series = passive.series
    window = long_window(position, series.span_m)
    windows = span_windows(position, series.span_m, passive.scenario.analysis_spans)
    out = {}
    for key, p, a in (('contact_force', force_p, force_a), ('collector_acceleration', accel_p, accel_a)):
        out[f'{key}_long'] = std_reduction_percent(filtered_std(p, position, rate, window),
                                                   filtered_std(a, position, rate, window))
        out[f'{key}_windows'] = [std_reduction_percent(sp, sa) for sp, sa in
                                 zip(window_stds(position, p, rate, windows), window_stds(position, a, rate, windows))]
    return out


def _entry(runs):
    """The row of one controller at one speed from [(passive, active, reductions)] over the seeds."""
    compared = [compare_runs(p.statistics, a.statistics) for p, a, _ in runs]
    entry = {}

    def put(key, values):
        entry[key], entry[key + '_spread'] = _mean_spread(values)
    put('contact_force_std_reduction_percent', [r['contact_force_long'] for _, _, r in runs])
    entry['contact_force_std_reduction_windows_percent'], entry['contact_force_std_reduction_spread'] = _mean_spread(
        [v for _, _, r in runs for v in r['contact_force_windows']])
    entry['contact_force_std_reduction_spread_over_seeds'] = entry.pop('contact_force_std_reduction_percent_spread')
    put('collector_acceleration_std_reduction_percent', [r['collector_acceleration_long'] for _, _, r in runs])
    entry['collector_acceleration_std_reduction_windows_percent'], \
        entry['collector_acceleration_std_reduction_spread'] = _mean_spread(
            [v for _, _, r in runs for v in r['collector_acceleration_windows']])
    entry['collector_acceleration_std_reduction_spread_over_seeds'] = entry.pop(
        'collector_acceleration_std_reduction_percent_spread')
    entry['windows_per_seed'] = len(runs[0][2]['contact_force_windows'])
    put('mean_force_change_N', [c['mean_force_change_N'] for c in compared])
    put('max_force_N', [c['active_max_N'] for c in compared])
    put('min_force_N', [c['active_min_N'] for c in compared])
    entry['passive_max_force_N'] = compared[0]['passive_max_N']
    entry['passive_min_force_N'] = compared[0]['passive_min_N']
    put('control_force_rms_N', [a.statistics['control_force_rms_N'] for _, a, _ in runs])
    put('control_force_max_abs_N', [a.statistics['control_force_max_abs_N'] for _, a, _ in runs])
    rmse = np.array([[a.statistics['estimator_rmse'][k] for k in estimator_rmse_keys(3)] for _, a, _ in runs])
    entry['estimator_rmse'] = rmse.mean(axis=0).tolist()
    entry['estimator_rmse_spread'] = (rmse.std(axis=0, ddof=1) if len(rmse) > 1 else np.zeros(rmse.shape[1])).tolist()
    entry['controller_refusals'] = int(sum(a.statistics['controller_refusals'] for _, a, _ in runs))
    return entry


def run_controllers_experiment(options=ControllersOptions()):
    started, cpu_started = time.perf_counter(), time.process_time()
    seeds = list(range(options.seeds))
    report = {'seeds': seeds, 'spans': options.spans, 'controllers': list(options.controllers),
              'estimator_rmse_order': list(estimator_rmse_keys(3)),
              'paper': {'hinf': PAPER_HINF, 'estimator_rmse_360': PAPER_ESTIMATOR_RMSE_360}, 'speeds': {}}
    traces = {}

    def log(text):
        if options.progress:
            print(f'[{time.perf_counter() - started:6.1f} s] {text}', file=sys.stderr, flush=True)

    for speed in options.speeds:
        base = Scenario(spans=options.spans, speed_kmh=speed, control=True)
        plant = build_plant(base)
        passive = run(base.replace(control=False), plant=plant)
        rows = report['speeds'][f'{speed:g}'] = {}
        if speed == 320.0:
            traces['passive'] = passive.series
        for name in options.controllers:
            runs = []
            for seed in seeds:
                active = run(base.replace(controller=name, seed=seed), plant=plant)
                runs.append((passive, active, _reductions(passive, active)))
                if speed == 320.0 and seed == 0:
                    traces[name] = active.series
            rows[name] = _entry(runs)
            if name == 'hinf' and options.load_cell_noise_N:
                loaded = [run(base.replace(seed=seed, load_cell_noise_N=options.load_cell_noise_N), plant=plant)
                          for seed in seeds]
                report.setdefault('sensor_sets', {})[f'{speed:g}'] = {
                    'load_cell_noise_N': options.load_cell_noise_N,
                    'displacements': {key: rows[name][key] for key in ('estimator_rmse', 'estimator_rmse_spread',
                                                                       'contact_force_std_reduction_percent')},
                    'displacements_and_load_cell': {key: value for key, value in _entry(
                        [(passive, a, _reductions(passive, a)) for a in loaded]).items()
                        if key in ('estimator_rmse', 'estimator_rmse_spread', 'contact_force_std_reduction_percent')}}
            log(f'{speed:g} km/h {name}: sigma(F) reduction {rows[name]["contact_force_std_reduction_percent"]:.2f} % '
                f'(2-span windows {rows[name]["contact_force_std_reduction_windows_percent"]:.2f} ± '
                f'{rows[name]["contact_force_std_reduction_spread"]:.2f} %)')
    report['wall_s'] = time.perf_counter() - started
    report['cpu_s'] = time.process_time() - cpu_started
    if options.figures:
        report['figures'] = write_figures(options.out_dir, report, traces)
    return report


def write_figures(out_dir, report, traces):
    """sigma(F) reduction per speed and controller (spread bars: 2-span windows and seeds), and the
    contact force of each controller at 320 km/h (seed 0)."""
    plt = pyplot()
    out_dir = pathlib.Path(out_dir)
    written = []
    speeds = list(report['speeds'])
    names = report['controllers']
    figure, axis = plt.subplots(figsize=(10, 4.5))
    width = 0.8 / len(names)
    for i, name in enumerate(names):
        x = np.arange(len(speeds)) + (i - 0.5 * (len(names) - 1)) * width
        rows = [report['speeds'][s][name] for s in speeds]
        axis.bar(x, [r['contact_force_std_reduction_windows_percent'] for r in rows], width,
                 yerr=[r['contact_force_std_reduction_spread'] for r in rows], capsize=3, label=name)
        axis.plot(x, [r['contact_force_std_reduction_percent'] for r in rows], 'k_', markersize=10)
    paper = [PAPER_HINF[s]['contact_force_std_reduction_percent'] if s in PAPER_HINF else np.nan for s in speeds]
    at = names.index('hinf') if 'hinf' in names else 0.5 * (len(names) - 1)        # beside the hinf bar
    axis.plot(np.arange(len(speeds)) + (at - 0.5 * (len(names) - 1)) * width, paper, 'r*', markersize=10,
              label='paper (H∞, one window)')
    axis.axhline(0.0, color='0.5', linewidth=0.5)
    axis.set_xticks(np.arange(len(speeds)), [f'{s} km/h' for s in speeds])
    axis.set_ylabel('σ(F) reduction [%]\n(bars: 2-span windows ± spread; dash: long window)')
    axis.legend(fontsize=8, ncol=4)
    figure.tight_layout()
    written.append(save_figure(figure, out_dir / 'controllers_sigma_reduction.png'))
    if traces:
        figure, axes = plt.subplots(len(traces), 1, figsize=(10, 1.6 * len(traces)), sharex=True, sharey=True)
        for axis, (name, series) in zip(np.atleast_1d(axes), traces.items()):
            axis.plot(series.position_m, lowpass(series.contact_force_N, 1.0 / series.dt_s), linewidth=0.6)
            axis.set_ylabel(name, fontsize=8)
        np.atleast_1d(axes)[-1].set_xlabel('position [m]; contact force 0-20 Hz [N], 320 km/h, seed 0')
        figure.tight_layout()
        written.append(save_figure(figure, out_dir / 'controllers_contact_force_320kmh.png'))
    return written


def controllers_table(report):
    rows = []
    for speed, entries in report['speeds'].items():
        for name, e in entries.items():
            paper = PAPER_HINF.get(speed) if name == 'hinf' else None
            rmse = e['estimator_rmse']
            rows.append([speed, name,
                         mean_and_spread(e['contact_force_std_reduction_percent'], e['contact_force_std_reduction_spread_over_seeds'], 1),
                         mean_and_spread(e['contact_force_std_reduction_windows_percent'], e['contact_force_std_reduction_spread'], 1),
                         f"{paper['contact_force_std_reduction_percent']:.2f}" if paper else '',
                         mean_and_spread(e['collector_acceleration_std_reduction_percent'],
                                         e['collector_acceleration_std_reduction_spread_over_seeds'], 1),
                         mean_and_spread(e['collector_acceleration_std_reduction_windows_percent'],
                                         e['collector_acceleration_std_reduction_spread'], 1),
                         f"{paper['collector_acceleration_std_reduction_percent']:.2f}" if paper else '',
                         mean_and_spread(e['mean_force_change_N'], e['mean_force_change_N_spread'], 2),
                         f"{e['passive_max_force_N']:.0f}→{e['max_force_N']:.0f} / "
                         f"{e['passive_min_force_N']:.0f}→{e['min_force_N']:.0f}",
                         f"{e['control_force_rms_N']:.1f}", f"{e['control_force_max_abs_N']:.0f}",
                         f"{rmse[0]:.4f} / {rmse[3]:.3f}", e['controller_refusals']])
    headers = ['km/h', 'controller', 'σ(F) red. long [%]', 'σ(F) red. 2-span [%]', 'paper', 'σ(PCA) red. long [%]',
               'σ(PCA) red. 2-span [%]', 'paper', 'Δ mean F [N]', 'max / min F [N]', 'RMS u [N]', 'max |u| [N]',
               'RMSE x1 [m] / x1\' [m/s]', 'refused']
    return '\n'.join(markdown_table(rows, headers))


def sensor_sets_table(report):
    """Estimator RMSE (x1, x2, x3 [m]; x1', x2', x3' [m/s]) of the two sensor sets under hinf, and the paper's."""
    rows = []
    for speed, sets in report.get('sensor_sets', {}).items():
        for label, key in (('displacements (paper)', 'displacements'),
                           (f"+ load cell σ = {sets['load_cell_noise_N']:g} N", 'displacements_and_load_cell')):
            e = sets[key]
            rows.append([speed, label] + [f'{v:.4f}' for v in e['estimator_rmse']]
                        + [f"{e['contact_force_std_reduction_percent']:.1f}"])
        if speed == '360':
            rows.append([speed, 'paper (Sec. IV-A)'] + [f'{v:.4f}' for v in PAPER_ESTIMATOR_RMSE_360] + [''])
    headers = ['km/h', 'sensor set (hinf)', 'x1 [m]', 'x2 [m]', 'x3 [m]', "x1' [m/s]", "x2' [m/s]", "x3' [m/s]",
               'σ(F) red. long [%]']
    return '\n'.join(markdown_table(rows, headers)) if rows else ''


def to_json(report):
    return json.dumps(report, indent=2, default=float)
