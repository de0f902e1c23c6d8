"""``panto experiment paper``: Zhang et al. 2019, Section IV, reproduced offline.

The cases are those of the campaign config/campaigns/paper.yaml (run by
:func:`panto_sim.workbench.campaign.run_campaign`, stored and resumable); the side-by-side table is
built from that campaign's stored results. Every case is a :class:`~panto_sim.workbench.Scenario` run by :func:`~panto_sim.workbench.run` on
the Beijing-Tianjin line with the DSA380; every figure of merit comes from panto_sim.metrics.
Every controlled run is repeated over several sensor-noise seeds and reported as mean and spread,
so that a point or two is not mistaken for a result; the passive runs do not depend on the seed
(the plant is deterministic and u = 0). The gain is the one designed on the nominal pantograph;
the perturbation cases run the Table 1 variants under that nominal estimator and gain.
"""
import dataclasses
import json
import pathlib
import sys
import time
import typing

import numpy as np

from panto_controller.control_law import ControllerSettings
from panto_controller.hinf_lmi import paper_gain
from panto_msgs_py.config import config_dir
from panto_msgs_py.errors import PantoInputError
from panto_sim.metrics import compare_runs, control_force_spectrum, estimator_rmse_keys, inside, lowpass
from panto_sim.workbench.campaign import (DEFAULT_ROOT, CampaignError, case_digest, code_version, load_spec_mapping,
                                          parse_spec, passive_twin, run_campaign, scenario_record)
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.figures import pyplot, save_figure
from panto_sim.workbench.loop import run
from panto_sim.workbench.scenario import Scenario
from panto_sim.workbench.tables import markdown_table, mean_and_spread

PAPER = {
    'speeds': {'280': {'contact_force_std_reduction_percent': 29.55, 'collector_acceleration_std_reduction_percent': 23.20},
               '320': {'contact_force_std_reduction_percent': 25.26, 'collector_acceleration_std_reduction_percent': 15.20},
               '360': {'contact_force_std_reduction_percent': 20.86, 'collector_acceleration_std_reduction_percent': 12.60}},
    'estimator_rmse_360': [0.0006, 0.0006, 0.0006, 0.0186, 0.0346, 0.0268],
    'dominant_frequency_Hz': 2.0,
    'threshold_280': {'contact_force_std_reduction_percent': 24.46, 'longest_interval_s': 0.321},
    'perturbation_280': {'dsa380_case1': 20.35, 'dsa380_case2': 18.37},
    'unevenness_280': [29.13, 24.17, 16.94],
}
# The paper gives no amplitude or wavelength for Fig. 15; we take a 10 m wavelength (7.8 Hz at
# 280 km/h, inside the 20 Hz band) and amplitudes of 2, 5 and 10 mm (Eq. 26), a documented choice.
UNEVENNESS_SETTINGS = ((0.002, 10.0), (0.005, 10.0), (0.010, 10.0))
SPEEDS = (280.0, 320.0, 360.0)


ESTIMATOR_RMSE_ORDER = estimator_rmse_keys(3)


def compare(passive, active):
    """The figures of merit of one controlled run against its passive twin (two workbench Results)."""
    return compare_runs(passive.statistics, active.statistics)


def _controlled_entry(passive, active):
    """compare_runs of two statistics dicts plus the estimator RMSE (in ESTIMATOR_RMSE_ORDER) and the peak of u."""
    entry = compare_runs(passive, active)
    entry['estimator_rmse'] = [active['estimator_rmse'][key] for key in ESTIMATOR_RMSE_ORDER]
    entry['dominant_frequency_Hz'] = active['control_force_dominant_frequency_Hz']
    return entry


def _aggregate(entries):
    """Mean and sample spread over seeds of every numeric key (lists element-wise)."""
    summary = {}
    for key in entries[0]:
        values = np.array([entry[key] for entry in entries], dtype=float)
        mean = values.mean(axis=0)
        spread = values.std(axis=0, ddof=1) if len(values) > 1 else np.zeros_like(mean)
        summary[key] = mean.tolist() if np.ndim(mean) else float(mean)
        summary[key + '_spread'] = spread.tolist() if np.ndim(spread) else float(spread)
    return summary


@dataclasses.dataclass
class ExperimentOptions:
    spans: int = 12
    seeds: int = 3
    out_dir: pathlib.Path = pathlib.Path('runs') / 'experiment_paper'
    design: ControllerSettings = ControllerSettings()
    figures: bool = True
    progress: bool = True
    workers: typing.Optional[int] = None        # embedded Dask cluster size (default: the cores)
    scheduler: typing.Optional[str] = None      # or the address of a running Dask scheduler
    campaign_dir: typing.Optional[pathlib.Path] = None   # default runs/campaigns/<campaign name>


def paper_campaign(options=ExperimentOptions()):
    """config/campaigns/paper.yaml with ``options.spans`` as base.spans, seeds 0..seeds-1 for every case
    and ``options.design`` as the controller settings (a non-default one renames the campaign)."""
    path = pathlib.Path(config_dir()) / 'campaigns' / 'paper.yaml'
    mapping = load_spec_mapping(path)
    seeds = list(range(options.seeds))
    base = dict(mapping['base'], spans=options.spans)
    if options.design != ControllerSettings():
        base['controller_settings'] = dataclasses.asdict(options.design)
    variants = []
    for case in mapping.get('cases') or []:
        variant = {key: value for key, value in case.items() if key != 'seed'}
        if variant not in variants:
            variants.append(variant)
    name = mapping['name']
    if (options.spans, options.seeds, options.design) != (12, 3, ControllerSettings()):
        name += f'_spans{options.spans}_seeds{options.seeds}' + (
            '' if options.design == ControllerSettings() else '_design' + case_digest(Scenario(
                controller_settings=options.design))[:8])
    return parse_spec({'name': name, 'base': base, 'grid': dict(mapping['grid'], seed=seeds),
                       'cases': [dict(variant, seed=seed) for variant in variants for seed in seeds]},
                      where=str(path))


def run_paper_experiments(options=ExperimentOptions()):
    """The paper campaign's cases (stored, on Dask) and the report of their results: the one code path."""
    started = time.perf_counter()
    seeds = list(range(options.seeds))
    campaign = paper_campaign(options)
    outcome = run_campaign(campaign, options.campaign_dir or DEFAULT_ROOT / campaign.name, scheduler=options.scheduler,
                           workers=options.workers, progress=options.progress, report=False)
    failed = [row for row in outcome.rows if row['error']]
    if failed:
        raise CampaignError(f'{len(failed)} of the paper campaign\'s cases failed, e.g. {failed[0]["error"]}')
    code = code_version()

    def record(scenario):
        found = outcome.records.get(case_digest(scenario, code))
        if found is None:
            raise PantoInputError(f'config/campaigns/paper.yaml: no case {scenario_record(scenario)} (the experiment '
                                  'needs it)')
        return found

    def pair(scenario):
        return record(passive_twin(scenario))['statistics'], record(scenario)['statistics']

    report = {'seeds': seeds, 'spans': options.spans, 'design': dataclasses.asdict(options.design),
              'estimator_rmse_order': list(ESTIMATOR_RMSE_ORDER), 'paper': PAPER}
    nominal = Scenario(spans=options.spans, control=True, controller_settings=options.design)
    threshold_entries = []
    for speed in SPEEDS:
        base = nominal.replace(speed_kmh=speed)
        entries = []
        for seed in seeds:
            passive, active = pair(base.replace(seed=seed))
            if 'gain' not in report:
                report['gain'] = {'K': active['gain_K'], 'gamma': active['gain_gamma'],
                                  'catenary_stiffness_N_per_m': active['catenary_stiffness_N_per_m']}
            entries.append(_controlled_entry(passive, active))
            if speed == 280.0:
                thresholded = record(base.replace(seed=seed, threshold=True))
                t_entry = compare_runs(passive, thresholded['statistics'])
                u_s, u_h, u_l = thresholded['thresholds_N']
                t_entry.update({'actuator_actions': thresholded['statistics']['actuator_switches'],
                                'longest_interval_s': thresholded['statistics']['actuator_longest_hold_s'],
                                'u_s_N': u_s, 'u_h_N': u_h, 'u_l_N': u_l})
                threshold_entries.append(t_entry)
        report[f'{speed:g}'] = _aggregate(entries)
        # Beyond the paper: its printed gain (Sec. IV-B) on this plant, with this estimator.
        paper = base.replace(gain_K=tuple(float(v) for v in paper_gain()))
        report[f'paper_gain_{speed:g}'] = _aggregate([compare_runs(*pair(paper.replace(seed=seed))) for seed in seeds])
    report['threshold_280'] = _aggregate(threshold_entries)
    report['perturbation_280'] = {}
    for case in ('dsa380_case1', 'dsa380_case2'):
        base = nominal.replace(pantograph=case, model_pantograph=nominal.pantograph)
        report['perturbation_280'][case] = _aggregate([compare_runs(*pair(base.replace(seed=seed))) for seed in seeds])
    report['unevenness_280'] = []
    for amplitude, wavelength in UNEVENNESS_SETTINGS:
        base = nominal.replace(unevenness=(amplitude, wavelength))
        entry = _aggregate([compare_runs(*pair(base.replace(seed=seed))) for seed in seeds])
        entry.update({'amplitude_m': amplitude, 'wavelength_m': wavelength})
        report['unevenness_280'].append(entry)
    report['campaign'] = {'name': campaign.name, 'out_dir': str(outcome.out_dir), **outcome.summary}
    if options.figures:
        # The figures need time series, which the stored cases do not keep: the seed-0 cases are run
        # again here (bit-identical to the stored ones, tests/test_campaign.py).
        if options.progress:
            print(f'[{time.perf_counter() - started:6.1f} s] figures: the seed-0 runs again, in this process',
                  file=sys.stderr, flush=True)
        report['figures'] = write_figures(options.out_dir, figure_runs(nominal))
    report['wall_s'] = time.perf_counter() - started
    return report


def figure_runs(nominal):
    """The Results of Figs. 8, 9, 11 and 13: seed 0, passive and controlled per speed, thresholded at 280 km/h."""
    figures = {}
    for speed in SPEEDS:
        base = nominal.replace(speed_kmh=speed, seed=0)
        plant = build_plant(base)
        figures[speed] = (run(passive_twin(base), plant=plant), run(base, plant=plant))
        if speed == 280.0:
            figures['threshold'] = (*figures[speed], run(base.replace(threshold=True), plant=plant))
    return figures


def write_figures(out_dir, figures):
    """Figs. 8, 9, 11 and 13 of the paper from the runs of seed 0; returns the PNG paths."""
    plt = pyplot()
    figures = {key: tuple(result.series for result in value) for key, value in figures.items()}
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    figure, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=False)
    for axis, speed in zip(axes, SPEEDS):
        passive, active = figures[speed]
        for result, label in ((passive, 'passive'), (active, 'controlled')):
            axis.plot(result.position_m, lowpass(result.contact_force_N, 1 / result.dt_s), label=label, linewidth=0.7)
        axis.axvspan(*passive.section_m, color='0.92')
        axis.set_title(f'{speed:g} km/h')
        axis.set_ylabel('contact force [N]')
        axis.legend(loc='upper right')
    axes[-1].set_xlabel('position [m]')
    figure.tight_layout()
    written.append(save_figure(figure, out_dir / 'fig09_contact_force.png'))

    passive, active = figures[360.0]
    figure, axes = plt.subplots(2, 3, figsize=(12, 6))
    mask = inside(active.position_m, active.section_m)
    t = active.time_s[mask]
    names = ['x1', 'x2', 'x3']
    for i in range(3):
        axes[0, i].plot(t, active.measured_displacement_m[mask, i], '.', markersize=1, color='0.7', label='measured')
        axes[0, i].plot(t, active.pantograph_displacement_m[mask, i], label='true')
        axes[0, i].plot(t, active.estimated_state[mask, 2 * i], '--', label='estimated')
        axes[0, i].set_title(f'{names[i]} [m]')
        axes[1, i].plot(t, active.pantograph_velocity_m_per_s[mask, i], label='true')
        axes[1, i].plot(t, active.estimated_state[mask, 2 * i + 1], '--', label='estimated')
        axes[1, i].set_title(f'{names[i]} velocity [m/s]')
    axes[0, 0].legend()
    figure.tight_layout()
    written.append(save_figure(figure, out_dir / 'fig08_estimator_360kmh.png'))

    figure, axes = plt.subplots(2, 1, figsize=(10, 6))
    for speed in SPEEDS:
        _, active = figures[speed]
        mask = inside(active.position_m, active.section_m)
        axes[0].plot(active.time_s[mask], active.commanded_force_N[mask], label=f'{speed:g} km/h', linewidth=0.7)
        frequencies, power = control_force_spectrum(active.commanded_force_N, active.position_m, active.span_m,
                                                    active.dt_s)
        peak = frequencies[1:][np.argmax(power[1:])]
        axes[1].semilogy(frequencies, power, label=f'{speed:g} km/h (peak {peak:.2f} Hz)')
    axes[0].set_ylabel('control force [N]')
    axes[1].set_xlim(0, 20)
    axes[1].set_xlabel('frequency [Hz]')
    axes[1].legend()
    figure.tight_layout()
    written.append(save_figure(figure, out_dir / 'fig11_control_force_spectrum.png'))

    passive, active, thresholded = figures['threshold']
    figure, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for result, label in ((passive, 'passive'), (active, 'control I'), (thresholded, 'control II (Eq. 25)')):
        axes[0].plot(result.position_m, lowpass(result.contact_force_N, 1 / result.dt_s), label=label, linewidth=0.7)
    axes[1].plot(active.position_m, active.commanded_force_N, label='control I', linewidth=0.7)
    axes[1].plot(thresholded.position_m, thresholded.commanded_force_N, label='control II', linewidth=0.9)
    axes[0].legend()
    axes[1].legend()
    axes[1].set_xlabel('position [m]')
    figure.tight_layout()
    written.append(save_figure(figure, out_dir / 'fig13_thresholded_280kmh.png'))
    return written


def experiment_table(report):
    rows = []
    for speed in ('280', '320', '360'):
        entry = report[speed]
        paper = PAPER['speeds'][speed]
        rows.append((f'σ(F) reduction, {speed} km/h [%]', paper['contact_force_std_reduction_percent'],
                     mean_and_spread(entry['contact_force_std_reduction_percent'], entry['contact_force_std_reduction_percent_spread'], 2)))
        rows.append((f'σ(PCA) reduction, {speed} km/h [%]', paper['collector_acceleration_std_reduction_percent'],
                     mean_and_spread(entry['collector_acceleration_std_reduction_percent'],
                                     entry['collector_acceleration_std_reduction_percent_spread'], 2)))
        rows.append((f'mean force change (spans 2..N-1), {speed} km/h [N]', '0 ("unchanged")',
                     mean_and_spread(entry['mean_force_change_N'], entry['mean_force_change_N_spread'], 2)))
        rows.append((f'mean force change (2 central spans), {speed} km/h [N]', '0 ("unchanged")',
                     mean_and_spread(entry['section_mean_force_change_N'], entry['section_mean_force_change_N_spread'], 2)))
        rows.append((f'max / min force, {speed} km/h [N]', 'max ↓, min ↑ (Fig. 10)',
                     f"{entry['passive_max_N']:.1f} → {entry['active_max_N']:.1f} / "
                     f"{entry['passive_min_N']:.1f} → {entry['active_min_N']:.1f}"))
        rows.append((f'control force RMS, {speed} km/h [N]', '—', mean_and_spread(entry['control_force_rms_N'], entry['control_force_rms_N_spread'], 2)))
        paper_gain_entry = report[f'paper_gain_{speed}']
        rows.append((f"the paper's printed K on this plant: σ(F) reduction, {speed} km/h [%]", '—',
                     mean_and_spread(paper_gain_entry['contact_force_std_reduction_percent'],
                                     paper_gain_entry['contact_force_std_reduction_percent_spread'], 2)
                     + f" (RMS u {paper_gain_entry['control_force_rms_N']:.1f} N)"))
        rows.append((f'control force dominant frequency, {speed} km/h [Hz]', '≈ 2 (Fig. 11)',
                     mean_and_spread(entry['dominant_frequency_Hz'], entry['dominant_frequency_Hz_spread'], 2)))
    rmse = report['360']['estimator_rmse']
    labels = ['x1 [m]', 'x2 [m]', 'x3 [m]', 'x1\' [m/s]', 'x2\' [m/s]', 'x3\' [m/s]']
    for label, value, spread, paper_value in zip(labels, rmse, report['360']['estimator_rmse_spread'],
                                                 PAPER['estimator_rmse_360']):
        rows.append((f'estimator RMSE {label}, 360 km/h', paper_value, mean_and_spread(value, spread, 4)))
    threshold = report['threshold_280']
    rows.append(('thresholded (Eq. 25) σ(F) reduction, 280 km/h [%]', 24.46,
                 mean_and_spread(threshold['contact_force_std_reduction_percent'], threshold['contact_force_std_reduction_percent_spread'], 2)))
    rows.append(('thresholded: longest interval between actions [s]', 0.321,
                 mean_and_spread(threshold['longest_interval_s'], threshold['longest_interval_s_spread'], 3)))
    rows.append(('thresholded: actuator actions in the section', '—',
                 mean_and_spread(threshold['actuator_actions'], threshold['actuator_actions_spread'], 0)))
    for case, paper_value in PAPER['perturbation_280'].items():
        entry = report['perturbation_280'][case]
        rows.append((f'{case} σ(F) reduction, 280 km/h [%]', paper_value,
                     mean_and_spread(entry['contact_force_std_reduction_percent'], entry['contact_force_std_reduction_percent_spread'], 2)))
    for entry, paper_value in zip(report['unevenness_280'], PAPER['unevenness_280']):
        rows.append((f"unevenness A = {entry['amplitude_m'] * 1e3:g} mm, λ = {entry['wavelength_m']:g} m: σ(F) reduction [%]",
                     paper_value, mean_and_spread(entry['contact_force_std_reduction_percent'],
                                                  entry['contact_force_std_reduction_percent_spread'], 2)))
    return '\n'.join(markdown_table(rows, ['quantity', 'paper',
                                           f"panto (mean ± spread over {len(report['seeds'])} seeds)"]))


def to_json(report):
    return json.dumps(report, indent=2, default=float)
