"""QoS profiles of panto, as plain data that imports without ROS.

Three profiles cover every topic (shared/notes/ros2-tooling.md, sections 4-5):

* ``CONTROL_LOOP``: RELIABLE, KEEP_LAST 100, VOLATILE. Lock-step publishes one message per step
  and waits for the answer, so 100 queued messages is far more than ever accumulates: none drops.
* ``ONE_SHOT``: RELIABLE, KEEP_LAST 1, TRANSIENT_LOCAL. Data published once (the controller gain)
  that a late subscriber, e.g. the recorder, must still receive.
* ``CLOCK``: RELIABLE, KEEP_LAST 100, VOLATILE. rclpy's TimeSource subscribes BEST_EFFORT depth 1,
  which is compatible with a reliable publisher; a reliable recorder still gets every tick.

panto_msgs_py.ros_topics.qos_profile builds the ``rclpy.qos.QoSProfile``;
:func:`offered_qos_profiles_yaml` gives the string rosbag2 (metadata version 9, Jazzy) stores in
the MCAP channel metadata ``offered_qos_profiles``.
"""
import dataclasses

import yaml

# RMW_DURATION_INFINITE as rosbag2 writes it (rmw/types.h: {9223372036, 854775807}).
_INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}

_RELIABILITIES = ('reliable', 'best_effort')
_DURABILITIES = ('volatile', 'transient_local')
_HISTORIES = ('keep_last', 'keep_all')


@dataclasses.dataclass(frozen=True)
class QosSpec:
    """The QoS policies panto sets; deadline, lifespan and liveliness stay at their defaults."""

    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'
    depth: int = 10

    def __post_init__(self):
        for field_name, allowed in (('reliability', _RELIABILITIES), ('durability', _DURABILITIES),
                                    ('history', _HISTORIES)):
            if getattr(self, field_name) not in allowed:
                raise ValueError(f'QosSpec.{field_name}={getattr(self, field_name)!r}: choose one of {", ".join(allowed)}')
        if not isinstance(self.depth, int) or self.depth < 1:
            raise ValueError(f'QosSpec.depth={self.depth!r} must be an integer >= 1')

    def to_rosbag2_dict(self):
        """One entry of rosbag2's ``offered_qos_profiles`` list, in rosbag2_storage's key order."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': dict(_INFINITE_DURATION),
            'lifespan': dict(_INFINITE_DURATION),
            'liveliness': 'automatic',
            'liveliness_lease_duration': dict(_INFINITE_DURATION),
            'avoid_ros_namespace_conventions': False,
        }


CONTROL_LOOP = QosSpec(reliability='reliable', durability='volatile', history='keep_last', depth=100)
ONE_SHOT = QosSpec(reliability='reliable', durability='transient_local', history='keep_last', depth=1)
CLOCK = QosSpec(reliability='reliable', durability='volatile', history='keep_last', depth=100)
DIAGNOSTICS = QosSpec(reliability='reliable', durability='volatile', history='keep_last', depth=10)


def offered_qos_profiles_yaml(*specs):
    """The YAML text of rosbag2's ``offered_qos_profiles`` (a sequence, one entry per publisher)."""
    return yaml.safe_dump([spec.to_rosbag2_dict() for spec in specs], sort_keys=False,
                          default_flow_style=False).strip()
