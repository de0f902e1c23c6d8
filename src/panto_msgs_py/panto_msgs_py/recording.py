"""MCAP run files: one writer for the offline runner and the recorder node, one reader for both.

The file follows the MCAP ROS 2 profile as rosbag2 writes it (ros2-tooling.md, section 3):
profile ``ros2``; one schema per type, named ``pkg/msg/Type``, encoding ``ros2msg`` with
rosbag2's full-text definition; message encoding ``cdr`` with exact-size payloads; channel
metadata ``offered_qos_profiles`` (rosbag2 v9 YAML) and ``topic_type_hash`` (``RIHS01_...``);
zstd chunks of bounded size; the summary with statistics at :meth:`RunRecorder.close`.
``log_time = publish_time =`` the message's simulated stamp in nanoseconds, so a file is indexed
by sim time and the offline runner and the ROS graph produce the same timeline.

Every finished chunk goes straight to the operating system (no user-space buffer), so a process
killed abruptly loses at most the chunk in progress; :func:`read_run` reads such a file (no
summary, cut anywhere) up to its last complete record.
"""
import contextlib
import dataclasses
import hashlib
import importlib.metadata
import io
import json
import os
import signal
import struct
import sys
import threading

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from panto_msgs_py import mcap_schemas
from panto_msgs_py.convert import GAIN_LABEL_FORMAT, MalformedMessage, counts_from_diagnostic_array, gain_from_msg
from panto_msgs_py.qos import offered_qos_profiles_yaml
from panto_msgs_py.topics import CLOCK, CONTROLLER_GAIN, TOPICS, resolve_topic_name

RUN_METADATA_NAME = 'panto_run'
PARAMETERS_METADATA_NAME = 'panto_parameters'
DEFAULT_CHUNK_SIZE = 256 * 1024
_VERSIONED_DISTRIBUTIONS = ('panto_msgs_py', 'panto_sim', 'panto_estimator', 'panto_controller',
                            'ros-jazzy-rclpy', 'numpy', 'scipy', 'cvxpy', 'mcap', 'mcap-ros2-support')
_MAGIC_SIZE = 8
_RECORD_HEADER = struct.Struct('<BQ')


class RecorderClosed(ValueError):
    """A write to a :class:`RunRecorder` after :meth:`RunRecorder.close`."""


# ------------------------------------------------------------------------------ run metadata

def _jsonable(value):
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f'cannot put {type(value).__name__} into the parameter record')


def canonical_json(params):
    """Canonical JSON of a parameter set: sorted keys, no spaces, shortest float repr, no NaN."""
    return json.dumps(params, sort_keys=True, separators=(',', ':'), ensure_ascii=False,
                      allow_nan=False, default=_jsonable)


def parameter_digest(params):
    """SHA-256 (hex) of :func:`canonical_json` ``(params)``: equal parameter sets, equal digests."""
    return hashlib.sha256(canonical_json(params).encode('utf-8')).hexdigest()


def package_versions():
    """Installed versions of panto and the libraries a run depends on (missing ones left out)."""
    versions = {}
    for name in _VERSIONED_DISTRIBUTIONS:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return versions


def run_metadata(*, seed, line, speed_kmh, pantograph, gain, gamma, mode, parameters):
    """The ``panto_run`` record: what identifies a run, all values as strings.

    ``gain`` is K (list or array), ``mode`` e.g. ``offline``/``lockstep``, ``parameters`` the full
    parameter set (a JSON-able mapping) whose :func:`parameter_digest` is stored.
    """
    return {
        'seed': str(int(seed)),
        'line': str(line),
        'speed_kmh': repr(float(speed_kmh)),
        'pantograph': str(pantograph),
        'controller_gain': json.dumps(np.asarray(gain, dtype=float).reshape(-1).tolist()),
        'controller_gamma': repr(float(gamma)),
        'mode': str(mode),
        'package_versions': json.dumps(package_versions(), sort_keys=True),
        'parameter_digest': parameter_digest(parameters),
    }


def _string_map(name, data):
    out = {}
    for key, value in data.items():
        if not isinstance(key, str):
            raise TypeError(f'metadata {name}: key {key!r} is not a string')
        out[key] = value if isinstance(value, str) else json.dumps(value, default=_jsonable)
    return out


# ----------------------------------------------------------------------------------- writing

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
                    msg_type, SchemaEncoding.ROS2, mcap_schemas.message_definition(msg_type).encode('utf-8'))
                self._schemas[msg_type] = schema_id
            metadata = {'topic_type_hash': mcap_schemas.type_hash(msg_type)}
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
        # change is complete (see install_finalizer), so the file is never finished half-written.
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
                channel.encode = serialize_dynamic(
                    channel.msg_type, mcap_schemas.message_definition(channel.msg_type))[channel.msg_type]
            if hasattr(message, 'get_fields_and_field_types'):
                message = mcap_schemas.message_to_dict(message)
            self.write_cdr(topic, channel.encode(message), stamp_ns)

    def write_joint_state(self, topic, stamp_ns, names, position, velocity=None, effort=None):
        """JointState at ``stamp_ns`` from arrays (``velocity``/``effort`` None: empty)."""
        frame_id = self._frame_id(topic)
        self.write_cdr(topic, mcap_schemas.encode_joint_state(
            stamp_ns, names, position, () if velocity is None else velocity, () if effort is None else effort,
            frame_id=frame_id), stamp_ns)

    def write_wrench_z(self, topic, stamp_ns, value, frame_id=None):
        """WrenchStamped with force.z = ``value`` [N]; frame_id defaults to the topic's."""
        frame_id = self._frame_id(topic) if frame_id is None else frame_id
        self.write_cdr(topic, mcap_schemas.encode_wrench_stamped(stamp_ns, frame_id, (0.0, 0.0, float(value))),
                       stamp_ns)

    def write_accel_z(self, topic, stamp_ns, value, frame_id=None):
        """AccelStamped with linear.z = ``value`` [m/s^2]."""
        frame_id = self._frame_id(topic) if frame_id is None else frame_id
        self.write_cdr(topic, mcap_schemas.encode_accel_stamped(stamp_ns, frame_id, (0.0, 0.0, float(value))),
                       stamp_ns)

    def write_point(self, topic, stamp_ns, x, y=0.0, z=0.0, frame_id=None):
        """PointStamped (x, y, z) [m]."""
        frame_id = self._frame_id(topic) if frame_id is None else frame_id
        self.write_cdr(topic, mcap_schemas.encode_point_stamped(stamp_ns, frame_id, (float(x), float(y), float(z))),
                       stamp_ns)

    def write_clock(self, stamp_ns):
        """/clock at ``stamp_ns``."""
        self.write_cdr(CLOCK, mcap_schemas.encode_clock(stamp_ns), stamp_ns)

    def write_gain(self, stamp_ns, K, gamma, topic=CONTROLLER_GAIN):
        """The controller gain (K entries then gamma, layout ``K[n],gamma``), logged at ``stamp_ns``."""
        K = np.asarray(K, dtype=float).reshape(-1)
        n = K.size
        self.write_cdr(topic, mcap_schemas.encode_float64_multi_array(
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
            self._writer.add_metadata(name, _string_map(name, data))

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

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()


# ----------------------------------------------------------------------------- signal safety

def install_finalizer(recorder, signals=(signal.SIGINT, signal.SIGTERM)):
    """Make SIGINT/SIGTERM close ``recorder`` cleanly, then act as before. Returns ``uninstall()``.

    Call it from the main thread, before or after ``rclpy.init``. The handler closes the file
    (deferred to the end of the current ``write`` when the signal interrupts one), then chains to
    what was installed before: rclpy's own handlers still run (they are re-installed on top, so
    they shut the context down and wake the executor, then call this one), SIGINT still raises
    KeyboardInterrupt, and a SIGTERM whose previous disposition was the default exits with
    ``SystemExit(128 + 15)`` through the ``finally`` blocks. Writes after that are dropped and
    counted in ``recorder.dropped_after_close``.
    """
    rclpy_options = None
    if 'rclpy' in sys.modules:
        from rclpy.signals import (SignalHandlerOptions, get_current_signal_handlers_options,
                                   uninstall_signal_handlers)
        rclpy_options = get_current_signal_handlers_options()
        if rclpy_options == SignalHandlerOptions.NO:
            rclpy_options = None
        else:
            uninstall_signal_handlers()
    previous = {}

    def make_chain(signum):
        before = signal.getsignal(signum)

        def chain(number, frame):
            if callable(before):
                before(number, frame)
            elif number == signal.SIGINT:
                raise KeyboardInterrupt
            elif before == signal.SIG_DFL:
                raise SystemExit(128 + number)
        return before, chain

    def handler(signum, frame):
        chain = chains[signum]
        if recorder._writing_thread == threading.get_ident():
            recorder._pending_signal = (signum, frame, chain)    # finish the write first
            return
        recorder.closed_by_signal = True
        recorder.close()
        chain(signum, frame)

    chains = {}
    for signum in signals:
        previous[signum], chains[signum] = make_chain(signum)
        signal.signal(signum, handler)
    if rclpy_options is not None:
        from rclpy.signals import install_signal_handlers
        install_signal_handlers(rclpy_options)

    def uninstall():
        if rclpy_options is not None:
            from rclpy.signals import install_signal_handlers, uninstall_signal_handlers
            uninstall_signal_handlers()
        for signum, before in previous.items():
            signal.signal(signum, before if before is not None else signal.SIG_DFL)
        if rclpy_options is not None:
            install_signal_handlers(rclpy_options)
    return uninstall


# ----------------------------------------------------------------------------------- reading

def _complete_length(stream):
    """Bytes of the file made of whole records (all of it when the footer is there)."""
    stream.seek(0, io.SEEK_END)
    size = stream.tell()
    position = _MAGIC_SIZE
    stream.seek(position)
    while position + _RECORD_HEADER.size <= size:
        opcode, length = _RECORD_HEADER.unpack(stream.read(_RECORD_HEADER.size))
        end = position + _RECORD_HEADER.size + length
        if end > size:
            break
        if opcode == Opcode.FOOTER:
            return size, True
        position = end
        stream.seek(position)
    return position, False


class _Prefix(io.RawIOBase):
    """The first ``limit`` bytes of a file, as a stream."""

    def __init__(self, stream, limit):
        self._stream, self._left = stream, limit
        stream.seek(0)

    def readable(self):
        return True

    def readinto(self, buffer):
        count = min(len(buffer), self._left)
        data = self._stream.read(count)
        buffer[:len(data)] = data
        self._left -= len(data)
        return len(data)


def iter_records(path, emit_chunks=False):
    """Yield ``(record, complete)`` for every whole record of an MCAP file, even a truncated one.

    ``complete`` is False when the file has no footer (cut short); reading stops at the last
    record that is entirely in the file. ``emit_chunks`` skips decompressing chunks.
    """
    with open(path, 'rb') as stream:
        limit, complete = _complete_length(stream)
        reader = StreamReader(io.BufferedReader(_Prefix(stream, limit)), validate_crcs=True,
                              emit_chunks=emit_chunks)
        try:
            for record in reader.records:
                yield record, complete
        except EndOfFile:
            return


def iter_decoded(path, topics=None, metadata=None):
    """Yield ``(topic, schema_name, log_time_ns, decoded_message)`` in file order.

    ``topics`` filters by name (relative names resolve under ``/``); metadata records met on the
    way are put into the ``metadata`` dict when one is given. Decoding uses mcap_ros2.
    """
    wanted = None if topics is None else {resolve_topic_name(t) for t in topics}
    factory = DecoderFactory()
    schemas, channels, decoders = {}, {}, {}
    for record, _ in iter_records(path):
        if isinstance(record, Message):
            channel = channels[record.channel_id]
            if wanted is not None and channel.topic not in wanted:
                continue
            decoder = decoders.get(channel.id)
            if decoder is None:
                decoder = factory.decoder_for(channel.message_encoding, schemas.get(channel.schema_id))
                if decoder is None:
                    raise McapError(f'{path}: cannot decode {channel.topic} ({channel.message_encoding})')
                decoders[channel.id] = decoder
            yield channel.topic, schemas[channel.schema_id].name, record.log_time, decoder(record.data)
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Metadata) and metadata is not None:
            metadata[record.name] = dict(record.metadata)


class RunData(dict):
    """``{topic: arrays}`` keyed by fully qualified names; relative names look up under ``/``.

    ``complete`` is False for a file cut short (no summary); ``metadata`` holds its records.
    """

    complete = True
    metadata = None

    def __missing__(self, key):
        if isinstance(key, str) and not key.startswith('/') and '/' + key in self:
            return self['/' + key]
        raise KeyError(key)


def _ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _padded(rows):
    width = max((len(row) for row in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, :len(row)] = row
    return out


def _arrays(schema_name, log_times, messages):
    data = {'msg_type': schema_name, 'count': len(messages), 'log_time_ns': np.asarray(log_times, dtype=np.int64)}
    if schema_name == 'rosgraph_msgs/msg/Clock':
        data['t_ns'] = np.array([_ns(m.clock) for m in messages], dtype=np.int64)
        return data
    first = messages[0] if messages else None
    if first is not None and hasattr(first, 'header'):
        data['t_ns'] = np.array([_ns(m.header.stamp) for m in messages], dtype=np.int64)
        data['frame_id'] = first.header.frame_id
    else:
        data['t_ns'] = data['log_time_ns'].copy()
    if schema_name == 'sensor_msgs/msg/JointState':
        data['names'] = list(first.name) if first is not None else []
        for field_name in ('position', 'velocity', 'effort'):
            data[field_name] = _padded([getattr(m, field_name) for m in messages])
    elif schema_name == 'geometry_msgs/msg/WrenchStamped':
        data['force'] = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in messages]).reshape(-1, 3)
        data['torque'] = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in messages]).reshape(-1, 3)
        data['z'] = data['force'][:, 2].copy()
    elif schema_name == 'geometry_msgs/msg/AccelStamped':
        data['linear'] = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z] for m in messages]).reshape(-1, 3)
        data['angular'] = np.array([[m.accel.angular.x, m.accel.angular.y, m.accel.angular.z] for m in messages]).reshape(-1, 3)
        data['z'] = data['linear'][:, 2].copy()
    elif schema_name == 'geometry_msgs/msg/PointStamped':
        data['point'] = np.array([[m.point.x, m.point.y, m.point.z] for m in messages]).reshape(-1, 3)
        data['x'], data['y'], data['z'] = (data['point'][:, i].copy() for i in range(3))
    elif schema_name == 'std_msgs/msg/Float64MultiArray':
        data['data'] = _padded([m.data for m in messages])
        data['labels'] = [[d.label for d in m.layout.dim] for m in messages]
        try:
            gains = [gain_from_msg(m) for m in messages]
        except MalformedMessage:
            gains = None
        if gains:
            data['K'] = _padded([K for K, _ in gains])
            data['gamma'] = np.array([gamma for _, gamma in gains])
    else:
        data['messages'] = messages
        if schema_name == 'diagnostic_msgs/msg/DiagnosticArray':
            data['counts'] = [counts_from_diagnostic_array(m) for m in messages]
    return data


def read_run(path, topics=None):
    """Read a run file into :class:`RunData` ``{topic: {'t_ns', 'log_time_ns', ...per type}}``.

    Per type: JointState ``names, position, velocity, effort`` (messages x joints, NaN-padded);
    WrenchStamped ``force, torque`` (x3) and ``z``; AccelStamped ``linear, angular, z``;
    PointStamped ``point, x, y, z``; Clock ``t_ns``; Float64MultiArray ``data, labels`` and, for
    the gain layout, ``K, gamma``; DiagnosticArray ``messages, counts``; anything else
    ``messages``. ``t_ns`` is the header stamp (the clock value for /clock, else log time).
    Reads files cut short by a kill up to their last complete chunk (``run.complete`` False).
    """
    collected, metadata = {}, {}
    for topic, schema_name, log_time, message in iter_decoded(path, topics, metadata):
        entry = collected.setdefault(topic, (schema_name, [], []))
        entry[1].append(log_time)
        entry[2].append(message)
    run = RunData({topic: _arrays(schema_name, times, messages)
                   for topic, (schema_name, times, messages) in collected.items()})
    with open(path, 'rb') as stream:
        run.complete = _complete_length(stream)[1]
    run.metadata = metadata
    return run


def read_metadata(path):
    """``{record name: {key: value}}`` of a run file (truncated files too; chunks are not decompressed)."""
    return {record.name: dict(record.metadata)
            for record, _ in iter_records(path, emit_chunks=True) if isinstance(record, Metadata)}


def read_parameters(path):
    """The parameter set stored by :meth:`RunRecorder.add_parameters`, checked against its digest."""
    record = read_metadata(path).get(PARAMETERS_METADATA_NAME)
    if record is None:
        raise KeyError(f'{path}: no {PARAMETERS_METADATA_NAME} metadata record')
    params = json.loads(record['json'])
    if parameter_digest(params) != record['digest']:
        raise ValueError(f'{path}: the stored parameters do not match their digest')
    return params
