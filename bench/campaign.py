"""Campaign throughput on 1 and 2 Dask workers, and worker memory over a 100-case campaign.

    .venv/bin/python bench/campaign.py [--cases 16] [--spans 12] [--memory-cases 100] [--json]

(a) Throughput: the same campaign (controlled cases on a short Beijing-Tianjin line, speeds x seeds)
run from scratch on an embedded LocalCluster of 1, then 2, worker processes (threads_per_worker=1);
the cluster is started and every worker warmed up (imports, the gain synthesis, cached per
process) before the clock starts, so the figure is the steady throughput of a long campaign, not
of the cluster's start-up. The issue asks for >= 1.7x on 2 cores; on a machine
shared with other work the ratio is lower by however much of a core the others take.
(b) Memory: a --memory-cases campaign on 2 workers with each worker process's RSS sampled every
second (psutil, asked of the worker itself); flat means no per-case growth (the task returns its
record and keeps nothing).
"""
import argparse
import json
import os
import pathlib
import sys
import tempfile
import threading
import time

from panto_sim.workbench import Scenario, run
from panto_sim.workbench.campaign import parse_spec, run_campaign


def spec(cases, spans, name):
    speeds = [280.0, 320.0]
    seeds = list(range(max(1, cases // len(speeds))))
    return parse_spec({'name': name, 'base': {'spans': spans, 'control': True},
                       'grid': {'speed_kmh': speeds, 'seed': seeds}})


def _worker_rss_mib():
    import psutil                                   # lazy: runs on the worker, which has it (distributed needs it)
    return psutil.Process().memory_info().rss / 2 ** 20


def _worker_cpu_s():
    import psutil                                   # lazy, as in _worker_rss_mib
    times = psutil.Process().cpu_times()
    return times.user + times.system


def _warm_up():
    """One tiny controlled run on the worker: imports, the stiffness file and the (cached) gain synthesis."""
    run(Scenario(spans=3, analysis_spans=1, distance_m=10.0, control=True))
    return os.getpid()


def timed_campaign(campaign, workers, sample_memory=False):
    from distributed import Client, LocalCluster     # lazy: the bench owns its clusters
    samples = []
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=':0') as cluster, \
            Client(cluster) as client, tempfile.TemporaryDirectory() as out:
        client.run(_warm_up)                         # every worker up and warm before the clock starts
        stop = threading.Event()

        def sample():
            while not stop.wait(1.0):
                samples.append({worker: rss for worker, rss in client.run(_worker_rss_mib).items()})
        sampler = threading.Thread(target=sample, daemon=True)
        if sample_memory:
            sampler.start()
        load_before, cpu_before = os.getloadavg()[0], client.run(_worker_cpu_s)
        started = time.perf_counter()
        result = run_campaign(campaign, pathlib.Path(out), scheduler=cluster.scheduler_address, progress=False,
                              report=False)
        wall = time.perf_counter() - started
        cpu = {worker: used - cpu_before.get(worker, 0.0) for worker, used in client.run(_worker_cpu_s).items()}
        stop.set()
        if sample_memory:
            sampler.join()
    runs = len(result.records)
    # cores the workers actually got: the machine's other load shows here, not in the engine
    return {'workers': workers, 'cases': result.summary['cases'], 'runs': runs, 'wall_s': wall,
            'runs_per_s': runs / wall, 'failed': result.summary['failed'], 'memory_samples': samples,
            'worker_cores_used': sum(cpu.values()) / wall, 'cpu_s_per_run': sum(cpu.values()) / runs,
            'load_average_before': load_before}


STATS = ('wall_s', 'runs_per_s', 'worker_cores_used', 'cpu_s_per_run', 'load_average_before')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=16)
    parser.add_argument('--spans', type=int, default=12)
    parser.add_argument('--memory-cases', type=int, default=100, help='0: skip the memory campaign')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    campaign = spec(args.cases, args.spans, 'bench')
    one = timed_campaign(campaign, 1)
    two = timed_campaign(campaign, 2)
    report = {'cases': one['cases'], 'runs': one['runs'], 'spans': args.spans,
              'one_worker': {k: one[k] for k in STATS},
              'two_workers': {k: two[k] for k in STATS},
              'speedup': two['runs_per_s'] / one['runs_per_s']}
    if args.memory_cases:
        memory = timed_campaign(spec(args.memory_cases, 3, 'bench_memory'), 2, sample_memory=True)
        samples = memory['memory_samples']
        workers = sorted({w for s in samples for w in s})
        report['memory'] = {'cases': memory['cases'], 'runs': memory['runs'], 'wall_s': memory['wall_s'],
                            'worker_rss_mib': {w: {'first': next(s[w] for s in samples if w in s),
                                                   'max': max(s[w] for s in samples if w in s),
                                                   'last': [s[w] for s in samples if w in s][-1]} for w in workers}}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{report['cases']} cases ({report['runs']} runs with the passive twins), {args.spans} spans:")
        for label, m in (('1 worker ', one), ('2 workers', two)):
            print(f"  {label}: {m['wall_s']:6.1f} s, {m['runs_per_s']:.3f} runs/s, workers used "
                  f"{m['worker_cores_used']:.2f} cores ({m['cpu_s_per_run']:.2f} CPU s per run; load average before "
                  f"{m['load_average_before']:.1f})")
        print(f"  speed-up {report['speedup']:.2f}x")
        if 'memory' in report:
            print(f"memory over {report['memory']['cases']} cases ({report['memory']['wall_s']:.0f} s), RSS MiB per worker:")
            for worker, rss in report['memory']['worker_rss_mib'].items():
                print(f"  {worker}: first {rss['first']:.0f}, max {rss['max']:.0f}, last {rss['last']:.0f}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
