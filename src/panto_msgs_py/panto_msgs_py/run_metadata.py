"""What identifies a run in its MCAP file: the ``panto_run`` record and the parameter digest.

One builder, :func:`build_run_metadata`, for every writer of run files (the recorder node and the
offline runner's writer), taking plain values; all values are stored as strings (MCAP metadata is
a string map). ``parameter_digest`` has one definition: the SHA-256 of the canonical JSON
(:func:`canonical_json`) of the parameter set the writer also stores in ``panto_parameters``
(RunRecorder.add_parameters), so a reader can check one against the other (read_parameters).
"""
import dataclasses
import hashlib
import importlib.metadata
import json

import numpy as np

from panto_msgs_py.stamps import ns_from_seconds

RUN_METADATA_NAME = 'panto_run'
RUN_END_METADATA_NAME = 'panto_run_end'
PARAMETERS_METADATA_NAME = 'panto_parameters'
_VERSIONED_DISTRIBUTIONS = ('panto_msgs_py', 'panto_sim', 'panto_estimator', 'panto_controller',
                            'ros-jazzy-rclpy', 'numpy', 'scipy', 'cvxpy', 'mcap', 'mcap-ros2-support')


def jsonable(value):
    """``json.dumps(default=...)`` for dataclasses, numpy arrays and scalars, sets."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f'cannot put {type(value).__name__} into the parameter record')


def canonical_json(params):
    """Canonical JSON of a parameter set: sorted keys, no spaces, shortest float repr, no NaN."""
    return json.dumps(params, sort_keys=True, separators=(',', ':'), ensure_ascii=False,
                      allow_nan=False, default=jsonable)


def parameter_digest(params):
    """SHA-256 (hex) of :func:`canonical_json` ``(params)``: equal parameter sets, equal digests."""
    return hashlib.sha256(canonical_json(params).encode('utf-8')).hexdigest()


def package_versions():
    """Installed versions of panto and the libraries a run depends on (missing ones left out)."""
    versions = {}
    for name in _VERSIONED_DISTRIBUTIONS:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return versions


def _control_text(control):
    if control is None:
        return 'passive'
    if isinstance(control, str):
        if control not in ('on', 'off', 'passive'):
            raise ValueError(f'control={control!r}: choose on, off or passive')
        return control
    return 'on' if control else 'off'


def build_run_metadata(*, mode, seed, line, speed_kmh, pantograph, K, gamma, parameters, control=None,
                       dt_s=None, spans=None, span_m=None, line_length_m=None, start_position_m=None,
                       support_positions_m=None, analysis_spans=None, analysis_section_m=None,
                       element_length_m=None, unevenness_m=None, control_period_steps=None,
                       total_steps=None, uplift_force_N=None, versions=None):
    """The ``panto_run`` record, all values as strings; a value given as None is left out.

    ``K`` is the state-feedback gain (list or array; empty when there is none), ``gamma`` its
    H-infinity level (NaN when there is none); ``control`` True/False (``on``/``off``) or None
    (``passive``: no control loop at all); ``parameters`` the parameter set (JSON-able mapping)
    whose :func:`parameter_digest` is stored; ``versions`` defaults to :func:`package_versions`.
    ``dt_ns`` is derived from ``dt_s`` (nearest nanosecond).
    """
    record = {
        'seed': str(int(seed)),
        'line': str(line),
        'speed_kmh': repr(float(speed_kmh)),
        'pantograph': str(pantograph),
        'controller_gain': json.dumps(np.asarray(K, dtype=float).reshape(-1).tolist()),
        'controller_gamma': repr(float(gamma)),
        'mode': str(mode),
        'package_versions': json.dumps(package_versions() if versions is None else versions, sort_keys=True),
        'parameter_digest': parameter_digest(parameters),
    }
    optional = {
        'control': _control_text(control),
        'dt_s': None if dt_s is None else repr(float(dt_s)),
        'dt_ns': None if dt_s is None else str(ns_from_seconds(dt_s)),
        'spans': None if spans is None else str(int(spans)),
        'span_m': None if span_m is None else repr(float(span_m)),
        'line_length_m': None if line_length_m is None else repr(float(line_length_m)),
        'start_position_m': None if start_position_m is None else repr(float(start_position_m)),
        'total_steps': None if total_steps is None else str(int(total_steps)),
        'uplift_force_N': None if uplift_force_N is None else repr(float(uplift_force_N)),
        'support_positions_m': (None if support_positions_m is None
                                else json.dumps([float(x) for x in support_positions_m])),
        'analysis_spans': None if analysis_spans is None else str(int(analysis_spans)),
        'analysis_section_m': (None if analysis_section_m is None
                               else json.dumps([float(analysis_section_m[0]), float(analysis_section_m[1])])),
        'element_length_m': None if element_length_m is None else repr(float(element_length_m)),
        'unevenness_m': None if unevenness_m is None else json.dumps([float(v) for v in unevenness_m]),
        'control_period_steps': None if control_period_steps is None else str(int(control_period_steps)),
    }
    record.update({key: value for key, value in optional.items() if value is not None})
    return record


def string_map(name, data):
    """A metadata record's values as strings (JSON for anything that is not a string already)."""
    out = {}
    for key, value in data.items():
        if not isinstance(key, str):
            raise TypeError(f'metadata {name}: key {key!r} is not a string')
        out[key] = value if isinstance(value, str) else json.dumps(value, default=jsonable)
    return out
