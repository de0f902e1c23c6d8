"""Development timing of a node process: per-topic callback cost and a cProfile of the spin loop.

Dev tooling for bench/graph.py (``PANTO_TIMING=1``, ``PANTO_PROFILE_DIR=D``), out of the node path:
it wraps a node class's methods by name and needs no rclpy import.
"""
import cProfile
import os
import resource
import sys
import time


class CallbackTimer:
    """``PANTO_TIMING=1``: wall and CPU time of every subscription callback and every publish, per
    topic, and the process's CPU time, printed at exit (bench/graph.py --timing).

    Installed by :func:`panto_msgs_py.ros_node.run_node` before the node is built (it wraps the node class's
    ``create_subscription`` and ``create_publisher``), so it measures what the node really does per
    message, without cProfile's per-call overhead (which triples the cost of small functions).
    """

    def __init__(self):
        self.totals = {}        # topic -> [calls, wall_s, cpu_s]

    def install(self, node_class):
        timer, original = self, node_class.create_subscription

        def create_subscription(node, msg_type, topic, callback, *args, **kwargs):
            entry = timer.totals.setdefault(topic, [0, 0.0, 0.0])

            def timed(*msg):
                wall, cpu = time.perf_counter(), time.thread_time()
                try:
                    return callback(*msg)
                finally:
                    entry[0] += 1
                    entry[1] += time.perf_counter() - wall
                    entry[2] += time.thread_time() - cpu
            return original(node, msg_type, topic, timed, *args, **kwargs)
        node_class.create_subscription = create_subscription
        original_pub = node_class.create_publisher

        def create_publisher(node, msg_type, topic, *args, **kwargs):
            publisher = original_pub(node, msg_type, topic, *args, **kwargs)
            entry = timer.totals.setdefault(f'publish {topic}', [0, 0.0, 0.0])
            publish = publisher.publish

            def timed_publish(msg):
                wall, cpu = time.perf_counter(), time.thread_time()
                try:
                    return publish(msg)
                finally:
                    entry[0] += 1
                    entry[1] += time.perf_counter() - wall
                    entry[2] += time.thread_time() - cpu
            publisher.publish = timed_publish
            return publisher
        node_class.create_publisher = create_publisher

    def start(self):
        usage = resource.getrusage(resource.RUSAGE_SELF)
        self._started = (time.perf_counter(), usage.ru_utime + usage.ru_stime, usage.ru_nvcsw, usage.ru_nivcsw)

    def report(self, prog):
        usage = resource.getrusage(resource.RUSAGE_SELF)
        wall0, cpu0, vol0, invol0 = self._started
        print(f'[timing] {prog} process (all threads) while spinning: {time.perf_counter() - wall0:.3f} s wall, '
              f'{usage.ru_utime + usage.ru_stime - cpu0:.3f} s cpu, {usage.ru_nvcsw - vol0} voluntary / '
              f'{usage.ru_nivcsw - invol0} involuntary context switches', file=sys.stderr, flush=True)
        for topic, (calls, wall, cpu) in sorted(self.totals.items()):
            if calls:
                print(f'[timing] {prog} {topic}: {calls} callbacks, {1e6 * wall / calls:.1f} us wall, '
                      f'{1e6 * cpu / calls:.1f} us cpu each', file=sys.stderr, flush=True)


def start_profile():
    """A cProfile of the spin loop when ``PANTO_PROFILE_DIR`` is set, else None (see bench/graph.py)."""
    if not os.environ.get('PANTO_PROFILE_DIR'):
        return None
    profiler = cProfile.Profile()
    profiler.enable()
    return profiler


def stop_profile(profiler, prog):
    """Write ``$PANTO_PROFILE_DIR/<prog>.prof`` (pstats format)."""
    if profiler is None:
        return
    profiler.disable()
    directory = os.environ['PANTO_PROFILE_DIR']
    os.makedirs(directory, exist_ok=True)
    profiler.dump_stats(os.path.join(directory, f'{prog}.prof'))
