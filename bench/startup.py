"""Benchmark of ``panto simulate``'s start-up: the process's wall time against its stepping time.

Issue 11, item 6: a 12-span passive ``panto simulate`` process within 0.7 s of its stepping time
(the JSON's ``wall_s``). Each case runs the command as a user does, a fresh process each time,
and reports the process wall time, ``wall_s``, their difference (everything but the stepping:
interpreter, imports, the FE assembly, k_bar, statistics, outputs) and the process's CPU time.

    .venv/bin/python bench/startup.py [--spans 12] [--speed 320] [--repeat 3] [--cases passive active] [--json]

The command is ``python -m panto_sim.workbench.cli`` of this interpreter, so the sources on
``sys.path`` (PYTHONPATH) are the ones measured; ``--console-script`` runs ``.venv/bin/panto``
instead (an editable install runs whatever checkout it points at). On a shared machine single
runs vary by 10-30 % (more when the load average exceeds the cores, which the output states): the
table gives the minimum and the median over ``--repeat`` runs, and the process CPU time, which
waiting for a core does not inflate.
"""
import argparse
import json
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import tempfile
import time

CASES = {
    'passive': ['--json'],
    'passive-estimator': ['--json', '--estimator', 'on'],
    'passive-table-plot': [],                     # the table, then the default PNG (matplotlib)
    'active': ['--json', '--control', 'on'],     # the gain synthesised now (cvxpy)
    'passive-numba': ['--json', '--kernel', 'numba'],   # the compiled plant kernel: numba's import, cached kernels
}


def run_once(command, cwd):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    completed = subprocess.run(command, capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if completed.returncode != 0:
        raise SystemExit(f'{" ".join(command)}: exit {completed.returncode}: {completed.stderr.strip()}')
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    stepping = json.loads(completed.stdout)['wall_s'] if completed.stdout.lstrip().startswith('{') else None
    return wall, stepping, cpu


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--spans', type=int, default=12)
    parser.add_argument('--speed', type=float, default=320.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--cases', nargs='+', default=list(CASES), choices=list(CASES))
    parser.add_argument('--console-script', action='store_true', help='run .venv/bin/panto, not python -m')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    entry = [str(pathlib.Path(sys.executable).parent / 'panto')] if args.console_script else \
        [sys.executable, '-m', 'panto_sim.workbench.cli']
    rows = []
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix='panto_startup_') as cwd:       # the default PNG lands here
        for case in args.cases:
            command = entry + ['simulate', '--speed', f'{args.speed:g}', '--spans', str(args.spans), *CASES[case]]
            runs = [run_once(command, cwd) for _ in range(max(1, args.repeat))]
            walls = [w for w, _, _ in runs]
            steppings = [s for _, s, _ in runs if s is not None]
            overheads = [w - s for w, s, _ in runs if s is not None]
            rows.append({'case': case, 'command': ' '.join(command[len(entry):]),
                         'wall_s_min': min(walls), 'wall_s_median': statistics.median(walls),
                         'stepping_s_min': min(steppings) if steppings else None,
                         'stepping_s_median': statistics.median(steppings) if steppings else None,
                         'overhead_s_min': min(overheads) if overheads else None,
                         'overhead_s_median': statistics.median(overheads) if overheads else None,
                         'cpu_s_min': min(c for _, _, c in runs)})
    load = [load_before, os.getloadavg()[0]]       # above the core count, walls measure the other processes too
    if args.json:
        print(json.dumps({'spans': args.spans, 'speed_kmh': args.speed, 'repeat': args.repeat,
                          'load_average_1min': load, 'cores': os.cpu_count(), 'rows': rows}, indent=2))
        return

    def cell(value):
        return '-' if value is None else f'{value:.2f}'
    print(f'panto simulate --speed {args.speed:g} --spans {args.spans}: min / median of {args.repeat} processes, s '
          f'(load average {load[0]:.1f} -> {load[1]:.1f} on {os.cpu_count()} cores)')
    print('| case | process wall | stepping (wall_s) | overhead = wall - wall_s | process CPU |')
    print('|---|---|---|---|---|')
    for r in rows:
        print(f"| {r['case']} | {cell(r['wall_s_min'])} / {cell(r['wall_s_median'])} | "
              f"{cell(r['stepping_s_min'])} / {cell(r['stepping_s_median'])} | "
              f"{cell(r['overhead_s_min'])} / {cell(r['overhead_s_median'])} | {cell(r['cpu_s_min'])} |")


if __name__ == '__main__':
    main()
