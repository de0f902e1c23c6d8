"""Replay: a recorded run's measurements and commands into a fresh estimator node give the recorded estimates."""
import time

import numpy as np
import pytest

from panto_msgs_py import topics as T
from panto_msgs_py.recording import read_run
from panto_msgs_py.ros_node import ros_context, spin_until
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_runs import SCENARIO

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')


def _replay(context, path, **params):
    from rclpy.parameter import Parameter

    from panto_sim.replay_node import ReplayNode
    overrides = [Parameter('input', value=str(path))] + [Parameter(k, value=v) for k, v in params.items()]
    return ReplayNode(context=context, parameter_overrides=overrides)


class Listener:
    """Collects (stamp, position, velocity) of a JointState topic."""

    def __init__(self, node, topic):
        spec = T.TOPICS[topic]
        self.rows = []
        node.create_subscription(msg_class(spec), topic, self._on, qos_profile(spec))

    def _on(self, msg):
        from panto_msgs_py.convert import arrays_from_joint_state
        self.rows.append(arrays_from_joint_state(msg))


def test_replayed_measurements_give_the_recorded_estimates(offline_runs):
    """No plant: sensors/displacement + controller/actuator_force (+ /clock) -> estimator node == recorded."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from panto_estimator.estimator_node import EstimatorNode
    recorded = read_run(offline_runs.active_path)
    steps = recorded[T.ESTIMATOR_STATE]['count']
    with ros_context() as context:
        estimator = EstimatorNode(context=context, parameter_overrides=[
            Parameter('line', value=SCENARIO.line), Parameter('speed', value=SCENARIO.speed_kmh),
            Parameter('spans', value=SCENARIO.spans), Parameter('pantograph', value=SCENARIO.pantograph),
            Parameter('seed', value=SCENARIO.seed),
            Parameter('catenary_stiffness', value=offline_runs.active_statistics['catenary_stiffness_N_per_m'])])
        replay = _replay(context, offline_runs.active_path, topics=[T.DISPLACEMENT, T.ACTUATOR_FORCE],
                         wait_for=T.ESTIMATOR_STATE, settle_s=0.05)
        probe = rclpy.create_node('probe', context=context)
        listener = Listener(probe, T.ESTIMATOR_STATE)
        executor = SingleThreadedExecutor(context=context)
        for node in (estimator, replay, probe):
            executor.add_node(node)
        try:
            from panto_sim.replay_node import run_replay
            started = time.monotonic()
            assert run_replay(executor, replay, timeout_s=40.0)
            wall = time.monotonic() - started
            assert spin_until(executor, lambda: len(listener.rows) >= steps, 5.0)
        finally:
            executor.shutdown()
            for node in (estimator, replay, probe):
                node.destroy_node()
    assert replay.wait_timeouts == 0 and replay.index == steps
    assert estimator.estimates == steps
    stamps = np.array([row[0] for row in listener.rows])
    np.testing.assert_array_equal(stamps, recorded[T.ESTIMATOR_STATE]['t_ns'])
    position = np.array([row[2] for row in listener.rows])
    velocity = np.array([row[3] for row in listener.rows])
    # Same filter, same inputs in the same order: the same floating-point operations.
    np.testing.assert_allclose(position, recorded[T.ESTIMATOR_STATE]['position'], rtol=0, atol=1e-12)
    np.testing.assert_allclose(velocity, recorded[T.ESTIMATOR_STATE]['velocity'], rtol=0, atol=1e-12)
    print(f'replay of {steps} steps through the estimator node: {wall:.2f} s wall, '
          f'max |diff| {np.max(np.abs(position - recorded[T.ESTIMATOR_STATE]["position"])):.3g}')


def test_rate_mode_keeps_the_recorded_timeline_and_clock(offline_runs, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from panto_sim.replay_node import run_replay
    recorded = read_run(offline_runs.passive_path)
    steps = recorded[T.CONTACT_FORCE]['count']
    rate = 2.0
    with ros_context() as context:
        replay = _replay(context, offline_runs.passive_path, topics=[T.CONTACT_FORCE], rate=rate, settle_s=0.05)
        probe = rclpy.create_node('probe', context=context)
        forces, clocks = [], []
        spec = T.TOPICS[T.CONTACT_FORCE]
        probe.create_subscription(msg_class(spec), T.CONTACT_FORCE, lambda m: forces.append(m.wrench.force.z),
                                  qos_profile(spec))
        spec = T.TOPICS[T.CLOCK]
        probe.create_subscription(msg_class(spec), T.CLOCK, lambda m: clocks.append(m.clock.sec * 10 ** 9 +
                                                                                      m.clock.nanosec),
                                  qos_profile(spec))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(replay)
        executor.add_node(probe)
        try:
            started = time.monotonic()
            assert run_replay(executor, replay, timeout_s=10.0)
            wall = time.monotonic() - started
            assert spin_until(executor, lambda: len(forces) >= steps, 5.0), (len(forces), len(clocks), steps)
        finally:
            executor.shutdown()
            replay.destroy_node()
            probe.destroy_node()
    assert replay.summary()['steps'] == steps
    np.testing.assert_array_equal(forces, recorded[T.CONTACT_FORCE]['z'])
    np.testing.assert_array_equal(clocks, recorded[T.CONTACT_FORCE]['t_ns'])
    # paced at `rate` x the recorded timeline: never faster than that (a load on the machine can only make it
    # slower, so no upper bound is asserted here: speed is measured in bench/, not in tests)
    expected = (recorded[T.CONTACT_FORCE]['t_ns'][-1] / 1e9) / rate
    assert wall > expected * 0.9


def test_bad_input_is_one_line(tmp_path):
    from panto_msgs_py.errors import PantoInputError
    with ros_context() as context:
        with pytest.raises(PantoInputError, match='no such file'):
            _replay(context, tmp_path / 'missing.mcap')
        (tmp_path / 'x.mcap').write_text('text')
        with pytest.raises(PantoInputError, match="'plant/nothing' is not a panto topic"):
            _replay(context, tmp_path / 'x.mcap', topics=['plant/nothing'])


# -- hostile run files: refused with one line, or read without their corrupt chunk (named by offset)
import json                                                        # noqa: E402
import re                                                          # noqa: E402
import struct                                                      # noqa: E402

from mcap.records import Chunk                                     # noqa: E402
from mcap.stream_reader import breakup_chunk                       # noqa: E402
from mcap.writer import CompressionType, Writer                    # noqa: E402

from panto_msgs_py.recording import RecordingError, iter_records, step_groups   # noqa: E402
from panto_msgs_py.ros_node import run_node                        # noqa: E402
from panto_sim.replay_node import ReplayNode, drive                # noqa: E402
from panto_sim.workbench import Scenario                           # noqa: E402
from panto_sim.workbench.mcap_run import run_to_mcap               # noqa: E402

ROS_LOG_LINE = re.compile(r'^\[(DEBUG|INFO|WARN|ERROR|FATAL)\] \[\d+\.\d+\] \[')
_RECORD = struct.Struct('<BQ')
_OPCODE_CHUNK = 0x06


@pytest.fixture(scope='module')
def small_run(tmp_path_factory):
    """A real offline recording (129 steps), re-written with 4 KiB chunks so it has many of them."""
    folder = tmp_path_factory.mktemp('small_run')
    original = folder / 'one_chunk.mcap'
    run_to_mcap(Scenario(spans=3, distance_m=10.0), original)
    path = folder / 'chunks.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=4096, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='test_replay')
        schema_ids, channel_ids = {}, {}
        for record, _ in iter_records(original):
            kind = type(record).__name__
            if kind == 'Schema':
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif kind == 'Channel':
                channel_ids[record.id] = writer.register_channel(record.topic, record.message_encoding,
                                                                 schema_ids[record.schema_id], record.metadata)
            elif kind == 'Message':
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
            elif kind == 'Metadata':
                writer.add_metadata(record.name, record.metadata)
        writer.finish()
    return path


def _chunks(path):
    """``[(offset, length)]`` of the top-level chunk records, walked independently of the reader."""
    data = path.read_bytes()
    found, position = [], 8
    while position + _RECORD.size <= len(data):
        opcode, length = _RECORD.unpack_from(data, position)
        if opcode == _OPCODE_CHUNK:
            found.append((position, length))
        position += _RECORD.size + length
    return found


def _replay_main(capfd, path, *overrides):
    status = run_node(ReplayNode, ['panto-replay', '--ros-args', '-p', f'input:={path}', '-p', 'start_timeout_s:=0.0',
                                   '-p', 'settle_s:=0.0', *overrides], prog='replay', drive=drive)
    captured = capfd.readouterr()
    return status, [line for line in captured.err.splitlines() if line.strip() and not ROS_LOG_LINE.match(line)], \
        captured.out, captured.err


def _foreign_mcap(path):
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='', library='other')
        schema = writer.register_schema('Pose', 'jsonschema', b'{}')
        channel = writer.register_channel('/robot/pose', 'json', schema)
        writer.add_message(channel, 1, b'{"x": 1}', 1)
        writer.finish()


@pytest.mark.parametrize('kind,reason', [
    ('empty', 'empty file (0 bytes): not an MCAP recording'),
    ('text', 'not an MCAP file (it does not start with the MCAP magic bytes)'),
    ('truncated', 'no channel in its {size} bytes: cut short before its first chunk, or empty'),
    ('foreign', 'no panto topic: not a panto run (its channels: /robot/pose (json))'),
])
def test_a_file_with_nothing_to_replay_is_refused_with_one_line(kind, reason, small_run, tmp_path, capfd):
    # before: "replaying 0 steps", exit 0
    path = tmp_path / f'{kind}.mcap'
    if kind == 'empty':
        path.write_bytes(b'')
    elif kind == 'text':
        path.write_text('step,force\n0,120.0\n')
    elif kind == 'truncated':
        first_offset, _ = _chunks(small_run)[0]
        path.write_bytes(small_run.read_bytes()[:first_offset + 100])    # inside the first chunk
    else:
        _foreign_mcap(path)
    reason = reason.format(size=path.stat().st_size)
    with pytest.raises(RecordingError) as refused:
        step_groups(path)
    assert str(refused.value) == f'{path}: {reason}'
    status, lines, _, _ = _replay_main(capfd, path)
    assert status == 2
    assert lines == [f'replay: error: input={path}: {reason}']


def test_a_corrupt_chunk_is_skipped_and_named_by_its_offset(small_run, tmp_path, capfd):
    chunks = _chunks(small_run)
    assert len(chunks) >= 4
    index = len(chunks) // 2
    offset, length = chunks[index]
    records = [record for record, _ in iter_records(small_run, emit_chunks=True)]
    chunk = [record for record in records if isinstance(record, Chunk)][index]     # the same, in file order
    topic_of = {record.id: record.topic for record, _ in iter_records(small_run) if type(record).__name__ == 'Channel'}
    lost = [(topic_of[m.channel_id], m.log_time) for m in breakup_chunk(chunk) if type(m).__name__ == 'Message']
    data = bytearray(small_run.read_bytes())
    data[offset + length // 2] ^= 0x10                   # one flipped bit in the compressed data
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(bytes(data))

    sound, damaged = read_run(small_run), read_run(corrupt)      # before: a zstd/CRC traceback
    assert [(s.path, s.offset, s.length) for s in damaged.skipped] == [(str(corrupt), offset, _RECORD.size + length)]
    assert damaged.complete and sound.skipped == []
    assert lost and sum(damaged[t]['count'] for t in damaged) == sum(sound[t]['count'] for t in sound) - len(lost)
    lost_force = [t for topic, t in lost if topic == '/' + T.CONTACT_FORCE]
    kept = ~np.isin(sound[T.CONTACT_FORCE]['log_time_ns'], lost_force)
    assert kept.sum() == sound[T.CONTACT_FORCE]['count'] - len(lost_force)
    np.testing.assert_array_equal(damaged[T.CONTACT_FORCE]['z'], sound[T.CONTACT_FORCE]['z'][kept])

    # the first chunk holds every channel record: the summary section's copies keep the rest readable
    offset0, length0 = chunks[0]
    data = bytearray(small_run.read_bytes())
    data[offset0 + length0 // 2] ^= 0x10
    first_corrupt = tmp_path / 'first_chunk_corrupt.mcap'
    first_corrupt.write_bytes(bytes(data))
    without_first = read_run(first_corrupt)
    assert [s.offset for s in without_first.skipped] == [offset0]
    first = [type(r).__name__ for r in breakup_chunk([r for r in records if isinstance(r, Chunk)][0])]
    assert 'Channel' in first                                  # without the summary, every message would be lost
    assert sum(without_first[t]['count'] for t in without_first) == (
        sum(sound[t]['count'] for t in sound) - first.count('Message'))
    assert without_first[T.CONTACT_FORCE]['count'] > 0

    status, lines, out, err = _replay_main(capfd, corrupt)      # the replay goes on with the rest
    assert status == 0 and lines == [] and 'Traceback' not in err
    assert f'skipped {_RECORD.size + length} bytes at byte offset {offset}' in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert [part['offset'] for part in summary['skipped']] == [offset]
    assert summary['steps'] == len(step_groups(corrupt)[1])


def test_a_replay_nobody_answers_stops_after_wait_timeout_s(small_run, capfd):
    # before: a warning per step and on to the end (hours for a long run)
    replayed = [T.DISPLACEMENT, T.ACTUATOR_FORCE]       # the estimator's inputs, not its own answer
    status, lines, out, _ = _replay_main(capfd, small_run, '-p', f'wait_for:={T.ESTIMATOR_STATE}',
                                         '-p', 'wait_timeout_s:=0.3', '-p', f'topics:=[{", ".join(replayed)}]')
    assert status == 1
    first_ns = step_groups(small_run, replayed)[1][0][0]
    assert lines == [f'replay: error: no {T.ESTIMATOR_STATE} stamped >= {first_ns} ns within wait_timeout_s=0.3 s '
                     f'(step 1/129): is the node publishing {T.ESTIMATOR_STATE} running?']
    assert json.loads(out.strip().splitlines()[-1])['exit_code'] == 1
