"""Validate a parameter dataclass built in Python with the same rules as its ROS parameters.

A settings class (``SensorSettings``, ``EstimatorSettings``, ``ControllerSettings``) is both a
node's parameter schema and a Python object a user builds in a notebook. ROS start-up checks the
values through :mod:`panto_msgs_py.param_schema`; :func:`check_fields` applies the very same
per-field checks (type, range, choices) on construction, so a bound exists once. Unlike a ROS
parameter, a Python ``int`` is accepted where a float is declared (``rho=300``) and stored as float.
"""
from panto_msgs_py.param_schema import check_value, parameter_specs


def check_fields(instance):
    """Check every ``param_field`` of the frozen dataclass ``instance``; raise a one-line PantoInputError."""
    for spec in parameter_specs(type(instance)):
        if len(spec.path) != 1:
            continue
        value = getattr(instance, spec.path[0])
        if spec.kind == 'double' and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
            object.__setattr__(instance, spec.path[0], value)
        check_value(spec, value)
