"""The plant node: owns simulated time, publishes /clock and the plant outputs, takes the actuator force.

Lock-step protocol (``mode: lockstep``, the reference mode; m = ``control_period_steps``):

1. Start: wait until the graph is complete (a subscriber on ``plant/pantograph_state``,
   ``sensors/displacement`` and ``estimator/state``, a publisher of ``controller/actuator_force``
   and two subscribers of it: the plant and the estimator; the recorder's endpoints do not count),
   and with ``wait_for_recorder`` until the node named ``recorder`` subscribes to every topic of
   the loop (the plant's, ``/clock``, ``sensors/displacement``, ``estimator/state`` and
   ``controller/actuator_force``) and reports on ``/diagnostics`` that it has matched a publisher
   on each (``unmatched_loop_topics`` = 0: discovery between the recorder and another node can lag
   by a second), then ``startup_settle_s`` more. A volatile writer sends nothing to a reader not
   yet discovered, so without the wait a recording may miss the first steps of a topic.
2. Publish step k: the pantograph state first (it starts the loop), then ``/clock`` = t_k, contact
   force, collector acceleration, contact point, support uplift and applied force, all stamped
   t_k = k * dt_ns, each on its topic while someone subscribes to it and, with ``record_feed``,
   into the plant's record feed for the recorder (panto_msgs_py.record_feed: the same bytes, one
   batch per 256 messages or 50 ms). Everything goes out and comes in as CDR bytes
   (panto_msgs_py.cdr), and the plant's own clock is set from k (StampClock): no node of the loop
   but the controller's watchdog takes ``/clock``.
3. If k is a control instant (k % m == 0) wait for the ``controller/actuator_force`` stamped
   exactly t_k; otherwise go on with the held command. Forces with other stamps are counted
   (``late_commands`` / ``unexpected_commands``) and dropped; a non-finite force is refused
   (``nonfinite_commands``) and replaced by the fallback 0 N at once.
4. No answer within ``actuator_timeout_s`` (wall clock): apply 0 N, count ``actuator_timeouts``, log
   it and go on; or stop with exit status 1 when ``stop_on_timeout``. No force at all for
   ``give_up_after_s`` (the loop is dead, e.g. no controller with ``wait_for_graph: false``): stop
   with one line and exit status 1.
5. Step the plant m times with the command (through the optional actuator model), publishing every
   step, and wait again. After the last step (the line end, ``distance_m`` or ``duration_s``) the
   node waits for the final answer, prints one JSON line of statistics on stdout and exits 0.

``mode: paced``: the plant steps on the wall clock at ``real_time_factor`` (to the control instant
nearest to it, see lockstep.LockstepScheduler._paced) and uses the latest force received; a control
instant whose force has not arrived when the step is due is a late command. The run's wall clock
starts once the loop has answered the initial state (or after ``actuator_timeout_s`` without it):
the graph's first pass pays its first-time costs before the pantograph moves, as a rig arms once its
controller is live; from then on no force is waited for.
A numerical blow-up (PlantDivergedError) ends the run with one error line and exit status 1.
"""
import dataclasses
import json
import sys
import time

import numpy as np
from rclpy.node import Node

from panto_msgs_py import cdr, convert, topics
from panto_msgs_py.ros_clock import default_use_sim_time, StampClock, steady_clock
from panto_msgs_py.ros_convert import deserialize
from panto_msgs_py.ros_diagnostics import Diagnostics
from panto_msgs_py.fault_spec import FaultsParameters, load_faults
from panto_msgs_py.record_feed import RecordFeedParameters, feed_topic
from panto_msgs_py.ros_node import declare_node_parameters, run_node, say
from panto_msgs_py.ros_record_feed import RecordFeed, StepPublisher
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import EXIT_FAILURE, RECORDER_NODE, check_dt_ns, ScenarioParameters
from panto_msgs_py.param_schema import param_field
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.actuator import ActuatorModel
from panto_sim.faults import ActuatorFaults
from panto_sim.lockstep import LockstepScheduler, LockstepSettings, last_step
from panto_sim.loop_latency import LoopLatency
from panto_sim.metrics import central_section, en50318_statistics
from panto_sim.params import KERNELS, MESH_KINDS, PlantScenario, check_speed_against_wave_speed, load_line, mesh_warning
from panto_sim.plant import Plant, PlantDivergedError
from panto_sim.resources import check_run_memory, estimate_run_bytes, run_size

GRAPH = ((topics.PANTOGRAPH_STATE, 'sub', 1), (topics.DISPLACEMENT, 'sub', 1), (topics.ESTIMATOR_STATE, 'sub', 1),
         (topics.ACTUATOR_FORCE, 'pub', 1), (topics.ACTUATOR_FORCE, 'sub', 2))
PLANT_TOPICS = (topics.CLOCK, topics.PANTOGRAPH_STATE, topics.CONTACT_FORCE, topics.COLLECTOR_ACCELERATION,
                topics.CONTACT_POINT, topics.SUPPORT_UPLIFT, topics.APPLIED_FORCE)
RECORDED_LOOP = PLANT_TOPICS + (topics.DISPLACEMENT, topics.ESTIMATOR_STATE, topics.ACTUATOR_FORCE)
# with record_feed the recorder takes the loop from the four producers' feeds instead
RECORDED_FEEDS = tuple(feed_topic(producer) for producer in ('plant', 'sensors', 'estimator', 'controller'))


@dataclasses.dataclass(frozen=True)
class PlantParameters(ScenarioParameters, FaultsParameters, RecordFeedParameters):
    """Parameters of the ``plant`` node."""

    mode: str = param_field('lockstep', 'lockstep: wait for the force of every control step; paced: wall clock',
                            choices=('lockstep', 'paced'), read_only=True)
    real_time_factor: float = param_field(1.0, 'paced mode: simulated seconds per wall-clock second', '', 0.001,
                                          100.0, read_only=True)
    distance_m: float = param_field(0.0, 'stop after this distance travelled; 0 = the whole line', 'm', 0.0, 1e6,
                                    read_only=True)
    duration_s: float = param_field(0.0, 'stop after this simulated time; 0 = no limit', 's', 0.0, 1e6,
                                    read_only=True)
    # 5 s: two graphs sharing 2 cores were seen to stall one step by > 2 s (DDS recovery under load);
    # in lock-step waiting is always correct, the timeout only detects a dead loop.
    actuator_timeout_s: float = param_field(5.0, 'lockstep: wall-clock wait for the force before the 0 N fallback',
                                            's', 0.001, 3600.0, read_only=True)
    stop_on_timeout: bool = param_field(False, 'lockstep: stop (exit 1) instead of applying the fallback',
                                        read_only=True)
    # 30 s: six 5 s fallbacks in a row; a loop that sends nothing for that long is dead, not slow
    give_up_after_s: float = param_field(30.0, 'lockstep: stop (exit 1) after this wall-clock time without any '
                                               'actuator force', 's', 0.1, 86400.0, read_only=True)
    actuator_model: str = param_field('none', 'actuator between command and applied force',
                                      choices=('none', 'delay', 'lag'), read_only=True)
    actuator_delay_steps: int = param_field(0, 'actuator_model delay: pure delay in plant steps', '', 0, 100000,
                                            read_only=True)
    actuator_time_constant: float = param_field(0.01, 'actuator_model lag: first-order time constant', 's', 0.0,
                                                10.0, read_only=True, low_open=True)
    wait_for_graph: bool = param_field(True, 'lockstep: wait for sensors, estimator and controller before step 0',
                                       read_only=True)
    graph_timeout_s: float = param_field(60.0, 'give up (exit 1) when the graph is still incomplete after this',
                                         's', 0.1, 3600.0, read_only=True)
    wait_for_recorder: bool = param_field(False, 'wait before step 0 until the node named recorder subscribes to '
                                                 'every loop topic (run_sil.sh --out sets it)', read_only=True)
    # 1.5 s: matching is asymmetric; a reader may see a writer before the writer sees it (8 processes
    # starting on 2 cores): a force published into that gap is lost.
    startup_settle_s: float = param_field(1.5, 'extra wall-clock wait after the graph is complete (DDS matching)',
                                          's', 0.0, 60.0, read_only=True)
    allow_supercritical: bool = param_field(False, "run at or above the contact wire's wave speed sqrt(T/rho) "
                                                   '(research; refused otherwise)', read_only=True)
    analysis_spans: int = param_field(2, 'spans of the EN 50318 analysis section, centred on the line', '', 1, 400,
                                      read_only=True)
    mesh: str = param_field(PlantScenario.mesh, 'full: mesh the whole line; window: window_spans spans travelling '
                                                'with the pantograph', choices=MESH_KINDS, read_only=True)
    window_spans: int = param_field(PlantScenario.window_spans, 'spans of the travelling window (mesh window)', '',
                                    3, 400, read_only=True)
    kernel: str = param_field(PlantScenario.kernel, "the step's passes over the whole mesh: blas (numpy/BLAS calls) "
                                                    'or numba (compiled loops, equal to round-off)', choices=KERNELS,
                              read_only=True)


def build_plant(p, log):
    """The plant core the scenario parameters describe, after the speed and memory limits (as offline)."""
    scenario = PlantScenario(speed_kmh=p.speed, spans=p.spans, dt_s=p.dt, element_length_m=p.element_length,
                             unevenness_amplitude_m=p.unevenness_amplitude,
                             unevenness_wavelength_m=p.unevenness_wavelength, mesh=p.mesh,
                             window_spans=p.window_spans, kernel=p.kernel)
    line, pantograph = load_line(p.line), load_pantograph(p.pantograph)
    steps, dofs, supports = run_size(line, scenario)
    check_run_memory(estimate_run_bytes(steps, dofs, pantograph.mass_count, supports),
                     what=f'speed={p.speed:g} km/h, spans={p.spans}, dt={p.dt:g} s')
    for warning in (check_speed_against_wave_speed(line, p.speed, allow_supercritical=p.allow_supercritical),
                    mesh_warning(scenario)):
        if warning:
            log.warning(warning)
    return Plant(line, pantograph, scenario)


class PlantNode(Node):
    """The plant core behind topics; the protocol (module docstring) runs in lockstep.LockstepScheduler."""

    def __init__(self, argv=None, **node_options):
        super().__init__('plant', **node_options)
        self.params = p = declare_node_parameters(self, PlantParameters, argv)
        default_use_sim_time(self)
        self.dt_ns = check_dt_ns(p)
        self.plant = plant = build_plant(p, self.get_logger())
        self.actuator = ActuatorModel(p.actuator_model, plant.dt, p.actuator_delay_steps, p.actuator_time_constant)
        faults = load_faults(p.faults_file)
        if faults.actuator:                   # the actuator faults after the nominal model (panto_sim.faults)
            self.actuator = ActuatorFaults(faults, p.seed, plant.dt, self.actuator)
        m = p.control_period_steps
        self.last_step = last = last_step(plant.total_steps, plant.speed, plant.dt, p.distance_m, p.duration_s)
        self.names = topics.joint_names(plant.n_masses)
        self.support_names = topics.support_names(len(plant.support_positions_m))
        self.position = np.zeros(last + 1)
        self.contact_force = np.zeros(last + 1)
        self.uplift_max = np.full(len(plant.support_positions_m), -np.inf)

        self.diag = Diagnostics(self, ('actuator_timeouts', 'late_commands', 'unexpected_commands',
                                       'nonfinite_commands', 'malformed_commands'))
        qos = topics.TOPICS
        self.feed = RecordFeed(self, 'plant', p.record_feed)
        self._pub = {name: StepPublisher(self, name, self.feed) for name in PLANT_TOPICS}
        # every output goes out as CDR bytes (panto_msgs_py.cdr), the loop's message and the rest alike
        self._state_codec = cdr.JointStateCodec(self.names, velocity=True)
        self._clock_codec = cdr.ClockCodec()
        self._contact_force_codec = cdr.WrenchZCodec(topics.COLLECTOR_FRAME)
        self._applied_force_codec = cdr.WrenchZCodec(topics.ACTUATOR_FRAME)
        self._uplift_codec = cdr.JointStateCodec(self.support_names)
        self.sim_clock = StampClock(self)   # the plant makes the time: no /clock subscription of its own
        spec = qos[topics.ACTUATOR_FORCE]
        # raw: the force is read from the bytes (panto_msgs_py.cdr), typed only when that fails
        self._force_codec = cdr.WrenchZCodec(topics.ACTUATOR_FRAME)
        self.create_subscription(msg_class(spec), topics.ACTUATOR_FORCE, self._on_force, qos_profile(spec),
                                 raw=True)
        self.recorder_unmatched = None       # the recorder's unmatched_loop_topics (wait_for_recorder)
        self._recorder_status_sub = None
        if p.wait_for_recorder:
            spec = qos[topics.DIAGNOSTICS]
            self._recorder_status_sub = self.create_subscription(msg_class(spec), topics.DIAGNOSTICS,
                                                                 self._on_diagnostics, qos_profile(spec))

        self.state = plant.initial_state()
        self.outputs = plant.initial_outputs(self.state)
        self.exit_code = 0
        self.scheduler = LockstepScheduler(
            LockstepSettings(mode=p.mode, control_period_steps=m, last_step=last, dt_s=plant.dt, dt_ns=self.dt_ns,
                             actuator_timeout_s=p.actuator_timeout_s, stop_on_timeout=p.stop_on_timeout,
                             real_time_factor=p.real_time_factor, wait_for_graph=p.wait_for_graph,
                             wait_for_recorder=p.wait_for_recorder, graph_timeout_s=p.graph_timeout_s,
                             startup_settle_s=p.startup_settle_s, give_up_after_s=p.give_up_after_s),
            clock=time.monotonic, step_plant=self._step_plant, publish_initial=lambda: self._publish(self.outputs),
            count=self._count, report_error=self._report_error, graph_missing=self.graph_missing,
            graph_complete=self._graph_complete)
        self._init_loop_latency(last, m)
        if p.mode == 'paced':       # real time: the first-time work before step 0, not on the loop's path
            plant.prebuild_contact(last)
            self.latency.warm_up()
        period = 0.01 if p.mode == 'lockstep' else max(0.001, min(0.01, p.dt * m / p.real_time_factor))
        self._timer = self.create_timer(period, self.scheduler.tick, clock=steady_clock())
        self.get_logger().info(
            f'{p.line}, {p.pantograph}, {p.speed:g} km/h, {p.spans} spans, dt {p.dt:g} s, control every {m} '
            f'step(s), mode {p.mode}; {last} steps ({last * plant.speed * plant.dt:.1f} m)')

    def _init_loop_latency(self, last, m):
        """The loop latency of every control instant (panto_sim.loop_latency), on its own topic and status."""
        self.latency = LoopLatency(last, m, self.dt_ns)
        self._latency_pub = StepPublisher(self, topics.LOOP_LATENCY, self.feed)
        spec = topics.TOPICS[topics.DIAGNOSTICS]
        # a second status ('plant/loop_latency') beside the plant's counts: those stay all-zero in a clean run
        self._latency_status_pub = self.create_publisher(msg_class(spec), topics.DIAGNOSTICS, qos_profile(spec))
        self._latency_timer = self.create_timer(1.0, self.publish_loop_latency, clock=steady_clock())

    def _publish_latency_batch(self, first, stop):
        stamp_ns, names, values = self.latency.batch(first, stop)
        try:
            self._latency_pub.publish(cdr.encode_joint_state(stamp_ns, names, values))
        except Exception:       # context shutting down (a signal): the summary still has every sample
            pass

    def _count(self, key, reason=None, log_every=1000):
        """The scheduler's counts. A paced late command is counted without its own /diagnostics publish
        (~170 us each): the 1 s report carries it, so an overloaded paced run does not add a publish per
        late step to the load that made it late. Everything else publishes at once, as before."""
        if key != 'late_commands' or self.params.mode != 'paced':
            self.diag.count(key, reason, log_every)
            return
        counts = self.diag.counts
        counts[key] = n = counts.get(key, 0) + 1
        if reason and (n == 1 or n % log_every == 0):
            self.get_logger().warning(f'{key} #{n}: {reason}')

    def publish_loop_latency(self):
        """``/diagnostics`` status ``plant/loop_latency``: samples, p50/p99/max [us], the histogram's counts."""
        try:
            self._latency_status_pub.publish(cdr.encode_diagnostic_counts(
                self.get_clock().now().nanoseconds, f'{self.get_name()}/{topics.LOOP_LATENCY_STATUS}',
                self.latency.diagnostic_counts(), 'loop latency, wall clock'))
        except Exception:       # context shutting down: diagnostics are best effort
            pass

    # ------------------------------------------------------------------------------ scheduling
    def graph_missing(self):
        """The first missing endpoint of the graph (loop nodes, then the recorder), or None when complete.

        The loop's endpoints are counted without the recorder's: it subscribes to everything, so
        counting it would call the graph complete before the sensors or the estimator are up.
        """
        p = self.params
        if p.mode == 'lockstep' and p.wait_for_graph:
            for name, kind, needed in GRAPH:
                infos = (self.get_subscriptions_info_by_topic(name) if kind == 'sub'
                         else self.get_publishers_info_by_topic(name))
                count = sum(1 for info in infos if info.node_name != RECORDER_NODE)
                if count < needed:
                    return f'{"subscriber" if kind == "sub" else "publisher"} on {name} ({count}/{needed})'
        if p.wait_for_recorder:
            for name in (RECORDED_FEEDS if p.record_feed else RECORDED_LOOP):
                if not any(info.node_name == RECORDER_NODE for info in self.get_subscriptions_info_by_topic(name)):
                    return f'subscriber of the node {RECORDER_NODE!r} on {name} (wait_for_recorder)'
            if self.recorder_unmatched != 0:
                return (f'{RECORDER_NODE!r} status on {topics.DIAGNOSTICS} with unmatched_loop_topics=0 (last: '
                        f'{self.recorder_unmatched}) (wait_for_recorder)')
        return None

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == RECORDER_NODE:
                for pair in status.values:
                    if pair.key == 'unmatched_loop_topics':
                        try:
                            self.recorder_unmatched = int(pair.value)
                        except ValueError:
                            pass

    def _graph_complete(self):
        if self._recorder_status_sub is not None:     # not needed any more: no per-second callbacks
            self.destroy_subscription(self._recorder_status_sub)
            self._recorder_status_sub = None

    def _on_force(self, data):
        decoded = self._force_codec.decode(data)
        if decoded is not None:
            t_ns, force = decoded
        else:
            try:
                t_ns, force = convert.wrench_z(deserialize(data, topics.ACTUATOR_FORCE))
            except Exception as error:        # noqa: BLE001 (a malformed message must never crash the node)
                self.diag.count('malformed_commands', f'{topics.ACTUATOR_FORCE}: {error}')
                return
        self.latency.force_arrived(t_ns, time.perf_counter())
        self.scheduler.on_force(t_ns, force)
        # A batch of latencies (~0.2 ms to lay out 100 names) goes out here, when a force has closed
        # the loop: in paced mode the slack before the next step follows, while after the state's
        # publish it would delay the chain that state starts (in a composed process, by its whole cost).
        batch = self.latency.due_batch()
        if batch is not None:
            self._publish_latency_batch(*batch)

    def _step_plant(self, command_N):
        """One plant step with ``command_N`` through the actuator model, published; False if the plant diverged."""
        applied = self.actuator.apply(command_N)
        try:
            self.state, outputs = self.plant.step(self.state, applied)
        except PlantDivergedError as error:      # its one line says where and how (as offline)
            self.scheduler.fail(str(error))
            return False
        self.outputs = outputs
        self._publish(outputs)
        return True

    def _publish(self, out):
        k = out.step
        t_ns = k * self.dt_ns
        pub = self._pub
        # The loop's message first: it starts the sensors -> estimator -> controller chain, and the
        # rest (publishing costs 50-100 us each) then overlaps with that chain on the other core.
        # No loop node orders its work by /clock (stamps carry t_k), and DDS never orders topics.
        state = self._state_codec.encode(t_ns, out.pantograph_displacement_m, out.pantograph_velocity_m_per_s)
        self.latency.published(k, time.perf_counter())     # the loop latency starts at this publish
        pub[topics.PANTOGRAPH_STATE].publish(state)
        self.sim_clock.advance(t_ns)
        pub[topics.CLOCK].publish(self._clock_codec.encode(t_ns))
        # The outputs nobody in the loop reads are built only while someone (the recorder's feed,
        # Foxglove, a test) takes them: building and publishing them is a third of the plant's step.
        if pub[topics.CONTACT_FORCE].wanted:
            pub[topics.CONTACT_FORCE].publish(self._contact_force_codec.encode(t_ns, out.contact_force_N))
        if pub[topics.COLLECTOR_ACCELERATION].wanted:
            pub[topics.COLLECTOR_ACCELERATION].publish(cdr.encode_accel_stamped(
                t_ns, topics.COLLECTOR_FRAME, (0.0, 0.0, out.collector_acceleration_m_per_s2)))
        if pub[topics.CONTACT_POINT].wanted:
            pub[topics.CONTACT_POINT].publish(cdr.encode_point_stamped(
                t_ns, topics.TRACK_FRAME, (out.position_m, 0.0, out.wire_height_m)))
        if pub[topics.SUPPORT_UPLIFT].wanted:
            pub[topics.SUPPORT_UPLIFT].publish(self._uplift_codec.encode(t_ns, out.support_uplift_m))
        if pub[topics.APPLIED_FORCE].wanted:
            pub[topics.APPLIED_FORCE].publish(self._applied_force_codec.encode(t_ns, out.applied_force_N))
        self.position[k] = out.position_m
        self.contact_force[k] = out.contact_force_N
        np.maximum(self.uplift_max, out.support_uplift_m, out=self.uplift_max)

    # ----------------------------------------------------------------------------------- ending
    def _report_error(self, line):
        print(f'plant: error: {line}', file=sys.stderr, flush=True)
        self.exit_code = EXIT_FAILURE

    @property
    def done(self):
        return self.scheduler.done

    @property
    def phase(self):
        return self.scheduler.phase

    @property
    def fallback_steps(self):
        return self.scheduler.fallback_steps

    def statistics(self):
        """EN 50318 statistics over the analysis section (clipped to the distance run), or None."""
        k = self.outputs.step
        section = central_section(self.plant.line_length_m, self.plant.line.span_m, self.params.analysis_spans)
        section = (section[0], min(section[1], self.position[k]))
        inside = (self.position[:k + 1] >= section[0]) & (self.position[:k + 1] <= section[1])
        if inside.sum() < 10:
            return None, section
        return en50318_statistics(self.position[:k + 1], self.contact_force[:k + 1], self.uplift_max[None, :],
                                  self.plant.support_positions_m, 1.0 / self.plant.dt, section), section

    def summary(self):
        stats, section = self.statistics() if self.outputs.step > 0 else (None, None)
        scheduler = self.scheduler
        started, finished = scheduler.started_wall, scheduler.finished_wall
        wall = ((finished or time.monotonic()) - started) if started else 0.0
        sim = self.outputs.step * self.plant.dt
        p = self.params
        return {
            'statistics': stats, 'analysis_section_m': list(section) if section else None,
            'steps': self.outputs.step, 'requested_steps': self.last_step, 'sim_time_s': sim, 'wall_s': wall,
            'real_time_factor': sim / wall if wall > 0 else None, 'mode': p.mode, 'line': p.line,
            'pantograph': p.pantograph, 'speed_kmh': p.speed, 'spans': p.spans, 'dt_s': p.dt,
            'control_period_steps': p.control_period_steps, 'control': p.control, 'threshold': p.threshold,
            'seed': p.seed, 'diagnostics': dict(self.diag.counts), 'fallback_steps': scheduler.fallback_steps[:50],
            'error': scheduler.error, 'exit_code': self.exit_code, 'loop_latency': self.latency.summary(),
        }

    def finish(self):
        """At exit: the JSON line of statistics on stdout, the diagnostics summary in the log."""
        self.diag.publish()
        for batch in self.latency.final_batches():
            self._publish_latency_batch(*batch)
        self.feed.close()
        self.publish_loop_latency()
        print(json.dumps(self.summary()), flush=True)
        say(self, f'finished at step {self.outputs.step}/{self.last_step}; {self.diag.summary()}')


def main(args=None):
    sys.exit(run_node(PlantNode, args, prog='plant'))


if __name__ == '__main__':
    main()
