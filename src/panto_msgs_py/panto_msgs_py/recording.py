"""MCAP run files, the reading half: records, decoded messages, arrays per topic, replay groups.

Reads files cut short by a kill (no summary) up to their last complete record. Decoding uses
mcap_ros2's public decoder; :func:`step_groups` hands the replay node the raw CDR per sim step.

Hostile files: an empty file or one that is no MCAP raises :class:`RecordingError` (one line:
the file and what is wrong). A chunk that does not decompress or fails its CRC (one flipped bit)
is skipped, not fatal: the readers go on with the next chunk and list it in ``skipped``
(:class:`SkippedChunk`: file, byte offset, length, reason), ``RunData.skipped`` for
:func:`read_run`, so the caller can say which part of which file is missing.
"""
import dataclasses
import io
import json
import struct

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from panto_msgs_py import topics
from panto_msgs_py.convert import MalformedMessage, counts_from_diagnostic_array, gain_from_msg
from panto_msgs_py.run_metadata import PARAMETERS_METADATA_NAME, parameter_digest
from panto_msgs_py.stamps import ns_from_stamp
from panto_msgs_py.topics import resolve_topic_name

_MAGIC_SIZE = 8
_MCAP_MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEADER = struct.Struct('<BQ')


class RecordingError(ValueError):
    """A file that is no readable run: ``str`` is one line naming the file and what is wrong."""

    def __init__(self, path, reason):
        super().__init__(f'{path}: {reason}')
        self.path, self.reason = str(path), reason


@dataclasses.dataclass(frozen=True)
class SkippedChunk:
    """A record the reader could not use and skipped: where it is in which file, and why."""

    path: str
    offset: int            # byte offset of the record's opcode in the file
    length: int            # bytes of the record, header included
    reason: str

    def __str__(self):
        return f'{self.path}: skipped {self.length} bytes at byte offset {self.offset} ({self.reason})'


def _check_magic(path, stream):
    """Refuse an empty file and one that does not start with the MCAP magic (a text file, a .npz)."""
    stream.seek(0)
    head = stream.read(_MAGIC_SIZE)
    if not head:
        raise RecordingError(path, 'empty file (0 bytes): not an MCAP recording')
    if head != _MCAP_MAGIC:
        raise RecordingError(path, 'not an MCAP file (it does not start with the MCAP magic bytes)')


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


def _record_at(opcode, length, body):
    """The one record ``opcode, length, body`` parsed by mcap's own reader (chunks not broken up)."""
    data = io.BytesIO(_RECORD_HEADER.pack(opcode, length) + body)
    return next(iter(StreamReader(data, skip_magic=True, emit_chunks=True).records), None)


def iter_records(path, emit_chunks=False, skipped=None):
    """Yield ``(record, complete)`` for every whole record of an MCAP file, even a truncated one.

    ``complete`` is False when the file has no footer (cut short); reading stops at the last
    record that is entirely in the file. ``emit_chunks`` skips decompressing chunks. A chunk
    (or other record) that cannot be read, e.g. one flipped bit in its compressed data or a
    CRC mismatch, is skipped and appended to ``skipped`` as a :class:`SkippedChunk` (when a
    list is given). Raises :class:`RecordingError` for an empty or non-MCAP file.
    """
    with open(path, 'rb') as stream:
        _check_magic(path, stream)
        limit, complete = _complete_length(stream)
        position = _MAGIC_SIZE
        while position + _RECORD_HEADER.size <= limit:
            stream.seek(position)
            opcode, length = _RECORD_HEADER.unpack(stream.read(_RECORD_HEADER.size))
            body = stream.read(length)
            offset, position = position, position + _RECORD_HEADER.size + length
            try:
                record = _record_at(opcode, length, body)
                inner = [record] if emit_chunks or not isinstance(record, Chunk) else \
                    breakup_chunk(record, validate_crc=True)
            except Exception as error:     # noqa: BLE001 (zstd, lz4, CRC, struct: any corruption skips the record)
                if skipped is not None:
                    skipped.append(SkippedChunk(str(path), offset, _RECORD_HEADER.size + length,
                                                f'{type(error).__name__}: {" ".join(str(error).split())}'))
                continue
            for item in inner:
                if item is not None:
                    yield item, complete
            if opcode == Opcode.FOOTER:
                return


_FOOTER = struct.Struct('<BQQQI')      # opcode, length, summary_start, summary_offset_start, summary_crc


def summary_definitions(path):
    """``(schemas, channels)`` by id from the summary section of a complete file, else empty dicts.

    The summary repeats every Schema and Channel record (MCAP spec, Summary Section), so messages
    after a corrupt chunk that held their channel's definition can still be read.
    """
    schemas, channels = {}, {}
    with open(path, 'rb') as stream:
        size = stream.seek(0, io.SEEK_END)
        if size < _MAGIC_SIZE + _FOOTER.size + _MAGIC_SIZE:
            return schemas, channels
        stream.seek(size - _MAGIC_SIZE - _FOOTER.size)
        opcode, length, summary_start, _, _ = _FOOTER.unpack(stream.read(_FOOTER.size))
        if opcode != Opcode.FOOTER or not _MAGIC_SIZE <= summary_start < size - _MAGIC_SIZE - _FOOTER.size:
            return schemas, channels
        position, end = summary_start, size - _MAGIC_SIZE - _FOOTER.size
        while position + _RECORD_HEADER.size <= end:
            stream.seek(position)
            opcode, length = _RECORD_HEADER.unpack(stream.read(_RECORD_HEADER.size))
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                try:
                    record = _record_at(opcode, length, stream.read(length))
                except Exception:          # noqa: BLE001 (a corrupt summary: the chunks' own records remain)
                    record = None
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
            position += _RECORD_HEADER.size + length
    return schemas, channels


def iter_decoded(path, topics=None, metadata=None, skipped=None, foreign=None):
    """Yield ``(topic, schema_name, log_time_ns, decoded_message)`` in file order.

    ``topics`` filters by name (relative names resolve under ``/``); metadata records met on the
    way are put into the ``metadata`` dict when one is given. Decoding uses mcap_ros2. Corrupt
    chunks are skipped into ``skipped`` (:func:`iter_records`), and so are the messages of a
    channel whose definition was in one. A channel that is not ROS 2 (``json``, ``protobuf``, ...:
    another tool's data in the same file) is not decoded; its ``topic (encoding)`` is added to the
    ``foreign`` set when one is given.
    """
    wanted = None if topics is None else {resolve_topic_name(t) for t in topics}
    factory = DecoderFactory()
    (schemas, channels), decoders = summary_definitions(path), {}
    for record, _ in iter_records(path, skipped=skipped):
        if isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None or channel.schema_id not in schemas:
                continue                   # its channel record was in a skipped chunk
            if wanted is not None and channel.topic not in wanted:
                continue
            decoder = decoders.get(channel.id)
            if decoder is None:
                decoder = factory.decoder_for(channel.message_encoding, schemas.get(channel.schema_id))
                if decoder is None:
                    if foreign is None:
                        raise McapError(f'{path}: cannot decode {channel.topic} ({channel.message_encoding})')
                    foreign.add(f'{channel.topic} ({channel.message_encoding})')
                    continue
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

    ``complete`` is False for a file cut short (no summary); ``metadata`` holds its records;
    ``skipped`` lists the :class:`SkippedChunk` records that could not be read (corrupt chunks:
    file, byte offset, length, reason), empty for a sound file.
    """

    complete = True
    metadata = None
    skipped = ()
    foreign = ()         # 'topic (encoding)' of the channels that are not ROS 2 (not read)

    def __missing__(self, key):
        if isinstance(key, str) and not key.startswith('/') and '/' + key in self:
            return self['/' + key]
        raise KeyError(key)


def _padded(rows):
    width = max((len(row) for row in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, :len(row)] = row
    return out


def _arrays(schema_name, log_times, messages):
    data = {'msg_type': schema_name, 'count': len(messages), 'log_time_ns': np.asarray(log_times, dtype=np.int64)}
    if schema_name == 'rosgraph_msgs/msg/Clock':
        data['t_ns'] = np.array([ns_from_stamp(m.clock) for m in messages], dtype=np.int64)
        return data
    first = messages[0] if messages else None
    if first is not None and hasattr(first, 'header'):
        data['t_ns'] = np.array([ns_from_stamp(m.header.stamp) for m in messages], dtype=np.int64)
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
    Reads files cut short by a kill up to their last complete chunk (``run.complete`` False),
    a file with corrupt chunks without them (``run.skipped``), and one with another tool's
    non-ROS channels without those (``run.foreign`` names them). Raises :class:`RecordingError`
    for an empty or non-MCAP file.
    """
    collected, metadata, skipped, foreign = {}, {}, [], set()
    for topic, schema_name, log_time, message in iter_decoded(path, topics, metadata, skipped, foreign):
        entry = collected.setdefault(topic, (schema_name, [], []))
        entry[1].append(log_time)
        entry[2].append(message)
    run = RunData({topic: _arrays(schema_name, times, messages)
                   for topic, (schema_name, times, messages) in collected.items()})
    with open(path, 'rb') as stream:
        run.complete = _complete_length(stream)[1]
    run.metadata = metadata
    run.skipped = skipped
    run.foreign = sorted(foreign)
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


def step_groups(path, wanted=None, skipped=None):
    """``(one_shot, groups)`` of a run file: raw messages ``(topic, cdr)`` grouped by log time (= t_k).

    ``one_shot``: messages of TRANSIENT_LOCAL topics (the gain), to publish once at start;
    ``groups``: ``[(t_ns, [(topic, cdr), ...]), ...]`` sorted by t_ns, file order within a group.
    ``wanted``: relative or absolute contract topic names to keep (None = all). The recorded
    ``/clock`` and topics outside the contract are left out. Corrupt chunks are skipped into
    ``skipped``. Raises :class:`RecordingError` for a file that holds nothing to replay (empty,
    no MCAP, cut short before its first chunk, no panto topic, no message on the wanted ones),
    McapError or OSError for one that cannot be read.
    """
    keep = None if wanted is None else {resolve_topic_name(t) for t in wanted}
    (_, channels), one_shot, by_time = summary_definitions(path), [], {}
    for record, _ in iter_records(path, skipped=skipped):
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                continue                   # its channel record was in a skipped chunk
            name = channel.topic
            if name == topics.CLOCK or (keep is not None and name not in keep):
                continue
            spec = topics.TOPICS.get(name) or topics.TOPICS.get(name.lstrip('/'))
            if spec is None:
                continue
            if spec.qos.durability == 'transient_local':
                one_shot.append((spec.name, bytes(record.data)))
            else:
                by_time.setdefault(record.log_time, []).append((spec.name, bytes(record.data)))
    if not by_time:
        raise RecordingError(path, _why_nothing_to_replay(path, channels, keep))
    return one_shot, sorted(by_time.items())


def _why_nothing_to_replay(path, channels, keep):
    contract = [c.topic for c in channels.values()
                if c.topic != topics.CLOCK and (c.topic in topics.TOPICS or c.topic.lstrip('/') in topics.TOPICS)]
    if not channels:
        with open(path, 'rb') as stream:
            size = stream.seek(0, io.SEEK_END)
        return f'no channel in its {size} bytes: cut short before its first chunk, or empty'
    if not contract:
        foreign = ', '.join(sorted(f'{c.topic} ({c.message_encoding})' for c in channels.values()))
        return f'no panto topic: not a panto run (its channels: {foreign})'
    if keep is not None:
        return f'no message on the topics asked for ({", ".join(sorted(keep))})'
    return 'no message on its panto topics'
