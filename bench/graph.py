"""The SIL graph's real-time table (default), or its per-step overhead against the rclpy ring floor.

    .venv/bin/python bench/graph.py [--deploy composed processes] [--modes lockstep paced] [--rates 1 2]
                                    [--rtf 1.0] [--spans 12] [--kernel blas|numba] [--no-recorder] [--timing]
    .venv/bin/python bench/graph.py --ring-floor [--distance 300] [--executors events single] [--loops 2000]
                                    [--repeat 3] [--timing]

The table (issue 11): the README main job (scripts/run_sil.sh: Beijing-Tianjin, 280 km/h, 12 spans,
control on, seed 0, recorder on with ``--out`` in a temporary folder) for every deployment x mode x
control rate (``--control-period-steps`` 1 = 1 kHz, 2 = 500 Hz): real-time factor, late commands
(% of plant steps), loop latency p50/p99/max (the plant's summary: state publish -> force arrival
per control instant), latency samples / control instants, the controller's stale episodes, sigma(F)
and its deviation from the lock-step run of the same deployment and rate (same seed), and the
1-minute load average before each run (the machine is shared: numbers under load are upper bounds).
``PANTO_CPU`` / ``PANTO_NICE`` / ``PANTO_RT_PRIORITY`` in the environment pin / renice / run under
SCHED_FIFO every process of the graph (panto_msgs_py.scheduling.apply_scheduling).

``--ring-floor``: the real-time factor of the 4-process graph in lock-step at 1 kHz, and its per-step
overhead against the rclpy 4-hop ring floor measured on the spot (same executor, same machine).

Per executor it reports: the ring floor (median and p90 ms per 4-hop loop: relay processes that
only forward one WrenchStamped), the graph's wall time per control step from the plant's summary
(run_sil.sh --json, plant dt = control period = 1 ms), the offline compute per step of the same
closed loop (panto_sim.workbench.run: plant step + sensors + filter + controller, no ROS), the overhead
= graph - compute, and overhead / floor. Target: RTF >= 1 and overhead <= 1.5x the floor.
``--repeat N`` measures N times (ring, then graph) and adds the range of each column: on this busy
2-core machine single runs vary by 10-20 %. ``--timing`` runs the graph with ``PANTO_TIMING=1``
and prints each node's per-callback and per-publish wall/CPU time and its process CPU
(panto_msgs_py.profiling.CallbackTimer); ``PANTO_PROFILE_DIR=D`` in the environment writes a
cProfile of each node's spin loop to ``D/<node>.prof``.

What bounds it (2 vCPUs, EventsExecutor, 300 km/h, 1 ms step; docs in the report of this change):
per step = 4 hops (publish, Fast DDS shared-memory delivery, two thread wake-ups, take; together
the ring floor, 0.65-0.75 ms) + the compute on the critical path (plant step ~0.3 ms in the node,
sensors, the estimator's Eq. 17 and the controller ~0.07 ms each). RTF >= 1 would need the whole
step under 1 ms, which the floor plus the plant step alone already exceed.
"""
import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from panto_sim.workbench import Scenario, run
from panto_sim.workbench.design import build_plant

REPO = pathlib.Path(__file__).resolve().parents[1]
PY = str(REPO / '.venv' / 'bin' / 'python')


def ring_member(index, loops, executor_kind):
    """One ring process: forward ring/index -> ring/index+1; member 0 starts loops and times them."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped

    from panto_msgs_py.qos import CONTROL_LOOP
    from panto_msgs_py.ros_node import make_executor
    from panto_msgs_py.ros_topics import qos_profile
    rclpy.init()
    node = rclpy.create_node(f'ring{index}')
    qos = qos_profile(CONTROL_LOOP)
    pub = node.create_publisher(WrenchStamped, f'ring/r{(index + 1) % 4}', qos)
    times, state = [], {'sent': 0.0, 'n': 0}

    def on(msg):
        if index != 0:
            pub.publish(msg)
            return
        now = time.perf_counter()
        times.append(now - state['sent'])
        state['n'] += 1
        if state['n'] < loops:
            state['sent'] = time.perf_counter()
            pub.publish(msg)
    node.create_subscription(WrenchStamped, f'ring/r{index}', on, qos)
    executor = make_executor(executor_kind, rclpy.get_default_context())
    executor.add_node(node)
    if index == 0:
        deadline = time.monotonic() + 30.0
        while node.count_subscribers('ring/r1') < 1 or node.count_publishers('ring/r0') < 1 or \
                node.count_subscribers('ring/r3') < 1 or node.count_subscribers('ring/r2') < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                sys.exit('ring incomplete')
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        state['sent'] = time.perf_counter()
        pub.publish(WrenchStamped())
        while state['n'] < loops:
            executor.spin_once(timeout_sec=1.0)
        warm = times[min(100, len(times) // 10):]
        warm.sort()
        print(json.dumps({'median_ms': 1e3 * statistics.median(warm), 'p90_ms': 1e3 * warm[int(0.9 * len(warm))]}))
    else:
        try:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, Exception):     # SIGINT from the lead: the end of the measurement
            pass
    node.destroy_node()
    rclpy.try_shutdown()


def ring_floor(executor_kind, loops, domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    members = [subprocess.Popen([PY, __file__, '--ring-member', str(i), '--loops', str(loops), '--executor',
                                 executor_kind], env=env, stdout=subprocess.PIPE, text=True) for i in (1, 2, 3)]
    lead = subprocess.run([PY, __file__, '--ring-member', '0', '--loops', str(loops), '--executor', executor_kind],
                          env=env, capture_output=True, text=True, timeout=300)
    for member in members:
        member.send_signal(2)
    for member in members:
        member.wait(timeout=10)
    if not lead.stdout.strip():
        sys.exit(f"ring lead failed: {lead.stderr[-800:]}")
    return json.loads(lead.stdout.strip().splitlines()[-1])


def graph_run(executor_kind, distance, domain, timing=False):
    env = dict(os.environ, PANTO_EXECUTOR=executor_kind)
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    if timing:
        env['PANTO_TIMING'] = '1'
    result = subprocess.run(['bash', str(REPO / 'scripts' / 'run_sil.sh'), '--speed', '300', '--spans', '12',
                             '--distance', str(distance), '--domain-id', str(domain), '--json'],
                            env=env, capture_output=True, text=True, timeout=900)
    if result.returncode:
        sys.exit(f'run_sil.sh failed ({result.returncode}): {result.stderr[-500:]}')
    if timing:
        for line in result.stderr.splitlines():
            if line.startswith('[timing]') and '/parameter_events' not in line:
                print(line)
    return json.loads(result.stdout.strip().splitlines()[-1])


def offline_compute(distance):
    """ms per step of the same closed loop without ROS (workbench.run, plant + sensors + filter + law)."""
    scenario = Scenario(speed_kmh=300.0, spans=12, control=True, distance_m=distance)
    result = run(scenario, plant=build_plant(scenario))
    return 1e3 * result.series.wall_s / result.series.steps


def load_average():
    return os.getloadavg()[0]


def sil_run(deploy, mode, period, rtf, spans, recorder, out_dir, timing=False, kernel='blas'):
    """One run_sil.sh --json run; returns (summary, stderr, load average before it)."""
    env = dict(os.environ)
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    if timing:
        env['PANTO_TIMING'] = '1'
    flags = ['--deploy', deploy, '--mode', mode, '--rtf', repr(rtf), '--control-period-steps', str(period),
             '--spans', str(spans), '--kernel', kernel, '--json']
    if recorder:
        flags += ['--out', str(pathlib.Path(out_dir) / f'{deploy}_{mode}_{period}.mcap'), '--overwrite']
    load = load_average()
    result = subprocess.run(['bash', str(REPO / 'scripts' / 'run_sil.sh'), *flags], env=env, capture_output=True,
                            text=True, timeout=1800)
    if result.returncode or not result.stdout.strip():
        sys.exit(f'run_sil.sh {" ".join(flags)} failed ({result.returncode}): {result.stderr[-800:]}')
    return json.loads(result.stdout.strip().splitlines()[-1]), result.stderr, load


def stale_episodes(stderr):
    """The controller's stale_episodes from its exit line (``... stale_episodes=N ...``)."""
    for line in reversed(stderr.splitlines()):
        if '[controller]' in line and 'stale_episodes=' in line:
            return int(line.split('stale_episodes=')[1].split(',')[0].split(';')[0])
    return None


def deployment_table(args):

    rows = []
    with tempfile.TemporaryDirectory(prefix='panto_bench_graph_') as out_dir:
        for deploy in args.deploy:
            for period in args.rates:
                reference = None
                for mode in sorted(args.modes, key=lambda m: m != 'lockstep'):   # lock-step first: sigma reference
                    summary, stderr, load = sil_run(deploy, mode, period, args.rtf, args.spans, not args.no_recorder,
                                                    out_dir, args.timing, args.kernel)
                    if args.timing:
                        print('\n'.join(line for line in stderr.splitlines() if line.startswith('[timing]')))
                    sigma = summary['statistics']['std_N']
                    if mode == 'lockstep':
                        reference = sigma
                    latency = summary['loop_latency']
                    steps = summary['steps']
                    rows.append((deploy, mode, f'{1000 // period} Hz', summary['real_time_factor'],
                                 100.0 * summary['diagnostics']['late_commands'] / steps, latency['p50_ms'],
                                 latency['p99_ms'], latency['max_ms'], f"{latency['samples']}/{latency['published_instants']}",
                                 stale_episodes(stderr), sigma,
                                 None if reference is None else 100.0 * (sigma - reference) / reference, load))
                    print(f'# {rows[-1]}', flush=True)
    hints = ' '.join(f'{k}={os.environ[k]}' for k in ('PANTO_CPU', 'PANTO_NICE', 'PANTO_RT_PRIORITY') if os.environ.get(k))
    print(f'scheduling: {hints or "ordinary (no PANTO_CPU / PANTO_NICE / PANTO_RT_PRIORITY)"}; recorder '
          f'{"off" if args.no_recorder else "on"}; {args.spans} spans; plant kernel {args.kernel}')
    print(f'| deploy | mode | control | RTF | late % | p50 ms | p99 ms | max ms | latency samples | stale episodes | '
          f'sigma(F) N | vs lock-step % | load |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    fmt = lambda v, d=3: '-' if v is None else (f'{v:.{d}f}' if isinstance(v, float) else str(v))   # noqa: E731
    for row in rows:
        print('| ' + ' | '.join([row[0], row[1], row[2], fmt(row[3]), fmt(row[4], 2), fmt(row[5]), fmt(row[6]),
                                 fmt(row[7], 1), row[8], fmt(row[9]), fmt(row[10]), fmt(row[11], 2),
                                 fmt(row[12], 2)]) + ' |')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ring-floor', action='store_true', help='the 4-process lock-step overhead against the ring')
    parser.add_argument('--deploy', nargs='+', default=['composed', 'processes'], choices=['composed', 'processes'])
    parser.add_argument('--modes', nargs='+', default=['lockstep', 'paced'], choices=['lockstep', 'paced'])
    parser.add_argument('--rates', nargs='+', type=int, default=[1, 2], help='control_period_steps values')
    parser.add_argument('--rtf', type=float, default=1.0, help='paced real-time factor')
    parser.add_argument('--spans', type=int, default=12)
    parser.add_argument('--no-recorder', action='store_true', help='without --out (the README job records)')
    parser.add_argument('--kernel', default='blas', choices=['blas', 'numba'], help="the plant's step kernel (PlantScenario.kernel)")
    parser.add_argument('--distance', type=float, default=300.0, help='m of line per graph run (300 km/h)')
    parser.add_argument('--executors', nargs='+', default=['events', 'single'], choices=['events', 'single'])
    parser.add_argument('--loops', type=int, default=2000)
    parser.add_argument('--domain', type=int, default=49)
    parser.add_argument('--repeat', type=int, default=1, help='measurements per executor (ranges printed)')
    parser.add_argument('--timing', action='store_true', help='per-node callback/publish timing (PANTO_TIMING=1)')
    parser.add_argument('--ring-member', type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument('--executor', default='events', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.ring_member is not None:
        ring_member(args.ring_member, args.loops, args.executor)
        return
    if not args.ring_floor:
        deployment_table(args)
        return
    compute = offline_compute(args.distance)
    print(f'offline closed loop (plant + stages, no ROS): {compute:.3f} ms/step')
    rows = []
    for kind in args.executors:
        for _ in range(args.repeat):
            ring = ring_floor(kind, args.loops, args.domain)
            summary = graph_run(kind, args.distance, args.domain, args.timing)
            per_step = 1e3 * summary['wall_s'] / summary['steps']
            overhead = per_step - compute
            rows.append((kind, ring['median_ms'], ring['p90_ms'], per_step, summary['real_time_factor'], overhead,
                         overhead / ring['median_ms']))
    print('| executor | ring 4-hop median ms | ring p90 ms | graph ms/step | RTF | overhead ms | overhead/floor |')
    print('|---|---|---|---|---|---|---|')
    for row in rows:
        print('| {} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.2f} |'.format(*row))
    if args.repeat > 1:
        for kind in args.executors:
            mine = [row[1:] for row in rows if row[0] == kind]
            cells = [f'{min(column):.3f}-{max(column):.3f}' for column in zip(*mine)]
            print(f'| {kind} (range of {len(mine)}) | ' + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()
