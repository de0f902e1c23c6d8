"""Node parameters: config/sil.yaml matches the schemas; bad values are refused with one line, exit 2."""
import dataclasses
import logging
import os
import subprocess
import sys

import pytest

from panto_testing import REPO, VENV_BIN

from panto_controller.controller_node import ControllerParameters
from panto_estimator.estimator_node import EstimatorParameters
from panto_msgs_py.config import load_yaml_mapping
from panto_sim.workbench import Scenario
from panto_sim.workbench.design import catenary_stiffness
from panto_msgs_py.param_overrides import SCENARIO_PARAMETER_NAMES
from panto_msgs_py.param_schema import from_mapping, load_parameters, parameter_specs, yaml_keys_match
from panto_sim.compiled import CompiledCatenaryNewmark
from panto_sim.plant_node import PlantParameters, build_plant
from panto_sim.sensor_node import SensorParameters

SIL = REPO / 'config' / 'sil.yaml'
SCHEMAS = {'plant': PlantParameters, 'sensors': SensorParameters, 'estimator': EstimatorParameters,
           'controller': ControllerParameters}


@pytest.mark.parametrize('node', sorted(SCHEMAS))
def test_sil_yaml_block_matches_schema_and_defaults(node):
    cls = SCHEMAS[node]
    keys = yaml_keys_match(cls, SIL, node)
    declared = {spec.name for spec in parameter_specs(cls)}
    assert set(keys) <= declared
    # the file states exactly the code defaults (the file documents them; drift would surprise), but for
    # k_bar: design data of the file's line, which has no default (the stored Eq. 9 fit of that line)
    loaded = load_parameters(cls, SIL, node)
    assert loaded.catenary_stiffness == catenary_stiffness(Scenario(line=loaded.line))
    assert dataclasses.replace(loaded, catenary_stiffness=0.0) == from_mapping(cls, {})


def test_wildcard_block_keys_are_scenario_parameters():
    wildcard = load_yaml_mapping(SIL)['/**']['ros__parameters']
    for key in set(wildcard) - {'use_sim_time'}:
        assert key in SCENARIO_PARAMETER_NAMES, key      # what the wildcard rule allows any node to receive
        assert all(key in {s.name for s in parameter_specs(cls)} for cls in SCHEMAS.values()), key


def _run(script, *ros_args):
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '43'))
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    return subprocess.run([str(VENV_BIN / script), '--ros-args', *ros_args], capture_output=True, text=True,
                          timeout=60, env=env, cwd=REPO)


@pytest.mark.parametrize('script,args,line', [
    ('panto-plant', ['-p', 'speed:=900.0'],
     'plant: error: speed=900.0 km/h is outside the allowed range [1, 500] km/h'),
    ('panto-plant', ['-p', 'speed:=300'],
     'plant: error: speed=300 is an integer, expected a float: write 300.0'),
    ('panto-plant', ['-p', 'mode:=fast'],
     "plant: error: mode='fast' is not allowed: choose one of lockstep, paced"),
    ('panto-plant', ['-p', 'kernel:=fast'],
     "plant: error: kernel='fast' is not allowed: choose one of blas, numba"),
    ('panto-sensors', ['-p', 'sensor_noise_std:=-1.0'],
     'sensors: error: sensor_noise_std=-1.0 m is outside the allowed range [0, 1] m'),
    ('panto-controller', ['-p', 'stale_after_periods:=1'],
     'controller: error: stale_after_periods=1 is outside the allowed range [2, 1e+06]'),
    ('panto-controller', ['-p', 'force_washout_cutoff:=9.0'],
     'controller: error: force_washout_cutoff=9.0 Hz is outside the allowed range [0, 5] Hz'),
    ('panto-controller', ['-p', 'threshold_decision_cutoff:=-1.0'],
     'controller: error: threshold_decision_cutoff=-1.0 Hz is outside the allowed range [0, 100] Hz'),
    ('panto-estimator', ['-p', 'spans:=2'],
     'estimator: error: spans=2 is outside the allowed range [3, 400]'),
])
def test_bad_parameter_is_one_line_and_exit_2(script, args, line):
    result = _run(script, *args)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == line
    assert 'Traceback' not in result.stderr


def test_bad_value_in_params_file_is_refused(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller:\n  ros__parameters:\n    threshold: true\n    threshold_u_h: -50.0\n')
    result = _run('panto-controller', '--params-file', str(SIL), '--params-file', str(bad))
    assert result.returncode == 2
    assert result.stderr.strip() == ('controller: error: threshold_u_h=-50.0 N must be >= threshold_u_l=-20.0 N')


# A misspelled key: rclpy would ignore it and run on the default, so every node refuses it.
MISSPELLED = {'panto-plant': ('plant', 'distance', 'distance_m'),
              'panto-sensors': ('sensors', 'sensor_noise', 'sensor_noise_std'),
              'panto-estimator': ('estimator', 'filter_alfa', 'filter_alpha'),
              'panto-controller': ('controller', 'stale_after_period', 'stale_after_periods'),
              'panto-recorder': ('recorder', 'flush_period', 'flush_period_s'),
              'panto-replay': ('replay', 'wait_timeout', 'wait_timeout_s')}


@pytest.mark.parametrize('script', sorted(MISSPELLED))
def test_unknown_key_in_the_nodes_own_block_is_refused(script, tmp_path):
    node, key, meant = MISSPELLED[script]
    user = tmp_path / 'user.yaml'
    other = 'plant' if node != 'plant' else 'controller'
    # another node's block (even a wrong one) and a /** scenario key pass (checked first)
    user.write_text(f'/**:\n  ros__parameters:\n    spans: 4\n'
                    f'{other}:\n  ros__parameters:\n    bogus: 8.0\n'
                    f'{node}:\n  ros__parameters:\n    {key}: 1.0\n')
    required = ['-p', f'recorder:output:={tmp_path / "x.mcap"}', '-p', f'replay:input:={tmp_path / "missing.mcap"}']
    result = _run(script, '--params-file', str(SIL), '--params-file', str(user), *required)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines()[-1] == (
        f"{node}: error: unknown parameter '{key}' in {user} (block /{node}); did you mean '{meant}'?")


@pytest.mark.parametrize('args,where', [
    (['--params-file', 'WILD'], 'WILD (block /**)'),
    (['-p', 'sped:=300.0'], '-p sped:=300.0'),
])
def test_wildcard_key_no_panto_node_declares_is_refused(args, where, tmp_path):
    wild = tmp_path / 'wild.yaml'
    wild.write_text('/**:\n  ros__parameters:\n    sped: 300.0\n')
    args = [str(wild) if a == 'WILD' else a for a in args]
    result = _run('panto-sensors', '--params-file', str(SIL), *args)
    assert result.returncode == 2
    assert result.stderr.strip() == (f"sensors: error: unknown parameter 'sped' in {where.replace('WILD', str(wild))}, "
                                     "which is no scenario parameter and not declared by this node; "
                                     "did you mean 'speed'?")


def test_wildcard_key_of_another_node_is_refused_by_the_contract_rule(tmp_path):
    """The /** rule needs only the contract: a key another node declares is not a scenario parameter."""
    wild = tmp_path / 'wild.yaml'
    wild.write_text('/**:\n  ros__parameters:\n    force_timeout_s: 2.0\n')
    assert 'force_timeout_s' not in SCENARIO_PARAMETER_NAMES
    result = _run('panto-sensors', '--params-file', str(SIL), '--params-file', str(wild))
    assert result.returncode == 2
    assert result.stderr.strip() == (f"sensors: error: unknown parameter 'force_timeout_s' in {wild} (block /**), "
                                     "which is no scenario parameter and not declared by this node")


# -- what rcl drops silently: a -p value of another type than the params file's, a block for no node
from panto_msgs_py.param_overrides import rcl_value            # noqa: E402
from panto_msgs_py.ros_node import run_node                    # noqa: E402
from panto_sim.plant_node import PlantNode                     # noqa: E402
from panto_sim.sensor_node import SensorNode                   # noqa: E402


def test_rcl_value_types_as_rcl_does():
    # rcl_yaml_param_parser: YAML 1.1 bool spellings, strtoll base 0, strtod (1e5 is a float), quotes = string
    assert [rcl_value(t) for t in ('abc', '3.5', '12', '1e5', 'yes', 'Off', '0x10', '010', "'12'", '1_0')] == [
        'abc', 3.5, 12, 1e5, True, False, 16, 8, '12', '1_0']
    assert [rcl_value(t) for t in ('.inf', 'inf', '1e400', str(2 ** 63))] == ['.inf', float('inf'), '1e400',
                                                                             float(2 ** 63)]
    assert rcl_value('[1.0, 2e3, 3]') == [1.0, 2000.0, 3]


@pytest.mark.parametrize('with_file', [True, False], ids=['params-file', 'no-file'])
@pytest.mark.parametrize('override,line', [
    ('speed:=abc', "plant: error: speed='abc' is a string, expected a float"),
    ('spans:=3.5', 'plant: error: spans=3.5 is a float, expected an integer'),
    ('speed:=300', 'plant: error: speed=300 is an integer, expected a float: write 300.0'),
])
def test_wrong_type_on_the_command_line_is_refused_with_or_without_params_file(with_file, override, line, capsys):
    # with config/sil.yaml rcl kept the file's 280.0 / 12 and dropped the -p value without a word
    files = ['--params-file', str(SIL)] if with_file else []
    status = run_node(PlantNode, ['panto-plant', '--ros-args', *files, '-p', override], prog='plant')
    err = capsys.readouterr().err.strip()
    assert (status, err) == (2, line)


@pytest.mark.parametrize('block,meant', [('plantt', 'plant'), ('estimater', 'estimator'), ('sensor', 'sensors')])
def test_misspelled_node_block_is_refused_with_did_you_mean(block, meant, tmp_path, capsys):
    user = tmp_path / 'user.yaml'
    user.write_text(f'{block}:\n  ros__parameters:\n    speed: 300.0\n')
    status = run_node(SensorNode, ['panto-sensors', '--ros-args', '--params-file', str(SIL),
                                   '--params-file', str(user)], prog='sensors')
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err == (f"sensors: error: unknown node '{block}' in {user}: the panto nodes are plant, sensors, "
                   f"estimator, controller, recorder, replay; did you mean '{meant}'?")


def test_plain_p_that_the_nodes_own_block_beats_is_refused(capsys):
    # rcl applies the plant: block of sil.yaml (mode: lockstep) after a plain -p: paced would be ignored
    status = run_node(PlantNode, ['panto-plant', '--ros-args', '--params-file', str(SIL), '-p', 'mode:=paced'],
                      prog='plant')
    assert status == 2
    assert capsys.readouterr().err.strip() == (
        "plant: error: -p mode:=paced does not reach plant: its own block in a params file sets mode='lockstep', "
        "which rcl applies after -p; write -p plant:mode:=paced")


def test_misspelled_node_in_a_p_override_is_refused(capsys):
    status = run_node(PlantNode, ['panto-plant', '--ros-args', '-p', 'plnat:speed:=300.0'], prog='plant')
    assert status == 2
    assert capsys.readouterr().err.strip().endswith("did you mean 'plant'?")


@pytest.mark.parametrize('kernel', ['blas', 'numba'])
def test_the_plant_nodes_kernel_parameter_builds_that_kernel(kernel):
    parameters = dataclasses.replace(from_mapping(PlantParameters, {}), spans=3, kernel=kernel)
    plant = build_plant(parameters, log=logging.getLogger('test_node_params'))
    assert plant.scenario.kernel == kernel
    assert isinstance(plant.catenary_newmark, CompiledCatenaryNewmark) == (kernel == 'numba')
