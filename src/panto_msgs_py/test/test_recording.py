"""MCAP run files: round trip of every topic, an independent reader (rosbags), truncation, metadata."""
import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from panto_msgs_py import cdr, mcap_writer, msgdefs, recording, ros_convert, run_metadata, stamps, topics
from panto_msgs_py.mcap_dynamic import dynamic_encoder
from panto_msgs_py.mcap_writer import RunRecorder
from panto_msgs_py.recording import read_metadata, read_run
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.topics import TOPICS

NAMES = topics.joint_names(3)
SUPPORTS = topics.support_names(4)
DT_NS = 1_000_000


def step_values(k):
    """Deterministic, distinct values for step k of every series."""
    x = 0.01 * np.array([1.0, 2.0, 3.0]) * np.sin(0.1 * k + np.arange(3))
    v = 0.1 * np.cos(0.1 * k + np.arange(3))
    return {'x': x, 'v': v, 'force': 120.0 + 10 * np.sin(0.05 * k), 'accel': -3.0 + 0.001 * k,
            'contact_x': 83.3 * k * 1e-3, 'height': 5.3 + 1e-4 * k, 'uplift': 0.001 * k * np.arange(1, 5),
            'applied': 4.0 * np.sin(0.2 * k), 'command': 4.1 * np.sin(0.2 * k), 'estimate': x + 1e-4}


def write_steps(recorder, steps):
    """The offline runner's pattern: every topic once per step, gain and diagnostics once."""
    recorder.write_gain(0, np.arange(1.0, 7.0), 1.25)
    for k in range(steps):
        t = stamps.time_ns_from_step(k, DT_NS)
        s = step_values(k)
        recorder.write_clock(t)
        recorder.write_joint_state(topics.PANTOGRAPH_STATE, t, NAMES, s['x'], s['v'])
        recorder.write_wrench_z(topics.CONTACT_FORCE, t, s['force'])
        recorder.write_accel_z(topics.COLLECTOR_ACCELERATION, t, s['accel'])
        recorder.write_point(topics.CONTACT_POINT, t, s['contact_x'], 0.0, s['height'])
        recorder.write_joint_state(topics.SUPPORT_UPLIFT, t, SUPPORTS, s['uplift'])
        recorder.write_wrench_z(topics.APPLIED_FORCE, t, s['applied'])
        recorder.write_joint_state(topics.DISPLACEMENT, t, NAMES, s['x'])
        recorder.write_joint_state(topics.ESTIMATOR_STATE, t, NAMES, s['estimate'], s['v'])
        recorder.write_wrench_z(topics.ACTUATOR_FORCE, t, s['command'])
        if k % 100 == 99:        # the plant's loop latency: one batch per 100 control instants
            recorder.write_joint_state(topics.LOOP_LATENCY, t, [f'k_{j}' for j in range(k - 99, k + 1)],
                                       np.full(100, 1e-3))
    last = stamps.time_ns_from_step(steps - 1, DT_NS)
    recorder.write(topics.DIAGNOSTICS, ros_convert.diagnostic_counts_msg(ros_convert.stamp_from_ns(last), 'estimator', {'dropped': 2}), last)


@pytest.fixture(scope='module')
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('run') / 'run.mcap'
    meta = run_metadata.build_run_metadata(seed=7, line='beijing_tianjin', speed_kmh=300.0, pantograph='dsa380',
                                           K=np.arange(1.0, 7.0), gamma=1.25, mode='offline',
                                  parameters={'speed': 300.0, 'seed': 7})
    with RunRecorder(path, meta) as recorder:
        recorder.add_parameters({'speed': 300.0, 'seed': 7, 'pantograph': {'name': 'dsa380'}})
        write_steps(recorder, 500)
        counts = recorder.message_counts
    return path, counts, meta


def test_round_trip_every_topic(run_file):
    path, counts, _ = run_file
    run = read_run(path)
    assert run.complete
    assert set(run) == {topics.resolve_topic_name(name) for name in TOPICS}
    assert {name: run[name]['count'] for name in counts} == counts
    t = np.arange(500, dtype=np.int64) * DT_NS
    values = [step_values(k) for k in range(500)]
    for name in TOPICS:
        if name not in (topics.CONTROLLER_GAIN, topics.DIAGNOSTICS, topics.LOOP_LATENCY):
            np.testing.assert_array_equal(run[name]['t_ns'], t)
            np.testing.assert_array_equal(run[name]['log_time_ns'], t)
    state = run[topics.PANTOGRAPH_STATE]
    assert state['names'] == NAMES and state['effort'].shape == (500, 0)
    np.testing.assert_array_equal(state['position'], [s['x'] for s in values])
    np.testing.assert_array_equal(state['velocity'], [s['v'] for s in values])
    np.testing.assert_array_equal(run[topics.DISPLACEMENT]['position'], [s['x'] for s in values])
    assert run[topics.DISPLACEMENT]['velocity'].shape == (500, 0)
    np.testing.assert_array_equal(run[topics.ESTIMATOR_STATE]['position'], [s['estimate'] for s in values])
    assert run[topics.SUPPORT_UPLIFT]['names'] == SUPPORTS
    np.testing.assert_array_equal(run[topics.SUPPORT_UPLIFT]['position'], [s['uplift'] for s in values])
    force = run[topics.CONTACT_FORCE]
    assert force['frame_id'] == 'collector'
    np.testing.assert_array_equal(force['z'], [s['force'] for s in values])
    np.testing.assert_array_equal(force['force'][:, :2], 0.0)
    np.testing.assert_array_equal(run[topics.APPLIED_FORCE]['z'], [s['applied'] for s in values])
    np.testing.assert_array_equal(run[topics.ACTUATOR_FORCE]['z'], [s['command'] for s in values])
    assert run[topics.ACTUATOR_FORCE]['frame_id'] == 'actuator'
    np.testing.assert_array_equal(run[topics.COLLECTOR_ACCELERATION]['z'], [s['accel'] for s in values])
    point = run[topics.CONTACT_POINT]
    np.testing.assert_array_equal(point['x'], [s['contact_x'] for s in values])
    np.testing.assert_array_equal(point['z'], [s['height'] for s in values])
    np.testing.assert_array_equal(run[topics.CLOCK]['t_ns'], t)
    gain = run[topics.CONTROLLER_GAIN]
    np.testing.assert_array_equal(gain['K'], [np.arange(1.0, 7.0)])
    assert gain['gamma'].tolist() == [1.25] and gain['labels'] == [['K[6],gamma']]
    assert run[topics.DIAGNOSTICS]['counts'] == [{'estimator': {'dropped': 2}}]
    # Filtering by relative name.
    assert set(read_run(path, topics=[topics.CONTACT_FORCE])) == {'/plant/contact_force'}


def test_file_follows_the_ros2_profile(run_file):
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    path, counts, _ = run_file
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(counts.values())
        assert summary.statistics.chunk_count >= 1
        assert {index.compression for index in summary.chunk_indexes} == {'zstd'}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            spec = TOPICS[channel.topic] if channel.topic in TOPICS else TOPICS[channel.topic[1:]]
            assert (schema.name, schema.encoding, channel.message_encoding) == (spec.msg_type, 'ros2msg', 'cdr')
            assert schema.data.decode() == msgdefs.message_definition(spec.msg_type)
            assert channel.metadata['topic_type_hash'] == typestore.hash_rihs01(spec.msg_type)
            [qos] = parse_qos(channel.metadata['offered_qos_profiles'])
            assert qos.depth == spec.qos.depth
            assert qos.durability.name.lower() == spec.qos.durability
        # Every chunk's CRC checks out.
        assert sum(1 for _ in make_reader(stream, validate_crcs=True).iter_messages()) == sum(counts.values())


def test_independent_reader_rosbags(run_file):
    from rosbags.highlevel import AnyReader
    path, counts, _ = run_file
    values = [step_values(k) for k in range(500)]
    seen = {}
    with AnyReader([Path(path)]) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            seen.setdefault(connection.topic, []).append((timestamp, msg))
    assert {topic: len(items) for topic, items in seen.items()} == {
        topics.resolve_topic_name(name): count for name, count in counts.items()}
    state = seen['/plant/pantograph_state']
    for k, (timestamp, msg) in enumerate(state):
        assert timestamp == k * DT_NS == msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
        assert list(msg.name) == NAMES
        np.testing.assert_array_equal(msg.position, values[k]['x'])
        np.testing.assert_array_equal(msg.velocity, values[k]['v'])
    assert [m.wrench.force.z for _, m in seen['/plant/contact_force']] == [s['force'] for s in values]
    assert [m.clock.nanosec + m.clock.sec * 10 ** 9 for _, m in seen['/clock']] == [k * DT_NS for k in range(500)]
    assert [m.point.x for _, m in seen['/plant/contact_point']] == [s['contact_x'] for s in values]
    [(_, gain)] = seen['/controller/gain']
    assert gain.layout.dim[0].label == 'K[6],gamma' and list(gain.data) == [1, 2, 3, 4, 5, 6, 1.25]
    [(_, diagnostics)] = seen['/diagnostics']
    assert diagnostics.status[0].values[0].key == 'dropped'


def _mcap_ros2_encoder(msg_type):
    return dynamic_encoder(msg_type)      # mcap_ros2's own encoder: the reference for panto's fast CDR


@pytest.mark.parametrize('fast, message, msg_type', [
    (lambda: cdr.encode_joint_state(1_500_000_001, tuple(NAMES), [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]),
     lambda: ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(1_500_000_001), NAMES, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]),
     'sensor_msgs/msg/JointState'),
    (lambda: cdr.encode_joint_state(5, ('support_0',), [0.5], frame_id='ab'),
     lambda: ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(5), ['support_0'], [0.5]).__class__(
         header=ros_convert.header(ros_convert.stamp_from_ns(5), 'ab'), name=['support_0'], position=[0.5]),
     'sensor_msgs/msg/JointState'),
    (lambda: cdr.encode_wrench_stamped(-7, 'collector', (0.0, 0.0, 99.5)),
     lambda: ros_convert.wrench_z_msg(ros_convert.stamp_from_ns(-7), 'collector', 99.5), 'geometry_msgs/msg/WrenchStamped'),
    (lambda: cdr.encode_accel_stamped(7, 'collector', (0.0, 0.0, -1.5)),
     lambda: ros_convert.accel_z_msg(ros_convert.stamp_from_ns(7), 'collector', -1.5), 'geometry_msgs/msg/AccelStamped'),
    (lambda: cdr.encode_point_stamped(7, 'track', (1.0, 0.0, 5.3)),
     lambda: ros_convert.point_msg(ros_convert.stamp_from_ns(7), 'track', 1.0, 0.0, 5.3), 'geometry_msgs/msg/PointStamped'),
    (lambda: cdr.encode_clock(3_000_000_007), lambda: ros_convert.clock_msg(ros_convert.stamp_from_ns(3_000_000_007)),
     'rosgraph_msgs/msg/Clock'),
    (lambda: cdr.encode_float64_multi_array([('K[2],gamma', 3, 3)], [1.0, 2.0, 0.5]),
     lambda: ros_convert.gain_msg([1.0, 2.0], 0.5), 'std_msgs/msg/Float64MultiArray'),
])
def test_fast_encoders_match_mcap_ros2(fast, message, msg_type):
    assert fast() == _mcap_ros2_encoder(msg_type)(message())


def test_generic_write_of_objects_and_dicts_equals_fast_path(tmp_path):
    path = tmp_path / 'generic.mcap'
    with RunRecorder(path) as recorder:
        recorder.write_joint_state(topics.PANTOGRAPH_STATE, 10, NAMES, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
        recorder.write(topics.PANTOGRAPH_STATE, ros_convert.joint_state_from_arrays(
            ros_convert.stamp_from_ns(10), NAMES, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]), 10)
        recorder.write(topics.PANTOGRAPH_STATE, {
            'header': {'stamp': {'sec': 0, 'nanosec': 10}, 'frame_id': ''}, 'name': NAMES,
            'position': [1.0, 2.0, 3.0], 'velocity': [4.0, 5.0, 6.0], 'effort': []}, 10)
        recorder.write(topics.PANTOGRAPH_STATE, cdr.encode_joint_state(
            10, tuple(NAMES), [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]), 10)
    with open(path, 'rb') as stream:
        payloads = [message.data for _, _, message in make_reader(stream).iter_messages()]
    assert len(payloads) == 4 and len(set(payloads)) == 1


def test_unknown_topic_needs_add_channel(tmp_path):
    with RunRecorder(tmp_path / 'x.mcap', namespace='/train1') as recorder:
        with pytest.raises(KeyError, match='add_channel'):
            recorder.write_cdr('extra/force', cdr.encode_clock(0), 0)
        recorder.add_channel('extra/tick', 'rosgraph_msgs/msg/Clock')
        recorder.write_cdr('extra/tick', cdr.encode_clock(5), 5)
        recorder.write_clock(5)
    run = read_run(tmp_path / 'x.mcap')
    assert set(run) == {'/train1/extra/tick', '/clock'}
    with pytest.raises(mcap_writer.RecorderClosed):
        recorder.write_clock(6)


def _messages_per_chunk(path):
    """(end offset, message count) of every chunk, from the summary of a complete file."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader, breakup_chunk
    with open(path, 'rb') as stream:
        indexes = sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
        result = []
        for index in indexes:
            stream.seek(index.chunk_start_offset)
            chunk = next(StreamReader(stream, skip_magic=True, emit_chunks=True).records)
            result.append((index.chunk_start_offset + index.chunk_length,
                           sum(isinstance(r, Message) for r in breakup_chunk(chunk))))
    return result


def test_truncated_file_reads_up_to_last_complete_chunk(tmp_path):
    path = tmp_path / 'full.mcap'
    with RunRecorder(path, {'seed': '3'}, chunk_size=16 * 1024) as recorder:
        write_steps(recorder, 400)
        counts = recorder.message_counts
    full = read_run(path)
    assert sum(counts.values()) == sum(entry['count'] for entry in full.values())
    data = path.read_bytes()
    chunks = _messages_per_chunk(path)
    assert len(chunks) >= 4
    cuts = [chunks[1][0] + 5,                          # inside the message indexes after chunk 1
            (chunks[1][0] + chunks[2][0]) // 2,        # inside chunk 2
            len(data) - 20,                            # inside the summary: every chunk is whole
            60]                                        # inside the run metadata: nothing is whole
    for cut in cuts:
        cut_path = tmp_path / f'cut_{cut}.mcap'
        cut_path.write_bytes(data[:cut])
        run = read_run(cut_path)
        assert not run.complete
        assert sum(entry['count'] for entry in run.values()) == sum(n for end, n in chunks if end <= cut)
        for name, entry in run.items():
            # What was read is exactly the beginning of what was written.
            np.testing.assert_array_equal(entry['t_ns'], full[name]['t_ns'][:entry['count']])
        assert read_metadata(cut_path) == ({} if cut == 60 else {'panto_run': {'seed': '3'}})


def test_metadata_and_parameters_round_trip(run_file):
    path, _, meta = run_file
    records = read_metadata(path)
    assert records['panto_run'] == meta
    assert meta['seed'] == '7' and meta['controller_gamma'] == '1.25'
    assert meta['controller_gain'] == '[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]'
    assert meta['parameter_digest'] == run_metadata.parameter_digest({'seed': 7, 'speed': 300.0})
    assert 'panto_msgs_py' in meta['package_versions']
    assert recording.read_parameters(path) == {'speed': 300.0, 'seed': 7, 'pantograph': {'name': 'dsa380'}}
    assert read_run(path).metadata == records


def test_parameter_digest_is_canonical_and_stable():
    params = {'speed': 300.0, 'pantograph': {'masses_kg': [7.12, 6.0, 5.8], 'name': 'dsa380'}, 'seed': 7}
    text = '{"pantograph":{"masses_kg":[7.12,6.0,5.8],"name":"dsa380"},"seed":7,"speed":300.0}'
    assert run_metadata.canonical_json(params) == text
    assert run_metadata.parameter_digest(params) == hashlib.sha256(text.encode()).hexdigest()
    reordered = {'seed': np.int64(7), 'pantograph': {'name': 'dsa380', 'masses_kg': np.array([7.12, 6.0, 5.8])},
                 'speed': np.float64(300.0)}
    assert run_metadata.parameter_digest(reordered) == run_metadata.parameter_digest(params)
    assert run_metadata.parameter_digest({**params, 'speed': 300.0000001}) != run_metadata.parameter_digest(params)
    with pytest.raises(ValueError):
        run_metadata.parameter_digest({'x': float('nan')})


_CHILD = textwrap.dedent('''
    import sys, time
    from panto_msgs_py.mcap_writer import RunRecorder
    path, mode = sys.argv[1], sys.argv[2]
    if mode != 'plain':
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
    if mode == 'ros_init_first':
        rclpy.init()
    recorder = RunRecorder(path, {'seed': '1'}, chunk_size=4096)
    if mode == 'plain':
        recorder.close_on_signals()
    else:
        from panto_msgs_py.ros_signals import close_recorder_on_signals
        close_recorder_on_signals(recorder)
    if mode == 'ros_init_last':
        rclpy.init()
    if mode != 'plain':
        executor = SingleThreadedExecutor()
        executor.add_node(rclpy.create_node('recorder'))
    k = 0
    try:
        while True:
            recorder.write_wrench_z('plant/contact_force', k * 1000, float(k))
            recorder.write_clock(k * 1000)
            k += 1
            if k % 200 == 0:
                if mode != 'plain':
                    executor.spin_once(timeout_sec=0.0)
                time.sleep(0.001)
    except KeyboardInterrupt:
        print('interrupted', recorder.closed, flush=True)
''')


def _run_child(tmp_path, sig, mode):
    """Run a writer in a child process, signal it once it has written a few chunks."""
    path = tmp_path / f'child_{int(sig)}_{mode}.mcap'
    env = dict(os.environ, ROS_LOG_DIR=os.environ.get('ROS_LOG_DIR', '/tmp/roslog'))
    child = subprocess.Popen([sys.executable, '-c', _CHILD, str(path), mode], stdout=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 20
    while (not path.exists() or path.stat().st_size < 40_000) and time.monotonic() < deadline:
        time.sleep(0.02)
    child.send_signal(sig)
    out, _ = child.communicate(timeout=20)
    return path, child.returncode, out


def test_finalizer_closes_file_on_sigterm(tmp_path):
    path, returncode, _ = _run_child(tmp_path, signal.SIGTERM, 'plain')
    assert returncode == 128 + signal.SIGTERM
    run = read_run(path)
    assert run.complete and run['/clock']['count'] > 200
    assert run['/clock']['count'] - run['/plant/contact_force']['count'] in (0, -1)


@pytest.mark.parametrize('mode', ['ros_init_first', 'ros_init_last'])
def test_finalizer_with_rclpy_closes_file_on_sigint(tmp_path, mode):
    path, returncode, out = _run_child(tmp_path, signal.SIGINT, mode)
    assert returncode == 0 and out.strip() == 'interrupted True'
    assert read_run(path).complete


def test_killed_writer_leaves_a_readable_file(tmp_path):
    path, returncode, _ = _run_child(tmp_path, signal.SIGKILL, 'plain')
    assert returncode == -signal.SIGKILL
    run = read_run(path)
    assert not run.complete
    clock = run['/clock']['t_ns']
    assert clock.size > 200 and np.array_equal(clock, np.arange(clock.size) * 1000)
    assert read_metadata(path)['panto_run'] == {'seed': '1'}


def test_live_raw_bytes_and_type_hashes_match(make_node, ros_context):
    """What rclpy puts on the wire equals the fast encoders, and rclpy's type hash equals ours."""
    from rclpy.executors import SingleThreadedExecutor
    node = make_node('wire')
    cases = [
        (topics.PANTOGRAPH_STATE, ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(1_000_000_123), NAMES, [0.1, 0.2, 0.3],
                                                            [1.0, 2.0, 3.0]),
         cdr.encode_joint_state(1_000_000_123, tuple(NAMES), [0.1, 0.2, 0.3], [1.0, 2.0, 3.0])),
        (topics.DISPLACEMENT, ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(5), NAMES, [0.1, 0.2, 0.3]),
         cdr.encode_joint_state(5, tuple(NAMES), [0.1, 0.2, 0.3])),
        (topics.CONTACT_FORCE, ros_convert.wrench_z_msg(ros_convert.stamp_from_ns(9), 'collector', 120.5),
         cdr.encode_wrench_stamped(9, 'collector', (0.0, 0.0, 120.5))),
        (topics.CONTROLLER_GAIN, ros_convert.gain_msg([1.0, 2.0, 3.0], 0.75),
         cdr.encode_float64_multi_array([('K[3],gamma', 4, 4)], [1.0, 2.0, 3.0, 0.75])),
    ]
    received = {}
    publishers = []
    for name, message, _ in cases:
        spec = TOPICS[name]
        publishers.append(node.create_publisher(msg_class(spec), name, qos_profile(spec)))
        node.create_subscription(msg_class(spec), name, lambda data, name=name: received.setdefault(name, data),
                                 qos_profile(spec), raw=True)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    deadline = time.monotonic() + 10
    while any(p.get_subscription_count() == 0 for p in publishers) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    for publisher, (_, message, _) in zip(publishers, cases):
        publisher.publish(message)
    while len(received) < len(cases) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    executor.shutdown()
    for name, message, expected in cases:
        assert received[name] == expected, name
        [info] = node.get_publishers_info_by_topic('/' + name)
        assert str(info.topic_type_hash) == msgdefs.type_hash(TOPICS[name].msg_type)
    assert cdr.leading_stamp_ns(received[topics.PANTOGRAPH_STATE]) == 1_000_000_123


def test_step_groups_for_replay(tmp_path):
    from panto_msgs_py.recording import step_groups
    path = tmp_path / 'groups.mcap'
    with RunRecorder(path) as recorder:
        recorder.write_gain(0, [1.0, 2.0], 0.5)
        for k in range(3):
            recorder.write_clock(k * DT_NS)
            recorder.write_wrench_z(topics.CONTACT_FORCE, k * DT_NS, float(k))
            recorder.write_joint_state(topics.DISPLACEMENT, k * DT_NS, NAMES, [k, k, k])
    one_shot, groups = step_groups(path)
    assert one_shot == [(topics.CONTROLLER_GAIN, cdr.encode_float64_multi_array([('K[2],gamma', 3, 3)],
                                                                                [1.0, 2.0, 0.5]))]
    assert [t for t, _ in groups] == [0, DT_NS, 2 * DT_NS]            # the recorded /clock is left out
    assert groups[2][1] == [(topics.CONTACT_FORCE, cdr.encode_wrench_stamped(2 * DT_NS, 'collector', (0.0, 0.0, 2.0))),
                            (topics.DISPLACEMENT, cdr.encode_joint_state(2 * DT_NS, NAMES, [2.0, 2.0, 2.0]))]
    assert step_groups(path, [topics.DISPLACEMENT])[1][0][1] == [groups[0][1][1]]
