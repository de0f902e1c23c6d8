"""One frozen dataclass per node, turned into declared ROS parameters (and back, without ROS).

A field is declared with :func:`param_field` (description, SI unit, bounds or choices, read-only);
a field whose type is itself such a dataclass, declared with :func:`param_group`, becomes a
dotted group (``pantograph.name``). Supported types: ``float, int, bool, str`` and lists (or
``tuple[T, ...]``) of them; bounds and choices apply to every entry of a list.

* :func:`panto_msgs_py.ros_params.declare_from_dataclass` declares every field on a node with a ``ParameterDescriptor``
  (FloatingPointRange / IntegerRange where bounded, so rclpy also refuses bad runtime sets), reads
  the values back, validates them (type, range, choices, finiteness) and builds the instance, whose
  ``__post_init__`` runs the cross-field rules. Every failure is one :class:`PantoInputError`
  line, e.g. ``speed=900.0 km/h is outside the allowed range [1, 500] km/h``.
* :func:`from_mapping` / :func:`load_parameters` build the same instance from a YAML
  ``ros__parameters`` block with the same checks, for the offline runner and the tests.
* :func:`yaml_keys_match` fails on a key that is not a declared field: rclpy ignores those
  silently, so a misspelled key would otherwise go unnoticed.
* :func:`panto_msgs_py.param_overrides.check_command_line_overrides` does the same for a node's
  own command line (``--params-file`` blocks and ``-p``).

ROS types are strict, and so is this module: a float parameter written ``7`` (an integer) is
refused with the hint to write ``7.0``, both from YAML files and from ``-p name:=7``.
"""
import array
import dataclasses
import difflib
import math
import typing

from panto_msgs_py.config import load_yaml_mapping
from panto_msgs_py.errors import PantoInputError

_META_KEY = 'panto_param'
_GROUP_KEY = 'panto_group'
ROS_BUILTIN_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


class _Required:
    def __repr__(self):
        return 'REQUIRED'


REQUIRED = _Required()
"""Default of a field that has none: the value must come from the parameters file or ``-p``."""


@dataclasses.dataclass(frozen=True)
class ParamMeta:
    """What :func:`param_field` stores in the field metadata."""

    description: str
    unit: str = ''
    low: typing.Optional[float] = None
    high: typing.Optional[float] = None
    choices: typing.Optional[tuple] = None
    read_only: bool = False
    low_open: bool = False
    high_open: bool = False


def param_field(default, description, unit='', low=None, high=None, choices=None, read_only=False, *,
                low_open=False, high_open=False):
    """A dataclass field that is a ROS parameter.

    ``low``/``high`` bound numbers (inclusive; ``low_open``/``high_open`` make a bound strict,
    which panto checks itself since ROS ranges are inclusive); ``choices`` lists the allowed
    strings; ``read_only`` parameters cannot change after start-up. ``default`` may be
    :data:`REQUIRED`; a list default is copied for each instance.
    """
    meta = ParamMeta(description=description, unit=unit, low=low, high=high,
                     choices=tuple(choices) if choices is not None else None, read_only=read_only,
                     low_open=low_open, high_open=high_open)
    metadata = {_META_KEY: meta}
    if default is REQUIRED:
        return dataclasses.field(kw_only=True, metadata=metadata)
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def param_group(cls, description=''):
    """A field holding a nested parameter dataclass: its fields become ``<field>.<name>``."""
    return dataclasses.field(default_factory=cls, metadata={_GROUP_KEY: description})


# ------------------------------------------------------------------------------------- schema

_SCALAR_KINDS = {float: 'double', int: 'integer', bool: 'bool', str: 'string'}
_KIND_TEXT = {
    'double': 'a float', 'integer': 'an integer', 'bool': 'a bool', 'string': 'a string',
    'double_array': 'a list of floats', 'integer_array': 'a list of integers',
    'bool_array': 'a list of bools', 'string_array': 'a list of strings',
}


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: dotted ``name``, ROS kind, default, metadata and container type."""

    name: str
    path: tuple          # attribute names from the root dataclass
    kind: str            # 'double', 'integer', 'bool', 'string' or '<scalar>_array'
    default: object
    meta: ParamMeta
    container: type = None   # list or tuple for array kinds

    @property
    def required(self):
        return self.default is REQUIRED


def _kind_of(annotation, where):
    if annotation in _SCALAR_KINDS:
        return _SCALAR_KINDS[annotation], None
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (list, tuple):
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            raise TypeError(f'{where}: use tuple[T, ...] for a parameter list, not {annotation}')
        if args and args[0] in _SCALAR_KINDS:
            return _SCALAR_KINDS[args[0]] + '_array', origin
    raise TypeError(f'{where}: parameter type {annotation!r} is not supported '
                    '(float, int, bool, str or a list of them)')


def parameter_specs(cls, prefix=''):
    """The flat list of :class:`ParamSpec` of a parameter dataclass, groups expanded, in field order."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f'{cls!r} is not a dataclass')
    hints = typing.get_type_hints(cls)
    specs = []
    for field in dataclasses.fields(cls):
        name = f'{prefix}{field.name}'
        if _GROUP_KEY in field.metadata:
            group = hints[field.name]
            specs.extend(dataclasses.replace(spec, path=(field.name,) + spec.path)
                         for spec in parameter_specs(group, prefix=f'{name}.'))
            continue
        meta = field.metadata.get(_META_KEY)
        if meta is None:
            raise TypeError(f'{cls.__name__}.{field.name}: declare it with param_field() or param_group()')
        kind, container = _kind_of(hints[field.name], f'{cls.__name__}.{field.name}')
        if field.default is not dataclasses.MISSING:
            default = field.default
        elif field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        else:
            default = REQUIRED
        spec = ParamSpec(name=name, path=(field.name,), kind=kind, default=default, meta=meta, container=container)
        if not spec.required:
            spec = dataclasses.replace(spec, default=check_value(spec, default))   # a bad default is a bug
        specs.append(spec)
    return specs


# ---------------------------------------------------------------------------------- validation

def _value_text(value, unit):
    return f'{value!r} {unit}' if unit else repr(value)


def _type_name(value):
    if isinstance(value, bool):
        return 'a bool'
    if isinstance(value, int):
        return 'an integer'
    if isinstance(value, float):
        return 'a float'
    if isinstance(value, str):
        return 'a string'
    if isinstance(value, (list, tuple, array.array)):
        return 'a list'
    return f'a {type(value).__name__}'


def _check_scalar(name, kind, value, meta):
    unit = meta.unit
    if kind == 'double':
        if isinstance(value, int) and not isinstance(value, bool):
            raise PantoInputError(f'{name}={value!r} is an integer, expected a float: write {float(value)!r}')
        if not isinstance(value, float):
            raise PantoInputError(f'{name}={value!r} is {_type_name(value)}, expected a float')
        if not math.isfinite(value):
            raise PantoInputError(f'{name}={value!r} must be a finite number')
    elif kind == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            raise PantoInputError(f'{name}={value!r} is {_type_name(value)}, expected an integer')
    elif kind == 'bool':
        if not isinstance(value, bool):
            raise PantoInputError(f'{name}={value!r} is {_type_name(value)}, expected a bool (true or false)')
        return value
    elif kind == 'string':
        if not isinstance(value, str):
            raise PantoInputError(f'{name}={value!r} is {_type_name(value)}, expected a string')
        if meta.choices is not None and value not in meta.choices:
            raise PantoInputError(f'{name}={value!r} is not allowed: choose one of {", ".join(map(str, meta.choices))}')
        return value
    low, high = meta.low, meta.high
    too_low = low is not None and (value <= low if meta.low_open else value < low)
    too_high = high is not None and (value >= high if meta.high_open else value > high)
    if too_low or too_high:
        unit_text = f' {unit}' if unit else ''
        left, right = '(' if meta.low_open or low is None else '[', ')' if meta.high_open or high is None else ']'
        low_text = '-inf' if low is None else f'{low:g}'
        high_text = 'inf' if high is None else f'{high:g}'
        raise PantoInputError(f'{name}={_value_text(value, unit)} is outside the allowed range '
                              f'{left}{low_text}, {high_text}{right}{unit_text}')
    return value


def check_value(spec, value):
    """Return ``value`` in the field's Python form, or raise one :class:`PantoInputError` line."""
    if not spec.kind.endswith('_array'):
        return _check_scalar(spec.name, spec.kind, value, spec.meta)
    if not isinstance(value, (list, tuple, array.array)):
        raise PantoInputError(f'{spec.name}={value!r} is {_type_name(value)}, expected {_KIND_TEXT[spec.kind]}')
    element_kind = spec.kind[:-len('_array')]
    checked = [_check_scalar(f'{spec.name}[{i}]', element_kind, item, spec.meta) for i, item in enumerate(value)]
    return spec.container(checked)


def build_instance(cls, values, prefix_path=()):
    """Instantiate ``cls`` from ``{path tuple: value}``; nested groups first. __post_init__ runs."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for field in dataclasses.fields(cls):
        path = prefix_path + (field.name,)
        if _GROUP_KEY in field.metadata:
            kwargs[field.name] = build_instance(hints[field.name], values, path)
        elif path in values:
            kwargs[field.name] = values[path]
    return cls(**kwargs)


def flatten_mapping(mapping, prefix=''):
    """``{'a': {'b': 1}}`` -> ``{'a.b': 1}`` (how ROS turns nested YAML into dotted names)."""
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_mapping(value, prefix=f'{name}.'))
        else:
            flat[name] = value
    return flat


def unknown_key_error(where, key, known, source=''):
    close = difflib.get_close_matches(key, sorted(known), n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ''
    source = f' in {source}' if source else ''
    return PantoInputError(f"{where}unknown parameter '{key}'{source}{hint}")


def from_mapping(cls, mapping, where=''):
    """Build ``cls`` from a (nested or dotted) mapping with the checks ROS start-up applies.

    Keys not given take their defaults; an unknown key, a wrong type, a value out of range or a
    missing :data:`REQUIRED` value raises :class:`PantoInputError` (prefixed by ``where``).
    """
    where = f'{where}: ' if where else ''
    flat = flatten_mapping(mapping)
    specs = parameter_specs(cls)
    by_name = {spec.name: spec for spec in specs}
    for key in flat:
        if key not in by_name and key not in ROS_BUILTIN_PARAMETERS and not key.startswith('qos_overrides.'):
            raise unknown_key_error(where, key, by_name)
    values = {}
    for spec in specs:
        if spec.name in flat:
            try:
                values[spec.path] = check_value(spec, flat[spec.name])
            except PantoInputError as error:
                raise PantoInputError(f'{where}{error}') from None
        elif spec.required:
            raise PantoInputError(f'{where}{spec.name} is required ({spec.meta.description}) and has no value')
        else:
            values[spec.path] = spec.default
    return build_instance(cls, values)


def as_parameter_dict(instance):
    """``{dotted name: value}`` of a parameter dataclass instance (lists as lists), for logs and digests."""
    result = {}
    for spec in parameter_specs(type(instance)):
        value = instance
        for attribute in spec.path:
            value = getattr(value, attribute)
        result[spec.name] = list(value) if isinstance(value, tuple) else value
    return result


def updated(instance, changes, where=''):
    """A new instance with ``changes`` (``{dotted name: value}``) applied and every check re-run.

    For a node's on-set-parameters callback: validate the whole new set, then swap it in.
    """
    values = as_parameter_dict(instance)
    values.update(changes)
    return from_mapping(type(instance), values, where=where)


# ------------------------------------------------------------------------------------ YAML files

def _node_block(data, yaml_path, node_name):
    for key in (node_name, '/' + node_name.lstrip('/')):
        if key in data:
            block = data[key]
            break
    else:
        raise PantoInputError(f"{yaml_path}: no '{node_name}:' block (found {', '.join(map(str, data)) or 'nothing'})")
    if not isinstance(block, dict) or not isinstance(block.get('ros__parameters'), dict):
        raise PantoInputError(f"{yaml_path}: {node_name}: expected 'ros__parameters:' holding a mapping")
    extra = sorted(set(block) - {'ros__parameters'})
    if extra:
        raise PantoInputError(f"{yaml_path}: {node_name}: unexpected key '{extra[0]}' beside ros__parameters")
    return block['ros__parameters']


def yaml_keys_match(cls, yaml_path, node_name):
    """Check the ``<node_name>: ros__parameters:`` block of a params file against ``cls``.

    Every key must be a declared field (or a ROS built-in such as ``use_sim_time``) and hold a
    value of the right type within range; returns the sorted dotted keys found. The ``/**``
    block is not checked here: it applies to every node.
    """
    parameters = _node_block(load_yaml_mapping(yaml_path), yaml_path, node_name)
    from_mapping(cls, parameters, where=f'{yaml_path}: {node_name}')
    return sorted(flatten_mapping(parameters))


def load_parameters(cls, yaml_path, node_name):
    """The instance a node named ``node_name`` would build from this params file (``/**`` then its block)."""
    data = load_yaml_mapping(yaml_path)
    known = {spec.name for spec in parameter_specs(cls)}
    merged = {}
    wildcard = data.get('/**', {}).get('ros__parameters', {}) if isinstance(data.get('/**'), dict) else {}
    merged.update({key: value for key, value in flatten_mapping(wildcard).items() if key in known})
    merged.update(flatten_mapping(_node_block(data, yaml_path, node_name)))
    return from_mapping(cls, merged, where=f'{yaml_path}: {node_name}')
