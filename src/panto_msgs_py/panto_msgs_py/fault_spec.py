"""A faults file (``config/faults/*.yaml``) parsed into a frozen :class:`FaultSpec`.

The spec is pure data, in the contract package because three stages read it: the plant side
(sensor and actuator faults, :mod:`panto_sim.faults`) and the two sending nodes of the graph's
links (``sensors`` and ``controller``, :mod:`panto_msgs_py.link_faults`). Layout::

    sensors:                       # per channel (mass index 0 = collector ... n-1)
      - {kind: dropout, channel: 0, probability: 0.02, burst_steps: 5}
      - {kind: outliers, channel: 0, rate: 0.01, magnitude_m: 0.05}
      - {kind: bias, channel: 1, step_m: 0.005, drift_m_per_s: 0.001, start_s: 1.0}
      - {kind: stuck, channel: 2, start_s: 2.0}
      - {kind: noise, channel: 0, std_m: 0.02}
      - {kind: delay, channel: 0, steps: 3}
    actuator:
      - {kind: saturation, limit_N: 40.0}
      - {kind: rate_limit, rate_N_per_s: 2000.0}
      - {kind: lag, time_constant_s: 0.02}
      - {kind: dead_time, steps: 5}
      - {kind: loss, mode: zero, start_s: 3.0}      # mode zero | last
    links:
      - {topic: sensors/displacement, drop_rate: 0.05, delay_steps: 1}
      - {topic: controller/actuator_force, drop_rate: 0.05, delay_steps: 0}

Every entry may carry ``start_s`` (default 0) and ``stop_s`` (default: never): the fault acts on
t in [start_s, stop_s). Random faults draw from their own generator, :func:`fault_rng`.
"""
import dataclasses
import math

import numpy as np

from panto_msgs_py.config import load_yaml_mapping, reject_unknown_keys
from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.param_schema import param_field

SENSOR_FAULT_KINDS = {           # kind -> {key: (low, high, unit, default)}
    'dropout': {'probability': (0.0, 1.0, '', None), 'burst_steps': (1, 100000, 'steps', 1)},
    'outliers': {'rate': (0.0, 1.0, '', None), 'magnitude_m': (0.0, 10.0, 'm', None)},
    'bias': {'step_m': (-1.0, 1.0, 'm', 0.0), 'drift_m_per_s': (-1.0, 1.0, 'm/s', 0.0)},
    'stuck': {},
    'noise': {'std_m': (0.0, 1.0, 'm', None)},
    'delay': {'steps': (0, 10000, 'steps', None)},
}
ACTUATOR_FAULT_KINDS = {
    'saturation': {'limit_N': (0.0, 1e5, 'N', None)},
    'rate_limit': {'rate_N_per_s': (0.0, 1e9, 'N/s', None)},
    'lag': {'time_constant_s': (1e-6, 10.0, 's', None)},
    'dead_time': {'steps': (0, 100000, 'steps', None)},
    'loss': {'mode': (('zero', 'last'), None, '', 'zero')},
}
LINK_TOPICS = ('sensors/displacement', 'controller/actuator_force')
LINK_KEYS = {'drop_rate': (0.0, 1.0, '', 0.0), 'delay_steps': (0, 10000, 'steps', 0)}
WINDOW_KEYS = ('start_s', 'stop_s')
#: spawn-key roots of the fault generators; 0 is the sensor noise (panto_sim.sensors.sensor_rng)
SEED_ROOTS = {'sensors': 1, 'actuator': 2, 'links': 3}


@dataclasses.dataclass(frozen=True)
class Fault:
    """One fault: its section, kind (or link topic), channel, window and parameters (sorted pairs)."""

    section: str                  # sensors | actuator | links
    kind: str                     # a *_FAULT_KINDS key, or the link topic
    index: int                    # position in its section (its generator's spawn key)
    params: tuple = ()            # ((key, value), ...)
    channel: int = -1             # sensors only
    start_s: float = 0.0
    stop_s: float = math.inf

    def get(self, key):
        return dict(self.params)[key]

    def active(self, time_s):
        return self.start_s <= time_s < self.stop_s


@dataclasses.dataclass(frozen=True)
class FaultSpec:
    """All faults of a run; empty = the nominal run."""

    sensors: tuple = ()
    actuator: tuple = ()
    links: tuple = ()
    source: str = ''

    def link(self, topic):
        """The link fault on ``topic``, or None."""
        return next((fault for fault in self.links if fault.kind == topic), None)

    @property
    def empty(self):
        return not (self.sensors or self.actuator or self.links)


def fault_rng(seed, fault):
    """The generator of ``fault``: its own child of SeedSequence(seed), keyed by (section, index).

    The sensor noise is child (0,) (``sensor_rng``); a fault's key never is, so adding or removing a
    fault changes neither the noise stream nor another section's faults.
    """
    key = (SEED_ROOTS[fault.section], fault.index)
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


def _value(where, key, value, bounds):
    low, high, unit, _ = bounds
    if isinstance(low, tuple):
        if value not in low:
            raise PantoInputError(f'{where}: {key}={value!r} must be one of {", ".join(low)}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PantoInputError(f'{where}: {key}={value!r} must be a number in [{low:g}, {high:g}] {unit}'.rstrip())
    if isinstance(low, int) and isinstance(high, int):
        if not float(value).is_integer() or not low <= value <= high:
            raise PantoInputError(f'{where}: {key}={value!r} must be a whole number in [{low}, {high}] {unit}'.rstrip())
        return int(value)
    return require_range(f'{where}: {key}', value, low, high, unit=unit)


def _window(where, entry):
    start = require_range(f'{where}: start_s', entry.get('start_s', 0.0), 0.0, 1e6, unit='s')
    stop = entry.get('stop_s', math.inf)
    stop = math.inf if stop == math.inf else require_range(f'{where}: stop_s', stop, start, 1e6, unit='s')
    return start, stop


def _entries(where, data, section):
    entries = data.get(section, [])
    if entries is None:
        return []
    if not isinstance(entries, list) or not all(isinstance(entry, dict) for entry in entries):
        raise PantoInputError(f'{where}: {section} must be a list of mappings')
    return entries


def _params(where, entry, schema):
    values = []
    for key, bounds in sorted(schema.items()):
        if key not in entry:
            if bounds[3] is None:
                raise PantoInputError(f'{where}: {key} is required')
            values.append((key, bounds[3]))
        else:
            values.append((key, _value(where, key, entry[key], bounds)))
    return tuple(values)


def _kind(where, entry, kinds):
    """The entry's ``kind`` and its parameter schema from ``kinds``; an unknown kind is one error line."""
    kind = entry.get('kind')
    if kind not in kinds:
        raise PantoInputError(f'{where}: kind={kind!r} must be one of {", ".join(kinds)}')
    return kind, kinds[kind]


def parse_faults(data, source='faults', channel_count=None):
    """A :class:`FaultSpec` from the mapping of a faults file; a bad entry is one :class:`PantoInputError` line."""
    if not isinstance(data, dict):
        raise PantoInputError(f'{source}: expected a mapping with sensors, actuator and links')
    reject_unknown_keys(source, data, ('sensors', 'actuator', 'links'))
    sensors, actuator, links = [], [], []
    for index, entry in enumerate(_entries(source, data, 'sensors')):
        where = f'{source}: sensors[{index}]'
        kind, schema = _kind(where, entry, SENSOR_FAULT_KINDS)
        reject_unknown_keys(where, entry, ('kind', 'channel', *WINDOW_KEYS, *schema))
        channel = _value(where, 'channel', entry.get('channel', 0), (0, 63, '', 0))
        if channel_count is not None and channel >= channel_count:
            raise PantoInputError(f'{where}: channel={channel} must be in [0, {channel_count - 1}]')
        start, stop = _window(where, entry)
        sensors.append(Fault('sensors', kind, index, _params(where, entry, schema), channel, start, stop))
    for index, entry in enumerate(_entries(source, data, 'actuator')):
        where = f'{source}: actuator[{index}]'
        kind, schema = _kind(where, entry, ACTUATOR_FAULT_KINDS)
        reject_unknown_keys(where, entry, ('kind', *WINDOW_KEYS, *schema))
        start, stop = _window(where, entry)
        actuator.append(Fault('actuator', kind, index, _params(where, entry, schema), -1, start, stop))
    for index, entry in enumerate(_entries(source, data, 'links')):
        where = f'{source}: links[{index}]'
        topic = entry.get('topic')
        if topic not in LINK_TOPICS:
            raise PantoInputError(f'{where}: topic={topic!r} must be one of {", ".join(LINK_TOPICS)}')
        if any(fault.kind == topic for fault in links):
            raise PantoInputError(f'{where}: topic {topic} appears twice; give one entry per link')
        reject_unknown_keys(where, entry, ('topic', *WINDOW_KEYS, *LINK_KEYS))
        start, stop = _window(where, entry)
        links.append(Fault('links', topic, index, _params(where, entry, LINK_KEYS), -1, start, stop))
    return FaultSpec(tuple(sensors), tuple(actuator), tuple(links), source)


def load_faults(path, channel_count=None):
    """The :class:`FaultSpec` of a faults YAML file (empty path = no faults)."""
    if not path:
        return FaultSpec()
    return parse_faults(load_yaml_mapping(path), str(path), channel_count)


@dataclasses.dataclass(frozen=True)
class FaultsParameters:
    """The ``faults_file`` parameter of the nodes that apply faults (plant, sensors, controller)."""

    faults_file: str = param_field('', 'faults YAML (config/faults/*.yaml); empty = no faults', read_only=True)
