"""The Foxglove layout plots fields that exist on topics that exist."""
import json
import re
from pathlib import Path

from panto_msgs_py.ros_topics import msg_class
from panto_msgs_py.topics import TOPICS, resolve_topic_name

LAYOUT = Path(__file__).resolve().parents[3] / 'config' / 'foxglove_layout.json'
_PATH_RE = re.compile(r'^(?P<topic>/[a-z_/]+?)\.(?P<fields>[a-z_.\[\]0-9]+)$')


def _panel_ids(node):
    if isinstance(node, str):
        return [node]
    return _panel_ids(node['first']) + _panel_ids(node['second'])


def _check_field_path(message, fields):
    value = message
    for part in fields.split('.'):
        name, _, index = part.partition('[')
        assert name in value.get_fields_and_field_types(), f'{type(value).__name__} has no field {name}'
        field_type = value.get_fields_and_field_types()[name]
        value = getattr(value, name)
        if index:
            assert field_type.startswith('sequence<'), f'{name} is not an array'
            return
    assert isinstance(value, float)


def test_layout_panels_and_paths():
    layout = json.loads(LAYOUT.read_text())
    panels = layout['configById']
    assert sorted(_panel_ids(layout['layout'])) == sorted(panels)
    by_resolved = {resolve_topic_name(name): spec for name, spec in TOPICS.items()}
    plotted = set()
    for panel_id, config in panels.items():
        kind = panel_id.split('!')[0]
        if kind == 'RawMessages':
            assert config['topicPath'] in by_resolved
            continue
        assert kind == 'Plot'
        for path in config['paths']:
            match = _PATH_RE.match(path['value'])
            assert match, path['value']
            spec = by_resolved[match['topic']]
            _check_field_path(msg_class(spec)(), match['fields'])
            plotted.add(path['value'])
    assert {'/plant/contact_force.wrench.force.z', '/plant/collector_acceleration.accel.linear.z',
            '/controller/actuator_force.wrench.force.z', '/plant/applied_force.wrench.force.z',
            '/plant/pantograph_state.position[0]', '/estimator/state.position[0]',
            '/plant/pantograph_state.velocity[0]', '/estimator/state.velocity[0]'} <= plotted
