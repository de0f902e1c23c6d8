"""The controller plug-in interface: loading every way, refusal of bad commands, and the built-in
baselines against independent expectations (Riccati equation, skyhook law, PID step response,
scheduling reduced to the fixed design)."""
import importlib.metadata
import math

import numpy as np
import pytest

from panto_controller.baselines import (BUILTINS, DiscretePID, HinfController, LqrController, PidController,
                                        ScheduledHinfController, SkyhookController, lqr_gain, lqr_weights,
                                        skyhook_damping)
from panto_controller.control_law import ControlLaw, ControllerSettings, Gain
from panto_controller.design import build_design_model
from panto_controller.hinf_lmi import paper_gain
from panto_controller.plugin import ControllerContext, ControllerHost, load_controller_class, observation
from panto_controller.stiffness_fit import StiffnessFit
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph

K_BAR = 4274.0
PANTOGRAPH = load_pantograph('dsa380')
SETTINGS = ControllerSettings()
PAPER = Gain(K=tuple(float(v) for v in paper_gain()), gamma=float('nan'), u_max_N=SETTINGS.u_max, source='paper')

PLUGIN = '''
class Damper:
    def __init__(self, context):
        self.c = 2.0 * context.control_dt_s * 1e5
    def reset(self):
        pass
    def command(self, observation):
        return -self.c * observation.state[1]
'''


def context(fit=None, gain=PAPER, thresholds=None, start=24.0):
    return ControllerContext(dt_s=1e-3, control_dt_s=1e-3, pantograph=PANTOGRAPH,
                             design_model=build_design_model(PANTOGRAPH, K_BAR, SETTINGS.dx_max),
                             catenary_stiffness_N_per_m=K_BAR, stiffness_fit=fit, speed_kmh=320.0,
                             start_position_m=start, span_m=48.0, seed=0, settings=SETTINGS, uplift_force_N=150.0,
                             gain=gain, thresholds_N=thresholds)


def observations(count=300, seed=3):
    rng = np.random.default_rng(seed)
    for k in range(count):
        state = 0.01 * rng.standard_normal(6)
        yield observation(k * 1_000_000, 24.0, 320.0 / 3.6, state, state[0::2], 150.0 + rng.normal(0, 20), k)


def test_builtins_files_modules_and_entry_points_load(tmp_path, monkeypatch):
    assert load_controller_class('lqr') is LqrController and set(BUILTINS) >= {
        'passive', 'hinf', 'hinf-paper', 'lqr', 'pid', 'skyhook', 'scheduled'}
    (tmp_path / 'damper_file.py').write_text(PLUGIN)
    from_file = load_controller_class(f'{tmp_path / "damper_file.py"}:Damper')
    assert from_file.__name__ == 'Damper'
    (tmp_path / 'damper_module.py').write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    from_module = load_controller_class('damper_module:Damper')
    assert from_module.__module__ == 'damper_module'
    points = [importlib.metadata.EntryPoint(name='other', value='damper_module:Nothing', group='panto.controllers'),
              importlib.metadata.EntryPoint(name='damper', value='damper_module:Damper', group='panto.controllers')]
    assert load_controller_class('damper', entry_points=points) is from_module
    host = ControllerHost('damper', context(), entry_points=points)
    first = next(observations())
    assert host.command(first) == -200.0 * first.state[1]


@pytest.mark.parametrize('spec,message', [
    ('nope', "controller='nope': unknown; give a built-in (passive, hinf"),
    ('no_such_module_xyz:C', 'importing no_such_module_xyz failed: ModuleNotFoundError'),
    ('math:NoSuch', "math has no 'NoSuch'"),
    ('math:pi', 'is not a class with reset() and command(observation)'),
    ('missing/file.py:C', 'no file missing/file.py'),
    ('', 'must be a non-empty string'),
])
def test_a_bad_spec_is_one_line(spec, message):
    with pytest.raises(PantoInputError) as error:
        load_controller_class(spec, entry_points=[])
    assert message in str(error.value) and '\n' not in str(error.value)


class Misbehaving:
    passive_force_N = -7.5

    def __init__(self, context):
        pass

    def reset(self):
        self.calls = 0

    def command(self, observation):
        self.calls += 1
        return {1: 5.0, 2: float('nan'), 3: np.array([1.0, 2.0]), 4: True, 5: np.float32(2.5)}.get(self.calls) \
            if self.calls != 6 else 1 / 0


def test_raising_nan_and_vector_commands_are_refused_counted_and_logged_once(monkeypatch):
    monkeypatch.setitem(BUILTINS, 'misbehaving', Misbehaving)
    lines = []
    host = ControllerHost('misbehaving', context(), log=lines.append)
    forces = [host.command(obs) for obs in list(observations(7))]
    # 5.0 ok; NaN, vector, bool refused; float32 ok; ZeroDivisionError and None refused
    assert forces == [5.0, -7.5, -7.5, -7.5, 2.5, -7.5, -7.5]
    assert host.refusals == 5 and len(lines) == 1 and 'returned float nan' in lines[0] and '\n' not in lines[0]


def test_hinf_is_the_stock_control_law_bit_for_bit():
    law = ControlLaw(PAPER, SETTINGS, 1e-3, thresholds=(0.0, 20.0, -20.0))
    state = law.initial_state()
    host = ControllerHost('hinf', context(thresholds=(0.0, 20.0, -20.0)))
    for obs in observations():
        expected, state = law.command(state, obs.state)
        assert host.command(obs) == expected
    assert host.passive_force_N == -20.0 and host.is_stock


def test_lqr_gain_solves_the_riccati_equation_and_stabilises_the_design_model():
    model = build_design_model(PANTOGRAPH, K_BAR, SETTINGS.dx_max)
    K, P = lqr_gain(model, SETTINGS.u_max)
    Q, R = lqr_weights(model, SETTINGS.u_max)
    residual = model.A.T @ P + P @ model.A - P @ model.B2 @ np.linalg.solve(R, model.B2.T @ P) + Q
    assert np.max(np.abs(residual)) <= 1e-9 * np.max(np.abs(P @ model.A))
    assert np.allclose(P, P.T) and np.min(np.linalg.eigvalsh(0.5 * (P + P.T))) > 0.0
    assert np.max(np.linalg.eigvals(model.A + model.B2 @ K[None, :]).real) < 0.0
    # Bryson's rule: R = 1/u_max^2 and the x2 - x1 weight 1/dx_max^2
    assert R[0, 0] == 1.0 / SETTINGS.u_max ** 2
    assert np.isclose((model.C3.T @ model.C3)[0, 0], 1.0 / SETTINGS.dx_max ** 2)


def test_skyhook_is_minus_c_times_the_collector_velocity():
    controller = SkyhookController(context())
    controller.reset()
    c = 2.0 * 0.7 * math.sqrt(K_BAR * sum(PANTOGRAPH.masses_kg))
    assert controller.c == skyhook_damping(PANTOGRAPH, K_BAR) == pytest.approx(c, rel=1e-15)
    for obs in observations():
        expected = -c * obs.state[1]
        assert controller.command(obs) == (expected if abs(expected) <= SETTINGS.u_max
                                           else math.copysign(SETTINGS.u_max, expected))


def test_discrete_pid_step_response():
    kp, ki, kd, dt, step = 2.0, 30.0, 0.05, 1e-3, 1.5
    pid = DiscretePID(kp, ki, kd, dt, u_max_N=1e6)
    response = [pid.step(0.0) for _ in range(3)] + [pid.step(step) for _ in range(5)]
    expected = [0.0] * 3 + [-(kp * step + ki * step * dt + kd * step / dt)] + [
        -(kp * step + ki * step * (j + 1) * dt) for j in range(1, 5)]
    np.testing.assert_allclose(response, expected, rtol=1e-14, atol=0)
    saturated = DiscretePID(kp, ki, 0.0, dt, u_max_N=1.0)
    assert [saturated.step(step) for _ in range(3)] == [-1.0] * 3 and saturated.integral == 0.0   # anti-windup


def test_pid_acts_on_the_estimated_contact_force_deviation():
    controller = PidController(context())
    controller.reset()
    obs = next(observations())
    e = obs.contact_force_N - 150.0
    kd = 1.0 / (2.0 * math.pi * 20.0)
    expected = -(e + 2.0 * math.pi * SETTINGS.washout_cutoff * e * 1e-3 + kd * 0.0)
    assert controller.command(obs) == pytest.approx(max(min(expected, 100.0), -100.0), rel=1e-14)


def test_scheduled_equals_hinf_when_the_stiffness_is_constant():
    flat = StiffnessFit(a=(1.0,), b=(10.0,), c=(20.0,), span_m=48.0)     # k(s) varies by < 1 N/m
    for fit in (None, flat):
        scheduled = ControllerHost('scheduled', context(fit=fit))
        hinf = ControllerHost('hinf', context(fit=fit))
        for obs in observations():
            assert scheduled.command(obs) == hinf.command(obs)


def test_scheduled_gain_follows_k_of_s():
    fit = StiffnessFit(a=(3000.0, 2500.0), b=(0.0, 24.0), c=(8.0, 8.0), span_m=48.0)
    controller = ScheduledHinfController(context(fit=fit))
    k = controller.stiffnesses
    assert k[0] < k[-1] and controller.gains.shape == (5, 6)
    s_peak = 0.0                                        # the stiffest point: the last design of the grid
    assert fit.evaluate(s_peak) == pytest.approx(k[-1], rel=1e-3)
    np.testing.assert_allclose(controller.gain_at(s_peak), controller.gains[-1], rtol=2e-3)
    assert not np.allclose(controller.gains[0], controller.gains[-1], rtol=0.05)
    hinf = HinfController(context())
    assert hinf.gain is PAPER
