"""A parameter dataclass (panto_msgs_py.param_schema) declared on an rclpy node, with descriptors.

:func:`declare_from_dataclass` declares every field on a node with a ``ParameterDescriptor``
(FloatingPointRange / IntegerRange where bounded, so rclpy also refuses bad runtime sets), reads
the values back, validates them (type, range, choices, finiteness) and builds the instance, whose
``__post_init__`` runs the cross-field rules. Every failure is one :class:`PantoInputError` line.
"""
import array
import dataclasses
import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterUninitializedException)
from rclpy.parameter import Parameter

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.param_schema import build_instance, check_value, parameter_specs
from panto_msgs_py.ros_clock import parameter_overrides

_INT64_MIN, _INT64_MAX = -2 ** 63, 2 ** 63 - 1


def _descriptor(spec):
    meta = spec.meta
    description = f'{meta.description} [{meta.unit}]' if meta.unit else meta.description
    constraints = []
    if meta.choices is not None:
        constraints.append('one of: ' + ', '.join(map(str, meta.choices)))
    if meta.low_open and meta.low is not None:
        constraints.append(f'> {meta.low:g}')
    if meta.high_open and meta.high is not None:
        constraints.append(f'< {meta.high:g}')
    if spec.kind.endswith('_array') and (meta.low is not None or meta.high is not None):
        low = '-inf' if meta.low is None else f'{meta.low:g}'
        high = 'inf' if meta.high is None else f'{meta.high:g}'
        constraints.append(f'each entry in [{low}, {high}]' + (f' {meta.unit}' if meta.unit else ''))
    descriptor = ParameterDescriptor(description=description, read_only=meta.read_only,
                                     additional_constraints='; '.join(constraints))
    if meta.low is not None or meta.high is not None:
        if spec.kind == 'double':
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if meta.low is None else float(meta.low),
                to_value=math.inf if meta.high is None else float(meta.high), step=0.0)]
        elif spec.kind == 'integer':
            descriptor.integer_range = [IntegerRange(
                from_value=_INT64_MIN if meta.low is None else math.ceil(meta.low),
                to_value=_INT64_MAX if meta.high is None else math.floor(meta.high), step=0)]
    return descriptor


def _ros_type(kind):
    return getattr(Parameter.Type, kind.upper())


def _one_line(error):
    return ' '.join(str(error).split())


def declare_from_dataclass(node, cls, prefix=''):
    """Declare every field of ``cls`` on ``node`` (names ``<prefix><field>``), validate, return the instance.

    Raises :class:`PantoInputError` with one line naming the parameter, the value and what is
    allowed, whether rclpy refused the override at declaration (type, descriptor range) or panto's
    checks did (open bounds, choices, finiteness, list entries, required values, ``__post_init__``).
    """
    specs = parameter_specs(cls)
    overrides = parameter_overrides(node)   # the -p/--params-file values rclpy holds
    values = {}
    for spec in specs:
        name = f'{prefix}{spec.name}'
        named = dataclasses.replace(spec, name=name)
        declare_default = spec.default
        if spec.required or (spec.kind.endswith('_array') and len(spec.default) == 0):
            declare_default = _ros_type(spec.kind)   # an empty list has no ROS type of its own
        elif spec.container is tuple:
            declare_default = list(spec.default)
        try:
            node.declare_parameter(name, declare_default, _descriptor(spec))
            value = node.get_parameter(name).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            if name in overrides:
                check_value(named, overrides[name].value)   # raises the one-line explanation
            raise PantoInputError(f'{name}: {_one_line(error)}') from None
        except ParameterUninitializedException:
            value = None
        if value is None:
            if spec.required:
                raise PantoInputError(f'{name} is required ({spec.meta.description}) and has no value: '
                                      f'set it in the parameters file or with -p {node.get_name()}:{name}:=...')
            value = spec.default
        values[spec.path] = check_value(named, list(value) if isinstance(value, array.array) else value)
    return build_instance(cls, values)


