"""The coupled pantograph-catenary plant: one implicit time step at a time.

The catenary (``catenary.py``) and the lumped-mass pantograph (Eq. 1-2) are integrated with the
Newmark method (average acceleration by default: unconditionally stable, no numerical damping) at
a fixed step. They interact through a penalty contact spring k_c that acts only in compression,
at the moving point x = x0 + v t of the contact wire, interpolated with the beam shape functions:

    F_pc = k_c * max(0, z_1 - (h_static(x) + w(x) + y(x)))        y: unevenness, Eq. (26)

Both nonlinearities (unilateral contact, slack droppers) are resolved exactly in every step. The
linear part of the step is one solve with the banded Cholesky factor of the effective stiffness
K + a0 M + a1 C, factorised once. The nonlinear forces act on a handful of DOFs, so they enter by
superposition of cached influence columns K_eff^{-1} b; the resulting small complementarity
problem (contact force >= 0, slack dropper tension correction <= 0) is solved by an active-set
iteration that ends when the sets repeat, i.e. to round-off (the problem is piecewise linear).

The plant is immutable after construction (but for caches); ``step(state, u)`` returns a new state
and the outputs. A step is bounded by the banded solve (LAPACK dpbtrs, ~70 us for 4600 DOFs) and the
sparse right-hand-side product (~35 us); the rest works on Python floats and cached small matrices.
"""
import bisect
import collections
import dataclasses
import math
import operator

import numpy as np
import scipy.linalg
import scipy.sparse
from scipy.linalg.blas import daxpy as _daxpy, dgemm as _dgemm, dger as _dger

from panto_msgs_py.errors import PantoInputError
from panto_sim.catenary import Catenary, hermite_shape, hermite_shape_slope

MAX_ACTIVE_SET_ITERATIONS = 50
ELEMENT_BATCH = 8               # contact elements whose influence columns one windowed solve computes


class PlantDivergedError(RuntimeError):
    """The integration produced a non-finite or runaway state."""


@dataclasses.dataclass(frozen=True)
class PlantState:
    step: int
    y: np.ndarray        # catenary [u, v, a] stacked: displacement from the static state, velocity, acceleration
    q: np.ndarray        # pantograph mass displacements from their initial static positions, m
    qd: np.ndarray
    qdd: np.ndarray
    slack: frozenset     # indices of slack droppers (warm start of the active set)

    @property
    def u(self):
        return self.y[:len(self.y) // 3]

    @property
    def v(self):
        n = len(self.y) // 3
        return self.y[n:2 * n]

    @property
    def a(self):
        return self.y[2 * (len(self.y) // 3):]


@dataclasses.dataclass(frozen=True)
class StepOutputs:
    step: int
    time_s: float
    position_m: float                    # along-track position of the contact point
    wire_height_m: float                 # contact surface height at the contact point (incl. unevenness)
    wire_slope: float                    # d(height)/dx of the contact surface at the contact point
    contact_force_N: float
    collector_acceleration_m_per_s2: float
    pantograph_displacement_m: np.ndarray
    pantograph_velocity_m_per_s: np.ndarray
    pantograph_acceleration_m_per_s2: np.ndarray
    support_uplift_m: np.ndarray         # CW uplift at every support (0 at the pinned anchors)
    applied_force_N: float
    in_contact: bool
    slack_droppers: int
    active_set_iterations: int


class Plant:
    """Pantograph on a finite-element catenary, stepping at ``scenario.dt_s``."""

    def __init__(self, line, pantograph, scenario, start_position_m=None):
        self.line = line
        self.pantograph = pantograph
        self.scenario = scenario
        self.catenary = catenary = Catenary(line, scenario.spans, scenario.element_length_m)
        self.dt = dt = scenario.dt_s
        beta, gamma = scenario.newmark_beta, scenario.newmark_gamma
        self.gamma = gamma
        # Newmark integration constants (Bathe, Finite Element Procedures, 9.2.4).
        self.a0 = a0 = 1.0 / (beta * dt * dt)
        self.a1 = a1 = gamma / (beta * dt)
        self.a2 = a2 = 1.0 / (beta * dt)
        self.a3 = a3 = 1.0 / (2.0 * beta) - 1.0
        self.a4 = a4 = gamma / beta - 1.0
        self.a5 = a5 = dt / 2.0 * (gamma / beta - 2.0)

        self.line_length_m = catenary.mesh.node_x[-1]
        span = line.span_m
        self.start_position_m = 0.5 * span if start_position_m is None else float(start_position_m)
        self.end_position_m = self.line_length_m - 0.5 * span
        if not 0.0 < self.start_position_m < self.end_position_m:
            raise PantoInputError(f'start position {self.start_position_m:g} m must lie in (0, {self.end_position_m:g}) m')
        self.speed = scenario.speed_m_per_s
        self.total_steps = int(np.floor((self.end_position_m - self.start_position_m) / (self.speed * dt) + 1e-9))

        # Catenary effective stiffness, factorised once (banded Cholesky, O(n) per solve).
        self.rayleigh_alpha, self.rayleigh_beta = alpha, beta_r = line.rayleigh_coefficients()
        K, M = catenary.K, catenary.M
        effective = (K * (1.0 + self.a1 * self.rayleigh_beta) + M * (self.a0 + self.a1 * self.rayleigh_alpha)).tocoo()
        bandwidth = int(np.max(effective.col - effective.row))
        banded = np.zeros((bandwidth + 1, K.shape[0]))
        upper = effective.col >= effective.row
        banded[bandwidth + effective.row[upper] - effective.col[upper], effective.col[upper]] = effective.data[upper]
        self._effective_banded = banded
        # Fortran order, so that pbtrs takes the factor, and any column slice of it (_local_solve), without a copy.
        self._cholesky = np.asfortranarray(scipy.linalg.cholesky_banded(banded, lower=False))
        self._solve_banded = scipy.linalg.get_lapack_funcs('pbtrs', (self._cholesky,))
        self._solve_small = scipy.linalg.get_lapack_funcs('gesv', (self._cholesky,))
        self.K = K
        self.M = M
        self._n = n = K.shape[0]
        # The Newmark right-hand side M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a) as one sparse
        # operator on the stacked state [u, v, a]: one matrix-vector product per step. CSR is the
        # fastest layout measured for it (CSC, BSR 2x2/4x4 and DIA were slower). The same product
        # as M s + K t on two combined vectors ([M K] has 2/3 of the entries) was as fast, but it
        # is a different operator in the last bit: runs then drift from the previous results 10x
        # further than any round-off change does (1e-10 instead of 1e-11 relative over 7000 steps
        # at dt = 0.5 ms), so this exact operator is kept.
        C = M * alpha + K * beta_r
        self._rhs_operator = scipy.sparse.hstack([M * self.a0 + C * self.a1, M * self.a2 + C * self.a4,
                                                  M * self.a3 + C * self.a5]).tocsr()
        self._rhs_operator.sort_indices()
        # Newmark update (Bathe 9.2.4) as [v, a]_{n+1} = [v a]_n @ B + (u_{n+1} - u_n) b^T, two BLAS
        # calls (dgemm, dger) instead of ~10 numpy passes and temporaries on n-vectors:
        #     a_{n+1} = a0 (u_{n+1} - u_n) - a2 v_n - a3 a_n,
        #     v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}) = a1 (u_{n+1} - u_n) - a4 v_n - a5 a_n.
        self._newmark_old = np.asfortranarray([[-a4, -a2], [-a5, -a3]])
        self._newmark_new = np.array([a1, a0])

        # Pantograph (Eq. 2) in deviations from its initial static state: the static uplift and the
        # static contact force cancel, leaving M q'' + C q' + K q = e_n u - e_1 (F_pc - F_pc0).
        self.uplift_force_N = pantograph.uplift_force(scenario.speed_kmh)
        self.Mp = Mp = pantograph.mass_matrix()
        self.Cp = Cp = pantograph.damping_matrix()
        self.Kp = Kp = pantograph.stiffness_matrix()
        effective_p = self.Kp + self.a0 * self.Mp + self.a1 * self.Cp
        self._pantograph_inverse = P = np.linalg.inv(effective_p)
        self._head_compliance = self._pantograph_inverse[:, 0].copy()
        self._head_compliance0 = float(self._head_compliance[0])
        self.n_masses = pantograph.mass_count
        self._pantograph_update = _pantograph_update_matrix(P, Mp, Cp, Kp, self.uplift_force_N, a0, a1, a2, a3, a4, a5)
        self._pantograph_free_head = self._pantograph_update[0, :-1].tolist()    # q_{n+1,0} for F = 0

        self.kc = line.contact_stiffness_N_per_m
        self.kd = line.dropper_stiffness_N_per_m
        self.dropper_tension0 = catenary.static.dropper_tension_N
        self._dropper_dofs = np.concatenate([catenary.dropper_mw, catenary.dropper_cw])   # one gather for both ends
        cw, mw = catenary.dropper_cw, catenary.dropper_mw
        # Droppers numbered along the line with the CW end first: the droppers inside a window are a slice.
        self._droppers_ordered = bool(np.all(np.diff(cw) > 0) and np.all(np.diff(mw) > 0) and np.all(cw < mw))
        self._dropper_cw_list, self._dropper_mw_list = cw.tolist(), mw.tolist()
        self._element_cache = collections.OrderedDict()
        self._dropper_cache = collections.OrderedDict()
        self._dropper_cache_size = 256
        self._slack_cache = collections.OrderedDict()
        self._current_element = None           # (element, x_start, x_end, length, contact data) of the last step
        self._window = self._measure_window()
        self.support_positions_m = catenary.mesh.node_x[catenary.mesh.support_nodes]
        self._support_gather = np.maximum(catenary.support_cw, 0)
        self._support_pinned = np.flatnonzero(catenary.support_cw < 0)
        self._node_x = catenary.mesh.node_x.tolist()

    # -- geometry ---------------------------------------------------------------------------
    def contact_position(self, step):
        return self.start_position_m + self.speed * self.dt * step

    def unevenness(self, x):
        """Contact-wire unevenness y(x) = A/2 (1 - cos(2 pi x / lambda)), Zhang et al. 2019 Eq. (26)."""
        amplitude = self.scenario.unevenness_amplitude_m
        if amplitude == 0.0:
            return 0.0
        return 0.5 * amplitude * (1.0 - np.cos(2.0 * np.pi * x / self.scenario.unevenness_wavelength_m))

    def _solve(self, rhs):
        solution, info = self._solve_banded(self._cholesky, rhs, lower=0)
        if info != 0:
            raise PlantDivergedError(f'banded solve failed (LAPACK info {info})')
        return solution

    def _free_response(self, y, out):
        """u_free = K_eff^{-1} (R y) for the contiguous stacked state ``y``, written into the n-vector ``out``."""
        _csr_product_into(self._rhs_operator, y, out)
        solution, info = self._solve_banded(self._cholesky, out, lower=0, overwrite_b=1)
        if info != 0:
            raise PlantDivergedError(f'banded solve failed (LAPACK info {info})')
        if solution is not out:               # f2py solves a contiguous float64 vector in place
            out[:] = solution
        return out

    def _local_solve(self, dofs, rhs_columns):
        """K_eff^{-1} of loads on a few DOFs, solved on a window around them.

        K_eff = K + a0 M + a1 C is dominated by its local mass term, so the response to a point
        load decays geometrically away from it (below 1e-17 of its peak within ``_window`` DOFs,
        measured at construction); solving on that window is exact to round-off and costs
        O(window) instead of O(n). The window's matrix is the block [lo, hi) of the global
        factor U (K_eff = U^T U): U[lo:hi, lo:hi] factorises K_eff[lo:hi, lo:hi] with the DOFs
        below lo condensed out exactly and those from hi on clamped, so no factorisation is needed
        per window (pbtrs reads no band entries outside the window; the slice is a view).
        ``rhs_columns[k]`` is the load on ``dofs[k]`` (rows with equal DOFs must not overlap).
        """
        lo = max(0, int(np.min(dofs)) - self._window)
        hi = min(self.catenary.dof_count, int(np.max(dofs)) + self._window + 1)
        rhs = np.zeros((hi - lo, rhs_columns.shape[1]), order='F')
        rows = np.asarray(dofs) - lo
        for row, load in zip(rows.tolist(), rhs_columns):
            rhs[row] += load
        solution, info = self._solve_banded(self._cholesky[:, lo:hi], rhs, lower=0, overwrite_b=1)
        if info != 0:
            raise PlantDivergedError(f'banded window solve failed (LAPACK info {info})')
        return lo, solution

    def _element_columns(self, element):
        """Contact-element data: reduced CW DOFs, K_eff^{-1} of a unit load on each (windowed), static shape."""
        cached = self._element_cache.get(element)
        if cached is None:
            self._build_elements(element)
            cached = self._element_cache[element]
        return cached

    def _build_elements(self, first):
        """Contact data of the elements first, first + 1, ... (the pantograph moves forward), cached.

        One windowed solve serves the batch: unit loads on all its distinct CW DOFs, on a window
        spanning their own windows; each element keeps the part on its own window (beyond which
        the columns are below round-off anyway, see _local_solve). It costs about what one
        element's solve did, and the per-element Python work is a few list operations.
        """
        catenary = self.catenary
        n = catenary.dof_count
        elements = [e for e in range(first, min(first + ELEMENT_BATCH, catenary.mesh.element_count))
                    if e == first or e not in self._element_cache]
        layouts = []
        for element in elements:
            dofs = catenary.element_cw_dofs(element).tolist()
            # A pinned DOF (w at an anchor) is replaced by a free neighbour and masked out of the shape.
            free = next(d for d in dofs if d >= 0)
            layouts.append(([d if d >= 0 else free for d in dofs], [1.0 if d >= 0 else 0.0 for d in dofs]))
        distinct = sorted({d for safe, _ in layouts for d in safe})
        lo_all = max(0, distinct[0] - self._window)
        hi_all = min(n, distinct[-1] + self._window + 1)
        unit = np.zeros((hi_all - lo_all, len(distinct)), order='F')
        unit[np.array(distinct) - lo_all, np.arange(len(distinct))] = 1.0
        solution, info = self._solve_banded(self._cholesky[:, lo_all:hi_all], unit, lower=0, overwrite_b=1)
        if info != 0:
            raise PlantDivergedError(f'banded window solve failed (LAPACK info {info})')
        column_of = {d: k for k, d in enumerate(distinct)}
        static_shape = catenary.static.contact_wire_shape
        cw, mw = catenary.dropper_cw, catenary.dropper_mw
        for element, (safe_list, mask_list) in zip(elements, layouts):
            lo = max(0, min(safe_list) - self._window)
            hi = min(n, max(safe_list) + self._window + 1)
            columns = solution[lo - lo_all:hi - lo_all, [column_of[d] for d in safe_list]]
            if 0.0 in mask_list:
                columns = columns * np.array(mask_list)
            columns = np.asfortranarray(columns)
            safe = np.array(safe_list)
            static_local = static_shape[element:element + 2].ravel()          # [w_i, theta_i, w_j, theta_j]
            near = self._droppers_inside(lo, hi)
            # Dropper tension per unit load on each element DOF: dT/dF = tension_per_unit @ N (zero off the window).
            tension_per_unit = np.zeros((len(cw), 4))
            tension_per_unit[near] = self.kd * (columns[mw[near] - lo] - columns[cw[near] - lo])
            self._element_cache[element] = _ContactElement(
                safe_dofs=safe, local_dofs=safe - lo, mask=np.array(mask_list), lo=lo, hi=hi, columns=columns,
                static_local=static_local, safe_list=safe_list, mask_list=mask_list,
                static_list=static_local.tolist(), tension_per_unit=tension_per_unit)
        while len(self._element_cache) > 2 * ELEMENT_BATCH:
            self._element_cache.popitem(last=False)

    def _droppers_inside(self, lo, hi):
        """Droppers with both ends in the DOF window [lo, hi): an index slice, droppers being numbered along the line."""
        if self._droppers_ordered:
            first = bisect.bisect_left(self._dropper_cw_list, lo)
            return slice(first, max(first, bisect.bisect_left(self._dropper_mw_list, hi)))
        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        return np.flatnonzero((cw >= lo) & (cw < hi) & (mw >= lo) & (mw < hi))

    def _dropper_column(self, index):
        """Windowed K_eff^{-1} (e_MW - e_CW) for dropper ``index`` (the slack correction pattern): (lo, values)."""
        record = self._dropper_record(index)
        return record.lo, record.values

    def _dropper_record(self, index):
        """The slack correction pattern of dropper ``index`` and its effect on every dropper tension (cached)."""
        cached = self._dropper_cache.get(index)
        if cached is not None:
            return cached
        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        lo, values = self._local_solve(np.array([mw[index], cw[index]]), np.array([[1.0], [-1.0]]))
        values = np.ascontiguousarray(values[:, 0])
        hi = lo + len(values)
        inside = self._droppers_inside(lo, hi)
        effect = np.zeros(len(cw))
        effect[inside] = self.kd * (values[mw[inside] - lo] - values[cw[inside] - lo])
        cached = _Dropper(lo=lo, hi=hi, values=values, values_list=values.tolist(), effect=effect,
                          effect_list=effect.tolist())
        self._dropper_cache[index] = cached
        if len(self._dropper_cache) > self._dropper_cache_size:
            self._dropper_cache.popitem(last=False)
        return cached

    def _measure_window(self):
        """DOF distance beyond which K_eff^{-1} e_j is below 1e-17 of its peak, plus a margin."""
        n = self.catenary.dof_count
        probe = (n // 2) - (n // 2) % 4
        unit = np.zeros(n)
        unit[probe] = 1.0
        column = np.abs(self._solve(unit))
        significant = np.flatnonzero(column > 1e-17 * column.max())
        return int(max(probe - significant.min(), significant.max() - probe)) + 16

    # -- state --------------------------------------------------------------------------------
    def initial_state(self):
        """Static equilibrium of catenary and pantograph pressed together by the uplift force.

        The contact force then equals the uplift force and all accelerations are zero.
        """
        x = self.contact_position(0)
        element, xi, length = self.catenary.contact_element(x)
        contact = self._element_columns(element)
        shape = hermite_shape(xi, length) * contact.mask
        safe_dofs = contact.safe_dofs
        load = np.zeros(self.catenary.dof_count)
        np.add.at(load, safe_dofs, shape * self.uplift_force_N)
        u0, _ = self.catenary.static_deflection(load)
        n = self.catenary.dof_count
        zeros = np.zeros(self.n_masses)
        self._initial_penetration = self.uplift_force_N / self.kc
        wire = self.catenary.static_height(x) + self.unevenness(x) + float(shape @ u0[safe_dofs])
        self._initial_head_height = wire + self._initial_penetration
        return PlantState(step=0, y=np.concatenate([u0, np.zeros(2 * n)]), q=zeros.copy(), qd=zeros.copy(),
                          qdd=zeros.copy(), slack=frozenset())

    def initial_outputs(self, state):
        x = self.contact_position(0)
        return StepOutputs(
            step=0, time_s=0.0, position_m=x, wire_height_m=self._initial_head_height - self._initial_penetration,
            wire_slope=self._wire_slope(x, state.u),
            contact_force_N=self.uplift_force_N, collector_acceleration_m_per_s2=0.0,
            pantograph_displacement_m=state.q.copy(), pantograph_velocity_m_per_s=state.qd.copy(),
            pantograph_acceleration_m_per_s2=state.qdd.copy(), support_uplift_m=self._support_uplift(state.u),
            applied_force_N=0.0, in_contact=True, slack_droppers=0, active_set_iterations=0)

    def unevenness_slope(self, x):
        amplitude = self.scenario.unevenness_amplitude_m
        if amplitude == 0.0:
            return 0.0
        wavelength = self.scenario.unevenness_wavelength_m
        return 0.5 * amplitude * 2.0 * np.pi / wavelength * np.sin(2.0 * np.pi * x / wavelength)

    def _wire_slope(self, x, u, element=None, xi=None, length=None, contact=None):
        if element is None:
            element, xi, length = self.catenary.contact_element(x)
            contact = self._element_columns(element)
        slope = hermite_shape_slope(xi, length) * contact.mask
        return float(slope @ (contact.static_local + u[contact.safe_dofs] * contact.mask)) + self.unevenness_slope(x)

    def _support_uplift(self, u):
        uplift = u[self._support_gather]            # one gather; the pinned anchors are then set to 0
        uplift[self._support_pinned] = 0.0
        return uplift

    def _contact_element(self, x):
        """catenary.contact_element(x) as floats, and the element's data; the last step's element is tried first."""
        current = self._current_element
        if current is not None and current[1] <= x < current[2]:
            element, start, _, length, contact = current
            return element, (x - start) / length, length, contact
        element, xi, length = self.catenary.contact_element(x)
        contact = self._element_columns(element)
        length = float(length)
        self._current_element = (element, self._node_x[element], self._node_x[element + 1], length, contact)
        return element, float(xi), length, contact

    # -- the time step ------------------------------------------------------------------------
    def step(self, state, actuator_force_N):
        """Advance one step of ``dt`` with the force ``actuator_force_N`` on the last mass.

        The hot path of every run. Besides the banded solve and the sparse product (most of the
        time), it works on Python floats for the scalars and calls numpy only on whole vectors or
        on small cached matrices: every small numpy call costs about a microsecond.
        """
        force = float(actuator_force_N)
        if not math.isfinite(force):
            raise PantoInputError(f'actuator force {actuator_force_N!r} N is not finite')
        n = self._n
        y = np.ascontiguousarray(state.y, dtype=float)
        if y.shape != (3 * n,):
            raise ValueError(f'state vector of shape {y.shape}, expected ({3 * n},)')
        step = state.step + 1

        # Free catenary response (no contact or slack forces), computed straight into the new state,
        # where the corrections are then added: u_{n+1} = u_free + K_eff^{-1} (N^T F + slack pairs).
        # The new state gets fresh memory: callers keep old states.
        y_new = np.empty(3 * n)
        u_new = self._free_response(y, y_new[:n])

        # Free pantograph response: one small matrix on [q, qd, qdd, u, 1, F] (_pantograph_update_matrix),
        # its head row first, on floats.
        pantograph_in = [*state.q.tolist(), *state.qd.tolist(), *state.qdd.tolist(), force, 1.0]
        head_free = sum(map(operator.mul, self._pantograph_free_head, pantograph_in))

        x = self.start_position_m + self.speed * self.dt * step          # contact_position(step)
        element, xi, length, contact = self._contact_element(x)
        # Hermite shape functions (catenary.hermite_shape) masked at pinned DOFs, as floats.
        xi2 = xi * xi
        xi3 = xi2 * xi
        m0, m1, m2, m3 = contact.mask_list
        n0 = (1 - 3 * xi2 + 2 * xi3) * m0
        n1 = length * (xi - 2 * xi2 + xi3) * m1
        n2 = (3 * xi2 - 2 * xi3) * m2
        n3 = length * (xi3 - xi2) * m3
        shape = np.array((n0, n1, n2, n3))
        s0, s1, s2, s3 = contact.static_list
        w0, w1, w2, w3 = u_new[contact.safe_dofs].tolist()
        contact_column = contact.columns @ shape              # K_eff^{-1} N^T on the element's window
        wire_free = (n0 * s0 + n1 * s1 + n2 * s2 + n3 * s3) + self.unevenness(x) + (n0 * w0 + n1 * w1 + n2 * w2 + n3 * w3)
        penetration_free = self._initial_head_height + head_free - wire_free
        wire_compliance = float(contact_column[contact.local_dofs] @ shape)
        contact_compliance = self._head_compliance0 + wire_compliance

        nd = len(self.dropper_tension0)
        ends = u_new[self._dropper_dofs]                        # [u at MW ends, u at CW ends]
        tension_free = self.dropper_tension0 + self.kd * (ends[:nd] - ends[nd:])
        tension_per_force = contact.tension_per_unit @ shape

        # Active sets: contact (F > 0) and slack droppers (correction c_j < 0), iterated until they
        # repeat. Without slack droppers F is explicit and no small system is needed.
        contact_active = penetration_free > 0.0
        slack = (tension_free < 0.0).nonzero()[0].tolist()
        if state.slack:
            slack = sorted(state.slack.union(slack))
        kc = self.kc
        for iteration in range(1, MAX_ACTIVE_SET_ITERATIONS + 1):
            if slack:
                contact_force, corrections, wire_shift, tension = self._solve_active_set(
                    contact_active, slack, penetration_free, contact_compliance, (n0, n1, n2, n3), contact,
                    tension_free, tension_per_force)
            else:
                contact_force = kc * penetration_free / (1.0 + kc * contact_compliance) if contact_active else 0.0
                corrections = ()
                wire_shift = 0.0
                tension = tension_free + tension_per_force * contact_force
            penetration = penetration_free - contact_compliance * contact_force - wire_shift
            new_contact = contact_force > 0.0 if contact_active else penetration > 0.0
            # fmin ignores NaN as (tension < 0).any() does; in the common case no dropper goes slack.
            add = (tension < 0.0).nonzero()[0].tolist() if nd and _fmin(tension) < 0.0 else []
            if slack:
                slack_set = set(slack)
                new_slack = sorted([j for j, c in zip(slack, corrections) if c < 0.0]
                                   + [j for j in add if j not in slack_set])
            else:
                new_slack = add
            if new_contact == contact_active and new_slack == slack:
                break
            contact_active, slack = new_contact, new_slack
        else:
            raise PlantDivergedError(f'contact/dropper active set did not settle in {MAX_ACTIVE_SET_ITERATIONS} iterations at step {step}')

        if contact_force != 0.0:
            _daxpy(contact_column, u_new[contact.lo:contact.hi], a=contact_force)
        for j, correction in zip(slack, corrections):
            record = self._dropper_record(j)
            _daxpy(record.values, u_new[record.lo:record.hi], a=correction)
        # [v, a]_{n+1} = [v a]_n @ B + (u_{n+1} - u_n) b^T (Newmark, see __init__), in place in the new
        # state. The difference is formed first, as a0 (u_{n+1} - u_n) loses less than a0 u_{n+1} - a0 u_n.
        velocity_acceleration = y_new[n:].reshape(2, n).T           # (n, 2) Fortran view: columns v, a
        result = _dgemm(1.0, y[n:].reshape(2, n).T, self._newmark_old, beta=0.0, c=velocity_acceleration,
                        overwrite_c=1)
        result = _dger(1.0, u_new - y[:n], self._newmark_new, a=result, overwrite_a=1)
        if result is not velocity_acceleration:                     # f2py works in place on the view
            velocity_acceleration[...] = result

        pantograph_in.append(contact_force)
        pantograph_new = self._pantograph_update @ np.array(pantograph_in)
        m = self.n_masses
        q_new, qd_new, qdd_new = pantograph_new[:m], pantograph_new[m:2 * m], pantograph_new[2 * m:]
        q_values = q_new.tolist()
        if not (math.isfinite(contact_force) and all(map(math.isfinite, q_values))) or abs(q_values[0]) > 10.0:
            raise PlantDivergedError(f'the plant diverged at step {step} (t = {step * self.dt:.4f} s): '
                                     f'collector displacement {q_values[0]!r} m, contact force {contact_force!r} N')
        new_state = _build(PlantState, step=step, y=y_new, q=q_new, qd=qd_new, qdd=qdd_new, slack=frozenset(slack))
        # Slope of the wire (catenary.hermite_shape_slope) at the contact point, in the new state.
        w0, w1, w2, w3 = u_new[contact.safe_dofs].tolist()
        slope = ((6 * xi2 - 6 * xi) / length * m0 * (s0 + w0 * m0) + (1 - 4 * xi + 3 * xi2) * m1 * (s1 + w1 * m1)
                 + (6 * xi - 6 * xi2) / length * m2 * (s2 + w2 * m2) + (3 * xi2 - 2 * xi) * m3 * (s3 + w3 * m3)
                 + self.unevenness_slope(x))
        outputs = _build(
            StepOutputs, step=step, time_s=step * self.dt, position_m=x,
            wire_height_m=wire_free + wire_compliance * contact_force + wire_shift,
            wire_slope=slope,
            contact_force_N=contact_force, collector_acceleration_m_per_s2=float(qdd_new[0]),
            pantograph_displacement_m=q_new, pantograph_velocity_m_per_s=qd_new,
            pantograph_acceleration_m_per_s2=qdd_new, support_uplift_m=self._support_uplift(u_new),
            applied_force_N=force, in_contact=contact_force > 0.0, slack_droppers=len(slack),
            active_set_iterations=iteration)
        return new_state, outputs

    def _solve_active_set(self, contact_active, slack, penetration_free, contact_compliance, shape, contact,
                          tension_free, tension_per_force):
        """Contact force and slack corrections for given active sets (a small dense linear system).

        Unknowns: F (if in contact) and c_j, the tension each slack dropper j would carry in the
        linear model, applied as the correction c_j (e_MW - e_CW) that cancels it:
            (1 + k_c g_cc) F + k_c (N G_S) c = k_c p_free
            -dT/dF_S F + (I - k_d D_SS) c = T_free_S
        Returns F, c, the shift of the wire at the contact point, and every dropper tension.
        """
        records, coupling, effects = self._slack_system(tuple(slack))
        safe = contact.safe_list
        wire_effect = []                   # N G_S: wire displacement at the contact point per unit c_j
        for record in records:
            values, lo, width = record.values_list, record.lo, record.hi - record.lo
            total = 0.0
            for weight, dof in zip(shape, safe):
                if 0 <= dof - lo < width:
                    total += weight * values[dof - lo]
            wire_effect.append(total)
        free = tension_free[slack]
        if contact_active:
            kc = self.kc
            matrix = [[1.0 + kc * contact_compliance] + [kc * w for w in wire_effect]]
            matrix += [[-t] + row for t, row in zip(tension_per_force[slack].tolist(), coupling)]
            rhs = np.concatenate(((kc * penetration_free,), free))
        else:
            matrix, rhs = coupling, free
        _, _, solution, info = self._solve_small(np.array(matrix), rhs, overwrite_a=1, overwrite_b=1)
        if info != 0:
            raise np.linalg.LinAlgError('Singular matrix')
        values = solution.tolist()
        # Every dropper tension: T_free + dT/dF F + k_d D_S c.
        if contact_active:
            contact_force, corrections = values[0], values[1:]
            tension = tension_free + contact_force * tension_per_force + solution[1:] @ effects
        else:
            contact_force, corrections = 0.0, values
            tension = tension_free + solution @ effects
        wire_shift = 0.0
        for w, c in zip(wire_effect, corrections):
            wire_shift += w * c
        return contact_force, corrections, wire_shift, tension

    def _slack_system(self, slack):
        """For a slack set (sorted tuple): dropper records, I - k_d D_SS (rows, as lists), stacked tension effects."""
        cached = self._slack_cache.get(slack)
        if cached is None:
            records = [self._dropper_record(j) for j in slack]
            coupling = [[(1.0 if r == c else 0.0) - record.effect_list[i] for c, record in enumerate(records)]
                        for r, i in enumerate(slack)]
            cached = (records, coupling, np.array([record.effect for record in records]))
            self._slack_cache[slack] = cached
            if len(self._slack_cache) > 64:
                self._slack_cache.popitem(last=False)
        return cached


def _pantograph_update_matrix(P, Mp, Cp, Kp, uplift, a0, a1, a2, a3, a4, a5):
    """[q, qd, qdd]_{n+1} = H [q_n, qd_n, qdd_n, u, 1, F_{n+1}]: the whole pantograph step as one small matrix.

    With P = (K + a0 M + a1 C)^{-1}, the Newmark step of M q'' + C q' + K q = e_n u - e_1 (F - F0) gives
        dq = P (-K q + (a2 M + a4 C) qd + (a3 M + a5 C) qdd + e_n u + e_1 F0 - e_1 F),
        q_{n+1} = q + dq,  qdd_{n+1} = a0 dq - a2 qd - a3 qdd,  qd_{n+1} = a1 dq - a4 qd - a5 qdd.
    The coefficients of qd and qdd in the last two are formed without cancellation using
    P (a0 M + a1 C) = I - P K, e.g. a0 P (a2 M + a4 C) - a2 I = P ((a0 a4 - a1 a2) C - a2 K).
    """
    m = len(P)
    e_u = np.zeros(m)
    e_u[-1] = 1.0
    e_1 = np.zeros(m)
    e_1[0] = 1.0
    inputs = np.column_stack([P @ e_u, P @ e_1 * uplift, -P @ e_1])       # columns for u, 1, F
    H = np.zeros((3 * m, 3 * m + 3))
    H[:m, :m] = np.eye(m) - P @ Kp
    H[:m, m:2 * m] = P @ (a2 * Mp + a4 * Cp)
    H[:m, 2 * m:3 * m] = P @ (a3 * Mp + a5 * Cp)
    H[:m, 3 * m:] = inputs
    H[m:2 * m, :m] = -a1 * (P @ Kp)
    H[m:2 * m, m:2 * m] = P @ ((a1 * a2 - a0 * a4) * Mp - a4 * Kp)
    H[m:2 * m, 2 * m:3 * m] = P @ ((a1 * a3 - a0 * a5) * Mp - a5 * Kp)
    H[m:2 * m, 3 * m:] = a1 * inputs
    H[2 * m:, :m] = -a0 * (P @ Kp)
    H[2 * m:, m:2 * m] = P @ ((a0 * a4 - a1 * a2) * Cp - a2 * Kp)
    H[2 * m:, 2 * m:3 * m] = P @ ((a0 * a5 - a1 * a3) * Cp - a3 * Kp)
    H[2 * m:, 3 * m:] = a0 * inputs
    return H


_fmin = np.fmin.reduce


def _build(cls, **fields):
    """cls(**fields) for the frozen dataclasses of a step, without the generated __init__.

    That __init__ sets every field through object.__setattr__ (frozen): ~2 us for StepOutputs. The
    classes have no defaults, __post_init__ or slots, so filling the instance dict is equivalent.
    """
    instance = object.__new__(cls)
    instance.__dict__.update(fields)
    return instance


def _csr_product_into(matrix, x, out):
    """out <- matrix @ x for a CSR matrix, without allocating the result (matters inside a step)."""
    out[:] = matrix @ x


try:
    # scipy's own CSR kernel (what matrix @ x calls), writing into ``out``: saves the allocation and
    # the copy of the result, ~10 us per step in a run (not in a tight loop, where both stay in cache).
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec

    def _csr_product_into(matrix, x, out):  # noqa: F811
        if (matrix.shape != (len(out), len(x)) or x.dtype != out.dtype or matrix.dtype != out.dtype
                or not (x.flags.c_contiguous and out.flags.c_contiguous)):
            raise ValueError('CSR product: shape, dtype or layout mismatch')
        out.fill(0.0)                       # csr_matvec accumulates
        _csr_matvec(matrix.shape[0], matrix.shape[1], matrix.indptr, matrix.indices, matrix.data, x, out)
except ImportError:                         # pragma: no cover - a scipy without the private module
    pass


@dataclasses.dataclass(frozen=True)
class _ContactElement:
    safe_dofs: np.ndarray      # reduced CW DOFs of the element (a pinned one replaced by a free neighbour, masked)
    local_dofs: np.ndarray     # the same, relative to the window start
    mask: np.ndarray           # 0 on pinned DOFs
    lo: int
    hi: int
    columns: np.ndarray        # (window, 4): K_eff^{-1} of a unit load on each DOF
    static_local: np.ndarray   # static CW [w_i, theta_i, w_j, theta_j]
    safe_list: list            # safe_dofs, mask and static_local as Python lists, for the scalar work of a step
    mask_list: list
    static_list: list
    tension_per_unit: np.ndarray   # (droppers, 4): dropper tension per unit load on each DOF (0 off the window)


@dataclasses.dataclass(frozen=True)
class _Dropper:
    lo: int                    # window [lo, hi) of the slack correction pattern K_eff^{-1} (e_MW - e_CW)
    hi: int
    values: np.ndarray
    values_list: list
    effect: np.ndarray         # k_d (values[MW_i] - values[CW_i]): tension of every dropper i per unit correction
    effect_list: list
