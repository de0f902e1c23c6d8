"""Banded Cholesky solves of the catenary's effective stiffness, whole and on windows, and a CSR product.

K_eff = U^T U is factorised once (LAPACK dpbtrf through scipy.linalg.cholesky_banded). A whole
solve uses the factor scaled to unit diagonal, K_eff = V^T D^2 V (V = D^-1 U, D = diag U): two
unit-triangular banded sweeps (BLAS dtbsv, diag='U') and one vector scaling by D^-2, O(n) per
right-hand side. A triangular sweep is latency-bound (each row waits for the one before), and
dpbtrs's sweeps divide by the pivot in every row: without the divisions the solve takes 48 us
instead of 72 us (n = 4608, half-bandwidth 5), the same to round-off (a few ulps). The rest of
those 48 us is OpenBLAS's per-row call of its dot/axpy kernel. PlantScenario.kernel 'numba'
(compiled.py) does the sweeps as compiled loops that keep the last five rows in registers, fused
with the right-hand side: the whole free response in 20-24 us (``compiled.CompiledBandedFactor``
solves with this factor's unit_factor and inverse_pivots_squared).

A point load's response decays geometrically along the line (K_eff is dominated by its local mass
term), so loads on a few DOFs are solved (LAPACK dpbtrs, several right-hand sides) on a window of
the factor around them (``BandedCholesky.window``, measured at construction), exact to round-off.

``CsrProduct`` is the one place that uses a scipy-private kernel (with a public fallback).
"""
import numpy as np
import scipy.linalg
from scipy.linalg.blas import dtbsv as _tbsv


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
        self.size = n = matrix.shape[0]
        self.bandwidth = bandwidth
        self._pbtrs = scipy.linalg.get_lapack_funcs('pbtrs', (self.factor,))
        # The unit-diagonal factor V = D^-1 U: band row k holds U[j - bandwidth + k, j] in column j,
        # divided by the pivot of its row j - bandwidth + k. Entries above the matrix (row < 0) stay 0.
        pivots = self.factor[bandwidth].copy()
        unit = np.zeros_like(self.factor)
        for k in range(bandwidth + 1):
            rows = np.arange(n) - (bandwidth - k)
            inside = rows >= 0
            unit[k, inside] = self.factor[k, inside] / pivots[rows[inside]]
        self.unit_factor = np.asfortranarray(unit)
        self.inverse_pivots_squared = 1.0 / (pivots * pivots)
        self.window = self._measure_window()

    def solve(self, rhs):
        """K_eff^{-1} rhs for a vector ``rhs`` (a new array)."""
        return self.solve_in_place(np.array(rhs, dtype=float))

    def solve_in_place(self, rhs):
        """K_eff^{-1} rhs = V^-1 D^-2 V^-T rhs, overwriting the contiguous float64 vector ``rhs``; returns it."""
        if rhs.shape != (self.size,) or rhs.dtype != np.float64 or not rhs.flags.c_contiguous:
            raise ValueError(f'banded solve: rhs must be a contiguous float64 vector of {self.size}')
        # f2py works in place on a contiguous float64 vector with overwrite_x (checked above).
        _tbsv(self.bandwidth, self.unit_factor, rhs, lower=0, trans=1, diag=1, overwrite_x=1)
        np.multiply(rhs, self.inverse_pivots_squared, out=rhs)
        _tbsv(self.bandwidth, self.unit_factor, rhs, lower=0, trans=0, diag=1, overwrite_x=1)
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


class CsrProduct:
    """out (+)= A x for a fixed CSR matrix A, shapes checked at construction and cheaply per call (inside a step).

    Uses scipy's own CSR kernel (what A @ x calls) writing into ``out``: no allocation or copy of
    the result, and no per-call validation of A. Private API: test_banded.py pins that it gives the
    public product's result bit for bit; without it the public product is used.
    """

    def __init__(self, matrix):
        matrix = matrix.tocsr(copy=True)
        matrix.sum_duplicates()
        matrix.sort_indices()
        self.matrix = matrix
        self.data = np.ascontiguousarray(matrix.data, dtype=np.float64)
        self.rows, self.cols = matrix.shape
        self.nnz = matrix.nnz

    def add_into(self, x, out):
        """out <- out + A x, for contiguous float64 vectors of the matrix's sizes."""
        if (x.shape != (self.cols,) or out.shape != (self.rows,) or x.dtype != np.float64 or out.dtype != np.float64
                or not (x.flags.c_contiguous and out.flags.c_contiguous)):
            raise ValueError('CSR product: shape, dtype or layout mismatch')
        self._kernel(x, out)

    def into(self, x, out):
        """out <- A x (overwritten)."""
        out.fill(0.0)
        self.add_into(x, out)

    def _kernel(self, x, out):
        matrix = self.matrix
        _csr_matvec(self.rows, self.cols, matrix.indptr, matrix.indices, self.data, x, out)


try:
    # The kernel accumulates into out; it reads x only at the column indices, checked against the size above.
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:                         # pragma: no cover - a scipy without the private module
    def _public_kernel(self, x, out):
        out += self.matrix @ x

    CsrProduct._kernel = _public_kernel
    _csr_matvec = None
