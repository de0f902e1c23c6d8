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


class BatchBuilder:
    """The CDR of one batch built a record at a time: each ``add`` lays out its dim entry (label,
    size, stride with their padding) at once, so ``finish`` only joins the parts. A flush then costs
    ~20 us, not the ~0.7 us per record of laying out 256 dims on the loop's path at once (a stall
    of ~0.2 ms in a paced step's ~0.5 ms of slack)."""

    def __init__(self):
        self._dims = [_HEADER, b'']             # [1]: the record count, filled in by finish()
        self._payloads = []
        self._offset = 4                        # bytes after the encapsulation header (CDR aligns there)

    def __len__(self):
        return len(self._payloads)

    def add(self, label, payload):
        """Append ``payload`` with ``label``, the topic's CDR string (uint32 length, UTF-8, NUL)."""
        pad = -self._offset % 4                 # the label's uint32 length
        tail_pad = -(self._offset + pad + len(label)) % 4      # size and stride: uint32
        self._dims.append(b'\x00' * pad + label + b'\x00' * tail_pad + _DIM_TAIL.pack(len(payload), 0))
        self._offset += pad + len(label) + tail_pad + 8
        self._payloads.append(payload)

    def finish(self):
        """The batch's ``UInt8MultiArray`` CDR bytes."""
        self._dims[1] = _UINT32.pack(len(self._payloads))
        data = b''.join(self._payloads)
        self._dims.append(b'\x00' * (-self._offset % 4) + _UINT32.pack(0) + _UINT32.pack(len(data)))  # data_offset, len
        self._dims.append(data)
        return b''.join(self._dims)


def label_cdr(name):
    """The CDR string of a topic's name: uint32 length (with the NUL), UTF-8, NUL."""
    text = name.encode('utf-8') + b'\x00'
    return _UINT32.pack(len(text)) + text


class RecordBatcher:
    """The records of one producer waiting for their batch: ``add``, then ``take`` the CDR of the batch."""

    def __init__(self, producer, max_records=FEED_MAX_RECORDS):
        self._label = {name: label_cdr(name) for name in fed_topics(producer)}    # laid out once per topic
        self.max_records = max_records
        self._batch = BatchBuilder()

    def __len__(self):
        return len(self._batch)

    def add(self, topic, payload):
        """Queue ``payload`` (the CDR bytes published on ``topic``); True when the batch is full."""
        label = self._label.get(topic)
        if label is None:
            raise ValueError(f'topic {topic!r} is not carried by this feed ({", ".join(self._label)})')
        self._batch.add(label, payload)
        return len(self._batch) >= self.max_records

    def take(self):
        """The batch's ``UInt8MultiArray`` CDR bytes (None when empty); the queue is emptied."""
        if not len(self._batch):
            return None
        batch, self._batch = self._batch, BatchBuilder()
        return batch.finish()


def encode_batch(names, payloads, labels=None):
    """CDR of the ``UInt8MultiArray`` that carries ``payloads`` (bytes) published on ``names``."""
    batch = BatchBuilder()
    for name, payload in zip(names, payloads):
        batch.add(labels[name] if labels else label_cdr(name), payload)
    return batch.finish()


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
