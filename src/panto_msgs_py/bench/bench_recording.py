"""Time MCAP writing and reading the way the offline runner uses it (10 topics x N steps).

    .venv/bin/python src/panto_msgs_py/bench/bench_recording.py [steps]

Prints microseconds per message for the fast path (``write_*``), for ``write()`` of prebuilt ROS
message objects and of dicts (mcap_ros2 encoder), and for ``read_run``.
"""
import os
import sys
import tempfile
import time

import numpy as np

from panto_msgs_py import ros_convert, stamps
from panto_msgs_py import topics
from panto_msgs_py.mcap_writer import RunRecorder
from panto_msgs_py.recording import read_run


def fast_path(path, steps):
    names, supports = topics.joint_names(3), topics.support_names(10)
    x, v, uplift = np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]), np.zeros(10)
    start = time.perf_counter()
    with RunRecorder(path) as recorder:
        for k in range(steps):
            t = stamps.time_ns_from_step(k, 500_000)
            recorder.write_clock(t)
            recorder.write_joint_state(topics.PANTOGRAPH_STATE, t, names, x, v)
            recorder.write_wrench_z(topics.CONTACT_FORCE, t, 120.0)
            recorder.write_accel_z(topics.COLLECTOR_ACCELERATION, t, 1.0)
            recorder.write_point(topics.CONTACT_POINT, t, 0.1 * k, 0.0, 5.3)
            recorder.write_joint_state(topics.SUPPORT_UPLIFT, t, supports, uplift)
            recorder.write_wrench_z(topics.APPLIED_FORCE, t, 3.0)
            recorder.write_joint_state(topics.DISPLACEMENT, t, names, x)
            recorder.write_joint_state(topics.ESTIMATOR_STATE, t, names, x, v)
            recorder.write_wrench_z(topics.ACTUATOR_FORCE, t, 3.0)
        count = sum(recorder.message_counts.values())
    return (time.perf_counter() - start) / count * 1e6, count


def generic(path, steps, as_dict):
    names = topics.joint_names(3)
    state = ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(0), names, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    force = ros_convert.wrench_z_msg(ros_convert.stamp_from_ns(0), 'collector', 120.0)
    if as_dict:
        from panto_msgs_py.mcap_dynamic import message_to_dict
        state, force = message_to_dict(state), message_to_dict(force)
    start = time.perf_counter()
    with RunRecorder(path) as recorder:
        for k in range(steps):
            recorder.write(topics.PANTOGRAPH_STATE, state, k)
            recorder.write(topics.CONTACT_FORCE, force, k)
    return (time.perf_counter() - start) / (2 * steps) * 1e6


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, 'bench.mcap')
        per_message, count = fast_path(path, steps)
        size = os.path.getsize(path)
        start = time.perf_counter()
        read_run(path)
        read_us = (time.perf_counter() - start) / count * 1e6
        print(f'fast path write_*: {per_message:.1f} us/message ({count} messages, {size / count:.1f} B/message on disk)')
        print(f'read_run:          {read_us:.1f} us/message')
        print(f'write(ROS object): {generic(path, steps // 2, as_dict=False):.1f} us/message (JointState + WrenchStamped)')
        print(f'write(dict):       {generic(path, steps // 2, as_dict=True):.1f} us/message')


if __name__ == '__main__':
    main()
