"""What every panto node shares: the scenario parameters, the Jazzy ``main()``, drop counters.

* :class:`ScenarioParameters`: the parameters every node declares under the same names as the
  ``scripts/run_sil.sh`` flags (``line``, ``speed`` in km/h, ``spans``, ``pantograph``, ``seed``,
  ``control``, ``threshold``, ``dt``, ``control_period_steps``, ...). ``config/sil.yaml`` sets them
  once in its ``/**`` block, so ``-p speed:=320.0`` after the params file overrides them for every
  node (a node-specific key would beat a ``-p``: ros2-tooling.md, section 7).
* :func:`run_node`: ``rclpy.init(args=args)``, build, a ``spin_once`` loop until the node says it
  is done, ``except (KeyboardInterrupt, ExternalShutdownException)``, ``finally`` summary, destroy,
  ``rclpy.try_shutdown()``. A bad parameter is one line on stderr and exit status 2, and so is an
  override on the command line that the node does not declare (:func:`refuse_unknown_overrides`).
* :class:`Diagnostics`: counts of dropped / late / stale inputs, published on ``/diagnostics``
  whenever a count changes (and once a wall-clock second), logged once per reason, summed up at exit.
"""
import contextlib
import dataclasses
import sys
import time

from panto_msgs_py.errors import EXIT_BAD_INPUT, PantoInputError
from panto_msgs_py.param_schema import param_field

EXIT_FAILURE = 1
RECORDER_NODE = 'recorder'      # the recorder's node name: the plant waits for it (wait_for_recorder)


@dataclasses.dataclass(frozen=True)
class ScenarioParameters:
    """Scenario parameters shared by the four nodes (and the run_sil.sh flags of the same names)."""

    line: str = param_field('beijing_tianjin', 'line name in config/lines or a path to a line YAML file', read_only=True)
    speed: float = param_field(280.0, 'train speed', 'km/h', 1.0, 500.0, read_only=True)
    spans: int = param_field(12, 'number of spans modelled', '', 3, 400, read_only=True)
    pantograph: str = param_field('dsa380', 'pantograph name in config/pantographs or a YAML path', read_only=True)
    dt: float = param_field(1e-3, 'plant time step', 's', 1e-5, 1e-2, read_only=True)
    element_length: float = param_field(0.5, 'largest finite-element length of the catenary', 'm', 0.05, 10.0,
                                        read_only=True)
    unevenness_amplitude: float = param_field(0.0, 'contact-wire unevenness amplitude A of Eq. (26)', 'm', 0.0, 0.5,
                                              read_only=True)
    unevenness_wavelength: float = param_field(0.0, 'contact-wire unevenness wavelength of Eq. (26); 0 = none', 'm',
                                               0.0, 10000.0, read_only=True)
    control_period_steps: int = param_field(1, 'plant steps per control period m (control at steps k*m)', '', 1, 1000,
                                            read_only=True)
    seed: int = param_field(0, 'seed of the run (sensor noise: first child of SeedSequence(seed))', '', 0,
                            2 ** 63 - 1, read_only=True)
    control: bool = param_field(True, 'active control; false publishes 0 N each control step (passive)',
                                read_only=True)
    threshold: bool = param_field(False, 'threshold the command by Eq. (25) (u_s, u_h, u_l)', read_only=True)
    catenary_stiffness: float = param_field(0.0, 'k_bar of the control model; 0 = span mean of the Eq. (9) fit of '
                                                 'the line built from these parameters', 'N/m', 0.0, 1e6,
                                            read_only=True)

    def __post_init__(self):
        if self.unevenness_amplitude > 0.0 and self.unevenness_wavelength <= 0.0:
            raise PantoInputError('unevenness_wavelength must be > 0 m when unevenness_amplitude > 0 m')

    @property
    def control_dt_s(self):
        return self.dt * self.control_period_steps

    @property
    def dt_ns(self):
        return round(self.dt * 1e9)

    def build_plant(self):
        """The plant core these parameters describe (the estimator and controller build it for k_bar)."""
        from panto_msgs_py.pantograph import load_pantograph
        from panto_sim.params import PlantScenario, load_line
        from panto_sim.plant import Plant
        scenario = PlantScenario(speed_kmh=self.speed, spans=self.spans, dt_s=self.dt,
                                 element_length_m=self.element_length,
                                 unevenness_amplitude_m=self.unevenness_amplitude,
                                 unevenness_wavelength_m=self.unevenness_wavelength)
        return Plant(load_line(self.line), load_pantograph(self.pantograph), scenario)

    def load_pantograph(self):
        from panto_msgs_py.pantograph import load_pantograph
        return load_pantograph(self.pantograph)

    def catenary_stiffness_N_per_m(self):
        """k_bar: the parameter when > 0, else the Eq. (9) fit on the plant built from these parameters."""
        if self.catenary_stiffness > 0.0:
            return float(self.catenary_stiffness)
        from panto_sim.closed_loop import default_catenary_stiffness
        return default_catenary_stiffness(self.build_plant())


def check_dt_ns(params):
    """dt must be a whole number of nanoseconds: stamps t_k = k * dt_ns are exact integers."""
    dt_ns = params.dt_ns
    if abs(dt_ns - params.dt * 1e9) > 1e-6 * max(1.0, dt_ns):
        raise PantoInputError(f'dt={params.dt!r} s must be a whole number of nanoseconds')
    return dt_ns


def default_use_sim_time(node):
    """All panto nodes follow ``/clock`` unless ``use_sim_time`` was set explicitly."""
    from rclpy.parameter import Parameter
    if 'use_sim_time' not in getattr(node, '_parameter_overrides', {}):
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])


class StampClock:
    """A node's sim time from the stamps it handles, instead of rclpy's ``/clock`` subscription.

    With ``use_sim_time`` rclpy's TimeSource subscribes every node to ``/clock``; in the 1 kHz loop
    each delivery wakes the process and runs Python (take, deserialise, set the clock) for nothing,
    since every loop message carries its t_k, and on two cores those wake-ups compete with the
    loop's critical path. :meth:`advance` sets the node's ROS clock to the newest stamp seen; the
    TimeSource is detached (its subscription destroyed), so the clock is sim time as before but
    driven by the node's own inputs. With ``use_sim_time`` false nothing changes (wall time). rclpy
    has no public handle on a node's TimeSource (``node._time_source``); should that attribute go,
    the node keeps its /clock subscription: the same clock, only slower.
    """

    def __init__(self, node):
        self.t_ns = -1
        self._clock = None
        if node.get_parameter('use_sim_time').value:
            source = getattr(node, '_time_source', None)   # rclpy keeps no public handle on it
            if source is not None and hasattr(source, 'detach_node'):
                source.detach_node()
                self._clock = node.get_clock()
                from rclpy.clock_type import ClockType
                from rclpy.time import Time
                self._time = lambda t_ns: Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME)

    def advance(self, t_ns):
        """The node's clock now reads ``t_ns`` (never backwards)."""
        if t_ns > self.t_ns:
            self.t_ns = t_ns
            if self._clock is not None:
                self._clock.set_ros_time_override(self._time(t_ns))


def deserialize(data, topic):
    """The typed message of a raw sample on a contract topic (the slow path after a codec said no)."""
    from rclpy.serialization import deserialize_message

    from panto_msgs_py import topics
    return deserialize_message(data, topics.TOPICS[topic].msg_class())


def steady_clock():
    from rclpy.clock import Clock, ClockType
    return Clock(clock_type=ClockType.STEADY_TIME)


class Diagnostics:
    """Counts of a node's refused and missing inputs, reported on ``/diagnostics``, in the log and at exit."""

    def __init__(self, node, keys, report_every_s=1.0):
        from panto_msgs_py import topics
        self.node = node
        self.counts = {key: 0 for key in keys}
        self.message = ''
        self._spec = topics.TOPICS[topics.DIAGNOSTICS]
        self._pub = node.create_publisher(self._spec.msg_class(), topics.DIAGNOSTICS, self._spec.qos_profile())
        self._logged = set()
        self._dirty = False
        self._timer = node.create_timer(report_every_s, self.publish, clock=steady_clock())

    def count(self, key, reason=None, log_every=1000):
        """Add one to ``key``; log the reason the first time and every ``log_every``-th time."""
        self.counts[key] = self.counts.get(key, 0) + 1
        n = self.counts[key]
        if reason and (key not in self._logged or n % log_every == 0):
            self._logged.add(key)
            self.node.get_logger().warning(f'{key} #{n}: {reason}')
        self._dirty = True
        self.publish()

    def publish(self):
        from panto_msgs_py.convert import diagnostic_counts_msg
        try:
            stamp = self.node.get_clock().now().to_msg()
            self._pub.publish(diagnostic_counts_msg(stamp, self.node.get_name(), self.counts, self.message))
        except Exception:       # context shutting down: diagnostics are best effort
            pass
        self._dirty = False

    def summary(self):
        return ', '.join(f'{key}={value}' for key, value in sorted(self.counts.items()))


def say(node, text):
    """Log ``text`` at INFO, or print it to stderr once the context is shut down (after SIGINT)."""
    if node.context.ok():
        node.get_logger().info(text)
    else:
        print(f'[{node.get_name()}] {text}', file=sys.stderr, flush=True)


def spin_until(executor, condition, timeout_s, step_s=0.01):
    """Spin ``executor`` until ``condition()`` or the wall-clock deadline; returns condition()."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step_s)
    return condition()


def make_executor(kind, context):
    """``single`` (SingleThreadedExecutor) or ``events`` (EventsExecutor, only ever driven by spin_once)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


# Every panto node's parameter dataclass: a /** key none of them declares is a mistake.
PANTO_PARAMETER_CLASSES = (('panto_sim.plant_node', 'PlantParameters'), ('panto_sim.sensor_node', 'SensorParameters'),
                           ('panto_estimator.estimator_node', 'EstimatorParameters'),
                           ('panto_controller.controller_node', 'ControllerParameters'),
                           ('panto_sim.recorder_node', 'RecorderParameters'),
                           ('panto_sim.replay_node', 'ReplayParameters'))


def panto_parameter_names():
    """The parameter names any panto node declares (imports the node modules: call it lazily)."""
    import importlib

    from panto_msgs_py.param_schema import parameter_specs
    names = set()
    for module, cls in PANTO_PARAMETER_CLASSES:
        names.update(spec.name for spec in parameter_specs(getattr(importlib.import_module(module), cls)))
    return names


_COMMAND_LINE = []      # the argv of the node being built by run_node (empty: built in-process, e.g. a test)


@contextlib.contextmanager
def command_line(argv):
    """While a node is built from this ``argv``, :func:`declare_node_parameters` checks its overrides."""
    _COMMAND_LINE.append(list(argv or []))
    try:
        yield
    finally:
        _COMMAND_LINE.pop()


def refuse_unknown_overrides(node, argv):
    """Raise :class:`PantoInputError` for a command-line override ``node`` does not declare.

    rclpy ignores a parameter nobody declares, so ``sped: 300.0`` in a user's params file would
    silently run at the default speed. A key in this node's own block (or ``-p node:key:=``) must
    be declared by this node; a ``/**`` key (or ``-p key:=``) by at least one panto node.
    """
    from panto_msgs_py.param_schema import check_command_line_overrides
    declared = node.list_parameters([], 0).names
    check_command_line_overrides(argv, node.get_fully_qualified_name(), declared, panto_parameter_names)


def declare_node_parameters(node, cls):
    """``declare_from_dataclass(node, cls)``, then (under :func:`command_line`) the unknown-override check.

    Both run before the node builds anything expensive, so a refused parameter costs no start-up.
    """
    from panto_msgs_py.param_schema import declare_from_dataclass
    params = declare_from_dataclass(node, cls)
    if _COMMAND_LINE:
        refuse_unknown_overrides(node, _COMMAND_LINE[-1])
    return params


class CallbackTimer:
    """``PANTO_TIMING=1``: wall and CPU time of every subscription callback and every publish, per
    topic, and the process's CPU time, printed at exit (bench/graph.py --timing).

    Installed by :func:`run_node` before the node is built (it wraps the node class's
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
        import resource
        usage = resource.getrusage(resource.RUSAGE_SELF)
        self._started = (time.perf_counter(), usage.ru_utime + usage.ru_stime, usage.ru_nvcsw, usage.ru_nivcsw)

    def report(self, prog):
        import resource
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
    import os
    if not os.environ.get('PANTO_PROFILE_DIR'):
        return None
    import cProfile
    profiler = cProfile.Profile()
    profiler.enable()
    return profiler


def stop_profile(profiler, prog):
    """Write ``$PANTO_PROFILE_DIR/<prog>.prof`` (pstats format)."""
    import os
    if profiler is None:
        return
    profiler.disable()
    directory = os.environ['PANTO_PROFILE_DIR']
    os.makedirs(directory, exist_ok=True)
    profiler.dump_stats(os.path.join(directory, f'{prog}.prof'))


def run_node(node_class, args=None, prog=None):
    """The Jazzy ``main()`` shape around ``node_class(context=...)``; returns the exit status.

    The node may define ``done`` (stop spinning when true), ``exit_code`` and ``finish()``
    (called once at the end, e.g. to print statistics and the diagnostics summary).
    """
    import os

    import rclpy
    from rclpy.executors import ExternalShutdownException
    prog = prog or os.path.basename(sys.argv[0] or node_class.__name__)
    argv = sys.argv if args is None else args
    try:
        rclpy.init(args=argv)
    except Exception as error:      # malformed --ros-args: rcl's message, one line
        print(f'{prog}: error: {" ".join(str(error).split())}', file=sys.stderr)
        return EXIT_BAD_INPUT
    node = profiler = None
    status = 0
    timing = CallbackTimer() if os.environ.get('PANTO_TIMING') else None
    if timing is not None:
        timing.install(node_class)
    try:
        try:
            with command_line(argv):
                node = node_class()
        except PantoInputError as error:
            print(f'{prog}: error: {error}', file=sys.stderr)
            return EXIT_BAD_INPUT
        executor = make_executor(os.environ.get('PANTO_EXECUTOR', 'events'), rclpy.get_default_context())
        executor.add_node(node)
        profiler = start_profile()
        if timing is not None:
            timing.start()
        while rclpy.ok() and not getattr(node, 'done', False):
            executor.spin_once(timeout_sec=0.05)
        status = getattr(node, 'exit_code', 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        status = getattr(node, 'exit_code', 0) if node is not None else 0
    finally:
        stop_profile(profiler, prog)
        if timing is not None and hasattr(timing, '_started'):
            timing.report(prog)
        if node is not None:
            try:
                node.finish()
            except Exception as error:   # a summary must never turn a clean stop into a traceback
                print(f'{prog}: error while finishing: {error}', file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return status
