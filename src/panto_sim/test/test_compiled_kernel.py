"""The compiled kernel (PlantScenario.kernel='numba', compiled.py) against the BLAS path and independent solves.

Tolerances. The compiled loops sum in another order than BLAS and may fuse multiply-adds, so each
step differs by a few ulps of the correction to the predictor. The acceleration a = a0 du - ...
(a0 = 4/dt^2) carries that difference relative to the step du, not to u, and the next steps carry
it on: over 400 steps at 320 km/h the contact force and the state differ by 1e-13 to 5e-13 of their
peaks (measured). 1e-9 of the peak leaves three orders of margin for other CPUs and LLVM versions,
and is far below any physical difference the tests of the plant resolve (0.05 N of 170 N: 3e-4).
"""
import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from panto_msgs_py.errors import PantoInputError
from panto_sim import compiled
from panto_sim.banded import BandedCholesky
from panto_sim.compiled import CompiledBandedFactor, CompiledCatenaryNewmark
from panto_sim.params import NUMBA_MISSING, PlantScenario
from panto_sim.plant import Plant

ROUND_OFF = 1e-9      # of the peak: see the module docstring


def _run(plant, steps):
    state = plant.initial_state()
    forces, slack = [], 0
    for _ in range(steps):
        state, outputs = plant.step(state, 0.0)
        forces.append(outputs.contact_force_N)
        slack = max(slack, outputs.slack_droppers)
    return np.array(forces), state, slack


@pytest.mark.parametrize('mesh', ['full', 'window'])
def test_numba_kernel_equals_blas_to_round_off_over_a_run_with_slack_droppers(beijing_tianjin, dsa380, mesh):
    # the window (6 spans of 12, open at its front end) has the end dashpots C_b the full mesh lacks
    scenario = PlantScenario(speed_kmh=320.0, spans=12, mesh=mesh, window_spans=6)
    blas = Plant(beijing_tianjin, dsa380, scenario)
    numba_plant = Plant(beijing_tianjin, dsa380, scenario.replace(kernel='numba'))
    assert isinstance(numba_plant.catenary_newmark, CompiledCatenaryNewmark)
    assert type(blas.catenary_newmark) is not CompiledCatenaryNewmark
    assert (numba_plant.catenary.boundary_damping is not None) == (mesh == 'window')
    forces, state, slack = _run(blas, 400)
    compiled_forces, compiled_state, compiled_slack = _run(numba_plant, 400)
    assert slack >= 1 and compiled_slack == slack          # slack droppers occurred, the same in both
    assert np.abs(forces).max() > 100.0                    # a real contact force, N
    np.testing.assert_allclose(compiled_forces, forces, rtol=0, atol=ROUND_OFF * np.abs(forces).max())
    for name in ('u', 'v', 'a', 'q', 'qd', 'qdd'):
        expected = getattr(state, name)
        np.testing.assert_allclose(getattr(compiled_state, name), expected, rtol=0,
                                   atol=ROUND_OFF * np.abs(expected).max(), err_msg=name)
    assert compiled_state.slack == state.slack


@pytest.mark.parametrize('mesh', ['full', 'window'])
def test_compiled_free_response_and_rate_update_are_the_newmark_step(beijing_tianjin, dsa380, mesh):
    # The textbook Newmark step (Bathe 9.2.4) with SuperLU: K_eff u_free = M (a0 u + a2 v + a3 a)
    # + C (a1 u + a4 v + a5 a), C = alpha M + beta K + C_b; then a_new = a0 du - a2 v - a3 a and
    # v_new = a1 du - a4 v - a5 a. A random state of a run's sizes excites every term.
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=320.0, spans=12, mesh=mesh, window_spans=6,
                                                         kernel='numba'))
    section = plant.section(3 if mesh == 'window' else 0)
    catenary, c = section.catenary, plant.newmark
    alpha, beta = plant.line.rayleigh_coefficients()
    damping = alpha * catenary.M + beta * catenary.K
    if catenary.boundary_damping is not None:
        damping = damping + catenary.boundary_damping
    effective = (catenary.K + c.a0 * catenary.M + c.a1 * damping).tocsc()
    rng = np.random.default_rng(11)
    n = catenary.dof_count
    u, v, a = 0.01 * rng.standard_normal(n), 0.3 * rng.standard_normal(n), 30.0 * rng.standard_normal(n)
    rhs = catenary.M @ (c.a0 * u + c.a2 * v + c.a3 * a) + damping @ (c.a1 * u + c.a4 * v + c.a5 * a)
    expected = scipy.sparse.linalg.spsolve(effective, rhs)
    y = np.concatenate([u, v, a])
    y_new = np.empty(3 * n)
    section.catenary_newmark.free_response(y, y_new[:n])
    np.testing.assert_allclose(y_new[:n], expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    section.catenary_newmark.update_rates(y, y_new)
    step = y_new[:n] - u
    for got, want in ((y_new[n:2 * n], c.a1 * step - c.a4 * v - c.a5 * a),
                      (y_new[2 * n:], c.a0 * step - c.a2 * v - c.a3 * a)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize('bandwidth', [5, 3, 1])
def test_compiled_solve_equals_scipy_solveh_banded(bandwidth):
    # a random symmetric banded matrix made positive definite by a dominant diagonal (condition ~10)
    rng = np.random.default_rng(bandwidth)
    n = 300
    bands = [rng.uniform(-1.0, 1.0, n - k) for k in range(1, bandwidth + 1)]
    upper = scipy.sparse.diags(bands, list(range(1, bandwidth + 1)), shape=(n, n))
    diagonal = 2.0 * bandwidth + rng.uniform(1.0, 2.0, n)
    matrix = (upper + upper.T + scipy.sparse.diags(diagonal)).tocsr()
    banded_upper = np.zeros((bandwidth + 1, n))          # solveh_banded's upper form: ab[u + i - j, j] = A[i, j]
    banded_upper[bandwidth] = diagonal
    for k, band in enumerate(bands, start=1):
        banded_upper[bandwidth - k, k:] = band
    rhs = rng.standard_normal(n)
    expected = scipy.linalg.solveh_banded(banded_upper, rhs)
    solution = CompiledBandedFactor(BandedCholesky(matrix)).solve_in_place(rhs.copy())
    np.testing.assert_allclose(solution, expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    np.testing.assert_allclose(matrix @ solution, rhs, rtol=0, atol=1e-12 * np.abs(rhs).max())


def test_a_band_wider_than_the_registers_is_refused():
    n = 40
    matrix = scipy.sparse.diags([np.full(n - 6, 0.1), np.full(n, 4.0), np.full(n - 6, 0.1)], [-6, 0, 6]).tocsr()
    with pytest.raises(PantoInputError, match=r"kernel='numba' handles a half-bandwidth up to 5, the mesh has 6"):
        CompiledBandedFactor(BandedCholesky(matrix))


@pytest.mark.parametrize('kernel', ['fast', 'BLAS', '', None, 1])
def test_a_bad_kernel_is_one_line_naming_it_and_the_choices(kernel):
    with pytest.raises(PantoInputError) as error:
        PlantScenario(kernel=kernel)
    assert str(error.value) == f'kernel={kernel!r} must be one of blas, numba'


def test_numba_missing_is_one_line_saying_how_to_install_it(monkeypatch):
    # sys.modules[name] = None is how Python marks a module as absent: find_spec gives None, import raises
    monkeypatch.setitem(sys.modules, 'numba', None)
    with pytest.raises(PantoInputError) as error:
        PlantScenario(kernel='numba')
    assert str(error.value) == NUMBA_MISSING
    assert 'pip install -r requirements.txt' in NUMBA_MISSING and "kernel='blas'" in NUMBA_MISSING
    compiled.kernels.cache_clear()
    try:
        with pytest.raises(PantoInputError, match=r"^kernel='numba' needs numba, which is not installed"):
            compiled.kernels()
    finally:
        compiled.kernels.cache_clear()        # the next plant loads the real kernels again
    PlantScenario(kernel='blas')              # the default needs no numba


def test_distinct_rows_give_back_the_band_bit_for_bit():
    # rows compared by their bits: 0.0 and -0.0 are two rows, equal values one
    band = np.array([[1.0, 0.0], [2.0, 3.0], [1.0, 0.0], [1.0, -0.0], [2.0, 3.0]])
    table, row_of = compiled.distinct_rows(band)
    assert len(table) == 3 and row_of.dtype == np.int32
    np.testing.assert_array_equal(table[row_of].view(np.uint64), band.view(np.uint64))


def test_the_row_table_holds_the_band_of_k_and_the_factor(beijing_tianjin, dsa380, monkeypatch):
    # the compiled loops read row j's numbers as rows[row_kind[j]]: K's band, the factor's column and row
    monkeypatch.setattr(compiled, 'ROW_TABLE_FROM_BYTES', 0)         # the table even on this small mesh
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(spans=4, kernel='numba'))
    forward_rows, backward_rows, row_kind = plant.catenary_newmark._rows
    numbers = np.hstack([forward_rows, backward_rows])[row_kind]
    K = plant.catenary.K.toarray()
    n = len(K)
    padded = np.zeros((n, n + 10))
    padded[:, 5:n + 5] = K
    np.testing.assert_array_equal(numbers[:, :11], np.array([padded[j, j:j + 11] for j in range(n)]))
    factor = plant.catenary_newmark.factor              # banded.BandedCholesky: K_eff = V^T D^2 V
    V = np.eye(n)
    for k in range(factor.bandwidth):                 # unit_factor[k, c] = V[c - bandwidth + k, c]
        offset = factor.bandwidth - k
        V[np.arange(n - offset), np.arange(offset, n)] = factor.unit_factor[k, offset:]
    padded_v = np.zeros((n + 10, n + 10))
    padded_v[5:n + 5, 5:n + 5] = V
    j = np.arange(n) + 5
    np.testing.assert_array_equal(numbers[:, 11:16], np.stack([padded_v[j - m, j] for m in range(5, 0, -1)], 1))
    np.testing.assert_array_equal(numbers[:, 16], factor.inverse_pivots_squared)
    np.testing.assert_array_equal(numbers[:, 17:22], np.stack([padded_v[j, j + m] for m in range(5, 0, -1)], 1))
    assert len(forward_rows) < n // 4       # the spans repeat, and so does the factor away from the ends


def test_the_row_table_gives_the_run_of_every_row_bit_for_bit(beijing_tianjin, dsa380, monkeypatch):
    scenario = PlantScenario(speed_kmh=320.0, spans=12, mesh='window', window_spans=6, kernel='numba')
    plants = [Plant(beijing_tianjin, dsa380, scenario)]
    monkeypatch.setattr(compiled, 'ROW_TABLE_FROM_BYTES', 0)         # every mesh then reads the table
    plants.append(Plant(beijing_tianjin, dsa380, scenario))
    assert plants[0].catenary_newmark._rows[2] is None and plants[1].catenary_newmark._rows[2] is not None
    (rows_forces, rows_state, slack), (table_forces, table_state, _) = (_run(plant, 400) for plant in plants)
    assert slack >= 1
    np.testing.assert_array_equal(table_forces, rows_forces)
    np.testing.assert_array_equal(table_state.y, rows_state.y)
