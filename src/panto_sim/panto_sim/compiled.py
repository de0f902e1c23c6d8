"""The plant step's passes over the whole mesh as compiled loops (PlantScenario.kernel='numba').

With kernel 'blas' (the default) a step's catenary part is ~8 numpy/BLAS calls (newmark.py,
banded.py); here it is two compiled loops, equal to the BLAS path to round-off:

* ``_newmark_solve``: u_free = P + K_eff^{-1} (K Z + C_b Z_b) of newmark.CatenaryNewmark in one
  forward and one backward pass. The forward pass forms Z (and Z_b) of the state row by row
  (Z of the 5 rows ahead and behind kept in registers), multiplies by row j of K (a band of
  width 11) and by the dashpots, and does the forward sweep V^T s = b with the last five s in
  registers, storing s scaled by D^-2; the backward pass does V x = s with the last five x in
  registers and adds the predictor P. A sweep is latency-bound (each row waits for the one
  before): in registers a row waits for one multiply-add, where OpenBLAS's dtbsv calls a dot/axpy
  kernel per row, so the product and the forming of Z are hidden in the sweep's wait. With the
  state 0 it is the plain banded solve K_eff^{-1} b (``CompiledBandedFactor``).
* ``_update_rates``: the Newmark update of velocity and acceleration (Bathe 9.2.4), one pass.

From ROW_TABLE_FROM_BYTES of rows on (~6000 DOFs: the 30-span window, not 12 spans) ``_newmark_solve``
reads K's band and the factor from tables of their distinct rows and an index per row
(``CompiledBandedFactor.row_table``): the same numbers bit for bit, 28 kB instead of 2 MB read a step,
which leaves a core's L2 to the rest of the step (plant.py, 'What bounds a step').

The loops assume a half-bandwidth of at most 5 (the catenary's: 4 DOFs a node, beam elements).
They are compiled by numba with its on-disk cache (cache=True: the first run compiles them in
0.9-1.2 s and writes the cache next to this file, in __pycache__; a later process imports numba,
0.15-0.22 s, and loads them, 0.2-0.3 s, +105 MB of RSS). On 12 spans the step then takes
0.069-0.081 ms of CPU instead of 0.118-0.139 (plant.py's docstring, bench/plant.py). Sums are
formed in another order than BLAS's and multiply-adds may fuse (fastmath 'contract'), so results
differ from the 'blas' kernel by round-off (a few ulps of the correction to the predictor per
step; over a 400-step run 1e-13 of the peak contact force, test_compiled_kernel).
"""
import functools
import typing

import numpy as np

from panto_msgs_py.errors import PantoInputError
from panto_sim.newmark import CatenaryNewmark
from panto_sim.params import NUMBA_MISSING

#: The band the register loops hold: rows j-5..j+5 of the state, the last five rows of a sweep.
HALF_BANDWIDTH = 5
#: Rows (22 float64 each) from which the loops read a table of the distinct rows and an index rather
#: than every row: measured on this machine (2 MB of L2 a core), 4608 rows (0.8 MB) are 3-5 us
#: faster row by row, 11522 rows (2 MB) 20-50 us a step faster by the table (``_newmark_solve``).
ROW_TABLE_FROM_BYTES = 1 << 20


def _newmark_solve(y, load, coefficients, forward_rows, backward_rows, row_kind, unit, inverse_pivots_squared,
                   dashpot_rows, dashpot_cols, dashpot_values, x):
    """x <- P + K_eff^{-1} (load + K Z + C_b Z_b) of the stacked state y = [u, v, a] (newmark.CatenaryNewmark).

    coefficients = [pv, pa, zv, za, bv, ba]: P = u + pv v + pa a, Z = zv v + za a - u, Z_b = bv v + ba a.
    Row j's numbers are forward_rows[row_kind[j]] and backward_rows[row_kind[j]] (``row_table``):
    forward [0:11] row j of K from column j - 5 to j + 5 (0 outside the matrix), [11:16] V[j - 5..j - 1, j]
    and [16] D^-2_j, with V the unit-diagonal factor of K_eff = V^T D^2 V (0 above the matrix);
    backward V[j, j + 5..j + 1] (0 past it). With row_kind None (a small mesh, the branch pruned when
    compiled) forward_rows is K's band (n, 11) and the sweeps read ``unit`` (6, n + 5), Fortran order,
    band row k of column c holding V[c - 5 + k, c], and ``inverse_pivots_squared`` D^-2. The mesh repeats
    and so, to the last bit, does the factor away from the ends, so a 30-span mesh has 165 kinds of row:
    the loops read a 28 kB table and an index instead of 2 MB of rows, which leaves the caches to the
    rest of the step (plant.py, 'What bounds a step'). The index costs the forward pass ~6 us on 4608
    rows, so a mesh whose rows fit in ROW_TABLE_FROM_BYTES reads the band and the factor (row_kind None).
    C_b as (row, column, value) triplets sorted by row. ``load`` may be ``x`` itself (read before x is written).
    Indices are cast to unsigned where numba cannot see they are >= 0: it then skips the test for a
    negative (from-the-end) index, which costs a third of the backward pass.
    """
    n = x.shape[0]
    last = n - 1
    u, v, a = y[:n], y[n:2 * n], y[2 * n:]
    pv, pa, zv, za, bv, ba = coefficients[0], coefficients[1], coefficients[2], coefficients[3], \
        coefficients[4], coefficients[5]
    # Z of rows j-5..j+5 (0 before row 0; past the last row K's entries are 0, so any finite value does)
    zm5 = zm4 = zm3 = zm2 = zm1 = 0.0
    z0 = zv * v[0] + za * a[0] - u[0]
    zp1 = zv * v[min(1, last)] + za * a[min(1, last)] - u[min(1, last)]
    zp2 = zv * v[min(2, last)] + za * a[min(2, last)] - u[min(2, last)]
    zp3 = zv * v[min(3, last)] + za * a[min(3, last)] - u[min(3, last)]
    zp4 = zv * v[min(4, last)] + za * a[min(4, last)] - u[min(4, last)]
    s1 = s2 = s3 = s4 = s5 = 0.0          # s of rows j-1..j-5 of the forward sweep
    # The rows with a dashpot start the segments of the forward pass, so that its loop has no branch
    # (a test per row costs 5 us): ``dashpot_load`` is C_b Z_b of the segment's first row.
    start, dashpot = 0, 0
    while start < n:
        dashpot_load = 0.0
        while dashpot < dashpot_rows.shape[0] and dashpot_rows[dashpot] == start:
            column = dashpot_cols[dashpot]
            dashpot_load += dashpot_values[dashpot] * (bv * v[column] + ba * a[column])
            dashpot += 1
        stop = dashpot_rows[dashpot] if dashpot < dashpot_rows.shape[0] else n
        for j in range(start, stop):
            row, ahead = np.uint64(j), np.uint64(min(j + 5, last))
            zp5 = zv * v[ahead] + za * a[ahead] - u[ahead]
            k = forward_rows[row] if row_kind is None else forward_rows[np.uint64(row_kind[row])]
            b = (load[row] + dashpot_load) + (((k[0] * zm5 + k[1] * zm4) + (k[2] * zm3 + k[3] * zm2))
                                            + ((k[4] * zm1 + k[5] * z0) + (k[6] * zp1 + k[7] * zp2))
                                            + ((k[8] * zp3 + k[9] * zp4) + k[10] * zp5))
            dashpot_load = 0.0
            # V^T s = b: s_j = b_j - sum_m V[j - m, j] s_{j-m}, the nearest row last (the only one it waits for)
            if row_kind is None:
                s = b - unit[0, row] * s5 - unit[1, row] * s4 - unit[2, row] * s3 - unit[3, row] * s2 \
                    - unit[4, row] * s1
                x[row] = s * inverse_pivots_squared[row]
            else:
                s = b - k[11] * s5 - k[12] * s4 - k[13] * s3 - k[14] * s2 - k[15] * s1
                x[row] = s * k[16]
            s5, s4, s3, s2, s1 = s4, s3, s2, s1, s
            zm5, zm4, zm3, zm2, zm1, z0, zp1, zp2, zp3, zp4 = zm4, zm3, zm2, zm1, z0, zp1, zp2, zp3, zp4, zp5
        start = stop
    x1 = x2 = x3 = x4 = x5 = 0.0          # x of rows i+1..i+5 of the backward sweep (0 past the last row)
    for i in range(last, -1, -1):
        # V x = D^-2 s: x_i = (D^-2 s)_i - sum_m V[i, i + m] x_{i+m}
        row = np.uint64(i)
        if row_kind is None:
            xi = x[row] - unit[0, np.uint64(i + 5)] * x5 - unit[1, np.uint64(i + 4)] * x4 \
                - unit[2, np.uint64(i + 3)] * x3 - unit[3, np.uint64(i + 2)] * x2 - unit[4, np.uint64(i + 1)] * x1
        else:
            k = backward_rows[np.uint64(row_kind[row])]
            xi = x[row] - k[0] * x5 - k[1] * x4 - k[2] * x3 - k[3] * x2 - k[4] * x1
        x[row] = xi + (u[row] + pv * v[row] + pa * a[row])
        x5, x4, x3, x2, x1 = x4, x3, x2, x1, xi


def _update_rates(y, y_new, rates):
    """[v, a] of y_new from its u and the old state y (Bathe 9.2.4), rates = [a0, a1, a2, a3, a4, a5]:
    a_{n+1} = a0 (u_{n+1} - u_n) - a2 v_n - a3 a_n,  v_{n+1} = a1 (u_{n+1} - u_n) - a4 v_n - a5 a_n."""
    n = y.shape[0] // 3
    a0, a1, a2, a3, a4, a5 = rates[0], rates[1], rates[2], rates[3], rates[4], rates[5]
    for i in range(n):
        step = y_new[i] - y[i]            # the difference first: a0 du loses less than a0 u_{n+1} - a0 u_n
        velocity, acceleration = y[n + i], y[2 * n + i]
        y_new[n + i] = a1 * step - a4 * velocity - a5 * acceleration
        y_new[2 * n + i] = a0 * step - a2 * velocity - a3 * acceleration


_NEWMARK_SOLVE_SIGNATURES = [f'void(float64[::1], float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], '
                             f'{row_kind}, float64[::1, :], float64[::1], int64[::1], int64[::1], float64[::1], '
                             'float64[::1])'
                             for row_kind in ('int32[::1]', 'none')]
_UPDATE_RATES_SIGNATURE = 'void(float64[::1], float64[::1], float64[::1])'


def distinct_rows(band):
    """(table, row_of) with band[j] == table[row_of[j]] bit for bit (int32 indices).

    The rows are compared by their bits, not their values (0.0 and -0.0 stay apart), so the loops
    multiply by exactly the numbers of the band: the same results bit for bit.
    """
    band = np.ascontiguousarray(band, dtype=np.float64)
    _, first, row_of = np.unique(band.view(np.uint64), axis=0, return_index=True, return_inverse=True)
    return np.ascontiguousarray(band[first]), np.ascontiguousarray(row_of.reshape(-1), dtype=np.int32)


class Kernels(typing.NamedTuple):
    newmark_solve: typing.Callable
    update_rates: typing.Callable


@functools.lru_cache(maxsize=None)
def kernels():
    """The compiled loops, loaded from numba's on-disk cache (compiled into it on the first run)."""
    try:
        # imported here, not at the top: numba's import costs 0.2-0.5 s that `panto simulate` with the
        # default kernel must not pay (issue 11 item 6)
        import numba
    except ImportError as error:
        raise PantoInputError(f'{NUMBA_MISSING} ({error})') from None
    # explicit signatures: compiled (or loaded) here, at plant construction, never inside a (paced) step
    jit = functools.partial(numba.njit, cache=True, fastmath={'contract'}, nogil=True)
    return Kernels(newmark_solve=jit(_NEWMARK_SOLVE_SIGNATURES)(_newmark_solve),
                   update_rates=jit(_UPDATE_RATES_SIGNATURE)(_update_rates))


class CompiledBandedFactor:
    """A banded.BandedCholesky's unit-diagonal factor laid out for the compiled sweeps (``_newmark_solve``)."""

    def __init__(self, factor):
        n, bandwidth = factor.size, factor.bandwidth
        if bandwidth > HALF_BANDWIDTH:
            raise PantoInputError(f"kernel='numba' handles a half-bandwidth up to {HALF_BANDWIDTH}, the mesh has "
                                  f"{bandwidth}: use kernel='blas'")
        self.kernels = kernels()
        self.size = n
        unit = np.zeros((HALF_BANDWIDTH + 1, n + HALF_BANDWIDTH), order='F')
        unit[HALF_BANDWIDTH - bandwidth:, :n] = factor.unit_factor
        self.unit = unit            # band row k of column c: V[c - 5 + k, c]; 0 above the matrix and past it
        self.inverse_pivots_squared = np.ascontiguousarray(factor.inverse_pivots_squared)
        self._zero_state = np.zeros(3 * n)
        self._solve_rows = self.row_table(np.zeros((n, 2 * HALF_BANDWIDTH + 1)))
        self._no_dashpots = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))

    def solve_in_place(self, rhs):
        """K_eff^{-1} rhs, overwriting the contiguous float64 vector ``rhs`` (the step's loops with the state 0)."""
        if rhs.shape != (self.size,) or rhs.dtype != np.float64 or not rhs.flags.c_contiguous:
            raise ValueError(f'banded solve: rhs must be a contiguous float64 vector of {self.size}')
        self.kernels.newmark_solve(self._zero_state, rhs, np.zeros(6), *self._solve_rows, self.unit,
                                   self.inverse_pivots_squared, *self._no_dashpots, rhs)
        return rhs

    def row_table(self, stiffness_band):
        """(forward_rows, backward_rows, row_kind) of ``_newmark_solve`` for the (n, 11) band of K: each row's
        numbers deduplicated into tables and an index when they exceed ROW_TABLE_FROM_BYTES, else K's band
        (the loops then read the factor's own layout: row_kind None)."""
        n, unit, columns = self.size, self.unit, np.arange(self.size)
        backward = [unit[k, columns + HALF_BANDWIDTH - k] for k in range(HALF_BANDWIDTH)]    # V[j, j + 5 - k]
        numbers = np.column_stack([stiffness_band, unit[:HALF_BANDWIDTH, :n].T, self.inverse_pivots_squared,
                                   *backward])
        if numbers.nbytes < ROW_TABLE_FROM_BYTES:
            return np.ascontiguousarray(stiffness_band, dtype=np.float64), np.zeros((0, HALF_BANDWIDTH)), None
        numbers, row_kind = distinct_rows(numbers)
        forward = 2 * HALF_BANDWIDTH + 1 + HALF_BANDWIDTH + 1
        return np.ascontiguousarray(numbers[:, :forward]), np.ascontiguousarray(numbers[:, forward:]), row_kind


class CompiledCatenaryNewmark(CatenaryNewmark):
    """CatenaryNewmark whose free response and rate update are the compiled loops (kernel 'numba')."""

    def __init__(self, K, M, rayleigh_alpha, rayleigh_beta, coefficients, boundary_damping=None):
        super().__init__(K, M, rayleigh_alpha, rayleigh_beta, coefficients, boundary_damping)
        n = self.size
        self.compiled_factor = compiled = CompiledBandedFactor(self.factor)
        self._kernels = compiled.kernels
        stiffness = K.tocoo()
        offsets = stiffness.col - stiffness.row
        if stiffness.nnz and int(np.max(np.abs(offsets))) > HALF_BANDWIDTH:
            raise PantoInputError(f"kernel='numba' handles a stiffness half-bandwidth up to {HALF_BANDWIDTH}: "
                                  "use kernel='blas'")
        band = np.zeros((n, 2 * HALF_BANDWIDTH + 1))
        np.add.at(band, (stiffness.row, offsets + HALF_BANDWIDTH), stiffness.data)   # duplicates summed, as CSR
        self._rows = compiled.row_table(band)
        # [pv, pa, zv, za, bv, ba] of P, Z, Z_b (predictor_coefficients, whose u-coefficients are exactly 1, -1, 0)
        columns = self.predictor_coefficients
        dashpot_columns = columns[1:, 2] if columns.shape[1] == 3 else (0.0, 0.0)
        self._coefficients = np.array([*columns[1:, 0], *columns[1:, 1], *dashpot_columns])
        if boundary_damping is None:
            self._dashpots = compiled._no_dashpots
        else:
            dashpots = boundary_damping.tocsr(copy=True)
            dashpots.eliminate_zeros()
            dashpots = dashpots.tocoo()          # row-major, sorted by row
            self._dashpots = (dashpots.row.astype(np.int64), dashpots.col.astype(np.int64),
                              np.ascontiguousarray(dashpots.data, dtype=np.float64))
        self._no_load = np.zeros(n)
        c = coefficients
        self._rates = np.array([c.a0, c.a1, c.a2, c.a3, c.a4, c.a5])

    def free_response(self, y, out):
        """u_free = K_eff^{-1} r(y) of the contiguous stacked state ``y`` into the n-vector ``out`` (one call)."""
        compiled = self.compiled_factor
        self._kernels.newmark_solve(y, self._no_load, self._coefficients, *self._rows, compiled.unit,
                                    compiled.inverse_pivots_squared, *self._dashpots, out)
        return out

    def update_rates(self, y, y_new):
        """[v, a]_{n+1} of ``y_new`` from its u_{n+1} and the old state ``y``, in place (one compiled call)."""
        self._kernels.update_rates(y, y_new, self._rates)


#: The catenary's Newmark step of each PlantScenario.kernel (params.KERNELS).
NEWMARK_BY_KERNEL = {'blas': CatenaryNewmark, 'numba': CompiledCatenaryNewmark}
