"""The recorder node: lock-step completeness in-process; SIGINT/SIGTERM finalise, SIGKILL leaves a prefix."""
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from panto_msgs_py import topics as T
from panto_msgs_py.recording import read_metadata, read_run
from panto_msgs_py.ros_node import ros_context, spin_until
from panto_msgs_py.ros_topics import msg_class, qos_profile
from ros_helpers import DT_NS, LOOP_TOPICS, StepPublisher

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')
STEPS = 400


def _recorder(context, output, **extra):
    from rclpy.parameter import Parameter

    from panto_sim.recorder_node import RecorderNode
    # record_feed off: these tests publish every loop topic themselves (ros_helpers.StepPublisher), as a
    # graph without feeds would (the feed: test_record_feed.py)
    overrides = [Parameter('output', value=str(output)), Parameter('line', value='beijing_tianjin'),
                 Parameter('spans', value=4), Parameter('seed', value=11), Parameter('record_feed', value=False)]
    overrides += [Parameter(name, value=value) for name, value in extra.items()]
    return RecorderNode(install_signal_handlers=False, context=context, parameter_overrides=overrides)


def test_lockstep_nothing_dropped_and_stamps_are_log_times(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    output = tmp_path / 'nested' / 'dir' / 'run.mcap'
    ready = tmp_path / 'ready'
    with ros_context() as context:
        recorder = _recorder(context, output, ready_file=str(ready))
        assert ready.read_text().strip() == str(output)
        source = rclpy.create_node('step_source', context=context)
        publisher = StepPublisher(source)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(recorder)
        executor.add_node(source)
        try:
            assert spin_until(executor, publisher.matched, 10.0)
            publisher.publish_gain()
            for k in range(STEPS):
                publisher.publish_step(k)
                # lock-step: the next step only once the recorder has every message of this one
                assert spin_until(executor, lambda: all(recorder.message_counts.get(t, 0) == k + 1
                                                        for t in LOOP_TOPICS), 5.0), k
            assert spin_until(executor, lambda: recorder.message_counts.get(T.CONTROLLER_GAIN) == 1, 5.0)
        finally:
            executor.shutdown()
            recorder.destroy_node()          # closes the file
            source.destroy_node()
    run = read_run(output)
    assert run.complete
    expected = np.arange(STEPS, dtype=np.int64) * DT_NS
    for topic in LOOP_TOPICS:
        assert run[topic]['count'] == STEPS, topic
        np.testing.assert_array_equal(run[topic]['log_time_ns'], expected)
        np.testing.assert_array_equal(run[topic]['t_ns'], expected)
    np.testing.assert_array_equal(run[T.CONTACT_FORCE]['z'], 100.0 + np.sin(0.01 * np.arange(STEPS)))
    assert run[T.CONTROLLER_GAIN]['count'] == 1 and run[T.CONTROLLER_GAIN]['gamma'][0] == 1.5
    meta = read_metadata(output)
    assert meta['panto_run']['seed'] == '11' and meta['panto_run']['mode'] == 'lockstep'
    assert meta['panto_run']['analysis_section_m'] == '[48.0, 144.0]'
    assert meta['panto_run_end']['controller_gamma'] == '1.5'
    assert 'panto_parameters' in meta


def test_bad_parameters_are_one_line(tmp_path):
    from panto_msgs_py.errors import PantoInputError
    with ros_context() as context:
        with pytest.raises(PantoInputError, match='output is required'):
            from panto_sim.recorder_node import RecorderNode
            RecorderNode(install_signal_handlers=False, context=context)
        with pytest.raises(PantoInputError, match="topics: 'plant/nothing' is not a panto topic"):
            _recorder(context, tmp_path / 'x.mcap', topics=['plant/nothing'])


# ----------------------------------------------------------------------------------- processes

def _start_recorder(tmp_path, name, *extra):
    env = dict(os.environ)
    env.setdefault('ROS_LOG_DIR', str(tmp_path / 'roslog'))
    output, ready = tmp_path / f'{name}.mcap', tmp_path / f'{name}.ready'
    command = [str(pathlib.Path(sys.executable).parent / 'panto-recorder'), '--ros-args',
               '-p', f'output:={output}', '-p', f'ready_file:={ready}', '-p', 'spans:=4',
               '-p', 'flush_period_s:=0.2', '-p', 'record_feed:=false', *extra]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 20.0
    while not ready.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert ready.exists(), process.communicate(timeout=5)
    return process, output


def _publish_steps(steps, settle_s=0.6):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    with ros_context() as context:
        node = rclpy.create_node('step_source', context=context)
        publisher = StepPublisher(node)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            assert spin_until(executor, publisher.matched, 15.0)
            spin_until(executor, lambda: False, 0.3)        # let the recorder's readers match too
            for k in range(steps):
                publisher.publish_step(k)
                executor.spin_once(timeout_sec=0.0005)
            for name, pub in publisher.pubs.items():      # (/clock also has a best-effort reader: no acks)
                assert name == T.CLOCK or pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
            spin_until(executor, lambda: False, settle_s)     # the recorder writes what it received
        finally:
            executor.shutdown()
            node.destroy_node()


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_finalise_the_file(tmp_path, signum):
    process, output = _start_recorder(tmp_path, f'sig{int(signum)}')
    try:
        _publish_steps(200)
        process.send_signal(signum)
        out, err = process.communicate(timeout=15)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode in (0, 128 + signum, -signum), err
    assert 'Traceback' not in err
    run = read_run(output)
    assert run.complete                                   # footer and summary written
    assert all(run[t]['count'] == 200 for t in LOOP_TOPICS), {t: run[t]['count'] for t in LOOP_TOPICS}
    from mcap.reader import make_reader
    with open(output, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    own_status = run[T.DIAGNOSTICS]['count'] if T.DIAGNOSTICS in run else 0   # the recorder's matching reports
    assert summary.statistics.message_count == 200 * len(LOOP_TOPICS) + own_status


def test_sigkill_leaves_a_readable_prefix(tmp_path):
    process, output = _start_recorder(tmp_path, 'killed')
    try:
        _publish_steps(300, settle_s=0.8)                    # > flush_period_s: the chunks are on disk
        process.kill()
        process.communicate(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    run = read_run(output)
    assert not run.complete
    counts = [run[t]['count'] for t in LOOP_TOPICS]
    assert min(counts) == 300, counts
    np.testing.assert_array_equal(run[T.CONTACT_FORCE]['t_ns'], np.arange(300) * DT_NS)



def test_plant_graph_ignores_the_recorder_and_waits_for_its_matches(tmp_path):
    """The recorder's subscriptions never complete the loop; wait_for_recorder holds step 0 until the
    recorder reports a matched publisher on every loop topic (its /diagnostics status)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from graph_testing import SCENARIO, overrides
    from panto_sim.plant_node import PlantNode
    with ros_context() as context:
        plant = PlantNode(context=context, parameter_overrides=overrides(dict(
            SCENARIO, distance_m=5.0, wait_for_recorder=True, startup_settle_s=0.0, record_feed=False)))
        recorder = _recorder(context, tmp_path / 'wait.mcap')
        other = rclpy.create_node('stand_ins', context=context)
        executor = SingleThreadedExecutor(context=context)
        for node in (plant, recorder, other):
            executor.add_node(node)
        try:
            spin_until(executor, lambda: False, 1.0)
            assert plant.phase == 'graph' and plant.outputs.step == 0
            assert plant.graph_missing() == f'subscriber on {T.PANTOGRAPH_STATE} (0/1)'   # the recorder's do not count
            assert recorder.unmatched_loop_topics == 3       # the plant's 7 topics matched; no sensors, estimator, controller
            # the other three writers and the loop's readers: the recorder reports 0, the plant starts
            for name in (T.DISPLACEMENT, T.ESTIMATOR_STATE, T.ACTUATOR_FORCE):
                spec = T.TOPICS[name]
                other.create_publisher(msg_class(spec), name, qos_profile(spec))
            for name in (T.PANTOGRAPH_STATE, T.DISPLACEMENT, T.ESTIMATOR_STATE, T.ACTUATOR_FORCE):
                spec = T.TOPICS[name]
                other.create_subscription(msg_class(spec), name, lambda msg: None, qos_profile(spec))
            assert spin_until(executor, lambda: plant.phase != 'graph', 10.0), plant.graph_missing()
            assert recorder.unmatched_loop_topics == 0 and plant.recorder_unmatched == 0
            assert plant._recorder_status_sub is None      # no /diagnostics callbacks once running
        finally:
            executor.shutdown()
            for node in (plant, recorder, other):
                node.destroy_node()


@pytest.mark.parametrize('control', [True, False], ids=['controlled', 'passive'])
def test_panto_run_carries_the_gain_the_controller_published(tmp_path, control):
    """panto_run holds the controller's own (K, gamma), received on controller/gain (TRANSIENT_LOCAL:
    the controller publishes it at start-up, before the recorder exists); a passive run has none."""
    import json
    import math

    from rclpy.executors import SingleThreadedExecutor

    from graph_testing import overrides
    from panto_controller.controller_node import ControllerNode
    gain_file = str(pathlib.Path(__file__).resolve().parents[1] / 'config' / 'gains' / 'beijing_tianjin_dsa380.yaml')
    output = tmp_path / 'gain.mcap'
    with ros_context() as context:
        controller = ControllerNode(context=context, parameter_overrides=overrides(
            {'gain_file': gain_file, 'control': control, 'spans': 4}))
        recorder = _recorder(context, output, control=control)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(controller)
        executor.add_node(recorder)
        try:
            if control:
                assert spin_until(executor, lambda: recorder.gain is not None, 10.0)
            else:
                spin_until(executor, lambda: False, 0.5)
        finally:
            executor.shutdown()
            recorder.destroy_node()
            controller.destroy_node()
    run = read_metadata(output)['panto_run']
    if control:
        assert len(controller.gain.K) == 6 and math.isfinite(controller.gain.gamma)
        assert json.loads(run['controller_gain']) == [float(v) for v in controller.gain.K]
        assert float(run["controller_gamma"]) == controller.gain.gamma and run['control'] == 'on'
    else:
        assert run['controller_gain'] == '[]' and run['controller_gamma'] == 'nan' and run['control'] == 'off'
