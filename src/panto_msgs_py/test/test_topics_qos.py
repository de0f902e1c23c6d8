"""The topic table and the QoS profiles."""
import pytest

from panto_msgs_py import qos, topics
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.topics import TOPICS


EXPECTED = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    'plant/pantograph_state': 'sensor_msgs/msg/JointState',
    'plant/contact_force': 'geometry_msgs/msg/WrenchStamped',
    'plant/collector_acceleration': 'geometry_msgs/msg/AccelStamped',
    'plant/contact_point': 'geometry_msgs/msg/PointStamped',
    'plant/support_uplift': 'sensor_msgs/msg/JointState',
    'plant/applied_force': 'geometry_msgs/msg/WrenchStamped',
    'plant/loop_latency': 'sensor_msgs/msg/JointState',
    'sensors/displacement': 'sensor_msgs/msg/JointState',
    'estimator/state': 'sensor_msgs/msg/JointState',
    'controller/actuator_force': 'geometry_msgs/msg/WrenchStamped',
    'controller/gain': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def test_table_holds_every_topic_with_its_type():
    assert {name: spec.msg_type for name, spec in TOPICS.items()} == EXPECTED
    for name, spec in TOPICS.items():
        assert spec.name == name
        assert spec.producer in ('plant', 'sensors', 'estimator', 'controller', 'any')
        assert spec.description
        # The message class is importable without rclpy.init and is the declared type.
        cls = msg_class(spec)
        assert f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}' == spec.msg_type


def test_relative_names_grouped_by_producer():
    for name, spec in TOPICS.items():
        if name in ('/clock', '/diagnostics'):
            continue
        assert not name.startswith('/')
        assert name.split('/')[0] == spec.producer
    assert [s.name for s in topics.topics_by_producer('controller')] == ['controller/actuator_force', 'controller/gain']


def test_qos_policies():
    for name, spec in TOPICS.items():
        assert spec.qos.reliability == 'reliable'
        if name == 'controller/gain':
            assert (spec.qos.durability, spec.qos.depth) == ('transient_local', 1)
        else:
            assert spec.qos.durability == 'volatile'
            if name != '/diagnostics':
                assert spec.qos.depth >= 100
    with pytest.raises(ValueError, match='reliability'):
        qos.QosSpec(reliability='sometimes')


def test_qos_to_rclpy():
    rclpy_qos = pytest.importorskip('rclpy.qos')
    profile = qos_profile(TOPICS['controller/gain'])
    assert profile.durability == rclpy_qos.DurabilityPolicy.TRANSIENT_LOCAL
    assert profile.reliability == rclpy_qos.ReliabilityPolicy.RELIABLE
    assert profile.history == rclpy_qos.HistoryPolicy.KEEP_LAST and profile.depth == 1
    loop = qos_profile(TOPICS['plant/contact_force'])
    assert loop.durability == rclpy_qos.DurabilityPolicy.VOLATILE and loop.depth == 100


def test_offered_qos_yaml_is_rosbag2_v9_and_parsed_by_rosbags():
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2.metadata import parse_qos
    text = qos.offered_qos_profiles_yaml(qos.ONE_SHOT)
    assert text.splitlines()[:4] == ['- history: keep_last', '  depth: 1', '  reliability: reliable',
                                     '  durability: transient_local']
    [parsed] = parse_qos(text)
    assert parsed.history == QosHistory.KEEP_LAST and parsed.depth == 1
    assert parsed.reliability == QosReliability.RELIABLE
    assert parsed.durability == QosDurability.TRANSIENT_LOCAL
    assert parsed.deadline.sec == 9223372036 and parsed.deadline.nsec == 854775807


def test_joint_and_support_names():
    assert topics.joint_names(3) == ['collector', 'upper_frame', 'lower_frame']
    assert topics.joint_names(2) == ['mass_1', 'mass_2']
    assert topics.support_names(3) == ['support_0', 'support_1', 'support_2']
    with pytest.raises(ValueError):
        topics.joint_names(0)


def test_resolve_names():
    assert topics.resolve_topic_name('plant/contact_force') == '/plant/contact_force'
    assert topics.resolve_topic_name('plant/contact_force', '/train1/') == '/train1/plant/contact_force'
    assert topics.resolve_topic_name('/clock', '/train1') == '/clock'
    assert topics.topic_spec('/plant/contact_force') is TOPICS['plant/contact_force']
    with pytest.raises(KeyError):
        topics.topic_spec('plant/nothing')


def test_core_modules_import_without_rclpy():
    """Rule 7: every contract module but ros_*.py imports without rclpy or a ROS message package."""
    import pathlib
    import subprocess
    import sys
    package = pathlib.Path(__file__).resolve().parents[1] / 'panto_msgs_py'
    modules = sorted(f'panto_msgs_py.{path.stem}' for path in package.glob('*.py')
                     if not path.stem.startswith('ros_') and path.stem != '__init__')
    assert 'panto_msgs_py.cdr' in modules and 'panto_msgs_py.scenario_params' in modules
    ros = ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
           'builtin_interfaces', 'rcl_interfaces', 'rosidl_runtime_py')
    code = (f'import sys, importlib; [importlib.import_module(m) for m in {modules!r}]; '
            f'bad = sorted(m for m in sys.modules if m.split(".")[0] in {ros!r}); assert not bad, bad')
    subprocess.run([sys.executable, '-c', code], check=True)
