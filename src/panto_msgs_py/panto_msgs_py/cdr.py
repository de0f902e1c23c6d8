"""The one CDR layout engine of panto: the contract's messages as bytes, without message objects.

Little-endian CDR (XCDR1, encapsulation ``00 01 00 00``) of exact size, byte-identical to
mcap_ros2's encoder and to what a ``raw=True`` subscription receives. CDR aligns every primitive
to its size relative to the byte after the 4-byte encapsulation header; padding is written as 0.
Never log ``rclpy.serialization.serialize_message`` output: it pads variable-size messages and
rosbags rejects them (ros2-tooling.md, section 3).

A :class:`Layout` lays out one message shape (frame id, joint names, sequence lengths) once:
the fixed bytes (lengths, strings) and where the stamp and the float64 blocks go. From it:

* the ``encode_*`` functions (any shape, layouts cached per shape) for the MCAP writer;
* the codecs (:class:`JointStateCodec`, :class:`WrenchZCodec`, :class:`ClockCodec`), which know
  the one layout their loop topic carries. At 1 kHz the lock-step loop is bound by what each hop
  costs (bench/graph.py): a typed rclpy subscription turns every sample into Python objects and a
  typed publish converts them back; with ``raw=True`` and a codec a node reads the stamp and the
  doubles straight from the bytes (measured: about 40 us less CPU per received message, about
  10 us less per publish, on this 2-core VM). :meth:`decode` checks every byte that is not padding
  (lengths, names, frame id; padding may hold anything, as rclpy's own serialiser leaves it) and
  that every value is finite; anything else (another layout, big-endian, malformed, non-finite)
  returns None and the node falls back to ``deserialize_message`` and its typed checks, which give
  the reason. Values pass as the same IEEE doubles, bit for bit.
"""
import functools
import math
import struct

import numpy as np

from panto_msgs_py.stamps import ns_from_sec_nanosec, sec_nanosec_from_ns

CDR_LE = b'\x00\x01'                    # encapsulation: CDR, little endian
CDR_LE_HEADER = CDR_LE + b'\x00\x00'    # ... then two option bytes
_STAMP = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')
_STAMP_OFFSET = 4                       # every stamped panto type starts with Header (or is a Time)


class Layout:
    """Fixed regions of a CDR payload; offsets count from the start of the payload (encapsulation included)."""

    def __init__(self):
        self.offset = 4            # CDR aligns relative to the byte after the encapsulation header
        self.regions = []          # (offset, bytes) that must match
        self.doubles = []          # (offset, count) of the value blocks, in order

    def align(self, alignment):
        self.offset += -(self.offset - 4) % alignment

    def fixed(self, data):
        self.regions.append((self.offset, data))
        self.offset += len(data)

    def stamp(self):
        """builtin_interfaces/Time: int32 sec, uint32 nanosec (filled per message at offset 4)."""
        self.align(4)
        self.offset += 8

    def header(self, frame_id):
        """std_msgs/Header: stamp, frame_id."""
        self.stamp()
        self.string(frame_id)

    def uint32(self, value):
        self.align(4)
        self.fixed(_UINT32.pack(value))

    def string(self, text):
        """CDR string: uint32 length including the NUL, the UTF-8 bytes, NUL."""
        data = text.encode('utf-8') + b'\x00'
        self.uint32(len(data))
        self.fixed(data)

    def float64s(self, count, sequence=True):
        """``count`` doubles: a sequence<float64> (length first) or, ``sequence=False``, fixed fields."""
        if sequence:
            self.uint32(count)
        if count:
            self.align(8)
            self.doubles.append((self.offset, count))
            self.offset += 8 * count

    def template(self):
        """The payload with zero padding, zero stamp and zero values."""
        out = bytearray(self.offset)
        out[0:4] = CDR_LE_HEADER
        for offset, data in self.regions:
            out[offset:offset + len(data)] = data
        return out


def _stamp_into(buffer, t_ns):
    _STAMP.pack_into(buffer, _STAMP_OFFSET, *sec_nanosec_from_ns(t_ns))


def stamp_ns(data):
    """Stamp of a little-endian payload that starts with a Header or a Time."""
    return ns_from_sec_nanosec(*_STAMP.unpack_from(data, _STAMP_OFFSET))


def leading_stamp_ns(data):
    """Sim time of a CDR payload whose first field is a Header or a Time (every panto type but the gain).

    For a live recorder with ``raw=True`` subscriptions: the log time without deserializing.
    """
    if len(data) < 12:
        raise ValueError(f'CDR payload of {len(data)} bytes has no stamp')
    big_endian = data[1] == 0x00
    return ns_from_sec_nanosec(*struct.unpack_from('>iI' if big_endian else '<iI', data, _STAMP_OFFSET))


class _Encoder:
    """A laid-out message: copies the template, writes the stamp and the float64 blocks."""

    def __init__(self, layout, stamped=True):
        self.size = layout.offset
        self._regions = layout.regions
        self._doubles = layout.doubles
        self._template = layout.template()
        self._stamped = stamped
        # one struct per value block: packing a flat sequence is ~5x faster than numpy for the
        # handful of doubles of a loop message (the same IEEE bytes)
        self._packers = [(offset, count, struct.Struct(f'<{count}d').pack_into) for offset, count in layout.doubles]

    def encode_blocks(self, t_ns, blocks):
        out = bytearray(self._template)
        if self._stamped:
            _stamp_into(out, t_ns)
        for (offset, count, pack_into), values in zip(self._packers, blocks):
            try:
                pack_into(out, offset, *values)
            except (struct.error, TypeError):       # not a flat sequence of count numbers: numpy says why
                block = np.ascontiguousarray(values, dtype='<f8').reshape(-1)
                if block.size != count:
                    raise ValueError(f'{block.size} values for {count} names') from None
                out[offset:offset + 8 * count] = block.tobytes()
        return bytes(out)

    def _matches(self, data):
        if len(data) < self.size or data[0:2] != CDR_LE:
            return False
        for offset, expected in self._regions:
            if data[offset:offset + len(expected)] != expected:
                return False
        return True

    stamp_ns = staticmethod(stamp_ns)


# ------------------------------------------------------------------------------------ layouts

@functools.lru_cache(maxsize=256)
def _joint_state(frame_id, names, position_count, velocity_count, effort_count):
    layout = Layout()
    layout.header(frame_id)
    layout.uint32(len(names))
    for name in names:
        layout.string(name)
    for count in (position_count, velocity_count, effort_count):
        layout.float64s(count)
    return _Encoder(layout)


@functools.lru_cache(maxsize=256)
def _vectors_stamped(frame_id, count):
    # WrenchStamped (force, torque), AccelStamped (linear, angular): 6 doubles; PointStamped: 3.
    layout = Layout()
    layout.header(frame_id)
    layout.float64s(count, sequence=False)
    return _Encoder(layout)


@functools.lru_cache(maxsize=64)
def _float64_multi_array(dims, count, data_offset):
    layout = Layout()
    layout.uint32(len(dims))
    for label, size, stride in dims:
        layout.string(label)
        layout.uint32(size)
        layout.uint32(stride)
    layout.uint32(data_offset)
    layout.float64s(count)
    return _Encoder(layout, stamped=False)


_CLOCK = Layout()
_CLOCK.stamp()
_CLOCK = _Encoder(_CLOCK)


def _doubles(values):
    return np.ascontiguousarray(() if values is None else values, dtype='<f8').reshape(-1)


# ----------------------------------------------------------------------------------- encoders

def encode_joint_state(t_ns, names, position, velocity=(), effort=(), frame_id=''):
    """CDR of ``sensor_msgs/JointState`` (``velocity``/``effort`` empty or None: not sent)."""
    blocks = [_doubles(values) for values in (position, velocity, effort)]
    encoder = _joint_state(frame_id, tuple(map(str, names)), *(block.size for block in blocks))
    return encoder.encode_blocks(t_ns, [block for block in blocks if block.size])   # empty: no value block


def encode_wrench_stamped(t_ns, frame_id, force, torque=(0.0, 0.0, 0.0)):
    """CDR of ``geometry_msgs/WrenchStamped`` (force and torque as 3-vectors)."""
    return _vectors_stamped(frame_id, 6).encode_blocks(t_ns, [(*force, *torque)])


def encode_accel_stamped(t_ns, frame_id, linear, angular=(0.0, 0.0, 0.0)):
    """CDR of ``geometry_msgs/AccelStamped``."""
    return _vectors_stamped(frame_id, 6).encode_blocks(t_ns, [(*linear, *angular)])


def encode_point_stamped(t_ns, frame_id, point):
    """CDR of ``geometry_msgs/PointStamped``."""
    return _vectors_stamped(frame_id, 3).encode_blocks(t_ns, [tuple(point)])


def encode_clock(t_ns):
    """CDR of ``rosgraph_msgs/Clock``."""
    return _CLOCK.encode_blocks(t_ns, ())


def encode_float64_multi_array(dims, data, data_offset=0):
    """CDR of ``std_msgs/Float64MultiArray``; ``dims`` is a sequence of (label, size, stride)."""
    data = _doubles(data)
    dims = tuple((str(label), int(size), int(stride)) for label, size, stride in dims)
    return _float64_multi_array(dims, data.size, int(data_offset)).encode_blocks(None, [data])


def encode_diagnostic_counts(t_ns, node_name, counts, message=''):
    """CDR of the ``diagnostic_msgs/DiagnosticArray`` every panto node reports its counts in: one status
    named ``node_name``, level OK when every count is 0, else WARN, the message (default ``ok`` /
    ``messages dropped``), hardware id ``panto``, the counts as sorted key/value strings. Built from bytes: a typed DiagnosticArray publish costs ~200 us per node and second,
    and the five nodes' heartbeats falling in one executor turn were two late steps every second
    in a paced run."""
    counts = {str(key): int(value) for key, value in counts.items()}
    level = 0 if not any(counts.values()) else 1            # DiagnosticStatus.OK / WARN
    out = bytearray(CDR_LE_HEADER)
    out += _STAMP.pack(*sec_nanosec_from_ns(t_ns))

    def string(text):
        out.extend(b'\x00' * (-(len(out) - 4) % 4))
        data = text.encode('utf-8') + b'\x00'
        out.extend(_UINT32.pack(len(data)))
        out.extend(data)

    def uint32(value):
        out.extend(b'\x00' * (-(len(out) - 4) % 4))
        out.extend(_UINT32.pack(value))

    string('')                                              # header.frame_id
    uint32(1)                                               # one status
    out.append(level)                                       # byte: no alignment
    string(node_name)
    string(message or ('ok' if level == 0 else 'messages dropped'))
    string('panto')
    uint32(len(counts))
    for key, value in sorted(counts.items()):
        string(key)
        string(str(value))
    return bytes(out)


# ------------------------------------------------------------------------------------- codecs

class JointStateCodec(_Encoder):
    """``sensor_msgs/JointState`` with these ``names``, frame id '', position (and velocity, and effort)."""

    def __init__(self, names, velocity=False, effort=False):
        self.count = len(names)
        self.velocity = velocity
        self.effort = effort
        encoder = _joint_state('', tuple(map(str, names)), self.count, self.count if velocity else 0,
                               self.count if effort else 0)
        self.__dict__.update(encoder.__dict__)
        self._unpack = struct.Struct(f'<{self.count}d').unpack_from

    def encode(self, t_ns, position, velocity=None, effort=None):
        """The payload stamped ``t_ns`` (position, and velocity / effort when the codec has them, as float64)."""
        blocks = [position] + ([velocity] if self.velocity else []) + ([effort] if self.effort else [])
        return self.encode_blocks(t_ns, blocks)

    def decode(self, data):
        """``(t_ns, position, velocity)`` (float64 arrays; velocity None without), with ``effort`` appended
        when the codec has it, or None (not this layout, or a value that is not finite: decode it
        typed for the reason)."""
        if not self._matches(data):
            return None
        values = []
        for offset, count in self._doubles:
            block = self._unpack(data, offset)
            if not all(map(math.isfinite, block)):
                return None
            values.append(np.array(block))
        if not self.velocity:
            values.insert(1, None)
        return (self.stamp_ns(data), *values)


class WrenchZCodec(_Encoder):
    """``geometry_msgs/WrenchStamped`` with this frame id; the value is force.z (the rest 0 when written)."""

    def __init__(self, frame_id):
        self.__dict__.update(_vectors_stamped(frame_id, 6).__dict__)
        self._z = self._doubles[0][0] + 16

    def encode(self, t_ns, value):
        out = bytearray(self._template)
        _stamp_into(out, t_ns)
        struct.pack_into('<d', out, self._z, float(value))
        return bytes(out)

    def decode(self, data):
        """``(t_ns, force.z)``, or None when the layout differs (decode it typed then). A non-finite
        force is returned as it is: the receivers have their own rule for it."""
        if not self._matches(data):
            return None
        return self.stamp_ns(data), struct.unpack_from('<d', data, self._z)[0]


class ClockCodec:
    """``rosgraph_msgs/Clock``: the stamp only."""

    size = _CLOCK.size

    @staticmethod
    def encode(t_ns):
        return encode_clock(t_ns)

    @staticmethod
    def decode(data):
        if len(data) < ClockCodec.size or data[0:2] != CDR_LE:
            return None
        return stamp_ns(data)
