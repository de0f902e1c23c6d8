"""The recorder node: every topic of the panto contract into one MCAP file, as the wire carried it.

* Subscribes with ``raw=True`` to every topic of :data:`panto_msgs_py.topics.TOPICS` (``/clock``
  included; ``topics`` restricts the set) with that topic's QoS, and writes the CDR bytes with
  ``log_time = publish_time =`` the message's own stamp (:func:`~panto_msgs_py.cdr.leading_stamp_ns`);
  ``controller/gain`` has no stamp and is logged at the recorder's current sim time (``/clock``).
  The file is then indexed by sim time exactly like the offline runner's (panto_sim.mcap_offline).
* ``record_feed`` (config/sil.yaml sets it for every node): the per-step topics of the plant, the
  sensors, the estimator and the controller are taken from their batched feeds
  ``<producer>/record_feed`` (panto_msgs_py.record_feed) instead of one subscription per topic, and
  each message is written exactly as above: same channels, same bytes, same times. Other topics
  (the gain, ``/diagnostics``) are subscribed to as before. A malformed batch is counted
  (``malformed_batches`` in the log and the summary) and skipped. A producer killed by SIGKILL
  loses the batch it had not sent yet (at most its last 50 ms) from the file. Recording another
  publisher of those topics (``panto-replay``, a test) needs ``record_feed: false``: it has no feed.
* Metadata: ``panto_run`` (panto_msgs_py.run_metadata.build_run_metadata) from the scenario
  parameters, which the recorder declares under the same names as every other node (``line,
  speed, spans, pantograph, seed, control, dt, ...``: config/sil.yaml's ``/**`` block sets them
  for all nodes at once), plus ``mode`` (default ``lockstep``), the line geometry the report needs
  (span, supports, analysis section, from the line file) and the controller's gain. The gain
  (K, gamma) is not a parameter: it comes from ``controller/gain`` (TRANSIENT_LOCAL, so a late
  recorder still gets it). With ``control`` false ``panto_run`` is written at start (no gain:
  ``[]`` and NaN); with ``control`` true it is written when the gain arrives, or at close if it
  never does. The gain is repeated, with per-topic counts, in ``panto_run_end`` at close.
* The chunk in progress is flushed about once per wall-clock second (``flush_period_s``), so a
  SIGKILL loses at most that second; SIGINT/SIGTERM close the file cleanly (summary included)
  through :func:`~panto_msgs_py.ros_signals.close_recorder_on_signals`, then stop the node.
* Readiness: once every subscription exists the node logs ``recording N topics to PATH`` and, when
  ``ready_file`` is set, writes that file (its content is the output path): scripts wait for it.
* Matching: a loop topic (volatile, stamped: every topic but the gain and ``/diagnostics``) loses
  whatever its writer sends before this node has discovered that writer, and discovery between two
  processes can lag the rest of the graph by a second on a busy machine. So the node reports on
  ``/diagnostics`` (status ``recorder``, key ``unmatched_loop_topics``) how many of its loop
  subscriptions have no matched publisher yet, at every change and once a second until the first
  loop message; the plant's ``wait_for_recorder`` waits for 0 before step 0. (The file holds these
  statuses too, as every ``/diagnostics`` message.)
* ``idle_timeout_s`` > 0: after the first stamped loop message, stop cleanly once none has come
  for that many wall-clock seconds AND no plant publishes ``plant/pantograph_state`` any more (a
  script can then simply wait for the recorder to exit and so lose nothing still queued; a loop
  that stalls, e.g. on an actuator timeout, while the plant lives never ends the recording). ``/diagnostics`` (once a second from every node, run or not) and
  the one-shot gain (published long before step 0) neither start nor extend that wait.
"""
import dataclasses
import json
import os
import pathlib
import sys
import time

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, UInt8MultiArray

from panto_msgs_py import topics
from panto_msgs_py.cdr import encode_diagnostic_counts, leading_stamp_ns
from panto_msgs_py.convert import gain_from_msg
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.mcap_writer import RunRecorder
from panto_msgs_py.param_schema import REQUIRED, param_field
from panto_msgs_py.record_feed import (FED_TOPIC_PRODUCER, FEED_QOS, MalformedBatch, RecordFeedParameters,
                                       decode_batch, feed_topic)
from panto_msgs_py.ros_clock import StampClock, default_use_sim_time, steady_clock
from panto_msgs_py.ros_node import declare_node_parameters, run_node
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.ros_signals import close_recorder_on_signals
from panto_msgs_py.run_metadata import RUN_END_METADATA_NAME, RUN_METADATA_NAME, build_run_metadata
from panto_msgs_py.scenario_params import RECORDER_NODE, ScenarioParameters
from panto_sim.metrics import central_section
from panto_sim.params import load_line

READY_LOG = 'recording'


@dataclasses.dataclass(frozen=True)
class RecorderParameters(ScenarioParameters, RecordFeedParameters):
    """Parameters of the ``recorder`` node (the scenario ones describe the run in the metadata)."""

    output: str = param_field(REQUIRED, 'MCAP file to write (parent directories are created)', read_only=True)
    topics: list[str] = param_field([], 'topics to record (names of the contract); empty = all of them',
                                    read_only=True)
    mode: str = param_field('lockstep', 'run mode stored in the metadata (lockstep, paced, replay, ...)',
                            read_only=True)
    flush_period_s: float = param_field(1.0, 'wall-clock period of the chunk flush (bounds the loss on SIGKILL)',
                                        's', 0.01, 3600.0, read_only=True)
    ready_file: str = param_field('', 'written once all subscriptions exist (for scripts); empty = none',
                                  read_only=True)
    idle_timeout_s: float = param_field(0.0, 'stop cleanly after this long without a loop message (after the first; '
                                             '/diagnostics and the gain do not count); 0 = run until SIGINT/SIGTERM',
                                        's', 0.0, 86400.0, read_only=True)
    analysis_spans: int = param_field(2, 'spans of the EN 50318 analysis section stored in the metadata', '', 1,
                                      400, read_only=True)


def scenario_parameter_dict(params):
    """``{name: value}`` of the :class:`ScenarioParameters` fields of ``params``: what the digest covers."""
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(ScenarioParameters)}


def recorder_metadata(params, K=(), gamma=float('nan')):
    """``panto_run`` of a live recording: scenario, mode, gain, versions, digest and the line geometry."""
    span = float(load_line(params.line).span_m)
    length = span * params.spans
    return build_run_metadata(
        mode=params.mode, seed=params.seed, line=params.line, speed_kmh=params.speed, pantograph=params.pantograph,
        K=K, gamma=gamma, parameters=scenario_parameter_dict(params), control=params.control, dt_s=params.dt,
        spans=params.spans, span_m=span, line_length_m=length, start_position_m=0.5 * span,
        support_positions_m=[span * i for i in range(params.spans + 1)], analysis_spans=params.analysis_spans,
        analysis_section_m=central_section(length, span, params.analysis_spans),
        element_length_m=params.element_length,
        unevenness_m=(params.unevenness_amplitude, params.unevenness_wavelength),
        control_period_steps=params.control_period_steps)


class RecorderNode(Node):
    """Raw subscriptions on the contract's topics into a :class:`~panto_msgs_py.recording.RunRecorder`.

    ``install_signal_handlers=False`` (tests, several nodes in one process) leaves the process's
    signal handlers alone; :meth:`close` then finalises the file.
    """

    def __init__(self, install_signal_handlers=True, argv=None, **node_options):
        super().__init__(RECORDER_NODE, **node_options)
        self.params = p = declare_node_parameters(self, RecorderParameters, argv)
        default_use_sim_time(self)
        wanted = list(p.topics) or list(topics.TOPICS)
        unknown = [name for name in wanted if name not in topics.TOPICS and name.lstrip('/') not in topics.TOPICS]
        if unknown:
            raise PantoInputError(f'topics: {unknown[0]!r} is not a panto topic; known: {", ".join(topics.TOPICS)}')
        load_line(p.line)          # a bad line is refused before the file exists
        output = pathlib.Path(p.output)
        try:
            output.parent.mkdir(parents=True, exist_ok=True)
            self.recorder = RunRecorder(output, namespace=self.get_namespace())
        except OSError as error:
            raise PantoInputError(f'output={p.output!r}: {error.strerror}') from None
        self.recorder.add_parameters(scenario_parameter_dict(p))
        self.run_metadata_written = False
        if not p.control:          # passive run: no gain will come, the record is complete now
            self._write_run_metadata()
        self._uninstall = close_recorder_on_signals(self.recorder) if install_signal_handlers else None
        self.gain = None
        self.first_message_wall = None
        self.last_message_wall = None
        self.done = False
        self.exit_code = 0
        self._raw_subscriptions = []
        # its own /clock subscription (recorded) sets the node's clock, when it records /clock
        wanted_names = {topics.topic_spec(name).name for name in wanted}
        self.sim_clock = StampClock(self) if topics.CLOCK in wanted_names else None
        self.topics = [topics.topic_spec(name).name for name in wanted]
        self.malformed_batches = 0
        self._loop_subscriptions = []
        feeds = {}                                    # producer -> {topic: writer} of the topics it feeds
        for name in self.topics:
            spec = topics.TOPICS[name]
            if p.record_feed and name in FED_TOPIC_PRODUCER:
                feeds.setdefault(FED_TOPIC_PRODUCER[name], {})[name] = self._writer_for(name)
                continue
            callback = self._on_gain if spec.name == topics.CONTROLLER_GAIN else self._writer_for(spec.name)
            subscription = self.create_subscription(msg_class(spec), spec.name, callback, qos_profile(spec), raw=True)
            self._raw_subscriptions.append(subscription)
            if name != topics.DIAGNOSTICS and spec.qos.durability == 'volatile':
                self._loop_subscriptions.append(subscription)
        for producer, writers in feeds.items():
            subscription = self.create_subscription(UInt8MultiArray, feed_topic(producer), self._feed_reader(writers),
                                                    qos_profile(FEED_QOS), raw=True)
            self._raw_subscriptions.append(subscription)
            self._loop_subscriptions.append(subscription)
        self.unmatched_loop_topics = None
        spec = topics.TOPICS[topics.DIAGNOSTICS]
        self._status_pub = self.create_publisher(msg_class(spec), topics.DIAGNOSTICS, qos_profile(spec))
        self._match_timer = self.create_timer(0.05, self._check_matched, clock=steady_clock())
        self._status_timer = self.create_timer(1.0, self._repeat_status, clock=steady_clock())
        self._flush_timer = self.create_timer(p.flush_period_s, self.recorder.flush, clock=steady_clock())
        if p.idle_timeout_s > 0.0:
            self._idle_timer = self.create_timer(min(0.1, p.idle_timeout_s), self._check_idle, clock=steady_clock())
        if p.ready_file:
            ready = pathlib.Path(p.ready_file)
            ready.parent.mkdir(parents=True, exist_ok=True)
            partial = ready.with_name(ready.name + '.partial')
            partial.write_text(str(output) + '\n')
            os.replace(partial, ready)           # appears whole, never half-written
        self.get_logger().info(f'{READY_LOG} {len(self.topics)} topics to {output}')

    def _writer_for(self, topic):
        write = self.recorder.write_cdr
        counts_as_activity = topic != topics.DIAGNOSTICS
        advance = self.sim_clock.advance if topic == topics.CLOCK and self.sim_clock is not None else None

        def on_message(data):
            try:
                stamp = leading_stamp_ns(data)
            except ValueError:
                return
            write(topic, data, stamp)
            if advance is not None:
                advance(stamp)
            if counts_as_activity:
                self._seen()
        return on_message

    def _feed_reader(self, writers):
        """A feed's batches into the writers of the topics it carries (others in it are not recorded)."""
        def on_batch(data):
            try:
                records = decode_batch(data)
            except MalformedBatch as error:
                self.malformed_batches += 1
                if self.malformed_batches == 1 or self.malformed_batches % 1000 == 0:
                    self.get_logger().warning(f'malformed_batches #{self.malformed_batches}: {error}')
                return
            for topic, payload in records:
                writer = writers.get(topic)
                if writer is not None:
                    writer(payload)
        return on_batch

    def _on_gain(self, data):
        self.recorder.write_cdr(topics.CONTROLLER_GAIN, data, self.get_clock().now().nanoseconds)
        try:
            self.gain = gain_from_msg(deserialize_message(data, Float64MultiArray))
        except Exception:        # noqa: BLE001  a malformed gain is still recorded as it came
            self.gain = None
        if self.gain is not None and not self.run_metadata_written and not self.recorder.closed:
            self._write_run_metadata()

    def _write_run_metadata(self):
        """``panto_run``, once: with the controller's (K, gamma) when one was received."""
        K, gamma = self.gain if getattr(self, 'gain', None) is not None else ((), float('nan'))
        self.recorder.add_metadata(RUN_METADATA_NAME, recorder_metadata(self.params, K, gamma))
        self.run_metadata_written = True

    def _seen(self):
        now = time.monotonic()
        if self.first_message_wall is None:
            self.first_message_wall = now
        self.last_message_wall = now

    def _check_matched(self):
        unmatched = [sub.topic_name for sub in self._loop_subscriptions if sub.get_publisher_count() == 0]
        if len(unmatched) != self.unmatched_loop_topics:
            if not unmatched:
                self.get_logger().info(f'a publisher matched on each of the {len(self._loop_subscriptions)} loop topics')
            self.unmatched_loop_topics = len(unmatched)
            self._unmatched_names = unmatched
            self._publish_status()

    def _repeat_status(self):
        if self.first_message_wall is None:     # once the loop runs nobody waits for it: on change only
            self._publish_status()

    def _publish_status(self):
        if self.unmatched_loop_topics is None:
            return
        names = self._unmatched_names
        message = 'recording' if not names else f'no publisher matched yet on {", ".join(names[:3])}' + (
            f' and {len(names) - 3} more' if len(names) > 3 else '')
        try:
            self._status_pub.publish(encode_diagnostic_counts(self.get_clock().now().nanoseconds, self.get_name(),
                                                           {'unmatched_loop_topics': len(names)}, message))
        except Exception:       # noqa: BLE001  context shutting down: the status is best effort
            pass

    def _check_idle(self):
        if self.last_message_wall is not None and time.monotonic() - self.last_message_wall > self.params.idle_timeout_s \
                and self.count_publishers(topics.PANTOGRAPH_STATE) == 0:
            self.done = True

    @property
    def message_counts(self):
        """Messages written so far, by topic name of the contract."""
        return self.recorder.message_counts

    def close(self):
        """Write ``panto_run_end`` (counts, gain) and finish the file; idempotent, safe after a signal."""
        recorder = self.recorder
        if not recorder.closed:
            if not self.run_metadata_written:
                self._write_run_metadata()
            end = {'message_counts': json.dumps(recorder.message_counts, sort_keys=True)}
            if self.gain is not None:
                end['controller_gain'] = json.dumps([float(v) for v in self.gain[0]])
                end['controller_gamma'] = repr(float(self.gain[1]))
            recorder.add_metadata(RUN_END_METADATA_NAME, end)
        recorder.close()

    def finish(self):
        counts = self.recorder.message_counts
        closed_by_signal = self.recorder.closed_by_signal
        self.close()
        total = sum(counts.values())
        how = 'closed on signal' if closed_by_signal else 'closed'
        self.get_logger().info(f'{total} messages on {len(counts)} topics written to {self.recorder.path} ({how}; '
                               f'{self.recorder.dropped_after_close} dropped after close'
                               + (f'; {self.malformed_batches} malformed feed batches skipped' if self.malformed_batches
                                  else '') + ')')

    def destroy_node(self):
        self.close()
        if self._uninstall is not None:
            self._uninstall()
            self._uninstall = None
        return super().destroy_node()


def main(args=None):
    sys.exit(run_node(RecorderNode, args, prog='recorder'))


if __name__ == '__main__':
    main()
