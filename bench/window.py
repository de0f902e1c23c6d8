"""Validation of the travelling window (PlantScenario mesh='window') against the full mesh, issue 11 item 5.

For every line length and speed, runs the full mesh and the window over the whole line, as
``panto simulate`` does, and prints each EN 50318 statistic (metrics.py, on the two central spans)
of the full mesh, the window's error against it, and the CPU ms per step of each run. Acceptance
(issue 11): sigma(F) within 0.5 %, every statistic within 1 %. The column "2-span sigma" is the
largest |error| of sigma(F) over every 2-span window of the run away from the ends
(metrics.span_windows): how much the figure would move if the section were elsewhere on the line;
its largest values lie in the last ~10 spans, where the full mesh carries the front anchor's
reflection and the window has not reached the anchor yet (plant.py's docstring, "Its limit").

    .venv/bin/python bench/window.py [--spans 100] [--speeds 280 320 360] [--window-spans 30 10] [--line L] [--pantograph P] [--json]

Beijing-Tianjin with the DSA380, 0.5 m elements, dt 1 ms. The full mesh of 100 spans takes 1-3 min
per speed on a 2-core machine, the default window about a quarter of that.
"""
import argparse
import json
import sys
import time

import numpy as np

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.metrics import STATISTIC_KEYS, run_figures, span_windows, window_stds
from panto_sim.offline import simulate
from panto_sim.params import PlantScenario, load_line
from panto_sim.plant import Plant

SHORT = {'mean_force_N': 'mean', 'std_N': 'sigma', 'stat_max_N': 'stat max', 'stat_min_N': 'stat min',
         'actual_max_N': 'max', 'actual_min_N': 'min', 'max_uplift_at_support_mm': 'uplift',
         'loss_of_contact_percent': 'loss %'}


def timed_run(plant):
    start = time.process_time()
    run = simulate(plant)
    return run, 1e3 * (time.process_time() - start) / run.steps


def relative_error_percent(value, reference):
    """Error in % of the reference; the plain difference where the reference is 0 (loss of contact)."""
    return 100.0 * (value - reference) / abs(reference) if reference != 0.0 else value - reference


def passes(errors, full):
    """Issue 11's acceptance: sigma within 0.5 %, every other statistic within 1 %; a statistic that is 0 in
    the full mesh (loss of contact on this line) must stay 0."""
    return abs(errors['std_N']) <= 0.5 and all(
        abs(errors[key]) <= (1.0 if full[key] != 0.0 else 1e-9) for key in STATISTIC_KEYS)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--spans', type=int, nargs='+', default=[100])
    parser.add_argument('--speeds', type=float, nargs='+', default=[280.0, 320.0, 360.0])
    parser.add_argument('--window-spans', type=int, nargs='+', default=[PlantScenario.window_spans],
                        help='window sizes to check (default: the default window)')
    parser.add_argument('--line', default='beijing_tianjin', help='a line name or YAML file (validate your own line)')
    parser.add_argument('--pantograph', default='dsa380', help='a pantograph name or YAML file')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    line, pantograph = load_line(args.line), load_pantograph(args.pantograph)
    rows = []
    for spans in args.spans:
        for speed in args.speeds:
            scenario = PlantScenario(speed_kmh=speed, spans=spans)
            full_run, full_ms = timed_run(Plant(line, pantograph, scenario))
            full = run_figures(full_run)
            windows = span_windows(full_run.position_m, line.span_m)
            full_stds = np.array(window_stds(full_run.position_m, full_run.contact_force_N, 1.0 / full_run.dt_s, windows))
            for window_spans in args.window_spans:
                plant = Plant(line, pantograph, scenario.replace(mesh='window', window_spans=window_spans))
                run, window_ms = timed_run(plant)
                figures = run_figures(run)
                stds = np.array(window_stds(run.position_m, run.contact_force_N, 1.0 / run.dt_s, windows))
                errors = {key: relative_error_percent(figures[key], full[key]) for key in STATISTIC_KEYS}
                worst = max((key for key in STATISTIC_KEYS if full[key] != 0.0), key=lambda key: abs(errors[key]))
                rows.append({'spans': spans, 'speed_kmh': speed, 'window_spans': plant.mesh_spans,
                             'spans_behind': plant.window_spans_behind, 'full': {key: full[key] for key in STATISTIC_KEYS},
                             'error_percent': errors, 'worst': worst,
                             'passes': passes(errors, full),
                             'two_span_sigma_max_error_percent': float(np.nanmax(np.abs(100.0 * (stds / full_stds - 1.0)))),
                             'full_cpu_ms_per_step': full_ms, 'window_cpu_ms_per_step': window_ms})
                if not args.json:
                    print_row(rows[-1], first=len(rows) == 1)
    if args.json:
        print(json.dumps(rows, indent=2))


def print_row(row, first):
    if first:
        print('| spans | km/h | window (behind+1+ahead) | ' + ' | '.join(SHORT[key] for key in STATISTIC_KEYS)
              + ' | worst | 2-span sigma | passes | full CPU ms/step | window CPU ms/step |')
        print('|' + '---|' * (len(STATISTIC_KEYS) + 8))
    behind = row['spans_behind']
    layout = (f"{behind}+1+{row['window_spans'] - 1 - behind}" if row['window_spans'] < row['spans']
              else 'the whole line')
    cells = ' | '.join(f"{row['full'][key]:.4g} ({row['error_percent'][key]:+.2f}"
                       f"{'' if key == 'loss_of_contact_percent' else ' %'})" for key in STATISTIC_KEYS)
    worst = row['worst']
    print(f"| {row['spans']} | {row['speed_kmh']:.0f} | {row['window_spans']} ({layout}) | {cells} "
          f"| {SHORT[worst]} {row['error_percent'][worst]:+.2f} % | {row['two_span_sigma_max_error_percent']:.2f} % "
          f"| {'yes' if row['passes'] else 'NO'} | {row['full_cpu_ms_per_step']:.3f} "
          f"| {row['window_cpu_ms_per_step']:.3f} |", flush=True)


if __name__ == '__main__':
    try:
        main()
    except PantoInputError as error:       # a bad flag or line file: one line, as every panto command
        sys.exit(f'bench/window.py: error: {error}')
