"""The generic (slow-path) CDR encoder of the MCAP writer: mcap_ros2's, the one private API it uses.

mcap_ros2 has no public encoder factory for a schema text: :func:`dynamic_encoder` calls its
private ``mcap_ros2._dynamic.serialize_dynamic`` (mcap-ros2-support 0.6), which returns
``{type name: encode(dict or object) -> bytes}``. This module is the only place that touches it;
test_mcap_dynamic.py pins its behaviour, so an upgrade that moves it fails there, not in a run.
The loop's own messages never come here: :mod:`panto_msgs_py.cdr` writes them.
"""
import numpy as np
from mcap_ros2._dynamic import serialize_dynamic

from panto_msgs_py.msgdefs import message_definition


def dynamic_encoder(msg_type):
    """``encode(message) -> CDR bytes`` for ``pkg/msg/Type`` (a dict, or an object with its fields)."""
    return serialize_dynamic(msg_type, message_definition(msg_type))[msg_type]


def message_to_dict(message):
    """A generated ROS message object as the plain dict mcap_ros2's encoder takes.

    mcap_ros2 reads attributes too, but it cannot encode a ``byte`` field (rclpy holds it as a
    1-byte ``bytes``, e.g. ``DiagnosticStatus.level``), so objects go through this first.
    """
    out = {}
    for field_name in message.get_fields_and_field_types():
        value = getattr(message, field_name)
        if hasattr(value, 'get_fields_and_field_types'):
            value = message_to_dict(value)
        elif isinstance(value, bytes):
            value = value[0] if len(value) == 1 else value
        elif isinstance(value, (list, tuple)):
            if value and hasattr(value[0], 'get_fields_and_field_types'):
                value = [message_to_dict(item) for item in value]
            elif value and isinstance(value[0], bytes):
                value = b''.join(value)
            else:
                value = list(value)
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        out[field_name] = value
    return out
