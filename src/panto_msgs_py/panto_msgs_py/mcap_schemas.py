"""MCAP schemas, type hashes and exact-size CDR for the panto message types, without ROS running.

* :func:`message_definition` assembles rosbag2's full-text ``ros2msg`` schema from the installed
  ``.msg`` files (``<prefix>/share/<pkg>/msg/<Type>.msg``), as rosbag2's
  ``LocalMessageDefinitionSource::get_full_text`` does: the type's own text, then each dependency,
  depth first in sorted order and once only, after a line of 80 ``=`` and ``MSG: pkg/Type``.
* :func:`type_hash` reads the ``RIHS01_...`` hash from the type description file
  ``<prefix>/share/<pkg>/msg/<Type>.json`` that rosidl generates next to the ``.msg``; it is the
  hash rclpy reports in ``get_publishers_info_by_topic(...)[i].topic_type_hash`` and rosbags
  computes with ``typestore.hash_rihs01`` (both checked in the tests).
* The ``encode_*`` functions write little-endian CDR (XCDR1, encapsulation ``00 01 00 00``) of
  exact size, byte-identical to mcap_ros2's encoder and to what a ``raw=True`` subscription
  receives, at a few microseconds per message. Never log ``rclpy.serialization.serialize_message``
  output: it pads variable-size messages and rosbags rejects them (ros2-tooling.md, section 3).
"""
import functools
import json
import os
import struct
import sys

import numpy as np

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})

CDR_LE_HEADER = b'\x00\x01\x00\x00'


def share_directories():
    """Where installed interface packages live: the venv's share/ first, then AMENT_PREFIX_PATH."""
    directories = [os.path.join(sys.prefix, 'share')]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            directories.append(os.path.join(prefix, 'share'))
    return directories


def _split_type(msg_type):
    parts = msg_type.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'message type {msg_type!r} is not of the form pkg/msg/Type')


def _interface_file(msg_type, suffix):
    package, name = _split_type(msg_type)
    for share in share_directories():
        path = os.path.join(share, package, 'msg', name + suffix)
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f'no {name}{suffix} for {msg_type} under {", ".join(share_directories())}')


def _dependencies(package, text):
    """Complex field types of a .msg text as ``pkg/Type``, in sorted order."""
    found = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0]
        base = field_type.split('[', 1)[0].split('<=', 1)[0]
        if base in _PRIMITIVES:
            continue
        found.add(base if '/' in base else f'{package}/{base}')
    return sorted(found)


@functools.lru_cache(maxsize=None)
def message_definition(msg_type):
    """rosbag2's full-text ``ros2msg`` schema for ``pkg/msg/Type`` (comments kept)."""
    seen = set()

    def expand(dep_type):
        package, _ = _split_type(dep_type)
        with open(_interface_file(dep_type, '.msg'), encoding='utf-8') as stream:
            text = stream.read()
        out = text
        for dependency in _dependencies(package, text):
            if dependency not in seen:
                seen.add(dependency)
                out += '\n' + '=' * 80 + '\nMSG: ' + dependency + '\n' + expand(dependency)
        return out

    return expand(msg_type)


@functools.lru_cache(maxsize=None)
def type_hash(msg_type):
    """The ``RIHS01_<sha256>`` type hash of ``pkg/msg/Type`` from its installed .json description."""
    package, name = _split_type(msg_type)
    full_name = f'{package}/msg/{name}'
    with open(_interface_file(msg_type, '.json'), encoding='utf-8') as stream:
        description = json.load(stream)
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return entry['hash_string']
    raise KeyError(f'{full_name}: no type hash in its type description file')


# ------------------------------------------------------------------------ exact-size CDR writers

_STAMP = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')
_NS_PER_S = 1_000_000_000


def _pad(offset, alignment):
    # CDR aligns relative to the byte after the 4-byte encapsulation header.
    return b'\x00' * (-offset % alignment)


def _string_bytes(text, offset):
    """(bytes, new offset) of a CDR string at ``offset``: uint32 length incl. NUL, data, NUL."""
    data = text.encode('utf-8') + b'\x00'
    pad = _pad(offset, 4)
    return pad + _UINT32.pack(len(data)) + data, offset + len(pad) + 4 + len(data)


def _stamp_bytes(t_ns):
    sec, nanosec = divmod(t_ns, _NS_PER_S)
    return _STAMP.pack(sec, nanosec)


@functools.lru_cache(maxsize=256)
def _header_tail(frame_id):
    """Bytes after the stamp up to the end of Header (the frame_id string) and the offset reached."""
    return _string_bytes(frame_id, 8)


@functools.lru_cache(maxsize=256)
def _joint_state_prefix(frame_id, names):
    # Everything after the stamp that only depends on frame_id and the names: cached per topic.
    out, offset = _header_tail(frame_id)
    pad = _pad(offset, 4)
    out += pad + _UINT32.pack(len(names))
    offset += len(pad) + 4
    for name in names:
        data, offset = _string_bytes(name, offset)
        out += data
    return out, offset


def _float64_sequence(values, offset):
    values = np.ascontiguousarray(values, dtype='<f8').reshape(-1)
    pad = _pad(offset, 4)
    out = pad + _UINT32.pack(values.size)
    offset += len(pad) + 4
    if values.size:
        pad = _pad(offset, 8)
        out += pad + values.tobytes()
        offset += len(pad) + 8 * values.size
    return out, offset


def encode_joint_state(t_ns, names, position, velocity=(), effort=(), frame_id=''):
    """CDR of ``sensor_msgs/JointState`` (``velocity``/``effort`` empty or None: not sent)."""
    prefix, offset = _joint_state_prefix(frame_id, tuple(names))
    parts = [CDR_LE_HEADER, _stamp_bytes(t_ns), prefix]
    for values in (position, velocity, effort):
        data, offset = _float64_sequence(values if values is not None else (), offset)
        parts.append(data)
    return b''.join(parts)


def _vectors_stamped(t_ns, frame_id, values):
    tail, offset = _header_tail(frame_id)
    return b''.join((CDR_LE_HEADER, _stamp_bytes(t_ns), tail, _pad(offset, 8),
                     struct.pack(f'<{len(values)}d', *values)))


def encode_wrench_stamped(t_ns, frame_id, force, torque=(0.0, 0.0, 0.0)):
    """CDR of ``geometry_msgs/WrenchStamped`` (force and torque as 3-vectors)."""
    return _vectors_stamped(t_ns, frame_id, (*force, *torque))


def encode_accel_stamped(t_ns, frame_id, linear, angular=(0.0, 0.0, 0.0)):
    """CDR of ``geometry_msgs/AccelStamped``."""
    return _vectors_stamped(t_ns, frame_id, (*linear, *angular))


def encode_point_stamped(t_ns, frame_id, point):
    """CDR of ``geometry_msgs/PointStamped``."""
    return _vectors_stamped(t_ns, frame_id, tuple(point))


def encode_clock(t_ns):
    """CDR of ``rosgraph_msgs/Clock``."""
    return CDR_LE_HEADER + _stamp_bytes(t_ns)


def encode_float64_multi_array(dims, data, data_offset=0):
    """CDR of ``std_msgs/Float64MultiArray``; ``dims`` is a sequence of (label, size, stride)."""
    out = [_UINT32.pack(len(dims))]
    offset = 4
    for label, size, stride in dims:
        text, offset = _string_bytes(label, offset)
        pad = _pad(offset, 4)
        out.append(text + pad + struct.pack('<II', size, stride))
        offset += len(pad) + 8
    pad = _pad(offset, 4)
    out.append(pad + _UINT32.pack(data_offset))
    offset += len(pad) + 4
    sequence, offset = _float64_sequence(data, offset)
    out.append(sequence)
    return CDR_LE_HEADER + b''.join(out)


def leading_stamp_ns(data):
    """Sim time of a CDR payload whose first field is a Header or a Time (every panto type but the gain).

    For a live recorder with ``raw=True`` subscriptions: the log time without deserializing.
    """
    if len(data) < 12:
        raise ValueError(f'CDR payload of {len(data)} bytes has no stamp')
    big_endian = data[1] == 0x00
    sec, nanosec = struct.unpack_from('>iI' if big_endian else '<iI', data, 4)
    return sec * _NS_PER_S + nanosec


def message_to_dict(message):
    """A generated ROS message object as the plain dict mcap_ros2's encoder takes.

    mcap_ros2 reads attributes too, but it cannot encode a ``byte`` field (rclpy holds it as a
    1-byte ``bytes``, e.g. ``DiagnosticStatus.level``), so objects go through this first.
    """
    out = {}
    for field_name in message.get_fields_and_field_types():
        value = getattr(message, field_name)
        if hasattr(value, 'get_fields_and_field_types'):
            value = message_to_dict(value)
        elif isinstance(value, bytes):
            value = value[0] if len(value) == 1 else value
        elif isinstance(value, (list, tuple)):
            if value and hasattr(value[0], 'get_fields_and_field_types'):
                value = [message_to_dict(item) for item in value]
            elif value and isinstance(value[0], bytes):
                value = b''.join(value)
            else:
                value = list(value)
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        out[field_name] = value
    return out
