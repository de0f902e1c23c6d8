"""MCAP schemas and type hashes of the panto message types, read from the installed interfaces.

* :func:`message_definition` assembles rosbag2's full-text ``ros2msg`` schema from the installed
  ``.msg`` files (``<prefix>/share/<pkg>/msg/<Type>.msg``), as rosbag2's
  ``LocalMessageDefinitionSource::get_full_text`` does: the type's own text, then each dependency,
  depth first in sorted order and once only, after a line of 80 ``=`` and ``MSG: pkg/Type``.
* :func:`type_hash` reads the ``RIHS01_...`` hash from the type description file
  ``<prefix>/share/<pkg>/msg/<Type>.json`` that rosidl generates next to the ``.msg``; it is the
  hash rclpy reports in ``get_publishers_info_by_topic(...)[i].topic_type_hash`` and rosbags
  computes with ``typestore.hash_rihs01`` (both checked in the tests).

The bytes themselves are :mod:`panto_msgs_py.cdr`'s.
"""
import functools
import json
import os
import sys

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})


def share_directories():
    """Where installed interface packages live: the venv's share/ first, then AMENT_PREFIX_PATH."""
    directories = [os.path.join(sys.prefix, 'share')]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            directories.append(os.path.join(prefix, 'share'))
    return directories


def _split_type(msg_type):
    parts = msg_type.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'message type {msg_type!r} is not of the form pkg/msg/Type')


def _interface_file(msg_type, suffix):
    package, name = _split_type(msg_type)
    for share in share_directories():
        path = os.path.join(share, package, 'msg', name + suffix)
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f'no {name}{suffix} for {msg_type} under {", ".join(share_directories())}')


def _dependencies(package, text):
    """Complex field types of a .msg text as ``pkg/Type``, in sorted order."""
    found = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0]
        base = field_type.split('[', 1)[0].split('<=', 1)[0]
        if base in _PRIMITIVES:
            continue
        found.add(base if '/' in base else f'{package}/{base}')
    return sorted(found)


@functools.lru_cache(maxsize=None)
def message_definition(msg_type):
    """rosbag2's full-text ``ros2msg`` schema for ``pkg/msg/Type`` (comments kept)."""
    seen = set()

    def expand(dep_type):
        package, _ = _split_type(dep_type)
        with open(_interface_file(dep_type, '.msg'), encoding='utf-8') as stream:
            text = stream.read()
        out = text
        for dependency in _dependencies(package, text):
            if dependency not in seen:
                seen.add(dependency)
                out += '\n' + '=' * 80 + '\nMSG: ' + dependency + '\n' + expand(dependency)
        return out

    return expand(msg_type)


@functools.lru_cache(maxsize=None)
def type_hash(msg_type):
    """The ``RIHS01_<sha256>`` type hash of ``pkg/msg/Type`` from its installed .json description."""
    package, name = _split_type(msg_type)
    full_name = f'{package}/msg/{name}'
    with open(_interface_file(msg_type, '.json'), encoding='utf-8') as stream:
        description = json.load(stream)
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return entry['hash_string']
    raise KeyError(f'{full_name}: no type hash in its type description file')
