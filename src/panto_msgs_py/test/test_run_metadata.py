"""The one panto_run builder: every value a string, derived values from their inputs, one digest."""
import hashlib
import json
import math

import pytest

from panto_msgs_py.run_metadata import build_run_metadata, canonical_json, parameter_digest


def _record(**extra):
    values = dict(mode='lockstep', seed=11, line='beijing_tianjin', speed_kmh=300, pantograph='dsa380',
                  K=[1.0, -2.5], gamma=1.25, parameters={'speed': 300.0, 'seed': 11}, versions={'numpy': '1'})
    values.update(extra)
    return build_run_metadata(**values)


def test_minimal_record():
    record = _record()
    assert record == {
        'seed': '11', 'line': 'beijing_tianjin', 'speed_kmh': '300.0', 'pantograph': 'dsa380',
        'controller_gain': '[1.0, -2.5]', 'controller_gamma': '1.25', 'mode': 'lockstep',
        'package_versions': '{"numpy": "1"}', 'control': 'passive',
        'parameter_digest': hashlib.sha256(b'{"seed":11,"speed":300.0}').hexdigest()}
    assert record['parameter_digest'] == parameter_digest({'seed': 11, 'speed': 300.0})
    assert canonical_json({'speed': 300.0, 'seed': 11}) == '{"seed":11,"speed":300.0}'


def test_geometry_and_derived_values():
    record = _record(control=True, dt_s=1e-3, spans=4, span_m=48.0, line_length_m=192.0, start_position_m=24.0,
                     support_positions_m=[0, 48, 96], analysis_spans=2, analysis_section_m=(48, 144),
                     element_length_m=0.5, unevenness_m=(0, 0), control_period_steps=4, total_steps=600,
                     uplift_force_N=120)
    assert record['control'] == 'on' and record['dt_s'] == '0.001' and record['dt_ns'] == '1000000'
    assert record['support_positions_m'] == '[0.0, 48.0, 96.0]' and record['analysis_section_m'] == '[48.0, 144.0]'
    assert record['unevenness_m'] == '[0.0, 0.0]' and record['total_steps'] == '600'
    assert record['uplift_force_N'] == '120.0' and record['control_period_steps'] == '4'
    assert all(isinstance(value, str) for value in record.values())


def test_no_gain_and_control_off():
    record = _record(K=(), gamma=math.nan, control=False)
    assert record['controller_gain'] == '[]' and record['controller_gamma'] == 'nan' and record['control'] == 'off'
    assert json.loads(record['package_versions']) == {'numpy': '1'}
    with pytest.raises(ValueError, match='control='):
        _record(control='maybe')
