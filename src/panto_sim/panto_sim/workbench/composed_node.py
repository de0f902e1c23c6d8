"""The SIL graph composed: plant, sensors, estimator and controller as four nodes in ONE process.

The rclpy counterpart of a ROS 2 component container (``ros2 run rclcpp_components
component_container`` + four ``ros2 component load``): the same node classes, names, topics and
parameters as ``--deploy processes``, each node still a node of the graph (``ros2 node list``
shows ``/plant``, ``/sensors``, ``/estimator``, ``/controller``; the recorder, Foxglove or a test
subscribe to their topics from outside), spun by ONE executor in one thread. What is saved is the
hop between processes, and with it DDS between the four: a loop message from one of them to
another is handed over in-process (panto_msgs_py.ros_local_bus.LocalBus, the counterpart of
rclcpp's intra-process comms), and goes out on DDS only while someone outside the process
subscribes to it. With the recorder on its record feeds (config/sil.yaml ``record_feed``) no
per-step message crosses DDS at all.

The spin loop runs the bus's queue (the loop's chain: state -> sensors -> estimator -> controller
-> plant -> next state ...) and gives the executor a turn (timers, DDS from outside) whenever the
queue is empty, and at least every ``EXECUTOR_TURN_S`` of wall time while it is not (a lock-step
chain never empties it): an executor turn costs ~90 us, so taking one per step would cost a
sixth of the step.

``panto-graph --ros-args --params-file config/sil.yaml ...`` (scripts/run_sil.sh --deploy composed):
one ``rclpy.init`` reads the command line for all four; each node takes its own block of the same
params files (``/**``, then ``plant:``, ``sensors:``, ...) and refuses an override of its own
block it does not declare, exactly as when it runs alone (ros_node.declare_node_parameters with
the same argv). A refused parameter is one line ``panto-graph: error: ...`` and exit status 2;
the process exits with the plant's status once the plant is done; SIGINT/SIGTERM (rclpy's
handlers shut the context down) stop the spin, every node prints its summary, status as the
plant's (130/143 are the caller's business: run_sil.sh maps its own signals).

Why here: only panto_sim/workbench/ may import panto_estimator and panto_controller
(tests/test_layering.py), and rclpy only in *_node.py; this is the workbench's second console
entry (``panto-graph``) beside ``panto``.

Scheduling (paced real time): ``PANTO_CPU``, ``PANTO_NICE`` and ``PANTO_RT_PRIORITY`` (SCHED_FIFO)
in the environment pin / renice / prioritise the process (panto_msgs_py.scheduling.apply_scheduling,
as every node process does); optional, and a refusal by the OS is a warning, never an error.
"""
import os
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from panto_controller.controller_node import ControllerNode
from panto_estimator.estimator_node import EstimatorNode
from panto_msgs_py.errors import EXIT_BAD_INPUT, PantoInputError
from panto_msgs_py.profiling import CallbackTimer, start_profile, stop_profile
from panto_msgs_py.record_feed import FED_TOPIC_PRODUCER
from panto_msgs_py.ros_local_bus import LocalBus
from panto_msgs_py.ros_node import freeze_setup_objects, make_executor
from panto_msgs_py.scheduling import apply_scheduling
from panto_sim.plant_node import PlantNode
from panto_sim.sensor_node import SensorNode

PROG = 'panto-graph'
# The plant first: a refused plant parameter (the scenario's limits) is reported before the
# controller synthesises its gain; the same order as run_sil.sh starts the processes.
NODE_CLASSES = (PlantNode, SensorNode, EstimatorNode, ControllerNode)
# 2 ms: timers of the nodes (diagnostics 1 s, record feeds 50 ms, the lock-step watchdog tick 10 ms)
# stay on time while the lock-step chain keeps the bus busy, for ~5 % of the wall time.
EXECUTOR_TURN_S = 0.002
# the loop's per-step topics: what the bus hands over in-process (diagnostics and the gain stay on DDS)
LOCAL_TOPICS = tuple(FED_TOPIC_PRODUCER)


def run_composed(args=None, node_classes=NODE_CLASSES, prog=PROG):
    """Build ``node_classes`` in one context with the same argv, spin them on one executor until the
    first (the plant) is done; returns its exit status (2 for a refused parameter)."""
    argv = list(sys.argv if args is None else args)
    apply_scheduling(prog=prog)      # before rclpy.init: the middleware's threads inherit it
    try:
        rclpy.init(args=argv)
    except Exception as error:      # malformed --ros-args: rcl's message, one line
        print(f'{prog}: error: {" ".join(str(error).split())}', file=sys.stderr)
        return EXIT_BAD_INPUT
    timing = CallbackTimer() if os.environ.get('PANTO_TIMING') else None
    if timing is not None:
        for node_class in node_classes:
            timing.install(node_class)
    nodes, profiler, executor = [], None, None
    status, refused = 0, False
    try:
        try:
            for node_class in node_classes:
                nodes.append(node_class(argv=argv))
        except PantoInputError as error:
            print(f'{prog}: error: {error}', file=sys.stderr)
            refused = True          # the nodes built so far never ran: no summaries, as a node refused alone
            return EXIT_BAD_INPUT
        plant = nodes[0]
        freeze_setup_objects()
        executor = make_executor(os.environ.get('PANTO_EXECUTOR', 'events'), rclpy.get_default_context())
        for node in nodes:
            executor.add_node(node)
        profiler = start_profile()
        if timing is not None:
            timing.start()
        bus = LocalBus(nodes, LOCAL_TOPICS)
        spin_composed(executor, bus, lambda: plant.done)
        status = plant.exit_code
        if bus.dropped:         # only a paced run that fell behind: the oldest queued inputs went, as DDS drops them
            print(f'{prog}: {bus.dropped} in-process messages dropped (a subscription queue at its QoS depth)',
                  file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        status = nodes[0].exit_code if nodes else 0
    except Exception:
        # SIGINT/SIGTERM shut the context down while a callback was publishing ("publisher's context is
        # invalid"): the signal's stop, not a failure of the run. Anything else is a real error.
        if rclpy.ok():
            raise
        status = nodes[0].exit_code if nodes else 0
    finally:
        stop_profile(profiler, prog)
        if timing is not None and hasattr(timing, '_started'):
            timing.report(prog)
        for node in ([] if refused else reversed(nodes)):   # the plant's JSON line last on stdout
            try:
                node.finish()
            except Exception as error:    # a summary must never turn a clean stop into a traceback
                print(f'{prog}: error while finishing {node.get_name()}: {error}', file=sys.stderr)
        for node in nodes:
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return status


def spin_composed(executor, bus, done):
    """Run the bus's deliveries and the executor's events until ``done()`` (or the context shuts down)."""
    next_turn = 0.0
    while rclpy.ok() and not done():
        if bus.pending:
            bus.deliver(budget=8)
            now = time.monotonic()
            if now < next_turn:
                continue
            next_turn = now + EXECUTOR_TURN_S
        executor.spin_once(timeout_sec=0.0 if bus.pending else 0.05)


def main(args=None):
    sys.exit(run_composed(args))


if __name__ == '__main__':
    main()
