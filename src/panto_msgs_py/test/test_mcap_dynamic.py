"""Pins mcap_ros2's private encoder (panto_msgs_py.mcap_dynamic, the one place that uses it)."""
import mcap_ros2._dynamic

from panto_msgs_py import cdr
from panto_msgs_py.mcap_dynamic import dynamic_encoder, message_to_dict


def test_private_serialize_dynamic_is_there():
    assert callable(mcap_ros2._dynamic.serialize_dynamic)


def test_dynamic_encoder_writes_the_same_bytes_as_the_cdr_engine():
    # two independent encoders of the same message: mcap_ros2's generic one and panto's layout engine
    wrench = {'header': {'stamp': {'sec': 3, 'nanosec': 7}, 'frame_id': 'collector'},
              'wrench': {'force': {'x': 0.0, 'y': 0.0, 'z': 120.5}, 'torque': {'x': 0.0, 'y': 0.0, 'z': 0.0}}}
    assert dynamic_encoder('geometry_msgs/msg/WrenchStamped')(wrench) == cdr.encode_wrench_stamped(
        3_000_000_007, 'collector', (0.0, 0.0, 120.5))
    state = {'header': {'stamp': {'sec': 0, 'nanosec': 5}, 'frame_id': ''}, 'name': ['a', 'bb'],
             'position': [0.5, -1.0], 'velocity': [], 'effort': []}
    assert dynamic_encoder('sensor_msgs/msg/JointState')(state) == cdr.encode_joint_state(5, ('a', 'bb'), [0.5, -1.0])
    # an empty sequence between two filled ones (no velocity, but effort): each block at its own offset
    state['effort'] = [3.0, 4.0]
    assert dynamic_encoder('sensor_msgs/msg/JointState')(state) == cdr.encode_joint_state(
        5, ('a', 'bb'), [0.5, -1.0], (), [3.0, 4.0])


def test_message_to_dict_turns_byte_fields_into_ints():
    from diagnostic_msgs.msg import DiagnosticStatus
    status = message_to_dict(DiagnosticStatus(level=DiagnosticStatus.WARN, name='x'))
    assert status['level'] == 1 and status['name'] == 'x' and status['values'] == []
