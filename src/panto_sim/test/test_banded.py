"""banded.py against dense linear algebra, and the scipy-private CSR kernel against the public product."""
import numpy as np
import pytest
import scipy.sparse

from panto_sim import banded
from panto_sim.banded import BandedCholesky, CsrProduct


def _spd_banded(n, bandwidth, seed=0):
    """A random symmetric, diagonally dominant (so positive definite) banded sparse matrix."""
    rng = np.random.default_rng(seed)
    dense = np.zeros((n, n))
    for offset in range(1, bandwidth + 1):
        values = rng.uniform(-1.0, 1.0, n - offset)
        dense[np.arange(n - offset), np.arange(offset, n)] = values
    dense = dense + dense.T
    dense[np.diag_indices(n)] = np.abs(dense).sum(axis=1) + rng.uniform(0.5, 1.5, n)
    return scipy.sparse.csr_matrix(dense), dense


def test_solve_equals_a_dense_solve():
    matrix, dense = _spd_banded(200, 5)
    rhs = np.random.default_rng(1).standard_normal(200)
    factor = BandedCholesky(matrix)
    expected = np.linalg.solve(dense, rhs)
    np.testing.assert_allclose(factor.solve(rhs), expected, rtol=1e-12, atol=1e-14)
    work = rhs.copy()
    assert factor.solve_in_place(work) is work
    np.testing.assert_allclose(work, expected, rtol=1e-12, atol=1e-14)


def test_unit_diagonal_solve_equals_the_lapack_banded_solve():
    # solve_in_place runs V^-1 D^-2 V^-T (BLAS dtbsv twice): the same as LAPACK dpbtrs on U to round-off.
    matrix, _ = _spd_banded(500, 5, seed=5)
    factor = BandedCholesky(matrix)
    rhs = np.random.default_rng(6).standard_normal(500)
    lapack, info = factor._pbtrs(factor.factor, rhs, lower=0)
    assert info == 0
    np.testing.assert_allclose(factor.solve(rhs), lapack, rtol=0, atol=1e-14 * np.abs(lapack).max())
    assert np.all(factor.unit_factor[-1] == 1.0)        # the diagonal band row: dtbsv never reads it (diag=U)


def test_in_place_solve_refuses_what_it_cannot_overwrite():
    # f2py would solve a strided or int copy and return it, leaving the caller's vector unsolved.
    factor = BandedCholesky(_spd_banded(40, 2)[0])
    for bad in (np.ones(80)[::2], np.ones(40, dtype=int), np.ones(41)):
        with pytest.raises(ValueError, match='contiguous float64 vector of 40'):
            factor.solve_in_place(bad)


def test_local_solve_equals_the_full_solve_on_its_window():
    # Diagonal dominance makes the response to a point load decay geometrically; the measured
    # window keeps everything above 1e-17 of the peak, so the windowed solve matches to round-off.
    n = 2000
    matrix, dense = _spd_banded(n, 3, seed=2)
    factor = BandedCholesky(matrix)
    assert 0 < factor.window < n // 4              # a real window, not the whole line
    dofs = np.array([900, 905])
    loads = np.array([[1.0, 0.5], [-1.0, 2.0]])
    lo, solution = factor.local_solve(dofs, loads)
    rhs = np.zeros((n, 2))
    rhs[dofs] = loads
    full = np.linalg.solve(dense, rhs)
    assert lo == 900 - factor.window and solution.shape == (905 + factor.window + 1 - lo, 2)
    np.testing.assert_allclose(solution, full[lo:lo + len(solution)], rtol=0, atol=1e-15 * np.abs(full).max())
    assert np.abs(np.delete(full, np.s_[lo:lo + len(solution)], axis=0)).max() < 1e-16 * np.abs(full).max()


def test_window_is_clipped_at_the_ends():
    matrix, _ = _spd_banded(300, 2)
    factor = BandedCholesky(matrix)
    assert factor.window_around(3, 4) == (0, min(300, 4 + factor.window + 1))
    assert factor.window_around(296, 299) == (max(0, 296 - factor.window), 300)


def test_private_csr_kernel_gives_the_public_product_bit_for_bit():
    # Pins the scipy-private scipy.sparse._sparsetools.csr_matvec: if scipy drops or changes it,
    # this fails (or the fallback, the public product, is in use and the test is skipped).
    if banded._csr_matvec is None:
        pytest.skip('this scipy has no scipy.sparse._sparsetools.csr_matvec: the public fallback is in use')
    assert banded._csr_matvec.__module__.startswith('scipy.sparse')
    rng = np.random.default_rng(3)
    matrix = scipy.sparse.random(300, 900, density=0.02, random_state=4, format='csr')
    matrix.sort_indices()
    x = rng.standard_normal(900)
    product = CsrProduct(matrix)
    out = np.full(300, np.nan)                     # the kernel accumulates: into() must clear stale contents
    product.into(x, out)
    assert out.tobytes() == (matrix @ x).tobytes()
    start = rng.standard_normal(300)
    accumulated = start.copy()
    product.add_into(x, accumulated)
    np.testing.assert_allclose(accumulated, start + matrix @ x, rtol=0, atol=1e-14)   # summed in another order


def test_csr_product_refuses_a_mismatched_vector():
    product = CsrProduct(scipy.sparse.identity(4, format='csr'))
    for x, out in ((np.ones(4), np.empty(5)), (np.ones(8)[::2], np.empty(4)), (np.ones(5), np.empty(4)),
                   (np.ones(4, dtype=int), np.empty(4))):
        with pytest.raises(ValueError, match='shape, dtype or layout'):
            product.into(x, out)
