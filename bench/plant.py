"""Benchmark of the plant's hot path: wall time per step and real-time factor, full mesh and travelling window.

Beijing-Tianjin, 0.5 m elements, dt = 1 ms, at 280/320/360 km/h (issue 11 target: at most 0.1 ms
per step on 12 spans on a 2-core machine), on 12 and 100 spans, with the full mesh and with the
travelling window (PlantScenario mesh='window', the default 10 spans): the window's step costs the
same on any line length. Also times the three parts of a step that grow with the mesh:
the banded Cholesky solve of the catenary (two unit-triangular BLAS dtbsv sweeps and a scaling), the
right-hand side (the predictor, one small dgemm on the state, and the sparse product [K C_b] of
newmark.CatenaryNewmark.correction_load) and the Newmark update of velocity and acceleration
(update_rates: dgemm + dger).

    .venv/bin/python bench/plant.py [--spans 12 100] [--meshes full window] [--steps 3000] [--repeat 1] [--json]

--repeat N runs every case N times (a fresh plant each time) and reports the range of ms/step:
on a shared machine single runs vary by 10-30 %. CPU ms/step (the process's CPU time, the best run)
leaves out the time the process waited for a core, so it stays comparable when other jobs share it.
"""
import argparse
import json
import time

import numpy as np

from panto_msgs_py.pantograph import load_pantograph
from panto_sim.params import PlantScenario, load_line
from panto_sim.plant import Plant


def time_per_call(function, repeats=2000):
    function()
    start = time.perf_counter()
    for _ in range(repeats):
        function()
    return (time.perf_counter() - start) / repeats


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--spans', type=int, nargs='+', default=[12, 100])
    parser.add_argument('--meshes', nargs='+', default=['full', 'window'], choices=['full', 'window'])
    parser.add_argument('--speeds', type=float, nargs='+', default=[280.0, 320.0, 360.0])
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--repeat', type=int, default=1, help='runs per case; the table then shows min-max ms/step')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    line, pantograph = load_line('beijing_tianjin'), load_pantograph('dsa380')
    rows = []
    for spans in args.spans:
        for mesh in args.meshes:
            for speed in args.speeds:
                runs, cpu_runs = [], []
                for _ in range(max(1, args.repeat)):
                    build_start = time.perf_counter()
                    plant = Plant(line, pantograph, PlantScenario(speed_kmh=speed, spans=spans, dt_s=1e-3,
                                                                  element_length_m=0.5, mesh=mesh))
                    state = plant.initial_state()
                    build = time.perf_counter() - build_start
                    steps = min(args.steps, plant.total_steps)
                    start, cpu_start = time.perf_counter(), time.process_time()
                    for _ in range(steps):
                        state, _ = plant.step(state, 0.0)
                    runs.append((time.perf_counter() - start) / steps)
                    cpu_runs.append((time.process_time() - cpu_start) / steps)
                per_step = min(runs)
                section = plant.section(state.first_span)
                newmark = section.catenary_newmark
                work = np.empty(newmark.size)
                y = np.ascontiguousarray(state.y)
                solve = time_per_call(lambda: newmark.factor.solve_in_place(work))
                product = time_per_call(lambda: newmark.correction_load(y, work))
                y_next = y.copy()
                rates = time_per_call(lambda: newmark.update_rates(y, y_next))
                rows.append({'spans': spans, 'mesh': mesh, 'window_spans': plant.mesh_spans, 'speed_kmh': speed,
                             'dofs': section.catenary.dof_count + plant.n_masses, 'steps': steps,
                             'build_s': build, 'ms_per_step': 1e3 * per_step, 'real_time_factor': plant.dt / per_step,
                             'banded_solve_ms': 1e3 * solve, 'rhs_product_ms': 1e3 * product,
                             'rate_update_ms': 1e3 * rates,
                             'ms_per_step_runs': [1e3 * r for r in runs], 'cpu_ms_per_step': 1e3 * min(cpu_runs)})
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print('| spans | mesh | km/h | active DOFs | steps | build s | ms/step | CPU ms/step | real-time factor '
          '| of which: banded solve ms | rhs product ms | rate update ms |')
    print('|-------|------|------|-------------|-------|---------|---------|-------------|------------------'
          '|---------------------------|----------------|----------------|')
    for r in rows:
        runs = r['ms_per_step_runs']
        ms = f"{r['ms_per_step']:.3f}" if len(runs) == 1 else f"{min(runs):.3f}-{max(runs):.3f}"
        mesh = r['mesh'] if r['mesh'] == 'full' else f"window {r['window_spans']}"
        print(f"| {r['spans']} | {mesh} | {r['speed_kmh']:.0f} | {r['dofs']} | {r['steps']} | {r['build_s']:.2f} "
              f"| {ms} | {r['cpu_ms_per_step']:.3f} | {r['real_time_factor']:.2f} | {r['banded_solve_ms']:.3f} | {r['rhs_product_ms']:.3f} "
              f"| {r['rate_update_ms']:.3f} |")


if __name__ == '__main__':
    main()
