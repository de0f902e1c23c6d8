"""MCAP run files, the writing half: one writer for the offline runner and the recorder node.

The file follows the MCAP ROS 2 profile as rosbag2 writes it (ros2-tooling.md, section 3):
profile ``ros2``; one schema per type, named ``pkg/msg/Type``, encoding ``ros2msg`` with
rosbag2's full-text definition; message encoding ``cdr`` with exact-size payloads; channel
metadata ``offered_qos_profiles`` (rosbag2 v9 YAML) and ``topic_type_hash`` (``RIHS01_...``);
zstd chunks of bounded size; the summary with statistics at :meth:`RunRecorder.close`.
``log_time = publish_time =`` the message's simulated stamp in nanoseconds, so a file is indexed
by sim time and the offline runner and the ROS graph produce the same timeline.

Every finished chunk goes straight to the operating system (no user-space buffer), so a process
killed abruptly loses at most the chunk in progress; panto_msgs_py.recording reads such a file (no
summary, cut anywhere) up to its last complete record.
"""
import contextlib
import dataclasses
import os
import signal
import threading

import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from panto_msgs_py import cdr
from panto_msgs_py.convert import GAIN_LABEL_FORMAT
from panto_msgs_py.mcap_dynamic import dynamic_encoder, message_to_dict
from panto_msgs_py.msgdefs import message_definition, type_hash
from panto_msgs_py.qos import offered_qos_profiles_yaml
from panto_msgs_py.run_metadata import (PARAMETERS_METADATA_NAME, RUN_METADATA_NAME, canonical_json,
                                        package_versions, parameter_digest, string_map)
from panto_msgs_py.topics import CLOCK, CONTROLLER_GAIN, TOPICS, resolve_topic_name

DEFAULT_CHUNK_SIZE = 256 * 1024


class RecorderClosed(ValueError):
    """A write to a :class:`RunRecorder` after :meth:`RunRecorder.close`."""


def _chain_to(before):
    """What a signal did before the recorder's handler: call it, or act as the default would."""
    def chain(number, frame):
        if callable(before):
            before(number, frame)
        elif number == signal.SIGINT:
            raise KeyboardInterrupt
        elif before == signal.SIG_DFL:
            raise SystemExit(128 + number)
    return chain


class _DirectFile:
    """A write-only file without a user-space buffer: every write reaches the OS at once.

    The MCAP writer only writes when a chunk (or a metadata record) is complete, so this costs a
    few system calls per chunk and makes each finished chunk survive a SIGKILL.
    """

    def __init__(self, path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._position = 0

    def write(self, data):
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
        return len(data)

    def tell(self):
        return self._position

    def flush(self):
        pass

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


@dataclasses.dataclass
class _Channel:
    channel_id: int
    msg_type: str
    encode: object = None      # dict / message object -> CDR bytes (mcap_ros2), built on first use
    count: int = 0


class RunRecorder:
    """Write one run to an MCAP file (ROS 2 profile); a context manager.

    ``write(topic, message, stamp_ns)`` takes a ROS message object, a dict (both encoded by
    mcap_ros2) or CDR bytes (e.g. from a ``raw=True`` subscription). The ``write_*`` methods are
    the fast path for the offline runner: numbers in, a few microseconds per message. Topics are
    the names of :data:`panto_msgs_py.topics.TOPICS` (relative names are resolved under
    ``namespace``); any other topic needs :meth:`add_channel` first.
    """

    def __init__(self, path, metadata=None, *, namespace='/', topics=None,
                 chunk_size=DEFAULT_CHUNK_SIZE, compression='zstd'):
        compressions = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}
        if compression not in compressions:
            raise ValueError(f'compression={compression!r}: choose one of {", ".join(compressions)}')
        self.path = os.fspath(path)
        self.namespace = namespace
        self._topics = TOPICS if topics is None else topics
        self._file = _DirectFile(self.path)
        self._writer = McapWriter(self._file, chunk_size=int(chunk_size), compression=compressions[compression])
        self._writer.start(profile='ros2', library=f'panto_msgs_py {package_versions().get("panto_msgs_py", "")}'.strip())
        self._schemas = {}
        self._channels = {}
        self._lock = threading.RLock()
        self._writing_thread = None
        self._pending_signal = None
        self._closed = False
        self.closed_by_signal = False
        self.dropped_after_close = 0
        if metadata:
            self.add_metadata(RUN_METADATA_NAME, metadata)

    # -- channels
    def add_channel(self, topic, msg_type, qos=None):
        """Register ``topic`` (type ``pkg/msg/Type``, QoS a :class:`~panto_msgs_py.qos.QosSpec`)."""
        with self._busy():
            if topic in self._channels:
                return self._channels[topic].channel_id
            schema_id = self._schemas.get(msg_type)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    msg_type, SchemaEncoding.ROS2, message_definition(msg_type).encode('utf-8'))
                self._schemas[msg_type] = schema_id
            metadata = {'topic_type_hash': type_hash(msg_type)}
            if qos is not None:
                metadata['offered_qos_profiles'] = offered_qos_profiles_yaml(qos)
            channel_id = self._writer.register_channel(
                topic=resolve_topic_name(topic, self.namespace), message_encoding=MessageEncoding.CDR,
                schema_id=schema_id, metadata=metadata)
            self._channels[topic] = _Channel(channel_id, msg_type)
            return channel_id

    def _channel(self, topic):
        channel = self._channels.get(topic)
        if channel is None:
            spec = self._spec(topic)
            if spec is None:
                raise KeyError(f'topic {topic!r} is not a panto topic: call add_channel(topic, msg_type, qos) first')
            self.add_channel(topic, spec.msg_type, spec.qos)
            channel = self._channels[topic]
        return channel

    # -- writing
    @contextlib.contextmanager
    def _busy(self):
        # Every change to the writer runs here. A signal that lands inside is deferred until the
        # change is complete (see close_on_signals), so the file is never finished half-written.
        with self._lock:
            outermost = self._writing_thread is None
            self._writing_thread = threading.get_ident()
            try:
                yield
            finally:
                if outermost:
                    self._writing_thread = None
        if outermost and self._pending_signal is not None:
            signum, frame, chain = self._pending_signal
            self._pending_signal = None
            self.closed_by_signal = True
            self.close()
            chain(signum, frame)

    def write_cdr(self, topic, data, stamp_ns):
        """Write a CDR payload (with its 4-byte encapsulation header) at sim time ``stamp_ns``."""
        with self._busy():
            if self._closed:
                return self._after_close()
            channel = self._channel(topic)
            self._writer.add_message(channel_id=channel.channel_id, log_time=stamp_ns,
                                     publish_time=stamp_ns, sequence=channel.count, data=data)
            channel.count += 1

    def write(self, topic, message, stamp_ns):
        """Write a ROS message object, a dict of its fields, or CDR bytes at sim time ``stamp_ns``."""
        if isinstance(message, (bytes, bytearray, memoryview)):
            return self.write_cdr(topic, bytes(message), stamp_ns)
        with self._busy():
            if self._closed:
                return self._after_close()
            channel = self._channel(topic)
            if channel.encode is None:
                channel.encode = dynamic_encoder(channel.msg_type)
            if hasattr(message, 'get_fields_and_field_types'):
                message = message_to_dict(message)
            self.write_cdr(topic, channel.encode(message), stamp_ns)

    def write_joint_state(self, topic, stamp_ns, names, position, velocity=None, effort=None):
        """JointState at ``stamp_ns`` from arrays (``velocity``/``effort`` None: empty)."""
        frame_id = self._frame_id(topic)
        self.write_cdr(topic, cdr.encode_joint_state(
            stamp_ns, names, position, () if velocity is None else velocity, () if effort is None else effort,
            frame_id=frame_id), stamp_ns)

    def write_wrench_z(self, topic, stamp_ns, value, frame_id=None):
        """WrenchStamped with force.z = ``value`` [N]; frame_id defaults to the topic's."""
        frame_id = self._frame_id(topic) if frame_id is None else frame_id
        self.write_cdr(topic, cdr.encode_wrench_stamped(stamp_ns, frame_id, (0.0, 0.0, float(value))),
                       stamp_ns)

    def write_accel_z(self, topic, stamp_ns, value, frame_id=None):
        """AccelStamped with linear.z = ``value`` [m/s^2]."""
        frame_id = self._frame_id(topic) if frame_id is None else frame_id
        self.write_cdr(topic, cdr.encode_accel_stamped(stamp_ns, frame_id, (0.0, 0.0, float(value))),
                       stamp_ns)

    def write_point(self, topic, stamp_ns, x, y=0.0, z=0.0, frame_id=None):
        """PointStamped (x, y, z) [m]."""
        frame_id = self._frame_id(topic) if frame_id is None else frame_id
        self.write_cdr(topic, cdr.encode_point_stamped(stamp_ns, frame_id, (float(x), float(y), float(z))),
                       stamp_ns)

    def write_clock(self, stamp_ns):
        """/clock at ``stamp_ns``."""
        self.write_cdr(CLOCK, cdr.encode_clock(stamp_ns), stamp_ns)

    def write_gain(self, stamp_ns, K, gamma, topic=CONTROLLER_GAIN):
        """The controller gain (K entries then gamma, layout ``K[n],gamma``), logged at ``stamp_ns``."""
        K = np.asarray(K, dtype=float).reshape(-1)
        n = K.size
        self.write_cdr(topic, cdr.encode_float64_multi_array(
            [(GAIN_LABEL_FORMAT.format(n=n), n + 1, n + 1)], np.append(K, float(gamma))), stamp_ns)

    def _spec(self, topic):
        spec = self._topics.get(topic)
        if spec is None and self.namespace.strip('/') == '' and topic.startswith('/'):
            spec = self._topics.get(topic[1:])      # '/plant/x' is 'plant/x' in the root namespace
        return spec

    def _frame_id(self, topic):
        spec = self._spec(topic)
        return spec.frame_id if spec is not None else ''

    # -- metadata, flushing, closing
    def add_metadata(self, name, data):
        """Write a metadata record ``name`` (values that are not strings are stored as JSON)."""
        with self._busy():
            if self._closed:
                raise RecorderClosed(f'{self.path}: recorder is closed')
            self._writer.add_metadata(name, string_map(name, data))

    def add_parameters(self, params):
        """Store the full parameter set as canonical JSON, with its digest, in ``panto_parameters``."""
        self.add_metadata(PARAMETERS_METADATA_NAME, {'json': canonical_json(params),
                                                     'digest': parameter_digest(params)})

    def flush(self):
        """End the chunk in progress now (e.g. once per wall-clock second in a live recorder)."""
        with self._busy():
            if not self._closed:
                self._writer.flush()

    @property
    def message_counts(self):
        """Messages written so far, by topic as given to ``write``."""
        return {topic: channel.count for topic, channel in self._channels.items()}

    @property
    def closed(self):
        return self._closed

    def close(self):
        """Write the last chunk, the summary and the statistics, and close the file (idempotent)."""
        with self._busy():
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def _after_close(self):
        if self.closed_by_signal:
            self.dropped_after_close += 1
            return None
        raise RecorderClosed(f'{self.path}: recorder is closed')

    def close_on_signals(self, signals=(signal.SIGINT, signal.SIGTERM)):
        """Make ``signals`` close this file cleanly, then act as before. Returns ``uninstall()``.

        Call it from the main thread. The handler closes the file (deferred to the end of the
        current ``write`` when the signal interrupts one), then chains to what was installed
        before: SIGINT still raises KeyboardInterrupt, and a SIGTERM whose previous disposition was
        the default exits with ``SystemExit(128 + 15)`` through the ``finally`` blocks. Writes after
        that are dropped and counted in :attr:`dropped_after_close`. With rclpy's own handlers
        installed, use panto_msgs_py.ros_signals.close_recorder_on_signals, which keeps them first.
        """
        previous, chains = {}, {}

        def handler(signum, frame):
            chain = chains[signum]
            if self._writing_thread == threading.get_ident():
                self._pending_signal = (signum, frame, chain)    # finish the write first
                return
            self.closed_by_signal = True
            self.close()
            chain(signum, frame)

        for signum in signals:
            previous[signum] = signal.getsignal(signum)
            chains[signum] = _chain_to(previous[signum])
            signal.signal(signum, handler)

        def uninstall():
            for signum, before in previous.items():
                signal.signal(signum, before if before is not None else signal.SIG_DFL)
        return uninstall

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
