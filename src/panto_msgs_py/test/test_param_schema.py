"""Parameter dataclass -> declared ROS parameters, with one-line errors; the same checks without ROS."""
import dataclasses

import pytest

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.param_overrides import (SCENARIO_PARAMETER_NAMES, check_command_line_overrides,
                                           command_line_overrides, node_pattern_matches)
from panto_msgs_py.param_schema import (REQUIRED, as_parameter_dict, from_mapping, load_parameters, param_field,
                                        param_group, parameter_specs, updated, yaml_keys_match)
from panto_msgs_py.ros_params import declare_from_dataclass


@dataclasses.dataclass(frozen=True)
class PantographGroup:
    name: str = param_field('dsa380', 'pantograph model', choices=['dsa380', 'en50318'], read_only=True)
    masses: list[float] = param_field([7.12, 6.0, 5.8], 'lumped masses, collector first', 'kg', low=0.0, low_open=True)


@dataclasses.dataclass(frozen=True)
class DemoParameters:
    speed: float = param_field(300.0, 'train speed', 'km/h', low=1.0, high=500.0)
    steps: int = param_field(100, 'number of steps', low=1, high=10_000)
    record: bool = param_field(True, 'write an MCAP file')
    mode: str = param_field('lockstep', 'stepping mode', choices=['lockstep', 'realtime'])
    labels: list[str] = param_field([], 'extra labels')
    gains: tuple[float, ...] = param_field((1.0, 2.0), 'feedback gains')
    pantograph: PantographGroup = param_group(PantographGroup)

    def __post_init__(self):
        if self.mode == 'realtime' and self.steps > 1000:
            raise PantoInputError(f'steps={self.steps} must be <= 1000 when mode=realtime')


@dataclasses.dataclass(frozen=True)
class WithRequired:
    line: str = param_field(REQUIRED, 'line name')
    speed: float = param_field(200.0, 'train speed', 'km/h', low=1.0, high=500.0)


def test_specs_flatten_groups_with_dotted_names():
    names = [spec.name for spec in parameter_specs(DemoParameters)]
    assert names == ['speed', 'steps', 'record', 'mode', 'labels', 'gains', 'pantograph.name', 'pantograph.masses']
    assert {spec.name: spec.kind for spec in parameter_specs(DemoParameters)}['pantograph.masses'] == 'double_array'


def test_declares_defaults_with_descriptors(make_node):
    node = make_node('demo')
    params = declare_from_dataclass(node, DemoParameters)
    assert params == DemoParameters()
    descriptor = node.describe_parameter('speed')
    assert descriptor.description == 'train speed [km/h]'
    assert (descriptor.floating_point_range[0].from_value, descriptor.floating_point_range[0].to_value) == (1.0, 500.0)
    assert node.describe_parameter('steps').integer_range[0].to_value == 10_000
    assert node.describe_parameter('pantograph.name').read_only
    assert node.describe_parameter('pantograph.name').additional_constraints == 'one of: dsa380, en50318'
    assert node.get_parameter('pantograph.masses').value == [7.12, 6.0, 5.8]
    # rclpy enforces the descriptor range on later sets.
    from rclpy.parameter import Parameter
    [result] = node.set_parameters([Parameter('speed', value=900.0)])
    assert not result.successful


def test_overrides_in_range(make_node):
    from rclpy.parameter import Parameter
    node = make_node('demo', parameter_overrides=[
        Parameter('speed', value=320.0), Parameter('pantograph.name', value='en50318'),
        Parameter('labels', value=['a', 'b']), Parameter('gains', value=[3.0]),
        Parameter('pantograph.masses', value=[8.0, 9.0])])
    params = declare_from_dataclass(node, DemoParameters)
    assert params.speed == 320.0 and params.pantograph.name == 'en50318'
    assert params.labels == ['a', 'b'] and params.gains == (3.0,) and params.pantograph.masses == [8.0, 9.0]


@pytest.mark.parametrize('name, value, message', [
    ('speed', 900.0, 'speed=900.0 km/h is outside the allowed range [1, 500] km/h'),
    ('speed', 320, 'speed=320 is an integer, expected a float: write 320.0'),
    ('speed', 'fast', "speed='fast' is a string, expected a float"),
    ('speed', float('nan'), 'speed=nan must be a finite number'),
    ('steps', 0, 'steps=0 is outside the allowed range [1, 10000]'),
    ('steps', 2.5, 'steps=2.5 is a float, expected an integer'),
    ('record', 'yes', "record='yes' is a string, expected a bool (true or false)"),
    ('mode', 'fast', "mode='fast' is not allowed: choose one of lockstep, realtime"),
    ('pantograph.name', 'x', "pantograph.name='x' is not allowed: choose one of dsa380, en50318"),
    ('pantograph.masses', [1.0, 0.0], 'pantograph.masses[1]=0.0 kg is outside the allowed range (0, inf) kg'),
    ('labels', [1, 2], 'labels[0]=1 is an integer, expected a string'),
    ('labels', 'a', "labels='a' is a string, expected a list of strings"),
])
def test_bad_override_is_one_line(make_node, name, value, message):
    from rclpy.parameter import Parameter
    node = make_node('demo', parameter_overrides=[Parameter(name, value=value)])
    with pytest.raises(PantoInputError) as caught:
        declare_from_dataclass(node, DemoParameters)
    assert str(caught.value) == message


def test_cross_field_rule_runs(make_node):
    from rclpy.parameter import Parameter
    node = make_node('demo', parameter_overrides=[Parameter('mode', value='realtime'), Parameter('steps', value=5000)])
    with pytest.raises(PantoInputError) as caught:
        declare_from_dataclass(node, DemoParameters)
    assert str(caught.value) == 'steps=5000 must be <= 1000 when mode=realtime'


def test_params_file_and_prefix(make_node, tmp_path):
    params_file = tmp_path / 'demo.yaml'
    params_file.write_text('demo:\n  ros__parameters:\n    sim:\n      speed: 250.0\n      pantograph:\n'
                           '        masses: [1.0, 2.0]\n')
    node = make_node('demo', cli_args=['--ros-args', '--params-file', str(params_file)])
    params = declare_from_dataclass(node, DemoParameters, prefix='sim.')
    assert params.speed == 250.0 and params.pantograph.masses == [1.0, 2.0]
    assert node.has_parameter('sim.pantograph.name')


def test_params_file_out_of_range(make_node, tmp_path):
    params_file = tmp_path / 'demo.yaml'
    params_file.write_text('demo:\n  ros__parameters:\n    speed: 900.0\n')
    node = make_node('demo', cli_args=['--ros-args', '--params-file', str(params_file)])
    with pytest.raises(PantoInputError) as caught:
        declare_from_dataclass(node, DemoParameters)
    assert str(caught.value) == 'speed=900.0 km/h is outside the allowed range [1, 500] km/h'


def test_required_parameter(make_node):
    from rclpy.parameter import Parameter
    with pytest.raises(PantoInputError) as caught:
        declare_from_dataclass(make_node('needs'), WithRequired)
    assert str(caught.value) == ('line is required (line name) and has no value: '
                                 'set it in the parameters file or with -p needs:line:=...')
    node = make_node('has', parameter_overrides=[Parameter('line', value='beijing_tianjin')])
    assert declare_from_dataclass(node, WithRequired).line == 'beijing_tianjin'


def test_from_mapping_applies_the_same_checks():
    assert from_mapping(DemoParameters, {'speed': 250.0, 'pantograph': {'name': 'en50318'}}) == DemoParameters(
        speed=250.0, pantograph=PantographGroup(name='en50318'))
    assert from_mapping(DemoParameters, {'pantograph.masses': [1.0]}).pantograph.masses == [1.0]
    with pytest.raises(PantoInputError) as caught:
        from_mapping(DemoParameters, {'sped': 250.0}, where='plant.yaml')
    assert str(caught.value) == "plant.yaml: unknown parameter 'sped'; did you mean 'speed'?"
    with pytest.raises(PantoInputError) as caught:
        from_mapping(DemoParameters, {'speed': 7})
    assert str(caught.value) == 'speed=7 is an integer, expected a float: write 7.0'
    with pytest.raises(PantoInputError, match='line is required'):
        from_mapping(WithRequired, {})


def test_updated_and_parameter_dict():
    params = DemoParameters()
    flat = as_parameter_dict(params)
    assert flat['pantograph.masses'] == [7.12, 6.0, 5.8] and flat['gains'] == [1.0, 2.0]
    assert updated(params, {'speed': 120.0}).speed == 120.0
    with pytest.raises(PantoInputError, match=r'speed=0.5 km/h is outside'):
        updated(params, {'speed': 0.5})


def test_yaml_keys_match(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n'
                    'demo:\n  ros__parameters:\n    use_sim_time: true\n    speed: 250.0\n'
                    '    pantograph:\n      name: en50318\n')
    assert yaml_keys_match(DemoParameters, good, 'demo') == ['pantograph.name', 'speed', 'use_sim_time']
    assert load_parameters(DemoParameters, good, 'demo').speed == 250.0
    misspelled = tmp_path / 'bad.yaml'
    misspelled.write_text('demo:\n  ros__parameters:\n    pantograph:\n      nmae: en50318\n')
    with pytest.raises(PantoInputError) as caught:
        yaml_keys_match(DemoParameters, misspelled, 'demo')
    assert str(caught.value) == f"{misspelled}: demo: unknown parameter 'pantograph.nmae'; did you mean 'pantograph.name'?"
    with pytest.raises(PantoInputError, match="no 'plant:' block"):
        yaml_keys_match(DemoParameters, good, 'plant')


def test_unsupported_field_type_is_a_programming_error():
    @dataclasses.dataclass(frozen=True)
    class Bad:
        impedance: complex = param_field(1j, 'a complex number')
    with pytest.raises(TypeError, match='not supported'):
        parameter_specs(Bad)


# ------------------------------------------------------------------- command-line overrides

def _demo_names():
    return {spec.name for spec in parameter_specs(DemoParameters)} | {'use_sim_time'}


def test_command_line_overrides_read_files_and_p_flags_as_rcl_does(tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters: {speed: 1.0}\n'
                      'robot1:\n  demo:\n    ros__parameters:\n      pantograph: {nmae: x}\n'
                      '/other:\n  ros__parameters: {steps: 3}\n')
    argv = ['demo', '--flag', '-p', 'not:ros', '--ros-args', '-r', '__ns:=/robot1', '--params-file', str(params),
            '-p', 'sped:=2.0', '--param', 'demo:mode:=lockstep', '--', '-p', 'x:=1']
    assert command_line_overrides(argv) == [
        (f'{params} (block /**)', '/**', ['speed']),
        (f'{params} (block /robot1/demo)', '/robot1/demo', ['pantograph.nmae']),
        (f'{params} (block /other)', '/other', ['steps']),
        ('-p sped:=2.0', '/**', ['sped']),
        ('-p demo:mode:=lockstep', '/demo', ['mode'])]
    assert node_pattern_matches('/**', '/robot1/demo') and node_pattern_matches('/**/demo', '/demo')
    assert node_pattern_matches('/*/demo', '/robot1/demo') and not node_pattern_matches('/*/demo', '/demo')
    assert not node_pattern_matches('/demo', '/robot1/demo') and not node_pattern_matches('/other', '/demo')


@pytest.mark.parametrize('text,node,line', [
    ('demo:\n  ros__parameters: {sped: 300.0}\n', '/demo',
     "unknown parameter 'sped' in {path} (block /demo); did you mean 'speed'?"),
    ('/**/demo:\n  ros__parameters:\n    pantograph: {nmae: x}\n', '/ns/demo',
     "unknown parameter 'pantograph.nmae' in {path} (block /**/demo); did you mean 'pantograph.name'?"),
    ('/**:\n  ros__parameters: {sped: 300.0}\n', '/demo',
     "unknown parameter 'sped' in {path} (block /**), which is no scenario parameter and not declared by this "
     "node; did you mean 'speed'?"),
])
def test_unknown_override_is_refused_with_a_suggestion(tmp_path, text, node, line):
    path = tmp_path / 'user.yaml'
    path.write_text(text)
    with pytest.raises(PantoInputError) as caught:
        check_command_line_overrides(['x', '--ros-args', '--params-file', str(path)], node, _demo_names(),
                                     _demo_names() | {'noise'})
    assert str(caught.value) == line.format(path=path)


def test_wildcard_keys_of_other_nodes_and_other_blocks_pass(tmp_path):
    path = tmp_path / 'user.yaml'
    path.write_text('/**:\n  ros__parameters: {noise: 0.1, use_sim_time: true, qos_overrides./x.publisher.depth: 5}\n'
                    'sensors:\n  ros__parameters: {nosie: 0.1}\n')   # the sensors' own check refuses that one
    wildcard = _demo_names() | {'noise'}
    check_command_line_overrides(['x', '--ros-args', '--params-file', str(path), '-p', 'sensors:x:=1'], '/demo',
                                 _demo_names(), wildcard)
    with pytest.raises(PantoInputError, match=r"unknown parameter 'nosie' in .* \(block /sensors\); did you mean "
                                              r"'noise'\?"):
        check_command_line_overrides(['x', '--ros-args', '--params-file', str(path)], '/sensors', {'noise'}, wildcard)
    with pytest.raises(PantoInputError, match=r"^unknown parameter 'sped' in -p sped:=1.0, which is no scenario "
                                              r"parameter and not declared by this node; did you mean 'speed'\?$"):
        check_command_line_overrides(['x', '--ros-args', '-p', 'sped:=1.0'], '/demo', _demo_names(), wildcard)


def test_wildcard_rule_defaults_to_the_scenario_parameters(tmp_path):
    """A /** key is fine when it is a ScenarioParameters field even if this node does not declare it."""
    assert {'line', 'speed', 'spans', 'pantograph', 'seed', 'control', 'dt'} <= SCENARIO_PARAMETER_NAMES
    assert 'noise' not in SCENARIO_PARAMETER_NAMES
    path = tmp_path / 'wild.yaml'
    path.write_text('/**:\n  ros__parameters: {speed: 300.0, spans: 4}\n')
    check_command_line_overrides(['x', '--ros-args', '--params-file', str(path)], '/replay', {'input'})
    path.write_text('/**:\n  ros__parameters: {noise: 0.1}\n')
    with pytest.raises(PantoInputError, match=r"^unknown parameter 'noise' in .*\(block /\*\*\), which is no "
                                              r"scenario parameter and not declared by this node"):
        check_command_line_overrides(['x', '--ros-args', '--params-file', str(path)], '/replay', {'input'})
    check_command_line_overrides(['x', '--ros-args', '--params-file', str(path)], '/sensors', {'noise'})
