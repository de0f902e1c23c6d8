"""The rcl command line read as rcl reads it, and the checks that refuse what rcl would silently drop.

rclpy ignores a ``-p`` / ``--params-file`` parameter that the node does not declare, so a typo
(``sped: 300.0``) would silently run at the default. :func:`command_line_overrides` lists the
overrides of an argv (``--params-file`` blocks with their node patterns, ``-p``);
:func:`check_command_line_overrides` applies the rule. Two more silent drops are refused:

* a ``-p`` value whose type differs from the params file's value of the same key is dropped by
  rcl (``--params-file sil.yaml -p speed:=abc`` runs at 280 km/h), so every ``-p`` value this
  node declares is read as rcl reads it (:func:`rcl_value`) and type/range checked against the
  node's schema (:func:`check_command_line_values`), params file or not;
* a block (or ``-p node:key:=``) naming a node that does not exist (``plantt:``) applies to
  nobody: :func:`check_node_names` refuses it with a did-you-mean.

Pure Python: the node passes its argv, its name and its schema (panto_msgs_py.ros_node).
"""
import difflib
import math
import re

import yaml

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.param_schema import (ROS_BUILTIN_PARAMETERS, check_value, flatten_mapping, parameter_specs,
                                        unknown_key_error)
from panto_msgs_py.record_feed import RecordFeedParameters
from panto_msgs_py.scenario_params import NODE_NAMES, ScenarioParameters

SCENARIO_PARAMETER_NAMES = frozenset(spec.name for spec in parameter_specs(ScenarioParameters)) | frozenset(
    spec.name for spec in parameter_specs(RecordFeedParameters))
"""What a ``/**`` key may name without this node declaring it: the scenario, and the graph-wide
``record_feed`` switch (panto_msgs_py.record_feed)."""

_ROS_FLAGS_WITH_VALUE = frozenset({'-p', '--param', '-r', '--remap', '--params-file', '--log-level',
                                   '--log-config-file', '--log-file-name', '-e', '--enclave'})


def _is_builtin(name):
    return name in ROS_BUILTIN_PARAMETERS or name.startswith('qos_overrides.')


def _yaml_blocks(data, path=()):
    """``(node pattern, {dotted name: value})`` of each ``ros__parameters`` block of a params file.

    As rcl reads it: the keys above ``ros__parameters`` join into the node name (``robot1: plant_b:``
    is ``/robot1/plant_b``), so ``/**``, ``plant`` and ``/ns/plant`` are all patterns.
    """
    if not isinstance(data, dict):
        return
    for key, value in data.items():
        if key == 'ros__parameters':
            pattern = '/' + '/'.join(str(part).strip('/') for part in path)
            yield pattern, flatten_mapping(value) if isinstance(value, dict) else {}
        elif isinstance(value, dict):
            yield from _yaml_blocks(value, path + (key,))


def _ros_arguments(argv):
    """``(flag, value)`` of every flag with a value inside the ``--ros-args`` sections of ``argv``."""
    in_ros = False
    tokens = list(argv or [])
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token == '--ros-args':
            in_ros = True
        elif token == '--':
            in_ros = False
        elif in_ros and token in _ROS_FLAGS_WITH_VALUE and i + 1 < len(tokens):
            yield token, tokens[i + 1]
            i += 1
        i += 1


def _override_target(value):
    """``(pattern, name, text)`` of a ``-p [node:]name:=text`` value (``/**`` without a node)."""
    target, _, text = value.partition(':=')
    node, _, name = target.rpartition(':')
    return ('/' + node.strip('/') if node else '/**'), name, text


def command_line_overrides(argv):
    """The parameter overrides in the ``--ros-args`` of ``argv``, in order: ``[(where, pattern, names)]``.

    ``--params-file PATH`` gives one entry per node block of the file (``where`` = ``PATH (block
    /**)``); ``-p name:=v`` has the pattern ``/**`` (rcl applies it to every node) and
    ``-p node:name:=v`` the node's. A file that does not parse is skipped: rcl has already read it.
    """
    found = []
    for flag, value in _ros_arguments(argv):
        if flag == '--params-file':
            try:
                with open(value, encoding='utf-8') as stream:
                    data = yaml.safe_load(stream)     # rcl reads the values; here only the keys matter
            except (OSError, yaml.YAMLError):
                data = None
            for pattern, names in _yaml_blocks(data):
                found.append((f'{value} (block {pattern})', pattern, sorted(names)))
        elif flag in ('-p', '--param') and ':=' in value:
            pattern, name, _ = _override_target(value)
            found.append((f'-p {value}', pattern, [name]))
    return found


def node_pattern_matches(pattern, fully_qualified_name):
    """Does an rcl node-name pattern (``/**``, ``/*/plant``, ``/ns/plant``) match ``/ns/plant``?"""
    regex = ''
    for token in pattern.strip('/').split('/'):
        if token == '**':
            regex += '(?:/[^/]+)*'
        elif token == '*':
            regex += '/[^/]+'
        else:
            regex += '/' + re.escape(token)
    return re.fullmatch(regex or '/', fully_qualified_name) is not None


def _names_a_node(pattern):
    """A block for one node by name (``plant``, ``/**/plant``), not a wildcard for all (``/**``)."""
    return pattern.rstrip('/').rsplit('/', 1)[-1] not in ('*', '**', '')


def check_command_line_overrides(argv, fully_qualified_name, declared, wildcard_names=None):
    """Refuse an override this node would silently ignore: raise one :class:`PantoInputError` line.

    rclpy ignores a parameter nobody declares, so ``sped: 300.0`` in a user's params file would
    silently run at the default speed. A key in this node's own block (or ``-p node:key:=``) must be
    ``declared`` by this node. A ``/**`` key (or a plain ``-p key:=``) must be declared by this node
    or be a field of :class:`~panto_msgs_py.scenario_params.ScenarioParameters` (``wildcard_names``,
    the default): the wildcard block is the scenario, every node reads what it needs of it, and
    this rule needs nothing but the contract (no node module is imported to learn other schemas).
    """
    declared = set(declared)
    if wildcard_names is None:
        wildcard_names = SCENARIO_PARAMETER_NAMES
    for where, pattern, names in command_line_overrides(argv):
        if not node_pattern_matches(pattern, fully_qualified_name):
            continue                       # another node's block: that node checks it
        for name in names:
            if name in declared or _is_builtin(name):
                continue
            if _names_a_node(pattern):
                raise unknown_key_error('', name, declared - ROS_BUILTIN_PARAMETERS, where)
            if name not in wildcard_names:
                raise unknown_key_error('', name, set(wildcard_names) | declared,
                                        f'{where}, which is no scenario parameter and not declared by this node')


# rcl_yaml_param_parser's plain-scalar booleans (parse.c, get_value): YAML 1.1 spellings.
_RCL_TRUE = frozenset({'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'})
_RCL_FALSE = frozenset({'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'})
_INT64 = (-2 ** 63, 2 ** 63 - 1)


def _rcl_scalar(text):
    """A plain YAML scalar typed as rcl's get_value types it: a bool spelling, then a whole
    ``strtol(text, &end, 0)`` (``0x10`` is 16, ``010`` octal 8), then a whole ``strtod`` (``1e5``
    is a float; ``.inf`` is not, and an overflow is not), else a string."""
    if text in _RCL_TRUE:
        return True
    if text in _RCL_FALSE:
        return False
    if '_' in text or text != text.strip():      # Python's int()/float() accept these, strtol/strtod do not
        return text
    number = None
    try:
        number = int(text, 0)
    except ValueError:
        if re.fullmatch(r'[+-]?0[0-7]+', text):   # strtol base 0: a leading 0 is octal
            number = int(text, 8)
    if number is not None and _INT64[0] <= number <= _INT64[1]:
        return number
    try:
        value = float(text)
    except ValueError:
        return text
    if math.isinf(value) and not re.fullmatch(r'[+-]?inf(inity)?', text, re.IGNORECASE):
        return text                               # strtod overflow: ERANGE, rcl keeps the string
    return value


def rcl_value(text):
    """The value rcl gives ``-p name:=text``: a quoted scalar is a string, ``[...]`` a list of scalars."""
    stripped = text.strip()
    if len(stripped) >= 2 and stripped[0] == stripped[-1] and stripped[0] in '\'"':
        return stripped[1:-1]
    if stripped.startswith('['):
        try:
            items = yaml.safe_load(stripped)
        except yaml.YAMLError:
            return text
        if isinstance(items, list):
            # re-typed one by one: PyYAML reads 1e5 as a string (YAML 1.1) where rcl reads a float
            return [_rcl_scalar(item) if isinstance(item, str) else item for item in items]
        return text
    return _rcl_scalar(text)


def _command_line_values(argv):
    """``[(where, pattern, name, value)]`` of the ``-p`` overrides of ``argv``'s ``--ros-args``."""
    found = []
    for flag, value in _ros_arguments(argv):
        if flag in ('-p', '--param') and ':=' in value:
            pattern, name, text = _override_target(value)
            found.append((f'-p {value}', pattern, name, rcl_value(text)))
    return found


def check_command_line_values(argv, fully_qualified_name, specs, held=None):
    """Type and range check every ``-p`` value of ``argv`` that applies to this node, as rcl reads it.

    rcl drops a ``-p`` value whose type differs from the params file's value of the same key
    (``--params-file sil.yaml -p spans:=3.5`` runs 12 spans), so the value the node finally gets
    says nothing about what was asked: the asked value is checked here, against ``specs``
    (the node's :func:`~panto_msgs_py.param_schema.parameter_specs`). Raises one
    :class:`PantoInputError` line, the same line the node prints without a params file.

    ``held`` (``{name: value}``, what rclpy holds for the node) adds the other silent drop: a
    plain ``-p name:=v`` of the right type loses to the node's own block of a params file (rcl
    applies ``/**`` first, the node's name after), so the last ``-p`` for a name must be what
    the node holds.
    """
    by_name = {spec.name: spec for spec in specs}
    last = {}
    for where, pattern, name, value in _command_line_values(argv):
        if name in by_name and node_pattern_matches(pattern, fully_qualified_name):
            check_value(by_name[name], value)
            last[name] = (where, pattern, value)
    node = fully_qualified_name.rstrip('/').rsplit('/', 1)[-1]
    for name, (where, pattern, value) in last.items():
        if held is None or name not in held:
            continue
        holding = list(held[name]) if isinstance(held[name], (list, tuple)) or hasattr(held[name], 'tolist') \
            else held[name]
        if holding != value and pattern == '/**':
            raise PantoInputError(f'{where} does not reach {node}: its own block in a params file sets '
                                  f'{name}={holding!r}, which rcl applies after -p; write '
                                  f'-p {node}:{where.partition(" ")[2]}')


def check_node_names(argv, fully_qualified_name, node_names=NODE_NAMES):
    """Refuse a params-file block or ``-p node:key:=`` naming a node that is not in the graph.

    rcl applies ``plantt: ros__parameters:`` to a node named ``plantt``: nobody, so the plant
    would silently run on its defaults. A pattern whose last part is neither a wildcard, one of
    ``node_names``, nor this node's own (possibly remapped) name is refused, with a did-you-mean.
    """
    own = fully_qualified_name.rstrip('/').rsplit('/', 1)[-1]
    known = set(node_names) | {own}
    for where, pattern, _ in command_line_overrides(argv):
        node = pattern.rstrip('/').rsplit('/', 1)[-1]
        if node in ('*', '**', '') or node in known:
            continue
        close = difflib.get_close_matches(node, sorted(known), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ''
        where = where.replace(f' (block {pattern})', '')
        raise PantoInputError(f"unknown node '{node}' in {where}: the panto nodes are "
                              f"{', '.join(node_names)}{hint}")
