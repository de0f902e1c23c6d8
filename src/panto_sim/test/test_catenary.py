"""The catenary FE model against analytic solutions and conservation laws."""
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from panto_msgs_py.errors import PantoInputError
from panto_sim.catenary import GRAVITY_M_PER_S2, Catenary, _wire_matrices, build_mesh, hermite_shape, hermite_shape_slope
from panto_sim.params import WireParameters


def decoupled_contact_wire(line, *, EI=0.0, steady_arm=1e9):
    """A line whose contact wire is alone: droppers almost without stiffness, rigid registrations."""
    return line.replace(dropper_stiffness_N_per_m=1e-6, steady_arm_stiffness_N_per_m=steady_arm,
                        contact_wire=WireParameters(line.contact_wire.tension_N, line.contact_wire.mass_per_m_kg, EI, 0.0))


def test_hermite_shape_functions_interpolate_cubics_exactly():
    # Hermite cubics reproduce any cubic from its end values and slopes: test f(x) = 1 + 2x - x^2 + 0.5x^3.
    length = 0.7
    f = lambda x: 1 + 2 * x - x ** 2 + 0.5 * x ** 3  # noqa: E731
    df = lambda x: 2 - 2 * x + 1.5 * x ** 2  # noqa: E731
    nodal = np.array([f(0.0), df(0.0), f(length), df(length)])
    for xi in np.linspace(0, 1, 11):
        assert hermite_shape(xi, length) @ nodal == pytest.approx(f(xi * length), rel=1e-13, abs=1e-13)
        assert hermite_shape_slope(xi, length) @ nodal == pytest.approx(df(xi * length), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize('EI', [0.0, 195.0])
def test_span_natural_frequencies_match_tensioned_beam_formula(beijing_tianjin, EI):
    # A pinned-pinned tensioned Euler-Bernoulli beam: f_n = n/(2L) sqrt(T/rho) sqrt(1 + (n pi)^2 EI / (T L^2)).
    line = beijing_tianjin
    mesh = build_mesh(line, 1, 0.5)
    wire = WireParameters(27000.0, 1.083, EI)
    K, M = _wire_matrices(mesh, wire)
    n_nodes = mesh.node_count
    free = np.setdiff1d(np.arange(2 * n_nodes), [0, 2 * (n_nodes - 1)])   # w pinned at both ends
    K = K.toarray()[np.ix_(free, free)]
    M = M.toarray()[np.ix_(free, free)]
    omega2 = scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, 9])
    frequencies = np.sqrt(omega2) / (2 * math.pi)
    L, T, rho = line.span_m, wire.tension_N, wire.mass_per_m_kg
    modes = np.arange(1, 11)
    analytic = modes / (2 * L) * math.sqrt(T / rho) * np.sqrt(1 + (modes * math.pi) ** 2 * EI / (T * L ** 2))
    # Cubic Hermite elements converge as h^4 in frequency; with 96 elements per span and at most 10
    # half-waves (>= 9.6 elements per half-wave) the discretisation error is below 1e-5.
    np.testing.assert_allclose(frequencies, analytic, rtol=1e-5)


def _string_stiffness_error(line, element_length, x_in_span, tension):
    catenary = Catenary(line, 3, element_length)
    stiffness = catenary.point_load_stiffness(48.0 + x_in_span, with_slack=False)
    return stiffness / (tension * 48.0 / (x_in_span * (48.0 - x_in_span))) - 1.0


def test_point_load_stiffness_of_a_lone_string_is_TL_over_x_L_minus_x(beijing_tianjin):
    # Decoupled contact wire with EI = 0 on rigid registrations: each span is a taut string with
    # static point-load stiffness T L / (x (L - x)). The string's deflection has a kink under the load
    # that C1 Hermite elements cannot represent, so the FE is slightly stiff, by O(h / x): the test
    # checks the magnitude at h = 0.05 m and first-order convergence from h = 0.1 m.
    line = decoupled_contact_wire(beijing_tianjin)
    x_in_span = np.array([5.0, 14.5, 24.0, 30.0, 43.0])
    fine = _string_stiffness_error(line, 0.05, x_in_span, 27000.0)
    coarse = _string_stiffness_error(line, 0.1, x_in_span, 27000.0)
    assert np.all(fine > 0) and np.all(np.abs(fine) < 2e-3)
    np.testing.assert_allclose(coarse / fine, 2.0, rtol=0.05)


def test_point_load_stiffness_of_rigidly_linked_wires_adds_tensions(beijing_tianjin):
    # Rigid droppers and rigid supports, EI = 0: loaded at a dropper, both wires take the same triangle,
    # so the stiffness is (T_cw + T_mw) L / (x (L - x)) at every dropper (same O(h / x) kink error).
    line = beijing_tianjin.replace(
        dropper_stiffness_N_per_m=1e9, steady_arm_stiffness_N_per_m=1e9, messenger_support_stiffness_N_per_m=1e9,
        contact_wire=WireParameters(27000.0, 1.083, 0.0, 0.0), messenger_wire=WireParameters(21000.0, 1.068, 0.0))
    error = _string_stiffness_error(line, 0.05, np.asarray(line.dropper_positions_m), 48000.0)
    assert np.all(np.abs(error) < 2e-3)


def test_beijing_tianjin_stiffness_profile_shape_and_magnitude(beijing_tianjin):
    catenary = Catenary(beijing_tianjin, 5, 0.5)
    x_in_span = np.linspace(0.0, 48.0, 33)
    stiffness = catenary.point_load_stiffness(96.0 + x_in_span)
    # Periodic over a span and symmetric about mid-span (the geometry is).
    np.testing.assert_allclose(stiffness, stiffness[::-1], rtol=1e-6)
    # Softest near mid-span, stiffest near the supports; the mid-span value sits below the rigid-link
    # bound 4 (T_cw + T_mw) / L = 4000 N/m (elastic droppers and sag only add compliance) and above half of it.
    middle = stiffness[12:21]
    assert middle.min() == stiffness.min()
    assert 2000.0 < stiffness[16] < 4000.0
    assert stiffness.max() / stiffness.min() > 1.3


def test_static_equilibrium_holds_design_heights_and_balances_weight(beijing_tianjin):
    catenary = Catenary(beijing_tianjin, 6, 0.5)
    line, mesh, static = beijing_tianjin, catenary.mesh, catenary.static
    x = np.mod(mesh.node_x[mesh.dropper_nodes], line.span_m)
    design = -line.presag_m * 4 * (x / line.span_m) * (1 - x / line.span_m)
    np.testing.assert_allclose(static.contact_wire_shape[mesh.dropper_nodes, 0], design, atol=1e-12)
    np.testing.assert_allclose(static.contact_wire_shape[mesh.support_nodes, 0], 0.0, atol=1e-12)
    # Vertical equilibrium of the contact wire: droppers and registrations carry its whole weight.
    length = mesh.node_x[-1]
    weight = (line.contact_wire.mass_per_m_kg * length + line.dropper_contact_clamp_mass_kg * len(mesh.dropper_nodes)
              + line.steady_arm_mass_kg * (len(mesh.support_nodes) - 2)) * GRAVITY_M_PER_S2
    carried = static.dropper_tension_N.sum() + static.steady_arm_force_N.sum()
    assert carried == pytest.approx(weight, rel=1e-10)
    # Symmetry of every interior span about its middle (the line repeats span by span).
    middle_span = static.dropper_tension_N.reshape(6, -1)[2]
    np.testing.assert_allclose(middle_span, middle_span[::-1], rtol=1e-6)
    assert np.all(static.dropper_length_m > 0.5) and np.all(static.dropper_length_m < line.encumbrance_m)


def test_mesh_places_nodes_on_droppers_and_supports(beijing_tianjin):
    mesh = build_mesh(beijing_tianjin, 3, 0.7)
    np.testing.assert_allclose(np.mod(mesh.node_x[mesh.dropper_nodes], 48.0), np.tile([5.0, 14.5, 24.0, 33.5, 43.0], 3))
    np.testing.assert_allclose(mesh.node_x[mesh.support_nodes], [0, 48, 96, 144])
    assert np.diff(mesh.node_x).max() <= 0.7 + 1e-12


def test_impossible_geometry_is_refused_with_one_line(beijing_tianjin):
    with pytest.raises(PantoInputError, match=r'element_length=60 m must not exceed span_m=48 m'):
        build_mesh(beijing_tianjin, 3, 60.0)
    with pytest.raises(PantoInputError, match=r'droppers.positions_m\[0\]=-1 m is outside the allowed range \(0, 48\) m'):
        beijing_tianjin.replace(dropper_positions_m=(-1.0, 10.0))
    with pytest.raises(PantoInputError, match='strictly increasing'):
        beijing_tianjin.replace(dropper_positions_m=(10.0, 5.0))


def test_dynamic_matrices_are_symmetric_positive_definite(beijing_tianjin):
    catenary = Catenary(beijing_tianjin, 3, 1.0)
    for matrix in (catenary.K, catenary.M):
        assert abs(matrix - matrix.T).max() < 1e-9 * abs(matrix).max()
    eigenvalues = scipy.sparse.linalg.eigsh(catenary.K.tocsc(), k=1, sigma=0, which='LM', return_eigenvectors=False)
    assert eigenvalues.min() > 0


def test_static_deflection_with_slack_droppers_satisfies_the_nonlinear_equilibrium(beijing_tianjin):
    # A 600 N upward point load lifts the contact wire past the droppers next to it: they go slack.
    # Check the complementarity (slack: linear tension < 0 and no force; taut: tension >= 0) and the
    # residual of the nonlinear equilibrium K u = f + sum_slack T_lin (e_MW - e_CW) to round-off.
    catenary = Catenary(beijing_tianjin, 5, 0.5)
    element, xi, length = catenary.contact_element(96.0 + 24.0)
    dofs = catenary.element_cw_dofs(element)
    load = np.zeros(catenary.dof_count)
    load[dofs] = hermite_shape(xi, length) * 600.0
    u, slack = catenary.static_deflection(load)
    # The line is symmetric about mid-span, where the load sits on a dropper: the slack droppers are
    # consecutive and placed symmetrically about 120 m (measured: the seven from 91 m to 149 m).
    slack_x = catenary.mesh.node_x[catenary.mesh.dropper_nodes][slack]
    assert np.array_equal(np.flatnonzero(slack), np.arange(np.flatnonzero(slack)[0], np.flatnonzero(slack)[-1] + 1))
    assert slack.sum() % 2 == 1 and 120.0 in slack_x
    np.testing.assert_allclose(np.sort(slack_x - 120.0), -np.sort(slack_x - 120.0)[::-1], atol=1e-9)
    tension = catenary.static.dropper_tension_N + beijing_tianjin.dropper_stiffness_N_per_m * (
        u[catenary.dropper_mw] - u[catenary.dropper_cw])
    assert np.all(tension[slack] < 0) and np.all(tension[~slack] >= 0)
    correction = np.zeros(catenary.dof_count)
    np.add.at(correction, catenary.dropper_mw[slack], tension[slack])
    np.add.at(correction, catenary.dropper_cw[slack], -tension[slack])
    residual = catenary.K @ u - load - correction
    assert np.abs(residual).max() < 1e-9 * 600.0
    # Slack droppers make the line softer than the linear (all-taut) model under the same load.
    u_linear, _ = catenary.static_deflection(load, with_slack=False)
    assert load @ u > load @ u_linear
