"""One strict YAML loader for every file the project reads (line, pantograph, gain, stiffness, ...).

PyYAML's ``safe_load`` follows YAML 1.1: ``1e5`` is a string, ``yes``/``on`` are booleans, ``010``
is octal, and anchors/aliases expand without bound (a 3 KB "billion laughs" file takes gigabytes).
This loader reads the YAML 1.2 core schema (YAML 1.2.2, sec. 10.3.2) instead:

* numbers: ``1e5``, ``2.7e4``, ``.5``, ``1.0e10`` are floats; ``010`` is ten; ``0x1F``/``0o17`` ints;
  ``.inf``/``.nan`` floats;
* booleans only ``true``/``false`` (also ``True``/``TRUE``...); ``yes``/``no``/``on``/``off`` are strings;
* no timestamps (a date stays a string);
* anchors and aliases are refused, duplicate keys are refused;
* the file size (:data:`MAX_FILE_BYTES`) is checked before parsing and the nesting depth
  (:data:`MAX_DEPTH`) while composing, so no input reaches Python's recursion limit;
* bytes that are not UTF-8, and NUL bytes, are refused.

Every failure is one :class:`~panto_msgs_py.errors.PantoInputError` line naming the file, e.g.
``my.yaml: aliases are not allowed at line 3``.
"""
import math
import os
import re

import yaml

from panto_msgs_py.errors import PantoInputError

#: Largest file read (bytes): the biggest shipped config file is a few KB.
MAX_FILE_BYTES = 1024 * 1024
#: Deepest nesting of mappings and sequences: shipped files nest 3 deep.
MAX_DEPTH = 32


class _Refused(yaml.YAMLError):
    """A rule of this loader was broken at ``mark``."""

    def __init__(self, problem, mark):
        super().__init__(problem)
        self.problem = problem
        self.problem_mark = mark


# YAML 1.2 core schema, sec. 10.3.2 (tag resolution), in the order the specification lists them.
_CORE_RESOLVERS = (
    ('tag:yaml.org,2002:null', r'^(?:~|null|Null|NULL|)$', list('~nN') + ['']),
    ('tag:yaml.org,2002:bool', r'^(?:true|True|TRUE|false|False|FALSE)$', list('tTfF')),
    ('tag:yaml.org,2002:int', r'^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$', list('-+0123456789')),
    ('tag:yaml.org,2002:float',
     r'^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$',
     list('-+0123456789.')),
)


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with the YAML 1.2 core schema, no aliases, no duplicate keys and a depth limit."""

    yaml_implicit_resolvers = {}   # a fresh table: none of SafeLoader's YAML 1.1 resolvers

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            raise _Refused('aliases are not allowed', self.peek_event().start_mark)
        event = self.peek_event()
        if getattr(event, 'anchor', None) is not None:
            raise _Refused('aliases are not allowed (anchor &{})'.format(event.anchor), event.start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refused(f'nesting deeper than {MAX_DEPTH} levels', event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:
                raise _Refused('a mapping key must be a plain value', key_node.start_mark) from None
            if duplicate:
                raise _Refused(f'duplicate key {key!r}', key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):
        text = self.construct_scalar(node)
        if text.startswith('0o'):
            return int(text[2:], 8)
        if text.startswith('0x'):
            return int(text[2:], 16)
        return int(text, 10)

    def construct_yaml_float(self, node):
        text = self.construct_scalar(node).lower()
        if text.lstrip('+-') == '.inf':
            return -math.inf if text.startswith('-') else math.inf
        if text == '.nan':
            return math.nan
        return float(text)

    def construct_yaml_bool(self, node):
        return self.construct_scalar(node).lower() == 'true'


for _tag, _pattern, _first in _CORE_RESOLVERS:
    StrictLoader.add_implicit_resolver(_tag, re.compile(_pattern), _first)
StrictLoader.add_constructor('tag:yaml.org,2002:int', StrictLoader.construct_yaml_int)
StrictLoader.add_constructor('tag:yaml.org,2002:float', StrictLoader.construct_yaml_float)
StrictLoader.add_constructor('tag:yaml.org,2002:bool', StrictLoader.construct_yaml_bool)
# YAML 1.1 only: no timestamps, no sets, no !!binary/!!omap/!!pairs (an explicit tag of these is refused).
for _tag in ('timestamp', 'set', 'binary', 'omap', 'pairs'):
    StrictLoader.yaml_constructors.pop(f'tag:yaml.org,2002:{_tag}', None)   # our copy (add_constructor made it)


def _where(error):
    mark = getattr(error, 'problem_mark', None) or getattr(error, 'context_mark', None)
    return f' at line {mark.line + 1}' if mark is not None else ''


def parse_strict_yaml(text, source='<string>'):
    """Parse YAML ``text`` with :class:`StrictLoader`; ``source`` names it in the one-line error."""
    if '\x00' in text:
        raise PantoInputError(f'{source}: is not a text file (NUL byte at offset {text.index(chr(0))})')
    try:
        return yaml.load(text, Loader=StrictLoader)   # noqa: S506 - StrictLoader is a SafeLoader
    except _Refused as error:
        raise PantoInputError(f'{source}: {error.problem}{_where(error)}') from None
    except yaml.constructor.ConstructorError as error:
        problem = ' '.join(str(error.problem or 'cannot read a value').split())
        raise PantoInputError(f'{source}: {problem}{_where(error)}') from None
    except yaml.YAMLError as error:
        raise PantoInputError(f'{source}: malformed YAML{_where(error)}') from None
    except RecursionError:      # not reachable with MAX_DEPTH; kept so no input ever gives a traceback
        raise PantoInputError(f'{source}: nesting deeper than {MAX_DEPTH} levels') from None


def load_strict_yaml(path, *, max_bytes=MAX_FILE_BYTES):
    """Read and parse the YAML file ``path``: size checked first, then UTF-8, then the strict parse."""
    try:
        size = os.path.getsize(path)
        if size > max_bytes:
            raise PantoInputError(f'{path}: {size} bytes is larger than the {max_bytes} bytes allowed for a YAML file')
        with open(path, 'rb') as stream:
            raw = stream.read(max_bytes + 1)
    except OSError as error:
        raise PantoInputError(f'{path}: cannot read ({error.strerror})') from None
    if len(raw) > max_bytes:     # grew between the size check and the read
        raise PantoInputError(f'{path}: larger than the {max_bytes} bytes allowed for a YAML file')
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as error:
        raise PantoInputError(f'{path}: is not UTF-8 text (undecodable byte at offset {error.start})') from None
    return parse_strict_yaml(text, str(path))


def refuse_bool(name, value):
    """Return ``value`` unless it is a boolean: ``true`` where a number goes is an error, not 1."""
    if isinstance(value, bool):
        raise PantoInputError(f'{name}={str(value).lower()} is a boolean; a number is expected')
    return value
