"""The control-oriented model of Eq. (11) and the gain file."""
import numpy as np
import pytest
import yaml

from panto_controller.design import build_design_model, load_gain_yaml, write_gain_yaml
from panto_controller.stiffness_fit import StiffnessFit
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph


@pytest.fixture(scope='module')
def dsa380():
    return load_pantograph('dsa380')


def test_matrices_are_eq_11_as_printed(dsa380):
    m1, m2, m3 = dsa380.masses_kg
    k1, k2, k3 = dsa380.stiffnesses_N_per_m
    c1, c2, c3 = dsa380.dampings_Ns_per_m
    k = 2750.0
    model = build_design_model(dsa380, k, dx_max_m=0.01)
    # Eq. (11), typed from the paper (with k(1) -> k).
    A = np.array([
        [0, 1, 0, 0, 0, 0],
        [-(k1 + k) / m1, -c1 / m1, k1 / m1, c1 / m1, 0, 0],
        [0, 0, 0, 1, 0, 0],
        [k1 / m2, c1 / m2, -(k1 + k2) / m2, -(c1 + c2) / m2, k2 / m2, c2 / m2],
        [0, 0, 0, 0, 0, 1],
        [0, 0, k2 / m3, c2 / m3, -(k2 + k3) / m3, -(c2 + c3) / m3]])
    assert np.allclose(model.A, A, rtol=1e-15, atol=0)
    assert np.allclose(model.B1.ravel(), [0, -1 / m1, 0, 0, 0, 0], rtol=1e-15, atol=0)
    assert np.allclose(model.B2.ravel(), [0, 0, 0, 0, 0, 1 / m3], rtol=1e-15, atol=0)
    assert np.allclose(model.C1.ravel(), [-(k1 + k) / m1, -c1 / m1, k1 / m1, c1 / m1, 0, 0], rtol=1e-15, atol=0)
    assert model.D11[0, 0] == pytest.approx(-1 / m1, rel=1e-15)
    assert np.allclose(model.C3.ravel(), [-100.0, 0, 100.0, 0, 0, 0], rtol=1e-15, atol=0)
    assert np.all(model.C2 == 0) and model.D22[0, 0] == 1.0 and model.D12[0, 0] == 0.0
    assert model.state_names == ('x1', 'x1_dot', 'x2', 'x2_dot', 'x3', 'x3_dot')


def test_stiffness_from_a_fit_is_its_span_mean(dsa380):
    fit = StiffnessFit(a=(2000.0, 1500.0), b=(0.0, 24.0), c=(10.0, 8.0), span_m=48.0)
    model = build_design_model(dsa380, fit)
    assert model.catenary_stiffness_N_per_m == pytest.approx(fit.mean_stiffness, rel=1e-15)
    assert model.A[1, 0] == pytest.approx(-(9430.0 + fit.mean_stiffness) / 7.12, rel=1e-15)


def test_bad_inputs(dsa380):
    with pytest.raises(PantoInputError, match='design.dx_max=0 m'):
        build_design_model(dsa380, 2750.0, 0.0)
    with pytest.raises(PantoInputError, match='design.catenary_stiffness=-1'):
        build_design_model(dsa380, -1.0)


class _FakeDesign:
    """The attributes write_gain_yaml reads, without running a solver."""

    def __init__(self, model):
        self.model = model
        self.K = np.array([-1.0, 2.0, 3.0, 4.0, -5.0, -6.0]) * 1e3
        self.gamma, self.u_max_N, self.dx_max_m, self.rho_N2s = 0.25, 100.0, 0.01, 300.0
        self.poles = np.array([-1 + 2j, -1 - 2j, -3.0, -4.0, -5 + 1j, -5 - 1j])
        self.solver, self.status = 'CLARABEL', 'optimal'


def test_gain_yaml_round_trip(tmp_path, dsa380):
    design = _FakeDesign(build_design_model(dsa380, 2750.0))
    path = write_gain_yaml(tmp_path / 'gains' / 'dsa380.yaml', design, {'line': 'surrogate'})
    raw = yaml.safe_load(path.read_text())
    assert all(isinstance(v, float) for v in raw['K'])
    gain = load_gain_yaml(path)
    assert np.array_equal(gain.K, design.K) and gain.u_max_N == 100.0 and gain.rho_N2s == 300.0
    assert gain.pantograph == 'dsa380' and gain.state[0] == 'x1' and gain.meta['line'] == 'surrogate'
    assert gain.closed_loop_poles[0] == -1 + 2j
    raw['gains'] = raw.pop('K')
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(PantoInputError, match="unknown key 'gains'"):
        load_gain_yaml(path)
