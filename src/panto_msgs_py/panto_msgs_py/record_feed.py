"""The record feed: a node's per-step messages for the recorder, batched into one message.

At 1 kHz a recorder that subscribes to every loop topic costs each producer one extra delivery per
message and wakes the recorder's process ten times per step; on a 2-core machine that is most of
what keeps the graph below real time (issue 11, bench/graph.py). With ``record_feed`` on, each
producer (plant, sensors, estimator, controller) still publishes its topics per step to whoever
subscribes to them (the loop, ``ros2 topic echo``, a bag recorder), and also appends the SAME CDR
bytes to its feed ``<producer>/record_feed``, published as one ``std_msgs/msg/UInt8MultiArray``
every ``FEED_MAX_RECORDS`` messages or ``FEED_PERIOD_S`` of wall time. The panto recorder then
subscribes to the feeds instead of the per-step topics and writes every message to its own channel
with its own stamp, so the MCAP file is the one it writes without the feed.

Wire layout of a batch (self-describing with the standard message alone): ``layout.dim[i]`` is
message i, ``label`` its topic (the contract's relative name), ``size`` its CDR length in bytes,
``stride`` 0; ``data`` is the messages' CDR payloads concatenated in publish order;
``layout.data_offset`` 0. The producer's order is kept, so a topic's messages stay in order.

Pure (no rclpy): panto_msgs_py.ros_record_feed publishes and subscribes.
"""
import dataclasses
import struct

from panto_msgs_py import qos as _qos
from panto_msgs_py import topics
from panto_msgs_py.param_schema import param_field

FEED_SUFFIX = 'record_feed'
FEED_PRODUCERS = ('plant', 'sensors', 'estimator', 'controller')
FEED_MSG_TYPE = 'std_msgs/msg/UInt8MultiArray'
# Reliable, KEEP_LAST 256: a producer never blocks on the recorder (KEEP_ALL would stall the loop
# for the writer's max_blocking_time at every flush once a killed recorder's reader fills the
# history); 256 batches (~10 MB) are ~12 s of a 1 kHz loop's feed, far more than a live recorder
# ever falls behind, and what a dead one lets go of is the oldest.
FEED_QOS = _qos.QosSpec(reliability='reliable', durability='volatile', history='keep_last', depth=256)
# 256 messages (~36 plant steps, ~25-40 kB) per batch: far below Fast DDS's 0.5 MB shared-memory
# segment, large enough that the batch's publish (~60 us) costs < 2 us per message.
FEED_MAX_RECORDS = 256
# 50 ms: what a SIGKILL of a producer can lose beyond the recorder's own flush period; the tail
# of a run (the loop stops) is flushed by this timer too, long before a script stops the node.
FEED_PERIOD_S = 0.05

_UINT32 = struct.Struct('<I')
_DIM_TAIL = struct.Struct('<II')       # size, stride
_HEADER = b'\x00\x01\x00\x00'           # CDR little endian


@dataclasses.dataclass(frozen=True)
class RecordFeedParameters:
    """The ``record_feed`` parameter of the producers and the recorder (config/sil.yaml sets it for all)."""

    record_feed: bool = param_field(True, 'producers: also batch every per-step message into <node>/record_feed; '
                                          'recorder: record the loop from those feeds (fewer messages per step)',
                                    read_only=True)


def feed_topic(producer):
    """``<producer>/record_feed`` (relative, like every loop topic)."""
    if producer not in FEED_PRODUCERS:
        raise ValueError(f'producer={producer!r}: the record feed producers are {", ".join(FEED_PRODUCERS)}')
    return f'{producer}/{FEED_SUFFIX}'


def fed_topics(producer):
    """The contract's topics a producer's feed carries: every volatile topic it publishes (/diagnostics not)."""
    return tuple(spec.name for spec in topics.topics_by_producer(producer) if spec.qos.durability == 'volatile')


FED_TOPIC_PRODUCER = {name: producer for producer in FEED_PRODUCERS for name in fed_topics(producer)}


class RecordBatcher:
    """The records of one producer waiting for their batch: ``add``, then ``take`` the CDR of the batch."""

    def __init__(self, producer, max_records=FEED_MAX_RECORDS):
        allowed = fed_topics(producer)
        self._label = {}
        for name in allowed:                      # per topic: CDR string of the label, laid out once
            label = name.encode('utf-8') + b'\x00'
            self._label[name] = _UINT32.pack(len(label)) + label
        self.max_records = max_records
        self._names = []
        self._payloads = []

    def __len__(self):
        return len(self._payloads)

    def add(self, topic, payload):
        """Queue ``payload`` (the CDR bytes published on ``topic``); True when the batch is full."""
        if topic not in self._label:
            raise ValueError(f'topic {topic!r} is not carried by this feed ({", ".join(self._label)})')
        self._names.append(topic)
        self._payloads.append(payload)
        return len(self._payloads) >= self.max_records

    def take(self):
        """The batch's ``UInt8MultiArray`` CDR bytes (None when empty); the queue is emptied."""
        if not self._payloads:
            return None
        names, payloads = self._names, self._payloads
        self._names, self._payloads = [], []
        return encode_batch(names, payloads, self._label)


def encode_batch(names, payloads, labels=None):
    """CDR of the ``UInt8MultiArray`` that carries ``payloads`` (bytes) published on ``names``."""
    parts = [_HEADER, _UINT32.pack(len(payloads))]
    offset = 4                                  # bytes after the encapsulation header
    for name, payload in zip(names, payloads):
        label = labels[name] if labels else None
        if label is None:
            text = name.encode('utf-8') + b'\x00'
            label = _UINT32.pack(len(text)) + text
        pad = -offset % 4                       # the label's uint32 length (CDR aligns after the header)
        if pad:
            parts.append(b'\x00' * pad)
        parts.append(label)
        offset += 4 + pad + len(label)
        pad = -offset % 4                       # size and stride: uint32
        if pad:
            parts.append(b'\x00' * pad)
        parts.append(_DIM_TAIL.pack(len(payload), 0))
        offset += pad + 8
    pad = -offset % 4
    data = b''.join(payloads)
    parts.append(b'\x00' * pad + _UINT32.pack(0) + _UINT32.pack(len(data)))   # data_offset, len(data)
    parts.append(data)
    return b''.join(parts)


class MalformedBatch(ValueError):
    """A record feed message that is not a batch of this layout."""


def decode_batch(data):
    """``[(topic, payload bytes), ...]`` of a batch's CDR; raises MalformedBatch with the reason."""
    data = bytes(data)
    if len(data) < 8 or data[:2] != _HEADER[:2]:
        raise MalformedBatch('not a little-endian CDR payload')
    end = len(data)
    try:
        (count,) = _UINT32.unpack_from(data, 4)
        offset = 8                              # absolute position (CDR aligns relative to byte 4)
        dims = []
        for _ in range(count):
            offset += -(offset - 4) % 4
            (length,) = _UINT32.unpack_from(data, offset)
            offset += 4
            if length < 1 or offset + length > end:
                raise MalformedBatch(f'label of {length} bytes runs past the end')
            label = data[offset:offset + length - 1].decode('utf-8')
            offset += length
            offset += -(offset - 4) % 4
            size, _stride = _DIM_TAIL.unpack_from(data, offset)
            offset += 8
            dims.append((label, size))
        offset += -(offset - 4) % 4
        _data_offset, data_length = struct.unpack_from('<II', data, offset)
        offset += 8
    except struct.error:
        raise MalformedBatch('cut short') from None
    except UnicodeDecodeError:
        raise MalformedBatch('a label is not UTF-8') from None
    if offset + data_length != end or sum(size for _, size in dims) != data_length:
        raise MalformedBatch(f'{data_length} data bytes do not match the {len(dims)} record sizes')
    records = []
    for label, size in dims:
        records.append((label, data[offset:offset + size]))
        offset += size
    return records
