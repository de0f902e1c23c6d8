"""The record feed (batched per-step messages for the recorder) and the composed deployment's local bus.

* A batch is a standard ``std_msgs/UInt8MultiArray``: rclpy decodes it into the records' topics,
  sizes and bytes, and our decoder reads rclpy's own serialisation (garbage in its padding).
* Hostile batches (random, cut, inconsistent) raise MalformedBatch, never anything else.
* A recorder on ``record_feed`` writes exactly the messages a producer fed, on their own channels,
  each at its own stamp, and an outside subscriber of a fed topic still gets every message.
* LocalBus: in-process delivery in publish order without DDS; with a subscriber outside the
  process each message goes out on DDS too and the local subscription still gets it exactly once;
  a message published from outside still reaches the local subscription.
"""
import pytest
from hypothesis import given, settings, strategies as st

from panto_msgs_py import cdr, topics as T
from panto_msgs_py.record_feed import (FEED_MAX_RECORDS, MalformedBatch, RecordBatcher, decode_batch, encode_batch,
                                       fed_topics)

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')
DT_NS = 1_000_000


def _plant_records(k):
    t = k * DT_NS
    return [(T.CLOCK, cdr.encode_clock(t)),
            (T.CONTACT_FORCE, cdr.WrenchZCodec(T.COLLECTOR_FRAME).encode(t, 100.0 + k)),
            (T.SUPPORT_UPLIFT, cdr.JointStateCodec(T.support_names(3)).encode(t, [1e-3 * k, 0.0, -1e-3]))]


def test_batch_is_a_standard_uint8_multi_array_both_ways():
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import UInt8MultiArray
    records = _plant_records(7) + _plant_records(8)
    batch = encode_batch([name for name, _ in records], [payload for _, payload in records])
    msg = deserialize_message(batch, UInt8MultiArray)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [(n, len(p), 0) for n, p in records]
    assert bytes(msg.data) == b''.join(p for _, p in records) and msg.layout.data_offset == 0
    assert decode_batch(batch) == records
    assert decode_batch(serialize_message(msg)[:len(batch)]) == records      # rclpy's bytes, its padding


def test_batcher_takes_its_producers_topics_only_and_reports_full():
    batcher = RecordBatcher('plant', max_records=4)
    assert set(fed_topics('plant')) >= {T.CLOCK, T.PANTOGRAPH_STATE, T.CONTACT_FORCE, T.LOOP_LATENCY}
    assert T.DIAGNOSTICS not in fed_topics('plant') and fed_topics('controller') == (T.ACTUATOR_FORCE,)
    with pytest.raises(ValueError, match='not carried'):
        batcher.add(T.ESTIMATOR_STATE, b'\x00\x01\x00\x00')
    full = [batcher.add(name, payload) for name, payload in _plant_records(1) + _plant_records(2)[:1]]
    assert full == [False, False, False, True] and len(batcher) == 4
    assert decode_batch(batcher.take()) == _plant_records(1) + _plant_records(2)[:1]
    assert batcher.take() is None and len(batcher) == 0
    assert FEED_MAX_RECORDS * 200 < 512 * 1024     # a full batch of ~100-200 B messages fits one SHM segment


@pytest.mark.parametrize('cut', [0, 3, 8, 20, -1])
def test_cut_batches_are_malformed(cut):
    records = _plant_records(3)
    batch = encode_batch([n for n, _ in records], [p for _, p in records])
    with pytest.raises(MalformedBatch):
        decode_batch(batch[:cut] if cut >= 0 else batch + b'\x00')


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.binary(max_size=300), st.integers(min_value=0, max_value=299), st.integers(min_value=0, max_value=255))
def test_hostile_batches_raise_malformed_batch_only(noise, position, value):
    records = _plant_records(5)
    batch = bytearray(encode_batch([n for n, _ in records], [p for _, p in records]))
    batch[position % len(batch)] = value                    # one flipped byte of a real batch ...
    for data in (bytes(batch), b'\x00\x01\x00\x00' + noise, noise):    # ... and noise
        try:
            decoded = decode_batch(data)
        except MalformedBatch:
            continue
        assert all(isinstance(name, str) and isinstance(payload, bytes) for name, payload in decoded)


def test_recorder_on_the_feed_writes_what_was_fed_and_observers_still_see_it(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from panto_msgs_py.recording import read_run
    from panto_msgs_py.ros_node import ros_context, spin_until
    from panto_msgs_py.ros_record_feed import RecordFeed, StepPublisher
    from panto_msgs_py.ros_topics import msg_class, qos_profile
    from panto_sim.recorder_node import RecorderNode

    steps, output = 300, tmp_path / 'fed.mcap'
    with ros_context() as context:
        recorder = RecorderNode(install_signal_handlers=False, context=context, parameter_overrides=[
            Parameter('output', value=str(output)), Parameter('line', value='beijing_tianjin'),
            Parameter('spans', value=4), Parameter('control', value=False), Parameter('record_feed', value=True),
            Parameter('topics', value=[T.CLOCK, T.CONTACT_FORCE, T.SUPPORT_UPLIFT])])
        producer = rclpy.create_node('plant', context=context)
        feed = RecordFeed(producer, 'plant', True)
        publishers = {name: StepPublisher(producer, name, feed) for name in (T.CLOCK, T.CONTACT_FORCE, T.SUPPORT_UPLIFT)}
        observer = rclpy.create_node('observer', context=context)
        seen = []
        spec = T.TOPICS[T.CONTACT_FORCE]
        observer.create_subscription(msg_class(spec), T.CONTACT_FORCE, seen.append, qos_profile(spec), raw=True)
        executor = SingleThreadedExecutor(context=context)
        for node in (recorder, producer, observer):
            executor.add_node(node)
        try:
            assert spin_until(executor, lambda: recorder.unmatched_loop_topics == 0
                              and publishers[T.CONTACT_FORCE].publisher.get_subscription_count() >= 1, 10.0)
            # the recorder subscribes to the feed, not to the topics themselves (its own subscriptions:
            # the domain is shared with the rest of the suite, whose nodes may still be leaving)
            own = {subscription.topic_name for subscription in recorder.subscriptions}
            assert '/plant/record_feed' in own and not own & {'/clock', '/plant/contact_force', '/plant/support_uplift'}
            for k in range(steps):
                for name, payload in _plant_records(k):
                    publishers[name].publish(payload)
                # lock-step, as the graph: the observer's queue (KEEP_LAST 100) never overflows
                assert spin_until(executor, lambda: len(seen) == k + 1, 10.0)
            feed.flush()
            assert spin_until(executor, lambda: sum(recorder.message_counts.values()) == 3 * steps
                              and len(seen) == steps, 20.0), (recorder.message_counts, len(seen))
        finally:
            recorder.close()
            for node in (recorder, producer, observer):
                executor.remove_node(node)
                node.destroy_node()
            executor.shutdown()
    assert feed.published_batches >= -(-3 * steps // FEED_MAX_RECORDS)      # full batches, and timer flushes
    run = read_run(output)
    for name in (T.CLOCK, T.CONTACT_FORCE, T.SUPPORT_UPLIFT):
        entry = run['/' + name.lstrip('/')]
        assert entry['count'] == steps and list(entry['t_ns']) == [k * DT_NS for k in range(steps)]
    assert list(run['/plant/contact_force']['z']) == [100.0 + k for k in range(steps)]
    assert seen == [_plant_records(k)[1][1] for k in range(steps)]


def test_local_bus_delivers_in_process_once_and_keeps_outside_traffic():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from panto_msgs_py.ros_local_bus import LocalBus
    from panto_msgs_py.ros_node import ros_context, spin_until
    from panto_msgs_py.ros_topics import msg_class, qos_profile

    spec = T.TOPICS[T.CONTACT_FORCE]
    codec = cdr.WrenchZCodec(T.COLLECTOR_FRAME)
    # a namespace of its own: the suite's other graphs on this domain never match these endpoints
    namespace = '/local_bus_test'
    with ros_context() as inside, ros_context() as outside:
        source = rclpy.create_node('plant', context=inside, namespace=namespace)
        sink = rclpy.create_node('estimator', context=inside, namespace=namespace)
        publisher = source.create_publisher(msg_class(spec), T.CONTACT_FORCE, qos_profile(spec))
        got, nested = [], []

        def on_message(data):
            got.append(codec.decode(data)[1])
            if len(got) == 1 and not nested:
                publisher.publish(codec.encode(0, -1.0))       # inside a callback: queued after the 5 (publish order)
                nested.append(bus.pending)

        sink.create_subscription(msg_class(spec), T.CONTACT_FORCE, on_message, qos_profile(spec), raw=True)
        bus = LocalBus([source, sink], [T.CONTACT_FORCE])
        assert bus.topics == [f'{namespace}/{T.CONTACT_FORCE}']
        executor = SingleThreadedExecutor(context=inside)
        for node in (source, sink):
            executor.add_node(node)
        assert spin_until(executor, lambda: publisher.get_subscription_count() == 1, 10.0)
        for k in range(5):
            publisher.publish(codec.encode(k * DT_NS, float(k)))
        assert bus.pending == 5 and got == []
        assert bus.deliver() == 6 and got == [0.0, 1.0, 2.0, 3.0, 4.0, -1.0] and nested == [5]
        spin_until(executor, lambda: False, 0.3)
        assert len(got) == 6 and bus.published_outside == 0           # nothing went through DDS

        observer = rclpy.create_node('observer', context=outside, namespace=namespace)
        seen = []
        observer.create_subscription(msg_class(spec), T.CONTACT_FORCE, seen.append, qos_profile(spec), raw=True)
        outside_executor = SingleThreadedExecutor(context=outside)
        outside_executor.add_node(observer)
        stranger = observer.create_publisher(msg_class(spec), T.CONTACT_FORCE, qos_profile(spec))
        try:
            assert spin_until(executor, lambda: publisher.get_subscription_count() == 2
                              and stranger.get_subscription_count() == 2, 10.0)
            del got[:]
            for k in range(10, 20):
                publisher.publish(codec.encode(k * DT_NS, float(k)))
            bus.deliver()
            assert spin_until(outside_executor, lambda: len(seen) == 10, 10.0)
            spin_until(executor, lambda: False, 0.5)                  # the DDS copies reach the sink: dropped
            assert got == [float(k) for k in range(10, 20)] and bus.published_outside == 10
            stranger.publish(codec.encode(99 * DT_NS, 99.0))          # from outside: delivered through DDS
            assert spin_until(executor, lambda: got[-1:] == [99.0], 10.0) and len(got) == 11
        finally:
            outside_executor.shutdown()
            observer.destroy_node()
            executor.shutdown()
            for node in (source, sink):
                node.destroy_node()


def test_local_bus_keeps_the_newest_depth_messages_of_a_slow_subscription():
    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import UInt8MultiArray

    from panto_msgs_py.ros_local_bus import LocalBus
    from panto_msgs_py.ros_node import ros_context

    with ros_context() as context:
        node = rclpy.create_node('plant', context=context)
        publisher = node.create_publisher(UInt8MultiArray, T.CONTACT_FORCE, QoSProfile(depth=3))
        got = []
        node.create_subscription(UInt8MultiArray, T.CONTACT_FORCE, got.append, QoSProfile(depth=3), raw=True)
        bus = LocalBus([node], [T.CONTACT_FORCE])
        payloads = [cdr.WrenchZCodec(T.COLLECTOR_FRAME).encode(k, float(k)) for k in range(5)]
        for payload in payloads:
            publisher.publish(payload)
        assert bus.deliver() == 3 and got == payloads[2:] and bus.dropped == 2 and bus.pending == 0
        publisher.publish(payloads[0])                       # below the depth again: nothing dropped
        assert bus.deliver() == 1 and got[-1] == payloads[0] and bus.dropped == 2
        node.destroy_node()
