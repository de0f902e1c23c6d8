"""Memory over a long run: resident set size of the offline closed loop and of the graph's processes.

    .venv/bin/python bench/memory.py [--spans 100] [--graph]

(a) Offline: the plant + sensors + estimator + controller composed directly, stepping a 100-span
Beijing-Tianjin line at 280 km/h; RSS sampled every 5000 steps with nothing stored per step, so
any growth is a leak (caches are bounded: LRU element/dropper/window caches).
(b) --graph: ``scripts/run_sil.sh --spans N`` with each node's RSS sampled from /proc every second.
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

from panto_sim.workbench import Scenario
from panto_sim.workbench.design import build_plant, catenary_stiffness, scenario_gain
from panto_sim.workbench.loop import build_loop

REPO = pathlib.Path(__file__).resolve().parents[1]


def rss_mib(pid='self'):
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def offline(spans, speed):
    scenario = Scenario(speed_kmh=speed, spans=spans, control=True)
    plant = build_plant(scenario)
    k_bar = catenary_stiffness(scenario)
    loop = build_loop(scenario, plant, k_bar, scenario_gain(scenario, k_bar), None)
    state = plant.initial_state()
    outputs = plant.initial_outputs(state)
    samples = []
    started = time.perf_counter()
    for k in range(plant.total_steps):
        state, outputs = plant.step(state, loop.command(outputs))
        if k % 5000 == 0:
            samples.append((k, round(rss_mib(), 1)))
    samples.append((plant.total_steps, round(rss_mib(), 1)))
    return {'spans': spans, 'steps': plant.total_steps, 'dofs': plant.catenary.dof_count,
            'wall_s': time.perf_counter() - started, 'rss_mib_by_step': samples,
            'growth_after_first_10k_steps_mib': samples[-1][1] - samples[min(2, len(samples) - 1)][1]}


def graph(spans, speed):
    command = ['bash', str(REPO / 'scripts' / 'run_sil.sh'), '--spans', str(spans), '--speed', str(speed), '--json']
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peaks, first, last = {}, {}, {}
    while process.poll() is None:
        for entry in pathlib.Path('/proc').iterdir():
            if not entry.name.isdigit():
                continue
            try:
                cmdline = (entry / 'cmdline').read_bytes().split(b'\0')
            except OSError:
                continue
            name = next((pathlib.Path(part.decode()).name for part in cmdline[:2] if b'panto-' in part), None)
            if name is None:
                continue
            try:
                value = rss_mib(entry.name)
            except OSError:
                continue
            first.setdefault(name, value)
            last[name] = value
            peaks[name] = max(peaks.get(name, 0.0), value)
        time.sleep(1.0)
    stdout, stderr = process.communicate()
    return {'exit': process.returncode, 'rss_first_mib': first, 'rss_last_mib': last, 'rss_peak_mib': peaks,
            'plant_output_tail': stdout.strip().splitlines()[-1:] if stdout else stderr.strip().splitlines()[-3:]}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--spans', type=int, default=100)
    parser.add_argument('--speed', type=float, default=280.0)
    parser.add_argument('--graph', action='store_true', help='also run the 4-process graph')
    args = parser.parse_args()
    report = {'offline': offline(args.spans, args.speed)}
    if args.graph:
        report['graph'] = graph(args.spans, args.speed)
    json.dump(report, sys.stdout, indent=2)
    print()


if __name__ == '__main__':
    main()
