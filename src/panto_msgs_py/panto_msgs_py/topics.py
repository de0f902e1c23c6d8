"""Every topic of the panto graph, in one table.

Names are relative and grouped by producer (``plant/...``, ``sensors/...``), so a namespace or a
remap moves the whole graph; only ``/clock`` and ``/diagnostics`` are absolute, as ROS expects.
All time series are stamped standard messages; the stamp is the simulated time t_k of the step.

Joint names (``pantograph_state``, ``sensors/displacement``, ``estimator/state``): mass 1 is the
collector (Zhang et al. 2019, Eq. 1), so a 3-mass pantograph uses ``collector, upper_frame,
lower_frame`` and any other count ``mass_1 ... mass_n`` (1-based, as in the paper). Support names
are ``support_<i>`` with i the 0-based mast index along the line (support i at x = i * span).
"""
import dataclasses

from panto_msgs_py import qos as _qos
from panto_msgs_py.qos import QosSpec

THREE_MASS_JOINT_NAMES = ('collector', 'upper_frame', 'lower_frame')
COLLECTOR_FRAME = 'collector'   # contact force, collector acceleration
TRACK_FRAME = 'track'           # contact point: x along the track from the line start, z height
ACTUATOR_FRAME = 'actuator'     # commanded and applied actuator force on the last mass


def joint_names(mass_count):
    """Joint names for a pantograph of ``mass_count`` lumped masses, collector first."""
    if not isinstance(mass_count, int) or mass_count < 1:
        raise ValueError(f'mass_count={mass_count!r} must be an integer >= 1')
    if mass_count == 3:
        return list(THREE_MASS_JOINT_NAMES)
    return [f'mass_{i}' for i in range(1, mass_count + 1)]


def support_names(support_count):
    """Names ``support_0 ... support_<n-1>`` of the contact-wire supports, in along-track order."""
    if not isinstance(support_count, int) or support_count < 0:
        raise ValueError(f'support_count={support_count!r} must be an integer >= 0')
    return [f'support_{i}' for i in range(support_count)]


@dataclasses.dataclass(frozen=True)
class TopicSpec:
    """A topic of the graph: name (relative unless it starts with /), ROS type, QoS and meaning."""

    name: str
    msg_type: str          # 'pkg/msg/Type', the MCAP schema name
    qos: QosSpec
    description: str
    producer: str          # 'plant', 'sensors', 'estimator', 'controller' or 'any'
    frame_id: str = ''     # header.frame_id the producer writes

    @property
    def package(self):
        return self.msg_type.split('/')[0]

    @property
    def type_name(self):
        return self.msg_type.split('/')[-1]

    def resolved(self, namespace='/'):
        """The fully qualified name under ``namespace`` (what a recorder or Foxglove sees)."""
        return resolve_topic_name(self.name, namespace)


def resolve_topic_name(name, namespace='/'):
    """``plant/x`` under ``/ns`` is ``/ns/plant/x``; absolute names are returned unchanged."""
    if name.startswith('/'):
        return name
    namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{namespace}/{name}'


CLOCK = '/clock'
PANTOGRAPH_STATE = 'plant/pantograph_state'
CONTACT_FORCE = 'plant/contact_force'
COLLECTOR_ACCELERATION = 'plant/collector_acceleration'
CONTACT_POINT = 'plant/contact_point'
SUPPORT_UPLIFT = 'plant/support_uplift'
APPLIED_FORCE = 'plant/applied_force'
LOOP_LATENCY = 'plant/loop_latency'
LOOP_LATENCY_STATUS = 'loop_latency'   # the plant's /diagnostics status <node>/loop_latency
DISPLACEMENT = 'sensors/displacement'
ESTIMATOR_STATE = 'estimator/state'
ACTUATOR_FORCE = 'controller/actuator_force'
CONTROLLER_GAIN = 'controller/gain'
DIAGNOSTICS = '/diagnostics'

_SPECS = (
    TopicSpec(CLOCK, 'rosgraph_msgs/msg/Clock', _qos.CLOCK,
              'simulated time t_k, published by the plant once per step (after the pantograph state)', 'plant'),
    TopicSpec(PANTOGRAPH_STATE, 'sensor_msgs/msg/JointState', _qos.CONTROL_LOOP,
              'true pantograph state: position [m] and velocity [m/s] of each mass, collector first; '
              'effort empty', 'plant'),
    TopicSpec(CONTACT_FORCE, 'geometry_msgs/msg/WrenchStamped', _qos.CONTROL_LOOP,
              'contact force on the collector, wrench.force.z [N]', 'plant', COLLECTOR_FRAME),
    TopicSpec(COLLECTOR_ACCELERATION, 'geometry_msgs/msg/AccelStamped', _qos.CONTROL_LOOP,
              'collector acceleration, accel.linear.z [m/s^2]', 'plant', COLLECTOR_FRAME),
    TopicSpec(CONTACT_POINT, 'geometry_msgs/msg/PointStamped', _qos.CONTROL_LOOP,
              'contact point: point.x along-track position [m], point.z contact-wire height there [m]', 'plant',
              TRACK_FRAME),
    TopicSpec(SUPPORT_UPLIFT, 'sensor_msgs/msg/JointState', _qos.CONTROL_LOOP,
              'contact-wire uplift at each support, position [m]; names support_<i>', 'plant'),
    TopicSpec(APPLIED_FORCE, 'geometry_msgs/msg/WrenchStamped', _qos.CONTROL_LOOP,
              'force the actuator actually applied on the last mass, wrench.force.z [N]', 'plant', ACTUATOR_FRAME),
    # A JointState (not std_msgs/Float64) because a panto time series is stamped: the recorder logs it
    # at t_k (leading_stamp_ns) and read_run gives it as arrays, like every other plant output.
    TopicSpec(LOOP_LATENCY, 'sensor_msgs/msg/JointState', _qos.CONTROL_LOOP,
              'wall-clock loop latency of each control instant t_k: from the publish of plant/pantograph_state '
              't_k to the arrival of controller/actuator_force t_k at the plant; batches of consecutive '
              'instants, name k_<step> and position = latency [s] (NaN: no force yet), stamped with the '
              "batch's last instant (panto_sim.loop_latency); both modes", 'plant'),
    TopicSpec(DISPLACEMENT, 'sensor_msgs/msg/JointState', _qos.CONTROL_LOOP,
              'measured displacements [m], position only', 'sensors'),
    TopicSpec(ESTIMATOR_STATE, 'sensor_msgs/msg/JointState', _qos.CONTROL_LOOP,
              'estimated positions [m] and velocities [m/s], stamped with the t_k of the measurement used',
              'estimator'),
    TopicSpec(ACTUATOR_FORCE, 'geometry_msgs/msg/WrenchStamped', _qos.CONTROL_LOOP,
              'commanded force on the last mass, wrench.force.z [N]; stamped with the t_k of the estimate '
              'it answers', 'controller', ACTUATOR_FRAME),
    TopicSpec(CONTROLLER_GAIN, 'std_msgs/msg/Float64MultiArray', _qos.ONE_SHOT,
              'state-feedback gain K then the H-infinity level gamma; layout labelled "K[n],gamma"', 'controller'),
    TopicSpec(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', _qos.DIAGNOSTICS,
              'per-node counts of dropped, malformed and stale messages', 'any'),
)

TOPICS = {spec.name: spec for spec in _SPECS}


def topics_by_producer(producer):
    """The :class:`TopicSpec` entries a producer publishes, in table order."""
    return [spec for spec in _SPECS if spec.producer == producer]


def topic_spec(name):
    """Look a topic up by relative or fully qualified (root namespace) name."""
    spec = TOPICS.get(name) or TOPICS.get(name.lstrip('/'))
    if spec is None:
        raise KeyError(f'unknown panto topic {name!r}; known: {", ".join(TOPICS)}')
    return spec
