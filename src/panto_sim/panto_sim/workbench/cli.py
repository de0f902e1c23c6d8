"""``panto``: the command line of the offline tools (argument parsing and printing only).

    panto simulate --line beijing_tianjin --speed 280 --spans 12 [--control on] [--json] [--out runs/x.mcap]
    panto validate en50318 [--json]
    panto design stiffness --line beijing_tianjin [--mean-only]
    panto design controller --line beijing_tianjin --speed 280 --u-max 100 --dx-max 0.01 --rho 300 [--sweep]
    panto experiment paper [--spans 12] [--seeds 3] [--workers N] [--scheduler ADDRESS] [--campaign-out DIR] [--json]
    panto campaign SPEC.yaml [--scheduler tcp://HOST:PORT] [--workers N] [--out DIR] [--overwrite] [--json]
    panto report RUN.mcap [OTHER.mcap ...] [--json]

Each command builds a :class:`~panto_sim.workbench.Scenario` (or reads recordings) and calls the
workbench; every bad input ends with one line on stderr naming it and exit status 2, never a traceback.
"""
import argparse
import dataclasses
import json
import pathlib
import sys

import numpy as np

from panto_controller.control_law import ControllerSettings
from panto_controller.supervisor import SupervisorSettings
from panto_controller.design import write_gain_yaml
from panto_controller.hinf_lmi import SynthesisError, check_design, evaluate_gain, paper_gain
from panto_controller.stiffness_fit import write_stiffness_yaml
from panto_estimator.estimator import EstimatorSettings
from panto_msgs_py.config import config_dir
from panto_msgs_py.errors import EXIT_BAD_INPUT, PantoInputError
from panto_msgs_py.output_files import atomic_output, partial_path, prepare_output, safe_file_stem
from panto_sim.metrics import STATISTIC_KEYS, compare_runs
from panto_sim.plant import PlantDivergedError
from panto_sim.workbench.campaign import DEFAULT_ROOT, CampaignError, load_spec, run_campaign
from panto_sim.workbench.design import (STIFFNESS_FIT_POINTS, STIFFNESS_FIT_SPANS, build_plant, catenary_stiffness,
                                        check_scenario_limits,
                                        fit_catenary_stiffness, line_digest, scenario_gain, scenario_line,
                                        stiffness_fit_plant)
from panto_sim.workbench.controllers_experiment import CONTROLLERS, ControllersOptions, controllers_table, \
    run_controllers_experiment, sensor_sets_table, to_json as controllers_json
from panto_sim.workbench.experiments import ExperimentOptions, experiment_table, run_paper_experiments, to_json
from panto_sim.workbench.faults_experiment import cmd_faults_experiment
from panto_sim.workbench.figures import plot_contact_force, plot_design_sweep
from panto_sim.workbench.loop import estimator_runs, run
from panto_sim.workbench.mcap_run import run_to_mcap
from panto_sim.workbench.report import DEFAULT_OUT_DIR, json_clean, report_runs
from panto_sim.workbench.scenario import DEFAULT_LINE, DEFAULT_PANTOGRAPH, Scenario
from panto_sim.workbench.tables import markdown_table, write_experiment_tables
from panto_sim.workbench.validate import validate_en50318

REPO_RUNS = pathlib.Path('runs')
EXIT_RUN_FAILED = 1


class PantoArgumentParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the default prints the usage block too)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def _whole_number(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None


def _count(low, high):
    """A whole number in [low, high] (argparse type)."""
    def parse(text):
        value = _whole_number(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f'{value} is outside the allowed range [{low}, {high}]')
        return value
    return parse


def _float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None


def _unevenness(text):
    parts = text.split(',')
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f'{text!r} must be AMPLITUDE_M,WAVELENGTH_M, e.g. 0.01,24')
    return _float(parts[0]), _float(parts[1])


def _on_off(text):
    if text not in ('on', 'off'):
        raise argparse.ArgumentTypeError(f'{text!r} must be on or off')
    return text == 'on'


def add_scenario_arguments(parser):
    """The scenario flags of ``panto simulate`` (the same names as ``scripts/run_sil.sh``'s)."""
    defaults = Scenario()
    parser.add_argument('--line', default=defaults.line, help='line name in config/lines or a YAML path')
    parser.add_argument('--speed', type=_float, default=defaults.speed_kmh, help='train speed, km/h')
    parser.add_argument('--spans', type=_whole_number, default=defaults.spans, help='number of spans modelled')
    parser.add_argument('--pantograph', default=defaults.pantograph,
                        help='pantograph name in config/pantographs or a YAML path')
    parser.add_argument('--unevenness', type=_unevenness, default=None, metavar='A,LAMBDA',
                        help='contact-wire unevenness of Eq. (26): amplitude and wavelength, m')
    parser.add_argument('--dt', type=_float, default=defaults.dt_s, help='plant time step, s')
    parser.add_argument('--element-length', type=_float, default=defaults.element_length_m,
                        help='largest finite-element length, m')
    parser.add_argument('--mesh', default=defaults.mesh, metavar='full|window',
                        help='mesh the whole line, or only --window-spans spans that travel with the pantograph')
    parser.add_argument('--window-spans', type=_whole_number, default=defaults.window_spans,
                        help='spans of the travelling window (--mesh window)')
    parser.add_argument('--kernel', default=defaults.kernel, metavar='blas|numba',
                        help="the plant step's passes over the whole mesh: numpy/BLAS calls, or compiled loops "
                             '(numba: equal to round-off, ~0.4 s more start-up, ~1 s more on the very first run)')
    parser.add_argument('--presag-per-mille', type=_float, default=None,
                        help='override the line file contact-wire pre-sag (1/1000 of the span)')
    parser.add_argument('--analysis-spans', type=_whole_number, default=defaults.analysis_spans,
                        help='spans of the EN 50318 analysis section, centred on the line')
    parser.add_argument('--control', type=_on_off, default=False, metavar='on|off',
                        help='H-infinity control with estimated-state feedback (default off: passive)')
    parser.add_argument('--threshold', type=_on_off, default=False, metavar='on|off',
                        help='thresholded actuation, Eq. (25) (needs --control on)')
    parser.add_argument('--seed', type=_whole_number, default=defaults.seed, help='seed of the sensor noise')
    parser.add_argument('--controller', default=defaults.controller, metavar='SPEC',
                        help='controller plug-in with --control on: hinf (default), hinf-paper, lqr, pid, skyhook, '
                             'scheduled, passive, module:Class, path/to/file.py:Class or a panto.controllers entry point')
    parser.add_argument('--gain', default='', help='gain YAML from `panto design controller` (default: designed now)')
    parser.add_argument('--catenary-stiffness', type=_float, default=None,
                        help='k_bar, N/m (default: the span mean of the line\'s Eq. (9) fit)')
    parser.add_argument('--control-period-steps', type=_whole_number, default=defaults.control_period_steps,
                        help='plant steps per control period (multi-rate)')
    parser.add_argument('--actuator', default=defaults.actuator, metavar='none|delay:STEPS|lag:S',
                        help='actuator dynamics between the commanded and the applied force (plant side)')
    parser.add_argument('--distance', type=_float, default=0.0,
                        help='stop after this distance travelled, m (default 0: the whole line)')
    parser.add_argument('--allow-supercritical', action='store_true',
                        help="run at or above the contact wire's wave speed sqrt(T/rho) (research)")
    parser.add_argument('--faults', default=None, metavar='FILE',
                        help='sensor, actuator and link faults (config/faults/*.yaml)')
    parser.add_argument('--estimator', type=_on_off, default=None, metavar='on|off',
                        help='run the sensors and the estimator (default: with --control on or an .mcap --out; '
                             'a passive run otherwise skips them: same contact force, no estimator RMSE)')
    parser.add_argument('--gating', type=_on_off, default=False, metavar='on|off',
                        help='chi-square innovation gating in the estimator (default off: the paper\'s filter)')
    parser.add_argument('--supervisor', type=_on_off, default=False, metavar='on|off',
                        help='safety supervisor: passive force when the estimate or the command is implausible')


def scenario_from_arguments(args):
    """The :class:`Scenario` of ``panto simulate``'s flags (validated: one line on a bad value)."""
    return Scenario(line=args.line, pantograph=args.pantograph, speed_kmh=args.speed, spans=args.spans,
                    dt_s=args.dt, element_length_m=args.element_length, mesh=args.mesh,
                    window_spans=args.window_spans, kernel=args.kernel, unevenness=args.unevenness,
                    presag_per_mille=args.presag_per_mille, seed=args.seed, control=args.control,
                    threshold=args.threshold, control_period_steps=args.control_period_steps, actuator=args.actuator,
                    controller=args.controller,
                    analysis_spans=args.analysis_spans, gain_file=args.gain,
                    catenary_stiffness_N_per_m=args.catenary_stiffness, allow_supercritical=args.allow_supercritical,
                    distance_m=args.distance, faults=args.faults,
                    estimator_settings=EstimatorSettings(filter_gating=args.gating),
                    supervisor_settings=SupervisorSettings(supervisor=args.supervisor))


def _print(summary, as_json):
    if as_json:
        print(json.dumps(json_clean(summary), indent=2))
        return
    rows = [[key, f'{value:.3f}' if isinstance(value, float) else value] for key, value in summary.items()
            if key not in ('gain_K',)]
    print('\n'.join(markdown_table(rows, ['quantity', 'value'])))


def _warn(command, lines):
    for line in lines:
        print(f'panto {command}: warning: {line}', file=sys.stderr)


def cmd_simulate(args):
    scenario = scenario_from_arguments(args)
    _warn('simulate', check_scenario_limits(scenario))
    out = pathlib.Path(args.out) if args.out else None
    estimator_runs(scenario, args.estimator, recorded=out is not None and out.suffix == '.mcap')  # refused before any run
    # the plot when asked (--plot), else by default only with the table (--json is for scripts: no PNG
    # unless asked), and there written after the table is printed (matplotlib is ~0.6 s of import and drawing)
    if args.no_plot or (args.json and not args.plot):
        plot = None
    else:
        plot = pathlib.Path(args.plot) if args.plot else REPO_RUNS / (
            f'simulate_{safe_file_stem(scenario_line(scenario).name, "line name")}_{scenario.speed_kmh:g}kmh.png')
    # every output is checked before the run (a refused run never touches an existing file) and
    # written to NAME.partial.SUFFIX, moved onto NAME only when complete
    if out is not None:
        if out.suffix not in ('.mcap', '.npz'):
            raise PantoInputError(f'--out {out}: the run is written as NAME.mcap (recording) or NAME.npz (arrays)')
        prepare_output(out, overwrite=args.overwrite, what='--out')
    if plot is not None:
        prepare_output(plot, overwrite=True, what='--plot')
    if out is not None and out.suffix == '.mcap':
        try:
            with atomic_output(out, overwrite=args.overwrite, what='--out', keep_partial=True) as temporary:
                result = run_to_mcap(scenario, temporary, progress=not args.json)
        except (PlantDivergedError, KeyboardInterrupt):
            print(f'panto simulate: the recording of the unfinished run is kept in {partial_path(out)}',
                  file=sys.stderr)
            raise
    else:
        result = run(scenario, progress=not args.json, estimator=args.estimator)
    summary = dict(result.statistics)
    if out is not None:
        if out.suffix == '.npz':
            with atomic_output(out, overwrite=args.overwrite, what='--out') as temporary:
                with open(temporary, 'wb') as stream:         # a file object: numpy appends no suffix
                    result.series.save_npz(stream)
        summary['out'] = str(out)
    if plot is not None and args.json:           # one JSON object: the plot is written before it names it
        _write_plot(plot, scenario, result)
        summary['plot'] = str(plot)
    _print(summary, args.json)
    if plot is not None and not args.json:       # the table first, the plot at the end
        sys.stdout.flush()
        _write_plot(plot, scenario, result)
        print(f'\nplot: {plot}')
    return 0


def _write_plot(plot, scenario, result):
    plant = result.plant
    with atomic_output(plot, overwrite=True, what='--plot') as temporary:
        plot_contact_force(temporary, [result.series], ['controlled' if scenario.control else 'passive'],
                           f'{plant.line.name}, {plant.pantograph.name}, {scenario.speed_kmh:g} km/h')


def cmd_validate(args):
    report = validate_en50318(dt_s=args.dt, element_length_m=args.element_length)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0 if report['pass'] else 1
    speeds = [key for key in report if key != 'pass']
    rows = []
    for speed in speeds:
        for key in STATISTIC_KEYS:
            e = report[speed][key]
            rows.append([speed, key, f"{e['value']:.2f}", f"[{e['range'][0]}, {e['range'][1]}]",
                         f"{e['normalized']:.3f}", 'pass' if e['pass'] else 'FAIL'])
    print('\n'.join(markdown_table(rows, ['km/h', 'statistic', 'value', 'range', 'y* (Eq. 5)', 'result'])))
    passed = sum(report[s][k]['pass'] for s in speeds for k in STATISTIC_KEYS)
    print(f'\n{passed}/{len(rows)} statistics inside the EN 50318:2002 ranges')
    return 0 if report['pass'] else 1


def cmd_campaign(args):
    campaign = load_spec(args.spec)
    out = pathlib.Path(args.out) if args.out else DEFAULT_ROOT / campaign.name
    result = run_campaign(campaign, out, scheduler=args.scheduler, workers=args.workers, overwrite=args.overwrite,
                          progress=True)
    summary = result.summary
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{summary['cases']} cases: {summary['ran']} ran, {summary['cached']} cached, {summary['failed']} failed "
              f"in {summary['wall_s']:.1f} s; {out}/results.parquet, results.csv, report.md")
        for row in result.rows:
            if row['error']:
                print(f"failed {row['case_digest'][:12]}: {row['error']}")
    return 1 if summary['failed'] else 0


def _scheduler_address(text):
    if not text.startswith(('tcp://', 'tls://', 'inproc://', 'ws://', 'wss://', 'ucx://')) or ':' not in text[6:]:
        raise argparse.ArgumentTypeError(f'{text!r} must be a Dask scheduler address, e.g. tcp://127.0.0.1:8786')
    return text


def cmd_experiment_controllers(args):
    out_dir = pathlib.Path(args.out_dir or 'runs/experiment_controllers')
    controllers = tuple(c for c in args.controllers.split(',') if c) if args.controllers else CONTROLLERS
    for spec in controllers:
        Scenario(control=True, controller=spec)             # an unknown spec: one line before any run
    if args.load_cell_noise:
        Scenario(load_cell_noise_N=args.load_cell_noise)
    report = run_controllers_experiment(ControllersOptions(spans=args.spans or 12, seeds=args.seeds, out_dir=out_dir,
                                                           controllers=controllers, progress=not args.json,
                                                           load_cell_noise_N=args.load_cell_noise))
    table = controllers_table(report) + '\n\n' + sensor_sets_table(report)
    write_experiment_tables(out_dir, {'experiment_controllers.md': table,
                                      'experiment_controllers.json': controllers_json(report)})
    if args.json:
        print(controllers_json(report))
    else:
        print(table)
        print(f"\nwall time {report['wall_s']:.1f} s, CPU time {report['cpu_s']:.1f} s; figures and tables in {out_dir}/")
    return 0


def cmd_experiment(args):
    if args.name == 'faults':
        return cmd_faults_experiment(args)
    if args.name == 'controllers':
        return cmd_experiment_controllers(args)
    out_dir = pathlib.Path(args.out_dir or 'runs/experiment_paper')
    options = ExperimentOptions(spans=args.spans or 12, seeds=args.seeds, out_dir=out_dir, progress=not args.json,
                                workers=args.workers, scheduler=args.scheduler,
                                campaign_dir=pathlib.Path(args.campaign_out) if args.campaign_out else None)
    try:
        report = run_paper_experiments(options)
    except CampaignError as error:
        print(f'panto experiment: error: {error}', file=sys.stderr)
        return 1
    table = experiment_table(report)
    write_experiment_tables(out_dir, {'experiment_paper.md': table, 'experiment_paper.json': to_json(report)})
    if args.json:
        print(to_json(report))
    else:
        print(table)
        print(f"\nwall time {report['wall_s']:.1f} s; figures and tables in {out_dir}/")
    return 0


def cmd_design_stiffness(args):
    line = scenario_line(Scenario(line=args.line))
    if args.mean_only:
        print(repr(catenary_stiffness(Scenario(line=args.line))))
        return 0
    # the default file is named after the line, a name checked to be a plain file stem when loaded
    out = pathlib.Path(args.out) if args.out else config_dir() / 'stiffness' / f'{safe_file_stem(line.name)}.yaml'
    prepare_output(out, overwrite=args.overwrite, what='stiffness file')
    plant = stiffness_fit_plant(line, spans=args.spans)
    fit = fit_catenary_stiffness(plant, points=args.points)
    write_stiffness_yaml(out, fit, line.name, overwrite=args.overwrite, meta={
        'spans': plant.scenario.spans, 'points': args.points, 'element_length_m': plant.scenario.element_length_m,
        'line_digest': line_digest(line),
        'source': 'panto design stiffness (FE point-load stiffness of the central span)'})
    summary = {'line': line.name, 'mean_stiffness_N_per_m': fit.mean_stiffness,
               'rms_error_N_per_m': fit.rms_error, 'max_relative_error': fit.max_relative_error,
               'a_N_per_m': list(fit.a), 'b_m': list(fit.b), 'c_m': list(fit.c), 'out': str(out)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f'8-Gaussian fit of Eq. (9) to the static stiffness of {line.name}: mean {fit.mean_stiffness:.1f} N/m, '
              f'RMS error {fit.rms_error:.2f} N/m, max relative error {100 * fit.max_relative_error:.2f} %')
        print(f'wrote {out}')
    return 0


def _design_scenario(args, **changes):
    settings = ControllerSettings(u_max=args.u_max, dx_max=args.dx_max, rho=args.rho)
    return Scenario(line=args.line, speed_kmh=args.speed, spans=args.spans, pantograph=args.pantograph,
                    control=True, controller_settings=settings).replace(**changes)


def cmd_design_controller(args):
    scenario = _design_scenario(args)
    k_bar = catenary_stiffness(scenario)
    gain = scenario_gain(scenario, k_bar)
    design = gain.design
    check = check_design(design)
    line_name = scenario_line(scenario).name
    out = pathlib.Path(args.out) if args.out else config_dir() / 'gains' / (
        f'{safe_file_stem(line_name)}_{safe_file_stem(design.model.pantograph_name)}.yaml')
    prepare_output(out, overwrite=args.overwrite, what='gain file')
    write_gain_yaml(out, design, overwrite=args.overwrite, meta={'line': line_name, 'speed_kmh': args.speed})
    paper = evaluate_gain(design.model, paper_gain())
    summary = {'K': list(gain.K), 'gamma': gain.gamma, 'catenary_stiffness_N_per_m': k_bar,
               'closed_loop_poles': [[p.real, p.imag] for p in design.poles], 'hurwitz': bool(check.hurwitz),
               'hinf_norm_sweep': check.hinf_norm, 'solver': design.solver, 'status': design.status,
               'solve_time_s': design.solve_time_s, 'out': str(out),
               'paper_gain': {'K': list(paper_gain()), 'hurwitz': bool(paper.hurwitz), 'hinf_norm': paper.hinf_norm,
                              'poles': [[p.real, p.imag] for p in paper.poles]}}
    if args.sweep:
        summary['sweep'] = design_sweep(args, pathlib.Path(args.sweep_out))
    if args.json:
        print(json.dumps(summary, indent=2, default=float))
        return 0
    print(f'K = {np.array2string(np.asarray(gain.K), precision=4)}  (u = K (x_hat - x_op), N per m and m/s)')
    print(f'gamma = {gain.gamma:.4f} (frequency sweep: {check.hinf_norm:.4f}), closed loop Hurwitz: {check.hurwitz}, '
          f'solver {design.solver} ({design.status}, {design.solve_time_s:.2f} s), k_bar = {k_bar:.1f} N/m')
    print(f'paper gain on this model: Hurwitz {paper.hurwitz}, ||T_z1w||_inf = {paper.hinf_norm:.4f}')
    print(f'wrote {out}')
    if args.sweep:
        rows = [[f"{r['u_max_N']:g}", f"{r['rho_N2s']:g}", f"{r['gamma']:.4f}",
                 f"{r['contact_force_std_reduction_percent']:.2f}", f"{r['control_force_rms_N']:.2f}"]
                for r in summary['sweep']['rows']]
        print('\n'.join(markdown_table(rows, ['u_max N', 'rho N^2 s', 'gamma', 'sigma(F) reduction %', 'RMS u N'])))
        print(f"trade-off plot: {summary['sweep']['plot']}")
    return 0


def design_sweep(args, out_png):
    """sigma(F) reduction against RMS control force over a grid of design weights (u_max, rho)."""
    base = _design_scenario(args)
    plant = build_plant(base)
    passive = run(base.replace(control=False), plant=plant)
    rows = []
    for u_max in (50.0, 100.0, 200.0):
        for rho in (100.0, 200.0, 300.0, 450.0):
            settings = dataclasses.replace(base.controller_settings, u_max=u_max, rho=rho)
            try:
                active = run(base.replace(controller_settings=settings), plant=plant)
            except SynthesisError as error:
                rows.append({'u_max_N': u_max, 'rho_N2s': rho, 'gamma': float('nan'), 'infeasible': str(error),
                             'contact_force_std_reduction_percent': float('nan'), 'control_force_rms_N': float('nan')})
                continue
            entry = compare_runs(passive.statistics, active.statistics)
            rows.append({'u_max_N': u_max, 'rho_N2s': rho, 'gamma': active.gain.gamma, 'K': list(active.gain.K),
                         'contact_force_std_reduction_percent': entry['contact_force_std_reduction_percent'],
                         'control_force_rms_N': entry['control_force_rms_N']})
    plot = plot_design_sweep(out_png, rows, f'{plant.line.name}, {base.speed_kmh:g} km/h: design trade-off (u_max, ρ)')
    return {'rows': rows, 'plot': plot}


def cmd_report(args):
    report, lines = report_runs(args.runs, out_dir=args.out_dir, name=args.name, figures=not args.no_figures,
                                overwrite=args.overwrite)
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print('\n'.join(lines))
        print(f"\nsummary: {report['summary']}")
    return 0


def make_parser():
    parser = PantoArgumentParser(prog='panto', description='Offline tools of the panto pantograph-catenary SIL.')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=PantoArgumentParser)

    simulate_parser = commands.add_parser('simulate', help='run the plant offline and print EN 50318 statistics')
    add_scenario_arguments(simulate_parser)
    simulate_parser.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    simulate_parser.add_argument('--out', default=None,
                                 help='write the run: NAME.mcap (the graph\'s topics, replayable) or NAME.npz (arrays)')
    simulate_parser.add_argument('--plot', default=None,
                                 help='PNG of contact force vs position (default: runs/simulate_LINE_SPEEDkmh.png '
                                      'after the table; none with --json unless given)')
    simulate_parser.add_argument('--no-plot', action='store_true', help='do not write the PNG of a table run')
    simulate_parser.add_argument('--overwrite', action='store_true', help='replace an existing --out file')
    simulate_parser.set_defaults(handler=cmd_simulate)

    validate_parser = commands.add_parser('validate', help='validate the model against a standard')
    validate_parser.add_argument('standard', choices=['en50318'], help='the standard')
    validate_parser.add_argument('--json', action='store_true')
    validate_parser.add_argument('--dt', type=_float, default=1e-3, help='plant time step, s')
    validate_parser.add_argument('--element-length', type=_float, default=0.5, help='largest element length, m')
    validate_parser.set_defaults(handler=cmd_validate)

    experiment_parser = commands.add_parser('experiment', help="reproduce the paper's experiments offline")
    experiment_parser.add_argument('name', choices=['paper', 'controllers', 'faults'],
                                   help='the experiment set: paper (Sec. IV), controllers (every built-in side by side) '
                                        'or faults (the degradation table)')
    experiment_parser.add_argument('--spans', type=_count(3, 400), default=None,
                                   help='spans of the Beijing-Tianjin model (default 12; faults: 6)')
    experiment_parser.add_argument('--seeds', type=_count(1, 50), default=3, help='sensor-noise seeds per controlled case')
    experiment_parser.add_argument('--out-dir', default=None,
                                   help='figures and tables go here (default runs/experiment_NAME)')
    experiment_parser.add_argument('--workers', type=_count(1, 512), default=None,
                                   help='worker processes of the embedded Dask cluster (default: the cores)')
    experiment_parser.add_argument('--scheduler', type=_scheduler_address, default=None,
                                   help='run the campaign on the Dask cluster at this address instead')
    experiment_parser.add_argument('--campaign-out', default=None,
                                   help='where the cases are stored (default runs/campaigns/paper[_spansN_seedsM]/)')
    experiment_parser.add_argument('--controllers', default='', metavar='SPEC,SPEC,...',
                                   help='experiment controllers: these instead of every built-in (e.g. hinf,my.py:Mine)')
    experiment_parser.add_argument('--load-cell-noise', type=_float, default=5.0, metavar='SIGMA_N',
                                   help='experiment controllers: sigma of the contact-force load cell of the second '
                                        'sensor set, N (0 = skip that set)')
    experiment_parser.add_argument('--json', action='store_true')
    experiment_parser.set_defaults(handler=cmd_experiment)

    campaign_parser = commands.add_parser('campaign', help='a parameter study (YAML spec) on a Dask cluster')
    campaign_parser.add_argument('spec', metavar='SPEC.yaml', help='name, base, grid and cases (Scenario keys)')
    campaign_parser.add_argument('--scheduler', type=_scheduler_address, default=None,
                                 help='address of a running Dask scheduler (default: an embedded LocalCluster)')
    campaign_parser.add_argument('--workers', type=_count(1, 512), default=None,
                                 help='worker processes of the embedded cluster (default: the number of cores)')
    campaign_parser.add_argument('--out', default=None, help=f'results directory (default {DEFAULT_ROOT}/NAME/)')
    campaign_parser.add_argument('--overwrite', action='store_true', help='discard the stored cases and run all again')
    campaign_parser.add_argument('--json', action='store_true',
                                 help='print {"cases", "ran", "cached", "failed", "wall_s"} on stdout')
    campaign_parser.set_defaults(handler=cmd_campaign)

    design_parser = commands.add_parser('design', help='control design: stiffness fit (Eq. 9) or H-infinity gain')
    design_commands = design_parser.add_subparsers(dest='design_command', required=True,
                                                   parser_class=PantoArgumentParser)
    stiffness_parser = design_commands.add_parser('stiffness', help='fit Eq. (9) to the line\'s FE static stiffness')
    stiffness_parser.add_argument('--line', default=DEFAULT_LINE)
    stiffness_parser.add_argument('--spans', type=_count(3, 400), default=STIFFNESS_FIT_SPANS,
                                  help='spans of the model whose central span is fitted')
    stiffness_parser.add_argument('--points', type=_count(17, 2001), default=STIFFNESS_FIT_POINTS,
                                  help='stiffness samples over one span')
    stiffness_parser.add_argument('--out', default=None, help='YAML path (default config/stiffness/LINE.yaml)')
    stiffness_parser.add_argument('--mean-only', action='store_true',
                                  help='print k_bar (N/m) as the runs use it (the stored fit when it matches the '
                                       'line, else fitted now) and write nothing')
    stiffness_parser.add_argument('--overwrite', action='store_true', help='replace an existing stiffness file')
    stiffness_parser.add_argument('--json', action='store_true')
    stiffness_parser.set_defaults(handler=cmd_design_stiffness)
    controller_parser = design_commands.add_parser('controller', help='synthesise the multi-objective H-infinity gain')
    defaults = ControllerSettings()
    controller_parser.add_argument('--line', default=DEFAULT_LINE)
    controller_parser.add_argument('--speed', type=_float, default=280.0, help='km/h (for --sweep and the file meta)')
    controller_parser.add_argument('--spans', type=_whole_number, default=12)
    controller_parser.add_argument('--pantograph', default=DEFAULT_PANTOGRAPH)
    controller_parser.add_argument('--u-max', type=_float, default=defaults.u_max, help='control force bound u_max, N (Eq. 8)')
    controller_parser.add_argument('--dx-max', type=_float, default=defaults.dx_max, help='bound of |x2 - x1|, m (Eq. 8)')
    controller_parser.add_argument('--rho', type=_float, default=defaults.rho,
                                   help='disturbance energy bound rho, N^2 s (Eqs. 22-23)')
    controller_parser.add_argument('--out', default=None, help='gain YAML (default config/gains/LINE_PANTOGRAPH.yaml)')
    controller_parser.add_argument('--sweep', action='store_true', help='also sweep (u_max, rho): sigma(F) vs RMS force')
    controller_parser.add_argument('--sweep-out', default='runs/design_sweep.png')
    controller_parser.add_argument('--overwrite', action='store_true', help='replace an existing gain file')
    controller_parser.add_argument('--json', action='store_true')
    controller_parser.set_defaults(handler=cmd_design_controller)

    report_parser = commands.add_parser('report', help='statistics, reductions and figures of recorded runs (.mcap)')
    report_parser.add_argument('runs', nargs='+', metavar='RUN.mcap',
                               help='recorded runs; the first passive one is the reference')
    report_parser.add_argument('--out-dir', default=None,
                               help=f'where the PNG figures and the Markdown go (default {DEFAULT_OUT_DIR}/)')
    report_parser.add_argument('--name', default=None, help='file name stem of the outputs (default report_<first run>)')
    report_parser.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    report_parser.add_argument('--no-figures', action='store_true', help='do not write the PNG figures')
    report_parser.add_argument('--overwrite', action='store_true', help='replace existing outputs of the same name')
    report_parser.set_defaults(handler=cmd_report)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except PantoInputError as error:
        print(f'panto {args.command}: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlantDivergedError as error:        # the same line as the plant node's, exit 1 as there
        print(f'panto {args.command}: error: {error}', file=sys.stderr)
        return EXIT_RUN_FAILED
    except OSError as error:
        print(f'panto {args.command}: error: {error.filename or ""}: {error.strerror}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f'panto {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
