"""Multi-objective H-infinity synthesis (Zhang et al. 2019, Eqs. 21-23), checked without the solver."""
import numpy as np
import pytest
import scipy.linalg

from panto_controller.design import build_design_model
from panto_controller.hinf_lmi import (DEFAULT_DX_MAX_M, DEFAULT_RHO_N2S, DEFAULT_U_MAX_N, SynthesisError,
                                       check_design, closed_loop, design_controller, evaluate_gain, hinf_norm,
                                       open_loop_rho_limit, paper_gain, worst_case_response)
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph

K_BAR = 2750.0   # span mean of the 1500-4000 N/m surrogate profile


@pytest.fixture(scope='module')
def dsa380():
    return load_pantograph('dsa380')


@pytest.fixture(scope='module')
def design(dsa380):
    return design_controller(dsa380, K_BAR)


def _has_imaginary_hamiltonian_eigenvalue(A, B, C, D, gamma):
    """gamma > ||G||_inf iff this Hamiltonian has no eigenvalue on the imaginary axis (bounded real lemma)."""
    R = gamma ** 2 * np.eye(D.shape[1]) - D.T @ D
    R_inv = np.linalg.inv(R)
    F = A + B @ R_inv @ D.T @ C
    H = np.block([[F, B @ R_inv @ B.T],
                  [-C.T @ (np.eye(C.shape[0]) + D @ R_inv @ D.T) @ C, -F.T]])
    eigenvalues = np.linalg.eigvals(H)
    return bool(np.any(np.abs(eigenvalues.real) < 1e-7 * np.abs(eigenvalues).max()))


def test_design_solves_and_is_stable(design):
    assert design.status == 'optimal' and design.solver == 'CLARABEL'
    assert np.max(design.poles.real) < 0.0
    assert design.u_max_N == DEFAULT_U_MAX_N and design.dx_max_m == DEFAULT_DX_MAX_M
    assert design.rho_N2s == DEFAULT_RHO_N2S
    print(f'\ngamma={design.gamma:.4f}  K={np.array2string(design.K, precision=1)}')
    print('poles', np.array2string(design.poles, precision=2))


def test_sweep_norm_within_gamma(design):
    check = check_design(design, tol=1e-3)
    assert check.hurwitz
    # gamma is an upper bound of ||T_z1w||_inf (Eq. 21); the solver's tolerance is ~1e-8, so 1e-3 is ample.
    assert check.hinf_norm <= design.gamma * (1.0 + 1e-3)
    # The norm is at least the high-frequency limit |D11| = 1/m1.
    assert check.hinf_norm >= 1.0 / 7.12


def test_sweep_agrees_with_hamiltonian_test(design):
    # Independent of the sweep: the Hamiltonian of the bounded real lemma brackets the norm to 1e-3.
    A, B, C, D = closed_loop(design.model, design.K)
    norm, _ = hinf_norm(A, B, C, D)
    assert not _has_imaginary_hamiltonian_eigenvalue(A, B, C, D, norm * (1.0 + 1e-3))
    assert _has_imaginary_hamiltonian_eigenvalue(A, B, C, D, norm * (1.0 - 1e-3))


def test_force_and_displacement_bounds_hold_for_worst_case(design):
    check = check_design(design)
    model = design.model
    # The ellipsoid bounds (22)-(23) hold up to the solver tolerance.
    assert check.force_bound_N <= design.u_max_N * (1.0 + 1e-6)
    assert check.displacement_bound_m <= design.dx_max_m * (1.0 + 1e-6)
    # At the defaults the displacement LMI (23) is active (the design point of hinf_lmi's notes).
    assert check.displacement_bound_m >= 0.99 * design.dx_max_m
    # The energy-to-peak worst case of ||w||^2 = rho stays inside the bounds ...
    assert check.worst_case_force_N <= design.u_max_N
    assert check.worst_case_displacement_m <= design.dx_max_m
    # ... and equals sqrt(rho c W_c c^T), W_c the closed-loop Gramian (the continuous-time value; the 1 ms
    # ZOH discretisation and the 5 s horizon change it by < 1 %).
    A, B, _, _ = closed_loop(model, design.K)
    W_c = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    expected = np.sqrt(design.rho_N2s * design.K @ W_c @ design.K)
    assert check.worst_case_force_N == pytest.approx(expected, rel=0.01)
    _, w, _ = worst_case_response(model, design.K, design.rho_N2s, design.K)
    assert np.sum(w ** 2) * 1e-3 == pytest.approx(design.rho_N2s, rel=1e-9)


def test_paper_gain_on_our_model(dsa380, design):
    model = build_design_model(dsa380, K_BAR)
    paper = evaluate_gain(model, paper_gain())
    # u = K x with u > 0 upward on mass 3 (the paper's convention) stabilises; the opposite sign does not.
    assert paper.hurwitz
    assert not evaluate_gain(model, -paper_gain()).hurwitz
    # Regression values on this model (k_bar = 2750 N/m): 0.3156 at 43.7 rad/s; open loop 0.981.
    assert paper.hinf_norm == pytest.approx(0.3156, abs=1e-3)
    assert evaluate_gain(model, np.zeros(6)).hinf_norm == pytest.approx(0.981, abs=1e-3)
    # Our design is better on the paper's own criterion, and has the same sign pattern on the positions.
    assert check_design(design).hinf_norm < paper.hinf_norm
    assert np.array_equal(np.sign(design.K[0::2]), np.sign(paper_gain()[0::2]))
    print('\npaper gain poles', np.array2string(paper.poles, precision=2), f'norm {paper.hinf_norm:.4f}')


@pytest.mark.parametrize('name', ['dsa380_case1', 'dsa380_case2'])
def test_perturbed_pantographs_solve(name):
    design = design_controller(load_pantograph(name), K_BAR)
    assert check_design(design).ok


def test_infeasible_request_raises_one_line(dsa380):
    with pytest.raises(SynthesisError) as error:
        design_controller(dsa380, K_BAR, u_max=1.0, rho=1e5)
    message = str(error.value)
    assert '\n' not in message and 'u_max=1 N' in message and 'rho=100000' in message
    assert isinstance(error.value, PantoInputError)


def test_open_loop_rho_limit_matches_gramian(dsa380):
    model = build_design_model(dsa380, K_BAR, 0.02)
    # From the Lyapunov equation: C3 W_c C3^T = 1/limit; 490 N^2 s for dx_max 0.02 m (measured).
    assert open_loop_rho_limit(model) == pytest.approx(490.36, rel=1e-3)
    assert open_loop_rho_limit(build_design_model(dsa380, K_BAR, 0.01)) == pytest.approx(490.36 / 4, rel=1e-3)


@pytest.mark.parametrize('kwargs, match', [
    ({'u_max': 0.0}, 'controller.u_max=0 N'),
    ({'rho': -1.0}, 'controller.rho=-1'),
    ({'dx_max': 2.0}, 'design.dx_max=2 m'),
])
def test_bad_parameters(dsa380, kwargs, match):
    with pytest.raises(PantoInputError, match=match):
        design_controller(dsa380, K_BAR, **kwargs)
