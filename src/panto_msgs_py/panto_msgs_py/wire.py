"""The loop's messages as CDR bytes: written and read without building rclpy message objects.

At 1 kHz the lock-step loop is bound by what each hop costs (bench/graph.py). A typed rclpy
subscription turns every sample into Python objects (a JointState is a header, a stamp, a list of
three strings and three arrays) and a typed publish converts them back; with ``raw=True`` and these
codecs a node reads the stamp and the doubles straight from the bytes (measured: about 40 us less
CPU per received message, about 10 us less per publish, on this 2-core VM).

A codec knows the one layout its topic carries in the loop (joint names, frame id, which sequences
are filled), as the loop nodes write it: exact-size little-endian CDR (the same bytes as
:mod:`panto_msgs_py.mcap_schemas`' encoders). :meth:`decode` checks every byte that is not padding
(lengths, names, frame id; padding may hold anything, as rclpy's own serialiser leaves it) and that
every value is finite; anything else (another layout, big-endian, a malformed or non-finite
message) returns None and the node falls back to ``deserialize_message`` and its typed checks,
which give the reason. Values pass as the same IEEE doubles, bit for bit.
"""
import math
import struct

import numpy as np

CDR_LE = b'\x00\x01'           # encapsulation: CDR, little endian (then two option bytes)
_STAMP = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')
_NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -2 ** 31, 2 ** 31 - 1


class _Layout:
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

    def uint32(self, value):
        self.align(4)
        self.fixed(_UINT32.pack(value))

    def string(self, text):
        data = text.encode('utf-8') + b'\x00'
        self.uint32(len(data))
        self.fixed(data)

    def float64s(self, count, sequence=True):
        if sequence:
            self.uint32(count)
        if count:
            self.align(8)
            self.doubles.append((self.offset, count))
            self.offset += 8 * count

    def template(self):
        """The payload with zero padding, zero stamp and zero values."""
        out = bytearray(self.offset)
        out[0:4] = CDR_LE + b'\x00\x00'
        for offset, data in self.regions:
            out[offset:offset + len(data)] = data
        return out


def _stamp_into(buffer, t_ns):
    sec, nanosec = divmod(t_ns, _NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(f'time {t_ns} ns does not fit builtin_interfaces/Time (int32 seconds)')
    _STAMP.pack_into(buffer, 4, sec, nanosec)


class _Codec:
    def __init__(self, layout):
        self.size = layout.offset
        self._regions = layout.regions
        self._doubles = layout.doubles
        self._template = layout.template()

    def _matches(self, data):
        if len(data) < self.size or data[0:2] != CDR_LE:
            return False
        for offset, expected in self._regions:
            if data[offset:offset + len(expected)] != expected:
                return False
        return True

    @staticmethod
    def stamp_ns(data):
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return sec * _NS_PER_S + nanosec


class JointStateCodec(_Codec):
    """``sensor_msgs/JointState`` with these ``names``, frame id '', position (and velocity), no effort."""

    def __init__(self, names, velocity=False):
        layout = _Layout()
        layout.offset += 8                       # stamp
        layout.string('')                        # header.frame_id
        layout.uint32(len(names))
        for name in names:
            layout.string(str(name))
        self.count = len(names)
        self.velocity = velocity
        layout.float64s(self.count)
        layout.float64s(self.count if velocity else 0)
        layout.uint32(0)                         # effort: empty
        super().__init__(layout)
        self._unpack = struct.Struct(f'<{self.count}d').unpack_from

    def encode(self, t_ns, position, velocity=None):
        """The payload stamped ``t_ns`` (position, and velocity when the codec has it, as float64)."""
        out = bytearray(self._template)
        _stamp_into(out, t_ns)
        for (offset, count), values in zip(self._doubles, (position, velocity)):
            block = np.ascontiguousarray(values, dtype='<f8').reshape(-1)
            if block.size != count:
                raise ValueError(f'{block.size} values for {count} names')
            out[offset:offset + 8 * count] = block.tobytes()
        return bytes(out)

    def decode(self, data):
        """``(t_ns, position, velocity)`` (float64 arrays; velocity None without) or None (not this layout,
        or a value that is not finite: decode it typed for the reason)."""
        if not self._matches(data):
            return None
        values = []
        for offset, count in self._doubles:
            block = self._unpack(data, offset)
            if not all(map(math.isfinite, block)):
                return None
            values.append(np.array(block))
        if not self.velocity:
            values.append(None)
        return (self.stamp_ns(data), *values)


class WrenchZCodec(_Codec):
    """``geometry_msgs/WrenchStamped`` with this frame id; the value is force.z (the rest 0 when written)."""

    def __init__(self, frame_id):
        layout = _Layout()
        layout.offset += 8
        layout.string(frame_id)
        layout.float64s(6, sequence=False)      # force x y z, torque x y z
        super().__init__(layout)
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

    size = 12

    def encode(self, t_ns):
        out = bytearray(b'\x00\x01\x00\x00' + bytes(8))
        _stamp_into(out, t_ns)
        return bytes(out)

    @staticmethod
    def decode(data):
        if len(data) < 12 or data[0:2] != CDR_LE:
            return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return sec * _NS_PER_S + nanosec
