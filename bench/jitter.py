"""The machine's floor for a paced run: how late a bare periodic loop wakes up, without ROS or panto.

A loop that sleeps to each deadline of a ``--rate`` Hz grid (coarse ``time.sleep``, then a short
spin) and records how late it woke, optionally under SCHED_FIFO (``--rt-priority``, as
``PANTO_RT_PRIORITY`` gives the graph). Every wake-up later than the slack of a paced step is a late
command no software above it can avoid: a 1 kHz composed graph has ~0.6 ms of slack per step
(bench/graph.py), so ``late > 0.5 ms`` here, weighted by each stall's length in periods, is the
share of steps the machine alone makes late.

    .venv/bin/python bench/jitter.py [--rate 1000] [--seconds 5] [--rt-priority 20] [--json]
"""
import argparse
import json
import math
import os
import time

import numpy as np


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='deadlines per second')
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--rt-priority', type=int, default=0, help='SCHED_FIFO priority 1..99; 0 = ordinary')
    parser.add_argument('--slack-ms', type=float, default=0.5, help='lateness that costs a paced step')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    if args.rt_priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
    period = 1.0 / args.rate
    count = int(args.seconds * args.rate)
    lateness = np.empty(count)
    start = time.perf_counter()
    for k in range(count):
        due = start + (k + 1) * period
        while True:
            now = time.perf_counter()
            if now >= due:
                break
            if due - now > 2e-4:                     # sleep most of the way, spin the last 0.15 ms
                time.sleep(due - now - 1.5e-4)
        lateness[k] = now - due
    late_ms = lateness * 1e3
    missed = late_ms > args.slack_ms
    # a stall of L ms makes about ceil(L / period) consecutive steps late
    steps_lost = int(sum(math.ceil(value / (1e3 * period)) for value in late_ms[missed]))
    result = {'rate_hz': args.rate, 'deadlines': count, 'rt_priority': args.rt_priority,
              'p50_ms': float(np.percentile(late_ms, 50)), 'p99_ms': float(np.percentile(late_ms, 99)),
              'p999_ms': float(np.percentile(late_ms, 99.9)), 'max_ms': float(late_ms.max()),
              'late_wakeups': int(missed.sum()), 'steps_made_late_percent': 100.0 * steps_lost / count}
    if args.json:
        print(json.dumps(result))
        return
    print(f"{count} deadlines at {args.rate:g} Hz, {'SCHED_FIFO ' + str(args.rt_priority) if args.rt_priority else 'ordinary'}"
          f": lateness p50 {result['p50_ms']:.3f} / p99 {result['p99_ms']:.3f} / p99.9 {result['p999_ms']:.3f} / "
          f"max {result['max_ms']:.2f} ms; {result['late_wakeups']} wake-ups > {args.slack_ms:g} ms, "
          f"~{result['steps_made_late_percent']:.2f} % of steps made late by the machine alone")


if __name__ == '__main__':
    main()
