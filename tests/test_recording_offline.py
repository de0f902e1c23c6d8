"""The offline MCAP writer: three independent readers, counts, stamps, values and metadata."""
import json
import pathlib

import numpy as np
import pytest

from panto_msgs_py import topics as T
from panto_msgs_py.recording import read_metadata, read_parameters, read_run
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.mcap_run import McapRunWriter, run_parameters

LOOP_TOPICS = ('/clock', '/plant/pantograph_state', '/plant/contact_force', '/plant/collector_acceleration',
               '/plant/contact_point', '/plant/support_uplift', '/plant/applied_force', '/sensors/displacement',
               '/estimator/state', '/controller/actuator_force')
PASSIVE_TOPICS = LOOP_TOPICS    # a passive run still measures and estimates (as the graph does), u = 0


def test_project_reader_counts_stamps_and_values(offline_runs):
    result = offline_runs.active
    run = read_run(offline_runs.active_path)
    assert run.complete
    steps = result.steps
    expected_t = np.arange(steps + 1, dtype=np.int64) * 1_000_000    # k * dt_ns, dt = 1 ms
    assert set(run) == set(LOOP_TOPICS) | {'/controller/gain'}
    for topic in LOOP_TOPICS:
        assert run[topic]['count'] == steps + 1, topic
        np.testing.assert_array_equal(run[topic]['t_ns'], expected_t)
        np.testing.assert_array_equal(run[topic]['log_time_ns'], expected_t)
    assert run[T.CONTROLLER_GAIN]['count'] == 1
    np.testing.assert_array_equal(run[T.CONTROLLER_GAIN]['K'][0], offline_runs.gain.K)
    assert run[T.CONTROLLER_GAIN]['gamma'][0] == offline_runs.gain.gamma   # the H-inf norm the paper's K achieves
    assert 0.2 < offline_runs.gain.gamma < 1.0
    # The recorded numbers are the runner's numbers, bit for bit.
    np.testing.assert_array_equal(run[T.CONTACT_FORCE]['z'], result.contact_force_N)
    np.testing.assert_array_equal(run[T.CONTACT_POINT]['x'], result.position_m)
    np.testing.assert_array_equal(run[T.CONTACT_POINT]['z'], result.wire_height_m)
    np.testing.assert_array_equal(run[T.COLLECTOR_ACCELERATION]['z'], result.collector_acceleration_m_per_s2)
    np.testing.assert_array_equal(run[T.PANTOGRAPH_STATE]['position'], result.pantograph_displacement_m)
    np.testing.assert_array_equal(run[T.PANTOGRAPH_STATE]['velocity'], result.pantograph_velocity_m_per_s)
    np.testing.assert_array_equal(run[T.ACTUATOR_FORCE]['z'], result.commanded_force_N)
    np.testing.assert_array_equal(run[T.APPLIED_FORCE]['z'], result.applied_force_N)
    np.testing.assert_array_equal(run[T.DISPLACEMENT]['position'], result.measured_displacement_m)
    np.testing.assert_array_equal(run[T.ESTIMATOR_STATE]['position'], result.estimated_state[:, 0::2])
    np.testing.assert_array_equal(run[T.ESTIMATOR_STATE]['velocity'], result.estimated_state[:, 1::2])
    np.testing.assert_array_equal(run[T.SUPPORT_UPLIFT]['position'].max(axis=0), result.support_uplift_max_m)
    assert run[T.PANTOGRAPH_STATE]['names'] == ['collector', 'upper_frame', 'lower_frame']
    assert run[T.SUPPORT_UPLIFT]['names'] == [f'support_{i}' for i in range(5)]
    assert run[T.CONTACT_FORCE]['frame_id'] == 'collector'


def test_passive_run_has_no_gain_and_no_force(offline_runs):
    run = read_run(offline_runs.passive_path)
    assert set(run) == set(PASSIVE_TOPICS)
    assert all(run[t]['count'] == offline_runs.passive.steps + 1 for t in PASSIVE_TOPICS)
    assert not np.any(run[T.ACTUATOR_FORCE]['z'])


def test_metadata_identifies_and_reruns_the_run(offline_runs):
    meta = read_metadata(offline_runs.active_path)
    run = meta['panto_run']
    assert run['seed'] == '7' and run['line'] == 'beijing_tianjin' and run['pantograph'] == 'dsa380'
    assert float(run['speed_kmh']) == 280.0 and run['mode'] == 'offline' and run['control'] == 'on'
    assert json.loads(run['controller_gain']) == list(offline_runs.gain.K)
    assert float(run['controller_gamma']) == offline_runs.gain.gamma
    assert {'panto_sim', 'panto_msgs_py', 'numpy', 'mcap'} <= set(json.loads(run['package_versions']))
    assert run['dt_ns'] == '1000000' and json.loads(run['analysis_section_m']) == [48.0, 144.0]
    assert meta['panto_run_end']['steps_written'] == str(offline_runs.active.steps + 1)
    params = read_parameters(offline_runs.active_path)
    assert params == json.loads(json.dumps(run_parameters(offline_runs.plant, offline_runs.scenario)))
    # The stored parameters rebuild the scenario of the run.
    assert Scenario.from_dict(params['run']) == offline_runs.scenario
    passive = read_metadata(offline_runs.passive_path)['panto_run']
    assert passive['control'] == 'off' and passive['parameter_digest'] != run['parameter_digest']


@pytest.mark.filterwarnings('ignore::DeprecationWarning')   # mcap_ros2.reader's own deprecation notice
def test_mcap_ros2_reader_decodes_every_message(offline_runs):
    from mcap_ros2.reader import read_ros2_messages
    counts, forces = {}, []
    for message in read_ros2_messages(str(offline_runs.active_path)):
        counts[message.channel.topic] = counts.get(message.channel.topic, 0) + 1
        if message.channel.topic == '/plant/contact_force':
            assert message.log_time_ns == message.ros_msg.header.stamp.sec * 10 ** 9 + message.ros_msg.header.stamp.nanosec
            forces.append(message.ros_msg.wrench.force.z)
        assert message.schema.encoding == 'ros2msg'
    assert counts == {**{t: offline_runs.active.steps + 1 for t in LOOP_TOPICS}, '/controller/gain': 1}
    np.testing.assert_array_equal(forces, offline_runs.active.contact_force_N)


def test_rosbags_reads_the_bare_mcap_file(offline_runs):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    path = pathlib.Path(offline_runs.active_path)
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        estimates = []
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)   # every message decodes (exact-size CDR)
            if connection.topic == '/estimator/state':
                estimates.append(message.position)
    assert counts == {**{t: offline_runs.active.steps + 1 for t in LOOP_TOPICS}, '/controller/gain': 1}
    assert types['/plant/contact_force'] == 'geometry_msgs/msg/WrenchStamped'
    assert types['/clock'] == 'rosgraph_msgs/msg/Clock'
    np.testing.assert_array_equal(np.array(estimates), offline_runs.active.estimated_state[:, 0::2])


def test_a_run_cut_short_reads_up_to_its_last_chunk(offline_runs, tmp_path):
    data = pathlib.Path(offline_runs.active_path).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    run = read_run(cut)
    assert not run.complete
    count = run[T.CONTACT_FORCE]['count']
    assert 0 < count < offline_runs.active.steps + 1
    np.testing.assert_array_equal(run[T.CONTACT_FORCE]['z'], offline_runs.active.contact_force_N[:count])


def test_writer_closes_the_file_when_the_run_fails(tmp_path):
    path = tmp_path / 'failed.mcap'

    def failing(outputs, commanded, loop):
        if outputs.step == 100:
            raise RuntimeError('stop')
    with pytest.raises(RuntimeError):
        run(Scenario(spans=3), on_step=failing, mcap_writer=lambda plant, scenario, gain, k_bar, thresholds:
            McapRunWriter(path, plant, scenario, gain, {'note': 'aborted'}))
    recorded = read_run(path)
    assert recorded.complete and recorded[T.CONTACT_FORCE]['count'] == 101
    assert recorded.metadata['panto_run']['note'] == 'aborted'
