"""Benchmark of the plant's hot path: time per step and real-time factor, full mesh and window, per kernel.

Beijing-Tianjin, 0.5 m elements, dt = 1 ms, at 280/320/360 km/h (issue 11 target: at most 0.1 ms
per step on 12 spans on a 2-core machine), on 12 and 100 spans, with the full mesh and with the
travelling window (PlantScenario mesh='window', the default 30 spans): the window's step costs the
same on any line length; with each kernel (PlantScenario.kernel: 'blas' numpy/BLAS calls, 'numba' the
compiled loops of compiled.py). Also times the parts of a step that grow with the mesh: the free
response u_free (newmark.CatenaryNewmark.free_response), and for 'blas' its banded Cholesky solve
(two unit-triangular BLAS dtbsv sweeps and a scaling) and its right-hand side (the predictor, one
small dgemm on the state, and the sparse product [K C_b] of correction_load; 'numba' fuses both into
the free response), and the Newmark update of velocity and acceleration (update_rates: dgemm + dger,
or one compiled loop). With 'numba' it prints what importing numba and loading its cached kernels
cost this process (the first run ever compiles them: ~1 s more).

    .venv/bin/python bench/plant.py [--spans 12 100] [--meshes full window] [--kernels blas numba] [--steps 3000]
                                    [--start-span S] [--repeat 1] [--json]

--start-span S starts the pantograph in the middle of span S (default 0, the first span). On a line
longer than the window the first 14 spans ride the window's start section (its rear end at the
anchor); from span 14 on it rides the middle section, which slides every span and, from the second
slide on, finds its contact elements built (contact.ContactSolver.keep_elements): --start-span 50
times what most of a long line costs.

--repeat N runs every case N times (a fresh plant each time) and reports the range of ms/step:
on a shared machine single runs vary by 10-30 %. CPU ms/step (the process's CPU time, the best run)
leaves out the time the process waited for a core, so it stays comparable when other jobs share it.
"""
import argparse
import itertools
import json
import time

import numpy as np

from panto_msgs_py.pantograph import load_pantograph
from panto_sim import compiled
from panto_sim.params import KERNELS, PlantScenario, load_line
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
    parser.add_argument('--kernels', nargs='+', default=list(KERNELS), choices=KERNELS)
    parser.add_argument('--speeds', type=float, nargs='+', default=[280.0, 320.0, 360.0])
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--start-span', type=int, default=0, help='span the pantograph starts in (its middle)')
    parser.add_argument('--repeat', type=int, default=1, help='runs per case; the table then shows min-max ms/step')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    line, pantograph = load_line('beijing_tianjin'), load_pantograph('dsa380')
    kernel_load_s = None
    if 'numba' in args.kernels:          # numba's import and the cached kernels, outside the builds timed below
        load_start, load_cpu = time.perf_counter(), time.process_time()
        compiled.kernels()
        kernel_load_s = (time.perf_counter() - load_start, time.process_time() - load_cpu)
    rows = []
    for spans, mesh, kernel, speed in itertools.product(args.spans, args.meshes, args.kernels, args.speeds):
        runs, cpu_runs = [], []
        for _ in range(max(1, args.repeat)):
            build_start = time.perf_counter()
            plant = Plant(line, pantograph, PlantScenario(speed_kmh=speed, spans=spans, dt_s=1e-3,
                                                          element_length_m=0.5, mesh=mesh, kernel=kernel),
                          start_position_m=(args.start_span + 0.5) * line.span_m)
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
        free = time_per_call(lambda: newmark.free_response(y, work))
        solve = product = None               # 'numba': fused into the free response
        if kernel == 'blas':
            solve = time_per_call(lambda: newmark.factor.solve_in_place(work))
            product = time_per_call(lambda: newmark.correction_load(y, work))
        y_next = y.copy()
        rates = time_per_call(lambda: newmark.update_rates(y, y_next))
        rows.append({'spans': spans, 'mesh': mesh, 'window_spans': plant.mesh_spans, 'kernel': kernel,
                     'speed_kmh': speed, 'dofs': section.catenary.dof_count + plant.n_masses, 'steps': steps,
                     'build_s': build, 'ms_per_step': 1e3 * per_step, 'real_time_factor': plant.dt / per_step,
                     'free_response_ms': 1e3 * free,
                     'banded_solve_ms': None if solve is None else 1e3 * solve,
                     'rhs_product_ms': None if product is None else 1e3 * product,
                     'rate_update_ms': 1e3 * rates,
                     'ms_per_step_runs': [1e3 * r for r in runs], 'cpu_ms_per_step': 1e3 * min(cpu_runs)})
    if args.json:
        for r in rows:
            if r['kernel'] == 'numba':
                r['numba_load_s'] = kernel_load_s[0]
        print(json.dumps(rows, indent=2))
        return
    print('| spans | mesh | kernel | km/h | active DOFs | steps | build s | ms/step | CPU ms/step | real-time factor '
          '| of which: free response ms | (banded solve ms | rhs product ms) | rate update ms |')
    print('|-------|------|--------|------|-------------|-------|---------|---------|-------------|------------------'
          '|----------------------------|------------------|----------------|----------------|')
    for r in rows:
        runs = r['ms_per_step_runs']
        ms = f"{r['ms_per_step']:.3f}" if len(runs) == 1 else f"{min(runs):.3f}-{max(runs):.3f}"
        mesh = r['mesh'] if r['mesh'] == 'full' else f"window {r['window_spans']}"
        solve, product = (('fused', 'fused') if r['banded_solve_ms'] is None
                          else (f"{r['banded_solve_ms']:.3f}", f"{r['rhs_product_ms']:.3f}"))
        print(f"| {r['spans']} | {mesh} | {r['kernel']} | {r['speed_kmh']:.0f} | {r['dofs']} | {r['steps']} "
              f"| {r['build_s']:.2f} | {ms} | {r['cpu_ms_per_step']:.3f} | {r['real_time_factor']:.2f} "
              f"| {r['free_response_ms']:.3f} | {solve} | {product} | {r['rate_update_ms']:.3f} |")
    if kernel_load_s is not None:
        print(f'numba: import and cached kernels {kernel_load_s[0]:.2f} s wall, {kernel_load_s[1]:.2f} s CPU '
              'in this process (compiled.kernels())')


if __name__ == '__main__':
    main()
