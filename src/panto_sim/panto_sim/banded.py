"""Banded Cholesky solves of the catenary's effective stiffness, whole and on windows, and a CSR product.

K_eff = U^T U is factorised once (LAPACK dpbtrf through scipy.linalg.cholesky_banded); every solve
is then dpbtrs, O(n) per right-hand side. A point load's response decays geometrically along the
line (K_eff is dominated by its local mass term), so loads on a few DOFs are solved on a window of
the factor around them (``BandedCholesky.window``, measured at construction), exact to round-off.

``csr_matvec_into`` is the one place that uses a scipy-private kernel (with a public fallback).
"""
import numpy as np
import scipy.linalg


class BandedCholesky:
    """Upper banded Cholesky factor of a sparse symmetric positive definite matrix, with whole and windowed solves."""

    def __init__(self, matrix):
        coo = matrix.tocoo()
        bandwidth = int(np.max(coo.col - coo.row))
        banded = np.zeros((bandwidth + 1, matrix.shape[0]))
        upper = coo.col >= coo.row
        banded[bandwidth + coo.row[upper] - coo.col[upper], coo.col[upper]] = coo.data[upper]
        # Fortran order, so that pbtrs takes the factor, and any column slice of it (window_solve), without a copy.
        self.factor = np.asfortranarray(scipy.linalg.cholesky_banded(banded, lower=False))
        self.size = matrix.shape[0]
        self._pbtrs = scipy.linalg.get_lapack_funcs('pbtrs', (self.factor,))
        self.window = self._measure_window()

    def solve(self, rhs):
        """K_eff^{-1} rhs (a new array)."""
        solution, info = self._pbtrs(self.factor, rhs, lower=0)
        _check(info)
        return solution

    def solve_in_place(self, rhs):
        """K_eff^{-1} rhs, overwriting the contiguous float64 vector ``rhs``; returns it."""
        solution, info = self._pbtrs(self.factor, rhs, lower=0, overwrite_b=1)
        _check(info)
        if solution is not rhs:               # f2py solves a contiguous float64 vector in place
            rhs[:] = solution
        return rhs

    def window_solve(self, lo, hi, rhs):
        """Solve with the block [lo, hi) of the factor, the Fortran-ordered ``rhs`` (hi - lo rows) overwritten.

        U[lo:hi, lo:hi] factorises K_eff[lo:hi, lo:hi] with the DOFs below lo condensed out exactly
        and those from hi on clamped, so no factorisation is needed per window (pbtrs reads no band
        entries outside the window; the slice is a view).
        """
        solution, info = self._pbtrs(self.factor[:, lo:hi], rhs, lower=0, overwrite_b=1)
        _check(info)
        return solution

    def window_around(self, first_dof, last_dof):
        """The DOF window [lo, hi) beyond which the response to loads on first_dof..last_dof is below round-off."""
        return max(0, first_dof - self.window), min(self.size, last_dof + self.window + 1)

    def local_solve(self, dofs, rhs_columns):
        """K_eff^{-1} of loads on a few DOFs, solved on the window around them: (lo, solution rows lo..hi).

        ``rhs_columns[k]`` is the load on ``dofs[k]`` (rows with equal DOFs must not overlap).
        Costs O(window) instead of O(n).
        """
        lo, hi = self.window_around(int(np.min(dofs)), int(np.max(dofs)))
        rhs = np.zeros((hi - lo, rhs_columns.shape[1]), order='F')
        rows = np.asarray(dofs) - lo
        for row, load in zip(rows.tolist(), rhs_columns):
            rhs[row] += load
        return lo, self.window_solve(lo, hi, rhs)

    def _measure_window(self):
        """DOF distance beyond which K_eff^{-1} e_j is below 1e-17 of its peak, plus a margin."""
        n = self.size
        probe = (n // 2) - (n // 2) % 4
        unit = np.zeros(n)
        unit[probe] = 1.0
        column = np.abs(self.solve(unit))
        significant = np.flatnonzero(column > 1e-17 * column.max())
        return int(max(probe - significant.min(), significant.max() - probe)) + 16


def _check(info):
    # dpbtrs reports only illegal arguments (info < 0), i.e. a programming error, never a numerical one.
    if info != 0:
        raise np.linalg.LinAlgError(f'banded solve failed (LAPACK dpbtrs info {info})')


def csr_matvec_public(matrix, x, out):
    """out <- matrix @ x for a CSR matrix through the public product (allocates the result, then copies)."""
    out[:] = matrix @ x


csr_matvec_into = csr_matvec_public
try:
    # scipy's own CSR kernel (what matrix @ x calls), writing into ``out``: saves the allocation and
    # the copy of the result, ~10 us per step in a run (not in a tight loop, where both stay in cache).
    # Private API: test_banded.py pins that it gives the public product's result bit for bit.
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec

    def csr_matvec_into(matrix, x, out):
        """out <- matrix @ x for a CSR matrix, without allocating the result (matters inside a step)."""
        if (matrix.shape != (len(out), len(x)) or x.dtype != out.dtype or matrix.dtype != out.dtype
                or not (x.flags.c_contiguous and out.flags.c_contiguous)):
            raise ValueError('CSR product: shape, dtype or layout mismatch')
        out.fill(0.0)                       # csr_matvec accumulates
        _csr_matvec(matrix.shape[0], matrix.shape[1], matrix.indptr, matrix.indices, matrix.data, x, out)
except ImportError:                         # pragma: no cover - a scipy without the private module
    pass
