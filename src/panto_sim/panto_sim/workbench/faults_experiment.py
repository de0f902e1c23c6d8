"""``panto experiment faults``: how the paper's controller degrades under sensor, actuator and link faults.

For each fault class at three levels (``FAULT_CLASSES``), at 280/320/360 km/h and over the seeds,
the closed loop runs twice: as the paper has it (no gating, no supervisor) and with the robust
estimator (chi-square gating, panto_estimator.gating) and the safety supervisor
(panto_controller.supervisor). Each is compared with the fault-free passive run of the same speed
and seed: sigma(F) reduction (positive = better than passive), the time the supervisor held the
passive force, and loss of contact. A faulty sensor, actuator or link does not act on the passive
pantograph (u = 0 N, nothing fed back), so the fault-free passive run is also the passive run under
the fault.

Goal (issue 14): with gating and the supervisor, no case is worse than passive by more than 2 % in
sigma(F) (reduction >= -2 %), and none loses contact where passive does not. ``violations`` lists
the cases that miss it.

The sensor faults act on the collector channel (mass 0, the one the law leans on most). The line
is shorter than the paper's (``DEFAULT_SPANS`` = 6 spans, EN 50318 section = the central 2 spans)
so that the 9 x 13 x 3 x 2 runs finish in minutes on a 2-core machine; each run is the full
offline loop of :func:`panto_sim.workbench.run`.
"""
import concurrent.futures
import dataclasses
import json
import os
import pathlib
import tempfile
import time

from panto_controller.supervisor import SupervisorSettings
from panto_estimator.estimator import EstimatorSettings
from panto_sim.metrics import std_reduction_percent
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.figures import pyplot, save_figure
from panto_sim.workbench.loop import run
from panto_sim.workbench.scenario import Scenario
from panto_sim.workbench.tables import markdown_table, write_experiment_tables

SPEEDS_KMH = (280.0, 320.0, 360.0)
DEFAULT_SPANS = 6
WORSE_THAN_PASSIVE_PERCENT = 2.0


def _sensor(kind, **params):
    return {'sensors': [dict(kind=kind, channel=0, **params)]}


def _actuator(kind, **params):
    return {'actuator': [dict(kind=kind, **params)]}


def _links(**params):
    return {'links': [dict(topic='sensors/displacement', **params), dict(topic='controller/actuator_force', **params)]}


#: class -> (level parameter, three levels, level -> faults mapping); mild, medium, severe
FAULT_CLASSES = {
    'sensor_dropout': ('probability (bursts of 5 periods)', (0.01, 0.05, 0.2),
                       lambda v: _sensor('dropout', probability=v, burst_steps=5)),
    'sensor_outliers': ('magnitude_m at 1 % of the samples', (0.02, 0.05, 0.2),
                        lambda v: _sensor('outliers', rate=0.01, magnitude_m=v)),
    'sensor_bias': ('step_m from 1 s', (0.005, 0.02, 0.05), lambda v: _sensor('bias', step_m=v, start_s=1.0)),
    'sensor_drift': ('drift_m_per_s', (0.002, 0.01, 0.05), lambda v: _sensor('bias', drift_m_per_s=v)),
    'sensor_stuck': ('stuck for s from 1 s', (0.05, 0.3, 10.0),
                     lambda v: _sensor('stuck', start_s=1.0, stop_s=1.0 + v)),
    'sensor_noise': ('extra std_m', (0.01, 0.03, 0.1), lambda v: _sensor('noise', std_m=v)),
    'sensor_delay': ('steps', (2, 5, 20), lambda v: _sensor('delay', steps=v)),
    'actuator_saturation': ('limit_N', (60.0, 30.0, 10.0), lambda v: _actuator('saturation', limit_N=v)),
    'actuator_rate_limit': ('rate_N_per_s', (20000.0, 5000.0, 1000.0),
                            lambda v: _actuator('rate_limit', rate_N_per_s=v)),
    'actuator_lag': ('time_constant_s', (0.005, 0.02, 0.05), lambda v: _actuator('lag', time_constant_s=v)),
    'actuator_dead_time': ('steps', (5, 20, 50), lambda v: _actuator('dead_time', steps=v)),
    'actuator_loss': ('stuck at the last force from start_s', (2.0, 1.5, 1.0),
                      lambda v: _actuator('loss', mode='last', start_s=v)),
    'link_drop': ('drop_rate on both links', (0.05, 0.2, 0.5), lambda v: _links(drop_rate=v)),
    'link_delay': ('delay_steps on both links', (1, 3, 10), lambda v: _links(delay_steps=v)),
}


@dataclasses.dataclass(frozen=True)
class FaultsOptions:
    spans: int = DEFAULT_SPANS
    seeds: int = 3
    workers: int = 2
    out_dir: pathlib.Path = pathlib.Path('runs/experiment_faults')
    classes: tuple = tuple(FAULT_CLASSES)
    progress: bool = True


_PLANTS = {}          # per worker process: (speed, spans) -> plant (the FE assembly is the same for every case)


def _run_case(scenario):
    key = (scenario.speed_kmh, scenario.spans)
    if key not in _PLANTS:
        _PLANTS[key] = build_plant(scenario)
    started = time.process_time()
    stats = run(scenario, plant=_PLANTS[key]).statistics
    return {'std_N': stats['std_N'], 'loss_of_contact_percent': stats['loss_of_contact_percent'],
            'passive_time_percent': stats['passive_time_percent'], 'gated_samples': stats['gated_samples'],
            'missing_samples': stats['missing_samples'], 'cpu_s': time.process_time() - started}


def _scenarios(options, faults_dir):
    """(key, Scenario) of every run: the passive baselines, then the faulty closed loops."""
    base = Scenario(spans=options.spans, analysis_spans=2)
    robust = dict(estimator_settings=EstimatorSettings(filter_gating=True),
                  supervisor_settings=SupervisorSettings(supervisor=True))
    cases = []
    for speed in SPEEDS_KMH:
        for seed in range(options.seeds):
            cases.append((('passive', speed, seed), base.replace(speed_kmh=speed, seed=seed)))
    for name in options.classes:
        _, levels, make = FAULT_CLASSES[name]
        for level in levels:
            path = faults_dir / f'{name}_{level}.yaml'
            path.write_text(json.dumps(make(level)))          # JSON is YAML 1.2: read by strict_yaml
            for speed in SPEEDS_KMH:
                for seed in range(options.seeds):
                    for gated in (False, True):
                        scenario = base.replace(speed_kmh=speed, seed=seed, control=True, faults=str(path),
                                                **(robust if gated else {}))
                        cases.append(((name, level, speed, seed, gated), scenario))
    return cases


def run_faults_experiment(options):
    """The report: ``{"cases": [...], "violations": [...], "cpu_s", "wall_s", ...}``."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='panto_faults_') as directory:
        cases = _scenarios(options, pathlib.Path(directory))
        results = {}
        workers = max(1, int(options.workers))
        with concurrent.futures.ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(_run_case, scenario): key for key, scenario in cases}
            for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
                results[futures[future]] = future.result()
                if options.progress and done % 25 == 0:
                    print(f'\r  {done}/{len(cases)} runs, {time.perf_counter() - started:.0f} s', end='', flush=True)
        if options.progress:
            print()
    rows = []
    for key, result in results.items():
        if key[0] == 'passive':
            continue
        name, level, speed, seed, gated = key
        passive = results[('passive', speed, seed)]
        rows.append({'fault': name, 'level': level, 'parameter': FAULT_CLASSES[name][0], 'speed_kmh': speed,
                     'seed': seed, 'gated': gated,
                     'contact_force_std_reduction_percent': std_reduction_percent(passive['std_N'], result['std_N']),
                     'passive_time_percent': result['passive_time_percent'],
                     'loss_of_contact_percent': result['loss_of_contact_percent'],
                     'passive_loss_of_contact_percent': passive['loss_of_contact_percent'],
                     'gated_samples': result['gated_samples'], 'missing_samples': result['missing_samples']})
    order = {name: i for i, name in enumerate(FAULT_CLASSES)}
    rows.sort(key=lambda r: (order[r['fault']], FAULT_CLASSES[r['fault']][1].index(r['level']), r['speed_kmh'],
                             r['seed'], r['gated']))
    violations = [r for r in rows if r['gated'] and (
        r['contact_force_std_reduction_percent'] < -WORSE_THAN_PASSIVE_PERCENT
        or (r['loss_of_contact_percent'] > 0.0 and r['passive_loss_of_contact_percent'] == 0.0))]
    nominal = {speed: [results[('passive', speed, seed)]['std_N'] for seed in range(options.seeds)]
               for speed in SPEEDS_KMH}
    return {'cases': rows, 'violations': violations, 'spans': options.spans, 'seeds': options.seeds,
            'passive_std_N': {str(k): v for k, v in nominal.items()}, 'runs': len(results),
            'cpu_s': sum(r['cpu_s'] for r in results.values()), 'wall_s': time.perf_counter() - started}


def _mean(values):
    return sum(values) / len(values)


def degradation_table(report):
    """Markdown: per class and level, sigma(F) reduction (mean over speeds and seeds; worst case) and more."""
    lines = []
    for name, (parameter, levels, _) in FAULT_CLASSES.items():
        for level in levels:
            group = [r for r in report['cases'] if r['fault'] == name and r['level'] == level]
            if not group:
                continue
            plain = [r for r in group if not r['gated']]
            robust = [r for r in group if r['gated']]
            red = lambda rows: [r['contact_force_std_reduction_percent'] for r in rows]  # noqa: E731
            lines.append([name, f'{parameter} = {level:g}', f'{_mean(red(plain)):.1f} ({min(red(plain)):.1f})',
                          f'{_mean(red(robust)):.1f} ({min(red(robust)):.1f})',
                          f"{_mean([r['passive_time_percent'] for r in robust]):.1f}",
                          f"{max(r['loss_of_contact_percent'] for r in plain):.2f} / "
                          f"{max(r['loss_of_contact_percent'] for r in robust):.2f}",
                          'no' if any(r in report['violations'] for r in robust) else 'yes'])
    header = ['fault', 'level', 'sigma(F) red. % paper loop: mean (worst)', 'with gating + supervisor: mean (worst)',
              'passive time %', 'loss of contact % max (paper / robust)', 'goal met']
    return '\n'.join(markdown_table(lines, header))


def plot_degradation(report, path):
    """Reduction against fault level (1 mild .. 3 severe) per class, both loops (mean over speeds and seeds)."""
    plt = pyplot()
    names = [name for name in FAULT_CLASSES if any(r['fault'] == name for r in report['cases'])]
    columns = 4
    rows = (len(names) + columns - 1) // columns
    figure, axes = plt.subplots(rows, columns, figsize=(4 * columns, 3 * rows), squeeze=False, sharey=True)
    for ax, name in zip(axes.flat, names):
        levels = FAULT_CLASSES[name][1]
        for gated, style in ((False, 'o-'), (True, 's--')):
            means = [_mean([r['contact_force_std_reduction_percent'] for r in report['cases']
                            if r['fault'] == name and r['level'] == level and r['gated'] == gated]) for level in levels]
            ax.plot([1, 2, 3], means, style, label='gating + supervisor' if gated else 'paper loop')
        ax.axhline(0.0, color='k', lw=0.8)
        ax.axhline(-WORSE_THAN_PASSIVE_PERCENT, color='r', lw=0.8, ls=':')
        ax.set_title(name, fontsize=9)
        ax.set_xticks([1, 2, 3], [f'{level:g}' for level in levels], fontsize=8)
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    axes[0, 0].set_ylabel('sigma(F) reduction vs passive, %')
    axes[0, 0].legend(fontsize=7)
    figure.tight_layout()
    save_figure(figure, path)


def cmd_faults_experiment(args):
    """``panto experiment faults [--json]``: run, write the table, the JSON and the figure, print."""
    out_dir = pathlib.Path(args.out_dir or 'runs/experiment_faults')
    out_dir.mkdir(parents=True, exist_ok=True)
    options = FaultsOptions(spans=args.spans or DEFAULT_SPANS, seeds=args.seeds, out_dir=out_dir,
                            workers=args.workers or min(2, os.cpu_count() or 1), progress=not args.json)
    report = run_faults_experiment(options)
    table = degradation_table(report)
    write_experiment_tables(out_dir, {'experiment_faults.md': table,
                                      'experiment_faults.json': json.dumps(report, indent=1)})
    plot_degradation(report, out_dir / 'faults_degradation.png')
    if args.json:
        print(json.dumps(report, indent=1, allow_nan=False))
    else:
        print(table)
        print(f"\n{len(report['violations'])} of {sum(r['gated'] for r in report['cases'])} robust cases miss the goal; "
              f"{report['runs']} runs, {report['cpu_s']:.0f} s CPU, {report['wall_s']:.0f} s wall; "
              f"files in {out_dir}/")
    return 0
