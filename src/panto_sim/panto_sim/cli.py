"""``panto``: the command line of the offline tools.

    panto simulate --line beijing_tianjin --speed 280 --spans 12 [--control on] [--json] [--out runs/x.mcap]
    panto validate en50318 [--json]
    panto design stiffness --line beijing_tianjin
    panto design controller --line beijing_tianjin --speed 280 --u-max 100 --dx-max 0.01 --rho 300 [--sweep]
    panto experiment paper [--json]
    panto report RUN.mcap [OTHER.mcap ...] [--json]

Every bad input ends with one line on stderr naming it and exit status 2, never a traceback.
"""
import argparse
import json
import pathlib
import sys

import numpy as np

from panto_msgs_py.errors import EXIT_BAD_INPUT, PantoInputError

REPO_RUNS = pathlib.Path('runs')


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the default prints the usage block too)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    return value


def _count(low, high):
    """A whole number in [low, high] (argparse type)."""
    def parse(text):
        value = _positive_int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f'{value} is outside the allowed range [{low}, {high}]')
        return value
    return parse


def _actuator(text):
    """none | delay:STEPS | lag:SECONDS (the plant-side actuator model)."""
    kind, _, value = text.partition(':')
    if kind == 'none' and not value:
        return ('none', 0, 0.01)
    if kind == 'delay' and value.isdigit():
        return ('delay', int(value), 0.01)
    if kind == 'lag':
        try:
            return ('lag', 0, float(value))
        except ValueError:
            pass
    raise argparse.ArgumentTypeError(f'{text!r} must be none, delay:STEPS or lag:SECONDS, e.g. lag:0.01')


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


def add_scenario_arguments(parser, default_speed=280.0, default_spans=12):
    """The scenario flags shared by ``panto simulate``, ``scripts/run_sil.sh`` and the nodes' parameters."""
    parser.add_argument('--line', default='beijing_tianjin', help='line name in config/lines or a YAML path')
    parser.add_argument('--speed', type=_float, default=default_speed, help='train speed, km/h')
    parser.add_argument('--spans', type=_positive_int, default=default_spans, help='number of spans modelled')
    parser.add_argument('--pantograph', default=None, help='pantograph name in config/pantographs or a YAML path')
    parser.add_argument('--unevenness', type=_unevenness, default=None, metavar='A,LAMBDA',
                        help='contact-wire unevenness of Eq. (26): amplitude and wavelength, m')
    parser.add_argument('--dt', type=_float, default=1e-3, help='plant time step, s')
    parser.add_argument('--element-length', type=_float, default=0.5, help='largest finite-element length, m')
    parser.add_argument('--presag-per-mille', type=_float, default=None,
                        help='override the line file contact-wire pre-sag (1/1000 of the span)')


def add_loop_arguments(parser):
    """The closed-loop flags shared with ``scripts/run_sil.sh``."""
    parser.add_argument('--control', type=_on_off, default=False, metavar='on|off',
                        help='H-infinity control with estimated-state feedback (default off: passive)')
    parser.add_argument('--threshold', type=_on_off, default=False, metavar='on|off',
                        help='thresholded actuation, Eq. (25) (needs --control on)')
    parser.add_argument('--seed', type=_positive_int, default=0, help='seed of the sensor noise')
    parser.add_argument('--gain', default=None, help='gain YAML from `panto design controller` (default: designed now)')
    parser.add_argument('--control-period-steps', type=_count(1, 1000), default=1,
                        help='plant steps per control period (multi-rate)')
    parser.add_argument('--actuator', type=_actuator, default=('none', 0, 0.01), metavar='none|delay:STEPS|lag:S',
                        help='actuator dynamics between the commanded and the applied force (plant side)')


def build_plant(args, default_pantograph='dsa380'):
    """The plant of the scenario flags (one builder for the CLI, the experiments and the nodes)."""
    from panto_sim.scenario import build_plant as build
    return build(line=args.line, speed_kmh=args.speed, spans=args.spans,
                 pantograph=args.pantograph or default_pantograph, dt_s=args.dt,
                 element_length_m=args.element_length, unevenness=args.unevenness,
                 presag_per_mille=args.presag_per_mille)


def _summary(result, plant):
    summary = dict(result.statistics())
    summary.update({
        'uplift_force_N': result.uplift_force_N, 'steps': result.steps, 'dofs': result.dofs,
        'wall_s': result.wall_s, 'real_time_factor': result.real_time_factor,
        'line': plant.line.name, 'pantograph': plant.pantograph.name, 'speed_kmh': plant.scenario.speed_kmh,
        'spans': plant.scenario.spans, 'dt_s': plant.dt, 'element_length_m': plant.scenario.element_length_m,
        'analysis_section_m': list(result.section_m),
    })
    return summary


def _print_table(rows, headers):
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    print('| ' + ' | '.join(str(h).ljust(w) for h, w in zip(headers, widths)) + ' |')
    print('|' + '|'.join('-' * (w + 2) for w in widths) + '|')
    for row in rows:
        print('| ' + ' | '.join(str(c).ljust(w) for c, w in zip(row, widths)) + ' |')


def plot_contact_force(path, results, labels, title):
    """Contact force (20 Hz low-passed) against position, one curve per run."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from panto_sim.metrics import lowpass
    figure, axis = plt.subplots(figsize=(10, 4))
    for result, label in zip(results, labels):
        axis.plot(result.position_m, lowpass(result.contact_force_N, 1.0 / result.dt_s), label=label, linewidth=0.8)
    section = results[0].section_m
    axis.axvspan(section[0], section[1], color='0.9', label='analysis section')
    axis.set_xlabel('position along the line [m]')
    axis.set_ylabel('contact force, 0-20 Hz [N]')
    axis.set_title(title)
    axis.legend(loc='upper right')
    axis.grid(True, linewidth=0.3)
    figure.tight_layout()
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)


def cmd_simulate(args):
    from panto_sim.closed_loop import rms, run_closed_loop
    from panto_sim.scenario import build_loop_settings
    plant = build_plant(args)
    settings = build_loop_settings(plant, control=args.control, threshold=args.threshold, seed=args.seed,
                                   gain_file=args.gain, control_period_steps=args.control_period_steps)
    writer = None
    if args.out and str(args.out).endswith('.mcap'):
        from panto_sim.mcap_offline import McapRunWriter
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        writer = McapRunWriter(args.out, plant, settings)
    from panto_sim.closed_loop import ActuatorStage
    kind, delay_steps, time_constant = args.actuator
    actuator = ActuatorStage(kind, plant.dt, delay_steps, time_constant) if kind != 'none' else None
    try:
        result = run_closed_loop(plant, settings, progress=not args.json, actuator=actuator,
                                 on_step=writer.on_step if writer is not None else None)
    finally:
        if writer is not None:
            writer.close()
    summary = _summary(result, plant)
    mask = (result.position_m >= result.section_m[0]) & (result.position_m <= result.section_m[1])
    summary.update({'control': args.control, 'threshold': args.threshold, 'seed': args.seed,
                    'control_force_rms_N': rms(result.commanded_force_N[mask])})
    if args.control:
        summary['gain_K'] = list(settings.K)
        summary['gain_gamma'] = settings.gamma
    name = f'simulate_{plant.line.name}_{plant.scenario.speed_kmh:g}kmh'
    if args.out:
        out = pathlib.Path(args.out)
        if writer is None:
            out.parent.mkdir(parents=True, exist_ok=True)
            result.save_npz(out)
        summary['out'] = str(out)
    plot = pathlib.Path(args.plot) if args.plot else REPO_RUNS / f'{name}.png'
    if not args.no_plot:
        plot_contact_force(plot, [result], ['controlled' if args.control else 'passive'],
                           f'{plant.line.name}, {plant.pantograph.name}, '
                                                        f'{plant.scenario.speed_kmh:g} km/h')
        summary['plot'] = str(plot)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    rows = [[key, f'{value:.3f}' if isinstance(value, float) else value] for key, value in summary.items()
            if key not in ('gain_K',)]
    _print_table(rows, ['quantity', 'value'])
    return 0


def validate_en50318(json_output=False, dt=1e-3, element_length=0.5):
    """Run the EN 50318:2002 reference model at 250 and 300 km/h against the acceptance ranges."""
    import yaml

    from panto_msgs_py.pantograph import load_pantograph
    from panto_sim.metrics import STATISTIC_KEYS, normalized
    from panto_sim.offline import simulate
    from panto_sim.params import PlantScenario, load_line
    from panto_sim.plant import Plant
    reference = _reference_ranges()
    line = load_line('en50318_2002')
    pantograph = load_pantograph('en50318_2002')
    report = {}
    all_pass = True
    for speed in reference['speeds_kmh']:
        plant = Plant(line, pantograph, PlantScenario(speed_kmh=speed, spans=10, dt_s=dt, element_length_m=element_length))
        stats = simulate(plant).statistics()
        ranges = reference['ranges'][str(speed)]
        entry = {}
        for key in STATISTIC_KEYS:
            low, high = ranges[key]
            value = stats[key]
            ok = low <= round(value, 6) <= high if low != high else abs(value - low) < 1e-9
            entry[key] = {'value': value, 'range': [low, high], 'normalized': normalized(value, low, high), 'pass': ok}
            all_pass &= ok
        report[str(speed)] = entry
    report['pass'] = all_pass
    if json_output:
        print(json.dumps(report, indent=2))
    else:
        rows = []
        for speed in reference['speeds_kmh']:
            for key in STATISTIC_KEYS:
                e = report[str(speed)][key]
                rows.append([speed, key, f"{e['value']:.2f}", f"[{e['range'][0]}, {e['range'][1]}]",
                             f"{e['normalized']:.3f}", 'pass' if e['pass'] else 'FAIL'])
        _print_table(rows, ['km/h', 'statistic', 'value', 'range', 'y* (Eq. 5)', 'result'])
        passed = sum(report[str(s)][k]['pass'] for s in reference['speeds_kmh'] for k in STATISTIC_KEYS)
        print(f'\n{passed}/{len(rows)} statistics inside the EN 50318:2002 ranges')
    return 0 if all_pass else 1


def _reference_ranges():
    """The acceptance ranges from shared/data (found beside the checkout) or the packaged copy."""
    import yaml

    from panto_msgs_py.config import config_dir
    candidates = [config_dir() / 'en50318_2002_acceptance.yaml']
    with open(candidates[0], encoding='utf-8') as stream:
        return yaml.safe_load(stream)['acceptance_ranges']


def cmd_validate(args):
    return validate_en50318(json_output=args.json, dt=args.dt, element_length=args.element_length)


def cmd_experiment(args):
    from panto_sim.experiments import ExperimentOptions, markdown_table, run_paper_experiments, to_json
    options = ExperimentOptions(spans=args.spans, seeds=args.seeds, out_dir=pathlib.Path(args.out_dir),
                                progress=not args.json)
    report = run_paper_experiments(options)
    table = markdown_table(report)
    out_dir = pathlib.Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'experiment_paper.md').write_text(table + '\n')
    (out_dir / 'experiment_paper.json').write_text(to_json(report) + '\n')
    if args.json:
        print(to_json(report))
    else:
        print(table)
        print(f"\nwall time {report['wall_s']:.1f} s; figures and tables in {out_dir}/")
    return 0


def cmd_design_stiffness(args):
    from panto_controller.stiffness_fit import write_stiffness_yaml
    from panto_sim.closed_loop import fit_catenary_stiffness
    from panto_sim.scenario import build_plant as build
    plant = build(line=args.line, speed_kmh=100.0, spans=max(args.spans, 3))
    fit = fit_catenary_stiffness(plant, points=args.points)
    out = pathlib.Path(args.out or f'config/stiffness/{plant.line.name}.yaml')
    write_stiffness_yaml(out, fit, plant.line.name, meta={'spans': plant.scenario.spans, 'points': args.points,
                                                         'source': 'panto design stiffness (FE point-load stiffness of the central span)'})
    summary = {'line': plant.line.name, 'mean_stiffness_N_per_m': fit.mean_stiffness,
               'rms_error_N_per_m': fit.rms_error, 'max_relative_error': fit.max_relative_error,
               'a_N_per_m': list(fit.a), 'b_m': list(fit.b), 'c_m': list(fit.c), 'out': str(out)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f'8-Gaussian fit of Eq. (9) to the static stiffness of {plant.line.name}: mean {fit.mean_stiffness:.1f} N/m, '
              f'RMS error {fit.rms_error:.2f} N/m, max relative error {100 * fit.max_relative_error:.2f} %')
        print(f'wrote {out}')
    return 0


def cmd_design_controller(args):
    from panto_controller.design import write_gain_yaml
    from panto_controller.hinf_lmi import check_design, evaluate_gain, paper_gain
    from panto_sim.scenario import ControllerDesignOptions, build_plant as build, design_gain
    plant = build(line=args.line, speed_kmh=args.speed, spans=args.spans, pantograph=args.pantograph or 'dsa380')
    options = ControllerDesignOptions(u_max_N=args.u_max, dx_max_m=args.dx_max, rho_N2s=args.rho)
    K, gamma, k_bar, design = design_gain(plant, options)
    check = check_design(design)
    out = pathlib.Path(args.out or f'config/gains/{plant.line.name}_{plant.pantograph.name}.yaml')
    write_gain_yaml(out, design, meta={'line': plant.line.name, 'speed_kmh': args.speed})
    paper = evaluate_gain(design.model, paper_gain())
    summary = {'K': list(K), 'gamma': gamma, 'catenary_stiffness_N_per_m': k_bar,
               'closed_loop_poles': [[p.real, p.imag] for p in design.poles], 'hurwitz': bool(check.hurwitz),
               'hinf_norm_sweep': check.hinf_norm, 'solver': design.solver, 'status': design.status,
               'solve_time_s': design.solve_time_s, 'out': str(out),
               'paper_gain': {'K': list(paper_gain()), 'hurwitz': bool(paper.hurwitz), 'hinf_norm': paper.hinf_norm,
                              'poles': [[p.real, p.imag] for p in paper.poles]}}
    if args.sweep:
        summary['sweep'] = design_sweep(plant, args, pathlib.Path(args.sweep_out))
    if args.json:
        print(json.dumps(summary, indent=2, default=float))
        return 0
    print(f'K = {np.array2string(np.asarray(K), precision=4)}  (u = K (x_hat - x_op), N per m and m/s)')
    print(f'gamma = {gamma:.4f} (frequency sweep: {check.hinf_norm:.4f}), closed loop Hurwitz: {check.hurwitz}, '
          f'solver {design.solver} ({design.status}, {design.solve_time_s:.2f} s), k_bar = {k_bar:.1f} N/m')
    print(f'paper gain on this model: Hurwitz {paper.hurwitz}, ||T_z1w||_inf = {paper.hinf_norm:.4f}')
    print(f'wrote {out}')
    if args.sweep:
        rows = [[f"{r['u_max_N']:g}", f"{r['rho_N2s']:g}", f"{r['gamma']:.4f}", f"{r['contact_force_std_reduction_percent']:.2f}",
                 f"{r['control_force_rms_N']:.2f}"] for r in summary['sweep']['rows']]
        _print_table(rows, ['u_max N', 'rho N^2 s', 'gamma', 'sigma(F) reduction %', 'RMS u N'])
        print(f"trade-off plot: {summary['sweep']['plot']}")
    return 0


def design_sweep(plant, args, out_png):
    """sigma(F) reduction against RMS control force over a grid of design weights (u_max, rho)."""
    from panto_controller.hinf_lmi import SynthesisError
    from panto_sim.closed_loop import rms, run_closed_loop
    from panto_sim.experiments import compare
    from panto_sim.scenario import ControllerDesignOptions, build_loop_settings
    passive_settings = build_loop_settings(plant, control=False)
    passive = run_closed_loop(plant, passive_settings)
    rows = []
    for u_max in (50.0, 100.0, 200.0):
        for rho in (100.0, 200.0, 300.0, 450.0):
            try:
                settings = build_loop_settings(plant, control=True, options=ControllerDesignOptions(u_max, args.dx_max, rho),
                                               catenary_stiffness=passive_settings.catenary_stiffness_N_per_m)
            except SynthesisError as error:
                rows.append({'u_max_N': u_max, 'rho_N2s': rho, 'gamma': float('nan'), 'infeasible': str(error),
                             'contact_force_std_reduction_percent': float('nan'), 'control_force_rms_N': float('nan')})
                continue
            entry = compare(passive, run_closed_loop(plant, settings))
            rows.append({'u_max_N': u_max, 'rho_N2s': rho, 'gamma': settings.gamma, 'K': list(settings.K),
                         'contact_force_std_reduction_percent': entry['contact_force_std_reduction_percent'],
                         'control_force_rms_N': entry['control_force_rms_N']})
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure, axis = plt.subplots(figsize=(6, 4))
    ok = [r for r in rows if np.isfinite(r['gamma'])]
    axis.plot([r['control_force_rms_N'] for r in ok], [r['contact_force_std_reduction_percent'] for r in ok], 'o')
    for r in ok:
        axis.annotate(f"{r['u_max_N']:g} N, {r['rho_N2s']:g}", (r['control_force_rms_N'], r['contact_force_std_reduction_percent']),
                      fontsize=7)
    axis.set_xlabel('RMS control force [N]')
    axis.set_ylabel('σ(F) reduction [%]')
    axis.set_title(f'{plant.line.name}, {plant.scenario.speed_kmh:g} km/h: design trade-off (u_max, ρ)')
    axis.grid(True, linewidth=0.3)
    figure.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_png, dpi=110)
    plt.close(figure)
    return {'rows': rows, 'plot': str(out_png)}


def make_parser():
    parser = _Parser(prog='panto', description='Offline tools of the panto pantograph-catenary SIL.')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    simulate_parser = commands.add_parser('simulate', help='run the plant offline and print EN 50318 statistics')
    add_scenario_arguments(simulate_parser)
    add_loop_arguments(simulate_parser)
    simulate_parser.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    simulate_parser.add_argument('--out', default=None,
                                 help='write the run: NAME.mcap (the graph\'s topics, replayable) or NAME.npz (arrays)')
    simulate_parser.add_argument('--plot', default=None, help='PNG of contact force vs position (default under runs/)')
    simulate_parser.add_argument('--no-plot', action='store_true', help='do not write the PNG')
    simulate_parser.set_defaults(handler=cmd_simulate)

    validate_parser = commands.add_parser('validate', help='validate the model against a standard')
    validate_parser.add_argument('standard', choices=['en50318'], help='the standard')
    validate_parser.add_argument('--json', action='store_true')
    validate_parser.add_argument('--dt', type=_float, default=1e-3, help='plant time step, s')
    validate_parser.add_argument('--element-length', type=_float, default=0.5, help='largest element length, m')
    validate_parser.set_defaults(handler=cmd_validate)

    experiment_parser = commands.add_parser('experiment', help="reproduce the paper's experiments offline")
    experiment_parser.add_argument('name', choices=['paper'], help='the experiment set')
    experiment_parser.add_argument('--spans', type=_count(3, 400), default=12, help='spans of the Beijing-Tianjin model')
    experiment_parser.add_argument('--seeds', type=_count(1, 50), default=3, help='sensor-noise seeds per controlled case')
    experiment_parser.add_argument('--out-dir', default='runs/experiment_paper', help='figures and tables go here')
    experiment_parser.add_argument('--json', action='store_true')
    experiment_parser.set_defaults(handler=cmd_experiment)

    design_parser = commands.add_parser('design', help='control design: stiffness fit (Eq. 9) or H-infinity gain')
    design_commands = design_parser.add_subparsers(dest='design_command', required=True, parser_class=_Parser)
    stiffness_parser = design_commands.add_parser('stiffness', help='fit Eq. (9) to the line\'s FE static stiffness')
    stiffness_parser.add_argument('--line', default='beijing_tianjin')
    stiffness_parser.add_argument('--spans', type=_positive_int, default=5)
    stiffness_parser.add_argument('--points', type=_count(17, 2001), default=97, help='stiffness samples over one span')
    stiffness_parser.add_argument('--out', default=None, help='YAML path (default config/stiffness/LINE.yaml)')
    stiffness_parser.add_argument('--json', action='store_true')
    stiffness_parser.set_defaults(handler=cmd_design_stiffness)
    controller_parser = design_commands.add_parser('controller', help='synthesise the multi-objective H-infinity gain')
    controller_parser.add_argument('--line', default='beijing_tianjin')
    controller_parser.add_argument('--speed', type=_float, default=280.0, help='km/h (for --sweep and the file meta)')
    controller_parser.add_argument('--spans', type=_positive_int, default=12)
    controller_parser.add_argument('--pantograph', default=None)
    controller_parser.add_argument('--u-max', type=_float, default=100.0, help='control force bound u_max, N (Eq. 8)')
    controller_parser.add_argument('--dx-max', type=_float, default=0.01, help='bound of |x2 - x1|, m (Eq. 8)')
    controller_parser.add_argument('--rho', type=_float, default=300.0, help='disturbance energy bound rho, N^2 s (Eqs. 22-23)')
    controller_parser.add_argument('--out', default=None, help='gain YAML (default config/gains/LINE_PANTOGRAPH.yaml)')
    controller_parser.add_argument('--sweep', action='store_true', help='also sweep (u_max, rho): sigma(F) vs RMS force')
    controller_parser.add_argument('--sweep-out', default='runs/design_sweep.png')
    controller_parser.add_argument('--json', action='store_true')
    controller_parser.set_defaults(handler=cmd_design_controller)

    from panto_sim.report import add_report_parser
    add_report_parser(commands)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except PantoInputError as error:
        print(f'panto {args.command}: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(f'panto {args.command}: error: {error.filename or ""}: {error.strerror}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f'panto {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
