"""Benchmark of the loop's stages other than the plant: wall time per control step of sensors, estimator, controller.

The README's main job (config/sil.yaml's blocks merged, the scenario the SIL graph runs), two ways:

* ``in loop``: the offline closed loop itself, each stage's calls timed where they run, between
  plant steps (caches cold from the plant's arrays, as in a real run). ``glue`` is the rest of
  ``ClosedLoop.command`` (building the Observation, the bookkeeping); ``timer`` the cost of one
  timed no-op call, included in each stage's figure.
* ``replay``: each stage built afresh (``build_loop``, as the offline loop builds it) and replayed
  on the run's own inputs in a tight loop, one stage at a time (caches warm: the stage's cost
  alone). Two call patterns are timed:

* ``offline``: what :class:`panto_sim.workbench.loop.ClosedLoop` calls at a control step
  (sensors ``measure``; estimator ``step`` + ``contact_force_estimate_N``; ``observation`` +
  ``host.command``);
* ``node``: the pure parts of the ROS nodes' callbacks, in lock-step order (sensor_node: ``measure``
  then ``prepare`` of the next noise; estimator_node: u_{k-1} into its ``InputPairing`` and
  ``prepare(u_{k-1})`` while the plant steps, then y_k into the pairing, ``ready()``, ``step``,
  ``robustness_counts`` and ``contact_force_estimate_N``; controller_node: its ``StaleWatchdog``
  around ``observation`` + ``host.command``). Decoding and publishing are not in it.
* ``node, precomputed``: as ``node``, after ``PantographEstimator.precompute_covariances`` at
  start-up (the covariance and gain sequence computed before the loop; not called by the nodes
  today: the row shows what it would give).

The replay must give the run's own commands bit for bit (checked: a replay that differs is
reported and the script exits 1), so the timed code is the code of the run.

    .venv/bin/python bench/stages.py [--distance 300] [--repeat 3] [--clock cpu|wall] [--json]

--repeat N replays every stage N times (fresh stages each time) and reports the minimum: on a
shared machine single passes vary by 10-30 %. --clock cpu (the default) times with this thread's
CPU time (time.thread_time: what the stage costs, not counting the time other processes of a busy
machine hold the core; 0.25 us per reading, in the ``timer`` column); wall uses time.perf_counter.
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np
import yaml

from panto_controller.plugin import observation
from panto_controller.watchdog import StaleWatchdog
from panto_estimator.input_pairing import InputPairing
from panto_sim.lockstep import last_step
from panto_sim.offline import simulate
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.loop import build_actuator, build_loop

REPO = pathlib.Path(__file__).resolve().parents[1]
CLOCKS = {'cpu': time.thread_time, 'wall': time.perf_counter}
clock = time.thread_time


def main_job_scenario(distance_m):
    """The README main job: config/sil.yaml's blocks merged (as tests/test_composed_graph.py builds it)."""
    config = yaml.safe_load((REPO / 'config' / 'sil.yaml').read_text())
    merged = {}
    for block in config.values():
        merged.update(block['ros__parameters'])
    merged.update(distance_m=float(distance_m))
    return Scenario.from_node_parameters(merged)


def _fresh_loop(result):
    return build_loop(result.scenario, result.plant, result.catenary_stiffness_N_per_m, result.gain,
                      result.thresholds_N, log=lambda line: None)


class _Timed:
    """Forwards to ``inner``; the calls of ``methods`` add their wall time to ``seconds``."""

    def __init__(self, inner, *methods):
        self._inner = inner
        self.seconds = 0.0
        for name in methods:
            setattr(self, name, self._timed(getattr(inner, name)))

    def _timed(self, function):
        def call(*args):
            start = clock()
            value = function(*args)
            self.seconds += clock() - start
            return value
        return call

    def __getattr__(self, name):
        return getattr(self._inner, name)


class _TimedEstimator(_Timed):
    """The estimator: ``step`` and the ``contact_force_estimate_N`` property read after it."""

    def __init__(self, inner):
        super().__init__(inner, 'step')

    @property
    def contact_force_estimate_N(self):
        start = clock()
        value = self._inner.contact_force_estimate_N
        self.seconds += clock() - start
        return value


def _in_loop(result):
    """us per control step of each stage inside the offline closed loop, and whether it ran the same commands."""
    scenario, plant = result.scenario, result.plant
    loop = _fresh_loop(result)
    loop.sensors = sensors = _Timed(loop.sensors, 'measure')
    loop.estimator = estimator = _TimedEstimator(loop.estimator)
    host = None
    if loop.host is not None:
        loop.host = host = _Timed(loop.host, 'command')
    whole = _Timed(loop, 'command')
    series = simulate(plant, control_loop=whole, actuator=build_actuator(scenario, plant),
                      steps=last_step(plant.total_steps, plant.speed, plant.dt, scenario.distance_m,
                                      scenario.duration_s),
                      analysis_spans=scenario.analysis_spans)
    calibration = _Timed(lambda: None, '__call__')
    for _ in range(10000):
        calibration.__call__()
    n = len(range(0, series.steps + 1, loop.period))
    row = {'sensors': sensors.seconds, 'estimator': estimator.seconds,
           'controller': host.seconds if host is not None else 0.0}
    row = {stage: seconds / n * 1e6 for stage, seconds in row.items()}
    row['glue'] = whole.seconds / n * 1e6 - sum(row.values())
    row['total'] = whole.seconds / n * 1e6
    row['timer'] = calibration.seconds / 10000 * 1e6
    row['closed_loop'] = series.wall_s / series.steps * 1e6
    same = np.array_equal(series.commanded_force_N, result.series.commanded_force_N)
    return row, same


def _time_sensors(result, control_steps, node):
    loop = _fresh_loop(result)
    sensors, true = loop.sensors, result.series.pantograph_displacement_m
    inputs = [true[k].copy() for k in control_steps]
    out = [None] * len(inputs)
    if node:
        sensors.prepare()
    start = clock()
    if node:
        for i, x in enumerate(inputs):
            out[i] = sensors.measure(x)
            sensors.prepare()
    else:
        for i, x in enumerate(inputs):
            out[i] = sensors.measure(x)
    elapsed = clock() - start
    return elapsed, np.array(out)


def _time_estimator(result, loop_template, control_steps, measurements, node, precomputed=False):
    loop = _fresh_loop(result)
    estimator = loop.estimator
    if precomputed:
        estimator.precompute_covariances(len(control_steps))
    held = np.concatenate([[0.0], result.series.commanded_force_N[control_steps][:-1]])
    inputs = [(measurements[i], float(held[i])) for i in range(len(control_steps))]
    out = [None] * len(inputs)
    forces = [0.0] * len(inputs)
    control_dt_ns = loop_template.dt_ns * loop_template.period
    pairing = InputPairing(control_dt_ns, 1.0)
    start = clock()
    if node:
        for i, (y, u) in enumerate(inputs):
            t_ns = i * control_dt_ns
            if i:                                 # u_{k-1} came first (lock-step): buffered, predicted ahead
                pairing.add_command(t_ns - control_dt_ns, u)
                pairing.ready()
                if pairing.is_next_previous_force(t_ns - control_dt_ns):
                    estimator.prepare(u)
            pairing.add_measurement(t_ns, y)
            for paired in pairing.ready():
                out[i] = estimator.step(paired.measurement, paired.previous_force_N)
                estimator.robustness_counts()
                forces[i] = estimator.contact_force_estimate_N
    else:
        for i, (y, u) in enumerate(inputs):
            out[i] = estimator.step(y, u)
            forces[i] = estimator.contact_force_estimate_N
    elapsed = clock() - start
    return elapsed, np.array(out), np.array(forces)


def _time_controller(result, loop_template, control_steps, estimates, measurements, contact_forces, node):
    loop = _fresh_loop(result)
    host = loop.host
    if host is None:
        return 0.0, np.zeros(len(control_steps))
    dt_ns, period = loop_template.dt_ns, loop_template.period
    start_m, speed = loop_template.start_position_m, loop_template.speed_m_per_s
    uses = host.uses_measurements
    inputs = [(int(k) * dt_ns, estimates[i], measurements[i] if uses else None, float(contact_forces[i]),
               int(k) // period) for i, k in enumerate(control_steps)]
    out = [0.0] * len(inputs)
    watchdog = StaleWatchdog(dt_ns * period, 5)
    start = clock()
    if node:
        for i, (t_ns, x_hat, y, force, step) in enumerate(inputs):
            watchdog.accept_estimate(t_ns)
            out[i] = host.command(observation(t_ns, start_m, speed, x_hat, y, force, step))
            watchdog.answered(t_ns)
    else:
        for i, (t_ns, x_hat, y, force, step) in enumerate(inputs):
            out[i] = host.command(observation(t_ns, start_m, speed, x_hat, y, force, step))
    elapsed = clock() - start
    return elapsed, np.array(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--distance', type=float, default=300.0, help='distance of the main job in m')
    parser.add_argument('--repeat', type=int, default=3, help='replays per stage; the minimum is reported')
    parser.add_argument('--clock', choices=sorted(CLOCKS), default='cpu',
                        help='cpu: this thread\'s CPU time (default); wall: perf_counter')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    global clock
    clock = CLOCKS[args.clock]
    result = run(main_job_scenario(args.distance))
    series = result.series
    template = _fresh_loop(result)
    control_steps = np.arange(0, series.steps + 1, template.period)
    n = len(control_steps)
    modes = ['offline', 'node']
    if hasattr(template.estimator, 'precompute_covariances'):
        modes.append('node, precomputed')
    best = {}
    mismatches = []
    in_loop = None
    for _ in range(max(1, args.repeat)):
        row, same = _in_loop(result)
        if not same:
            mismatches.append('in loop')
        in_loop = row if in_loop is None else {key: min(value, row[key]) for key, value in in_loop.items()}
        for mode in modes:
            node = mode != 'offline'
            t_sensors, y = _time_sensors(result, control_steps, node)
            t_estimator, x_hat, forces = _time_estimator(result, template, control_steps, y, node,
                                                         precomputed=mode == 'node, precomputed')
            t_controller, u = _time_controller(result, template, control_steps, x_hat, y, forces, node)
            if not (np.array_equal(y, series.measured_displacement_m[control_steps])
                    and np.array_equal(x_hat, series.estimated_state[control_steps])
                    and (template.host is None or np.array_equal(u, series.commanded_force_N[control_steps]))):
                mismatches.append(mode)
            for stage, seconds in (('sensors', t_sensors), ('estimator', t_estimator), ('controller', t_controller)):
                key = (mode, stage)
                best[key] = min(best.get(key, float('inf')), seconds / n * 1e6)
    rows = {mode: {stage: best[(mode, stage)] for stage in ('sensors', 'estimator', 'controller')}
            for mode in modes}
    for mode in rows:
        rows[mode]['total'] = sum(rows[mode].values())
    if args.json:
        print(json.dumps({'control_steps': n, 'clock': args.clock, 'in_loop_us_per_step': in_loop,
                          'replay_us_per_step': rows,
                          'replay_matches_run': not mismatches}))
    else:
        print(f'main job, {args.distance:g} m: {n} control steps; closed loop (plant + stages + recording) '
              f'{in_loop["closed_loop"]:.1f} us/step (wall); {args.clock} time, '
              f'minimum of {max(1, args.repeat)} passes')
        print(f'{"us/step":>18} {"sensors":>9} {"estimator":>10} {"controller":>11} {"glue":>6} {"total":>8}')
        print(f'{"in loop":>18} {in_loop["sensors"]:9.1f} {in_loop["estimator"]:10.1f} '
              f'{in_loop["controller"]:11.1f} {in_loop["glue"]:6.1f} {in_loop["total"]:8.1f}'
              f'   (timer {in_loop["timer"]:.2f} us per timed call)')
        print('replay:')
        for mode, row in rows.items():
            print(f'{mode:>18} {row["sensors"]:9.1f} {row["estimator"]:10.1f} {row["controller"]:11.1f} '
                  f'{"":>6} {row["total"]:8.1f}')
    if mismatches:
        print(f'stages.py: the replay differs from the run ({", ".join(sorted(set(mismatches)))}): the timed code '
              'is not the code of the run', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
