"""Benchmark of the plant's hot path: wall time per step and real-time factor.

Beijing-Tianjin, 12 spans, 0.5 m elements, dt = 1 ms, at 280/320/360 km/h (issue target: at most
0.1 ms per step on a 2-core machine). Also times the two parts that bound a step: the banded
Cholesky solve of the catenary (LAPACK dpbtrs) and the sparse right-hand-side product.

    .venv/bin/python bench/plant.py [--spans 12] [--steps 3000] [--repeat 1] [--json]

--repeat N runs every speed N times (a fresh plant each time) and reports the range of ms/step:
on a shared machine single runs vary by 10-30 %.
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
    parser.add_argument('--spans', type=int, default=12)
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--repeat', type=int, default=1, help='runs per speed; the table then shows min-max ms/step')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    line, pantograph = load_line('beijing_tianjin'), load_pantograph('dsa380')
    rows = []
    for speed in (280.0, 320.0, 360.0):
        runs = []
        for _ in range(max(1, args.repeat)):
            build_start = time.perf_counter()
            plant = Plant(line, pantograph, PlantScenario(speed_kmh=speed, spans=args.spans, dt_s=1e-3, element_length_m=0.5))
            state = plant.initial_state()
            build = time.perf_counter() - build_start
            steps = min(args.steps, plant.total_steps)
            start = time.perf_counter()
            for _ in range(steps):
                state, _ = plant.step(state, 0.0)
            runs.append((time.perf_counter() - start) / steps)
        per_step = min(runs)
        rhs = np.random.default_rng(0).standard_normal(plant.catenary.dof_count)
        solve = time_per_call(lambda: plant.catenary_newmark.factor.solve(rhs))
        product = time_per_call(lambda: plant.catenary_newmark.rhs_operator @ state.y)
        rows.append({'speed_kmh': speed, 'dofs': plant.catenary.dof_count + plant.n_masses, 'steps': steps,
                     'build_s': build, 'ms_per_step': 1e3 * per_step, 'real_time_factor': plant.dt / per_step,
                     'banded_solve_ms': 1e3 * solve, 'rhs_product_ms': 1e3 * product,
                     'ms_per_step_runs': [1e3 * r for r in runs]})
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print('| km/h | DOFs | steps | ms/step | real-time factor | of which: banded solve ms | rhs product ms |')
    print('|------|------|-------|---------|------------------|---------------------------|----------------|')
    for r in rows:
        runs = r['ms_per_step_runs']
        ms = f"{r['ms_per_step']:.3f}" if len(runs) == 1 else f"{min(runs):.3f}-{max(runs):.3f}"
        print(f"| {r['speed_kmh']:.0f} | {r['dofs']} | {r['steps']} | {ms} | {r['real_time_factor']:.2f} "
              f"| {r['banded_solve_ms']:.3f} | {r['rhs_product_ms']:.3f} |")


if __name__ == '__main__':
    main()
