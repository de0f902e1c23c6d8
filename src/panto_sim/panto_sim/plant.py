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

The plant is immutable after construction; ``step(state, u)`` returns a new state and the outputs.
"""
import collections
import dataclasses

import numpy as np
import scipy.linalg
import scipy.sparse

from panto_msgs_py.errors import PantoInputError
from panto_sim.catenary import Catenary, hermite_shape, hermite_shape_slope

MAX_ACTIVE_SET_ITERATIONS = 50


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
        self.a0 = 1.0 / (beta * dt * dt)
        self.a1 = gamma / (beta * dt)
        self.a2 = 1.0 / (beta * dt)
        self.a3 = 1.0 / (2.0 * beta) - 1.0
        self.a4 = gamma / beta - 1.0
        self.a5 = dt / 2.0 * (gamma / beta - 2.0)

        self.line_length_m = catenary.mesh.node_x[-1]
        span = line.span_m
        self.start_position_m = 0.5 * span if start_position_m is None else float(start_position_m)
        self.end_position_m = self.line_length_m - 0.5 * span
        if not 0.0 < self.start_position_m < self.end_position_m:
            raise PantoInputError(f'start position {self.start_position_m:g} m must lie in (0, {self.end_position_m:g}) m')
        self.speed = scenario.speed_m_per_s
        self.total_steps = int(np.floor((self.end_position_m - self.start_position_m) / (self.speed * dt) + 1e-9))

        # Catenary effective stiffness, factorised once (banded Cholesky, O(n) per solve).
        self.rayleigh_alpha, self.rayleigh_beta = line.rayleigh_coefficients()
        K, M = catenary.K, catenary.M
        effective = (K * (1.0 + self.a1 * self.rayleigh_beta) + M * (self.a0 + self.a1 * self.rayleigh_alpha)).tocoo()
        bandwidth = int(np.max(effective.col - effective.row))
        banded = np.zeros((bandwidth + 1, K.shape[0]))
        upper = effective.col >= effective.row
        banded[bandwidth + effective.row[upper] - effective.col[upper], effective.col[upper]] = effective.data[upper]
        self._effective_banded = banded
        self._cholesky = scipy.linalg.cholesky_banded(banded, lower=False)
        self._solve_banded = scipy.linalg.get_lapack_funcs('pbtrs', (self._cholesky,))
        self.K = K
        self.M = M
        # The Newmark right-hand side M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a) as one sparse
        # operator on the stacked state [u, v, a]: one matrix-vector product per step.
        C = M * self.rayleigh_alpha + K * self.rayleigh_beta
        self._rhs_operator = scipy.sparse.hstack([M * self.a0 + C * self.a1, M * self.a2 + C * self.a4,
                                                  M * self.a3 + C * self.a5]).tocsr()

        # Pantograph (Eq. 2) in deviations from its initial static state: the static uplift and the
        # static contact force cancel, leaving M q'' + C q' + K q = e_n u - e_1 (F_pc - F_pc0).
        self.uplift_force_N = pantograph.uplift_force(scenario.speed_kmh)
        self.Mp = pantograph.mass_matrix()
        self.Cp = pantograph.damping_matrix()
        self.Kp = pantograph.stiffness_matrix()
        effective_p = self.Kp + self.a0 * self.Mp + self.a1 * self.Cp
        self._pantograph_inverse = np.linalg.inv(effective_p)
        self._head_compliance = self._pantograph_inverse[:, 0].copy()
        self.n_masses = pantograph.mass_count

        self.kc = line.contact_stiffness_N_per_m
        self.kd = line.dropper_stiffness_N_per_m
        self.dropper_tension0 = catenary.static.dropper_tension_N
        self._element_cache = collections.OrderedDict()
        self._dropper_cache = collections.OrderedDict()
        self._dropper_cache_size = 256
        self._window_factors = collections.OrderedDict()
        self._window = self._measure_window()
        self.support_positions_m = catenary.mesh.node_x[catenary.mesh.support_nodes]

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

    def _local_solve(self, dofs, rhs_columns):
        """K_eff^{-1} of loads on a few DOFs, solved on a window around them.

        K_eff = K + a0 M + a1 C is dominated by its local mass term, so the response to a point
        load decays geometrically away from it (below 1e-17 of its peak within ``_window`` DOFs,
        measured at construction); solving on that window with the far field clamped is exact to
        round-off and costs O(window) instead of O(n).
        """
        lo = max(0, int(np.min(dofs)) - self._window)
        hi = min(self.catenary.dof_count, int(np.max(dofs)) + self._window + 1)
        key = (lo, hi)
        factor = self._window_factors.get(key)
        if factor is None:
            sub = self._effective_banded[:, lo:hi].copy()
            bandwidth = sub.shape[0] - 1
            for column in range(min(bandwidth, hi - lo)):
                sub[:bandwidth - column, column] = 0.0       # entries coupling to rows above the window
            factor = scipy.linalg.cholesky_banded(sub, lower=False)
            self._window_factors[key] = factor
            if len(self._window_factors) > 64:
                self._window_factors.popitem(last=False)
        rhs = np.zeros((hi - lo, rhs_columns.shape[1]))
        rhs[np.asarray(dofs) - lo] += rhs_columns
        solution, info = self._solve_banded(factor, rhs, lower=0)
        if info != 0:
            raise PlantDivergedError(f'banded window solve failed (LAPACK info {info})')
        return lo, solution

    def _element_columns(self, element):
        """Contact-element data: reduced CW DOFs, K_eff^{-1} of a unit load on each (windowed), static shape."""
        cached = self._element_cache.get(element)
        if cached is not None:
            return cached
        dofs = self.catenary.element_cw_dofs(element)
        mask = (dofs >= 0).astype(float)
        # A pinned DOF (w at an anchor) is replaced by a free neighbour and masked out of the shape.
        safe = np.where(dofs >= 0, dofs, dofs[dofs >= 0][0])
        lo, columns = self._local_solve(safe, np.diag(mask))
        static_shape = self.catenary.static.contact_wire_shape
        static_local = np.array([static_shape[element, 0], static_shape[element, 1],
                                 static_shape[element + 1, 0], static_shape[element + 1, 1]])
        hi = lo + columns.shape[0]
        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        near = np.flatnonzero((cw >= lo) & (cw < hi) & (mw >= lo) & (mw < hi))
        cached = _ContactElement(safe_dofs=safe, local_dofs=safe - lo, mask=mask, lo=lo, hi=hi, columns=columns,
                                 static_local=static_local, near_droppers=near,
                                 near_cw=cw[near] - lo, near_mw=mw[near] - lo)
        self._element_cache[element] = cached
        if len(self._element_cache) > 8:
            self._element_cache.popitem(last=False)
        return cached

    def _dropper_column(self, index):
        """Windowed K_eff^{-1} (e_MW - e_CW) for dropper ``index`` (the slack correction pattern): (lo, values)."""
        cached = self._dropper_cache.get(index)
        if cached is not None:
            return cached
        dofs = np.array([self.catenary.dropper_mw[index], self.catenary.dropper_cw[index]])
        lo, values = self._local_solve(dofs, np.array([[1.0], [-1.0]]))
        cached = (lo, values[:, 0])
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
        u0 = _solve_static(self.catenary, load)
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
        index = self.catenary.support_cw
        return np.where(index >= 0, u[np.maximum(index, 0)], 0.0)

    # -- the time step ------------------------------------------------------------------------
    def step(self, state, actuator_force_N):
        """Advance one step of ``dt`` with the force ``actuator_force_N`` on the last mass."""
        force = float(actuator_force_N)
        if not np.isfinite(force):
            raise PantoInputError(f'actuator force {actuator_force_N!r} N is not finite')
        a0, a1, a2, a3, a4, a5 = self.a0, self.a1, self.a2, self.a3, self.a4, self.a5
        y = state.y
        n = len(y) // 3
        u, v, a = y[:n], y[n:2 * n], y[2 * n:]
        u_free = self._solve(self._rhs_operator @ y)

        q, qd, qdd = state.q, state.qd, state.qdd
        rhs_p = self.Mp @ (a0 * q + a2 * qd + a3 * qdd) + self.Cp @ (a1 * q + a4 * qd + a5 * qdd)
        rhs_p[-1] += force
        rhs_p[0] += self.uplift_force_N          # -e_1 (F_pc - F_pc0): the F_pc0 part
        q_free = self._pantograph_inverse @ rhs_p

        step = state.step + 1
        x = self.contact_position(step)
        element, xi, length = self.catenary.contact_element(x)
        contact = self._element_columns(element)
        shape = hermite_shape(xi, length) * contact.mask
        contact_column = contact.columns @ shape              # K_eff^{-1} N^T on the element's window
        wire_free = float(shape @ contact.static_local) + self.unevenness(x) + float(shape @ u_free[contact.safe_dofs])
        penetration_free = self._initial_head_height + q_free[0] - wire_free
        wire_compliance = float(shape @ contact_column[contact.local_dofs])
        contact_compliance = self._head_compliance[0] + wire_compliance

        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        tension_free = self.dropper_tension0 + self.kd * (u_free[mw] - u_free[cw])
        tension_per_force = np.zeros(len(cw))
        tension_per_force[contact.near_droppers] = self.kd * (contact_column[contact.near_mw] - contact_column[contact.near_cw])

        contact_active = penetration_free > 0.0
        slack = sorted(state.slack | set(np.flatnonzero(tension_free < 0.0).tolist()))
        for iteration in range(1, MAX_ACTIVE_SET_ITERATIONS + 1):
            contact_force, corrections, dropper_effect, wire_effect = self._solve_active_set(
                contact_active, slack, penetration_free, contact_compliance, shape, contact,
                tension_free, tension_per_force)
            tension = tension_free + tension_per_force * contact_force
            wire_shift = 0.0
            if slack:
                tension += dropper_effect @ corrections
                wire_shift = float(wire_effect @ corrections)
            penetration = penetration_free - contact_compliance * contact_force - wire_shift
            new_contact = contact_force > 0.0 if contact_active else penetration > 0.0
            slack_set = set(slack)
            keep = {j for j, c in zip(slack, corrections) if c < 0.0}
            add = {j for j in np.flatnonzero(tension < 0.0).tolist() if j not in slack_set}
            new_slack = sorted(keep | add)
            if new_contact == contact_active and new_slack == slack:
                break
            contact_active, slack = new_contact, new_slack
        else:
            raise PlantDivergedError(f'contact/dropper active set did not settle in {MAX_ACTIVE_SET_ITERATIONS} iterations at step {step}')

        y_new = np.empty_like(y)
        u_new, v_new, a_new = y_new[:n], y_new[n:2 * n], y_new[2 * n:]
        u_new[:] = u_free
        u_new[contact.lo:contact.hi] += contact_column * contact_force
        for j, correction in zip(slack, corrections):
            lo, values = self._dropper_column(j)
            u_new[lo:lo + len(values)] += values * correction
        # a_{n+1} = a0 (u_{n+1} - u_n) - a2 v_n - a3 a_n ; v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})
        np.subtract(u_new, u, out=a_new)
        a_new *= a0
        a_new -= a2 * v
        a_new -= a3 * a
        np.multiply(a_new, self.dt * self.gamma, out=v_new)
        v_new += v
        v_new += (self.dt * (1.0 - self.gamma)) * a

        q_new = q_free - self._head_compliance * contact_force
        qdd_new = a0 * (q_new - q) - a2 * qd - a3 * qdd
        qd_new = qd + self.dt * ((1.0 - self.gamma) * qdd + self.gamma * qdd_new)

        if not (np.isfinite(contact_force) and np.isfinite(q_new).all()) or abs(q_new[0]) > 10.0:
            raise PlantDivergedError(f'the plant diverged at step {step} (t = {step * self.dt:.4f} s): '
                                     f'collector displacement {q_new[0]!r} m, contact force {contact_force!r} N')
        new_state = PlantState(step=step, y=y_new, q=q_new, qd=qd_new, qdd=qdd_new, slack=frozenset(slack))
        outputs = StepOutputs(
            step=step, time_s=step * self.dt, position_m=x,
            wire_height_m=wire_free + wire_compliance * contact_force + wire_shift,
            wire_slope=self._wire_slope(x, u_new, element, xi, length, contact),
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
        Returns F, c, the effect of c on every dropper tension, and on the wire at the contact point.
        """
        if not slack:
            if not contact_active:
                return 0.0, np.zeros(0), None, None
            return self.kc * penetration_free / (1.0 + self.kc * contact_compliance), np.zeros(0), None, None
        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        size = len(slack)
        dropper_effect = np.zeros((len(cw), size))
        wire_effect = np.zeros(size)
        for column, j in enumerate(slack):
            lo, values = self._dropper_column(j)
            hi = lo + len(values)
            inside = np.flatnonzero((cw >= lo) & (cw < hi) & (mw >= lo) & (mw < hi))
            dropper_effect[inside, column] = self.kd * (values[mw[inside] - lo] - values[cw[inside] - lo])
            local = contact.safe_dofs - lo
            ok = (local >= 0) & (local < len(values))
            wire_effect[column] = float(shape[ok] @ values[local[ok]])
        coupling = dropper_effect[slack]
        if not contact_active:
            corrections = np.linalg.solve(np.eye(size) - coupling, tension_free[slack])
            return 0.0, corrections, dropper_effect, wire_effect
        matrix = np.zeros((size + 1, size + 1))
        matrix[0, 0] = 1.0 + self.kc * contact_compliance
        matrix[0, 1:] = self.kc * wire_effect
        matrix[1:, 0] = -tension_per_force[slack]
        matrix[1:, 1:] = np.eye(size) - coupling
        rhs = np.concatenate([[self.kc * penetration_free], tension_free[slack]])
        solution = np.linalg.solve(matrix, rhs)
        return float(solution[0]), solution[1:], dropper_effect, wire_effect


@dataclasses.dataclass(frozen=True)
class _ContactElement:
    safe_dofs: np.ndarray      # reduced CW DOFs of the element (a pinned one replaced by a free neighbour, masked)
    local_dofs: np.ndarray     # the same, relative to the window start
    mask: np.ndarray           # 0 on pinned DOFs
    lo: int
    hi: int
    columns: np.ndarray        # (window, 4): K_eff^{-1} of a unit load on each DOF
    static_local: np.ndarray   # static CW [w_i, theta_i, w_j, theta_j]
    near_droppers: np.ndarray  # droppers inside the window, and their local DOFs
    near_cw: np.ndarray
    near_mw: np.ndarray


def _solve_static(catenary, load, max_iterations=50):
    """Static deviation under ``load`` with slack droppers resolved by fixed-point on the slack set."""
    import scipy.sparse.linalg as spla
    factor = spla.splu(catenary.K.tocsc())
    kd = catenary.line.dropper_stiffness_N_per_m
    cw, mw = catenary.dropper_cw, catenary.dropper_mw
    u = factor.solve(load)
    for _ in range(max_iterations):
        tension = catenary.static.dropper_tension_N + kd * (u[mw] - u[cw])
        correction = np.minimum(tension, 0.0)
        total = load.copy()
        np.add.at(total, mw, correction)
        np.add.at(total, cw, -correction)
        new_u = factor.solve(total)
        if np.max(np.abs(new_u - u)) < 1e-14:
            break
        u = new_u
    return u
