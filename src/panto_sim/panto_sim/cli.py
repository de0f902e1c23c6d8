"""``panto``: the command line of the offline tools.

    panto simulate --line beijing_tianjin --speed 280 --spans 12 [--json] [--out runs/x.npz]
    panto validate en50318 [--json]

Every bad input ends with one line on stderr naming it and exit status 2, never a traceback.
"""
import argparse
import json
import pathlib
import sys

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


def build_plant(args, default_pantograph='dsa380'):
    from panto_msgs_py.pantograph import load_pantograph
    from panto_sim.params import PlantScenario, load_line
    from panto_sim.plant import Plant
    line = load_line(args.line)
    if args.presag_per_mille is not None:
        line = line.replace(contact_wire=line.contact_wire.__class__(
            line.contact_wire.tension_N, line.contact_wire.mass_per_m_kg, line.contact_wire.EI_Nm2,
            args.presag_per_mille))
        line.__post_init__()
    pantograph = load_pantograph(args.pantograph or default_pantograph)
    amplitude, wavelength = args.unevenness if args.unevenness else (0.0, 0.0)
    scenario = PlantScenario(speed_kmh=args.speed, spans=args.spans, dt_s=args.dt,
                             element_length_m=args.element_length, unevenness_amplitude_m=amplitude,
                             unevenness_wavelength_m=wavelength)
    return Plant(line, pantograph, scenario)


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
    from panto_sim.offline import simulate
    plant = build_plant(args)
    result = simulate(plant, progress=not args.json)
    summary = _summary(result, plant)
    name = f'simulate_{plant.line.name}_{plant.scenario.speed_kmh:g}kmh'
    if args.out:
        out = pathlib.Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        result.save_npz(out)
        summary['out'] = str(out)
    plot = pathlib.Path(args.plot) if args.plot else REPO_RUNS / f'{name}.png'
    if not args.no_plot:
        plot_contact_force(plot, [result], ['passive'], f'{plant.line.name}, {plant.pantograph.name}, '
                                                        f'{plant.scenario.speed_kmh:g} km/h')
        summary['plot'] = str(plot)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    rows = [[key, f'{value:.3f}' if isinstance(value, float) else value] for key, value in summary.items()]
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


def make_parser():
    parser = _Parser(prog='panto', description='Offline tools of the panto pantograph-catenary SIL.')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    simulate_parser = commands.add_parser('simulate', help='run the plant offline and print EN 50318 statistics')
    add_scenario_arguments(simulate_parser)
    simulate_parser.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    simulate_parser.add_argument('--out', default=None, help='write the time histories (.npz)')
    simulate_parser.add_argument('--plot', default=None, help='PNG of contact force vs position (default under runs/)')
    simulate_parser.add_argument('--no-plot', action='store_true', help='do not write the PNG')
    simulate_parser.set_defaults(handler=cmd_simulate)

    validate_parser = commands.add_parser('validate', help='validate the model against a standard')
    validate_parser.add_argument('standard', choices=['en50318'], help='the standard')
    validate_parser.add_argument('--json', action='store_true')
    validate_parser.add_argument('--dt', type=_float, default=1e-3, help='plant time step, s')
    validate_parser.add_argument('--element-length', type=_float, default=0.5, help='largest element length, m')
    validate_parser.set_defaults(handler=cmd_validate)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except PantoInputError as error:
        print(f'panto {args.command}: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f'panto {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
