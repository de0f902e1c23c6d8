"""The plant's two nonlinearities: unilateral contact and slack droppers, resolved exactly in every step.

Both act on a handful of DOFs, so they enter the linear step by superposition of cached influence
columns K_eff^{-1} b (windowed solves, ``banded.BandedCholesky.local_solve``). The small
complementarity problem (contact force >= 0, slack dropper tension correction <= 0) is solved by an
active-set iteration that ends when the sets repeat, i.e. to round-off (the problem is piecewise linear).
"""
import bisect
import collections
import operator
import typing

import numpy as np
import scipy.sparse
from scipy.linalg.blas import dgemv as _dgemv

from panto_sim.banded import CsrProduct

MAX_ACTIVE_SET_ITERATIONS = 50
ELEMENT_BATCH = 8               # contact elements whose influence columns one windowed solve computes
DROPPER_CACHE_SIZE = 256
SLACK_CACHE_SIZE = 64

_fmin = np.fmin.reduce
DROPPER_ELEMENT_CACHE_SIZE = 1024


class ActiveSetNotSettled(RuntimeError):
    """The contact/dropper active sets kept changing for MAX_ACTIVE_SET_ITERATIONS iterations."""


class ContactElement(typing.NamedTuple):
    index: int                 # the element's index in the mesh
    safe_dofs: np.ndarray      # reduced CW DOFs of the element (a pinned one replaced by a free neighbour, masked)
    local_dofs: np.ndarray     # the same, relative to the window start
    mask: np.ndarray           # 0 on pinned DOFs
    lo: int
    hi: int
    columns: np.ndarray        # (window, 4): K_eff^{-1} of a unit load on each DOF
    local_columns: np.ndarray  # (4, 4): its rows at the element's own DOFs (N local_columns N^T = wire compliance)
    static_local: np.ndarray   # static CW [w_i, theta_i, w_j, theta_j]
    safe_list: list            # safe_dofs, mask and static_local as Python lists, for the scalar work of a step
    mask_list: list
    static_list: list
    tension_per_unit: np.ndarray   # (droppers, 4), Fortran order: dropper tension per unit load on each DOF
                                   # (0 off the window)


class Dropper(typing.NamedTuple):
    lo: int                    # window [lo, hi) of the slack correction pattern K_eff^{-1} (e_MW - e_CW)
    hi: int
    values: np.ndarray
    values_list: list
    effect: np.ndarray         # k_d (values[MW_i] - values[CW_i]): tension of every dropper i per unit correction
    effect_list: list


class ActiveSetResult(typing.NamedTuple):
    contact_force: float
    slack: list                # sorted indices of the slack droppers
    corrections: typing.Sequence   # tension correction c_j of each slack dropper (applied as c_j (e_MW - e_CW))
    wire_shift: float          # wire displacement at the contact point due to the corrections
    iterations: int


class ContactSolver:
    """Influence caches of contact elements and droppers on one catenary, and the active-set solver."""

    def __init__(self, catenary, factor, contact_stiffness_N_per_m, dropper_stiffness_N_per_m):
        self.catenary = catenary
        self.factor = factor                     # banded.BandedCholesky of K_eff
        self.kc = contact_stiffness_N_per_m
        self.kd = dropper_stiffness_N_per_m
        cw, mw = catenary.dropper_cw, catenary.dropper_mw
        # Droppers numbered along the line with the CW end first: the droppers inside a window are a slice.
        self._droppers_ordered = bool(np.all(np.diff(cw) > 0) and np.all(np.diff(mw) > 0) and np.all(cw < mw))
        self._dropper_cw_list, self._dropper_mw_list = cw.tolist(), mw.tolist()
        self._node_x = catenary.mesh.node_x.tolist()
        self._element_cache = collections.OrderedDict()
        self._element_cache_size = 2 * ELEMENT_BATCH     # raised by prebuild_elements
        self._dropper_cache = collections.OrderedDict()
        self._slack_cache = collections.OrderedDict()
        self._dropper_element_cache = {}
        self._current_element = None           # (element, x_start, x_end, length, contact data) of the last step
        # T0 + k_d (u_MW - u_CW) of every dropper as one sparse product on u (a row per dropper).
        self.dropper_tension0 = catenary.static.dropper_tension_N
        droppers = len(cw)
        self._dropper_stretch = CsrProduct(scipy.sparse.csr_matrix(
            (np.concatenate([np.full(droppers, self.kd), np.full(droppers, -self.kd)]),
             (np.tile(np.arange(droppers), 2), np.concatenate([mw, cw]))), shape=(droppers, catenary.dof_count)))

    def free_tensions(self, u):
        """Dropper tensions T0 + k_d (u_MW - u_CW) of the displacement ``u`` (a new array)."""
        tension = self.dropper_tension0.copy()
        self._dropper_stretch.add_into(u, tension)
        return tension

    # -- contact elements ------------------------------------------------------------------
    def element(self, element):
        """Contact-element data: reduced CW DOFs, K_eff^{-1} of a unit load on each (windowed), static shape."""
        cached = self._element_cache.get(element)
        if cached is None:
            self._build_elements(element)
            cached = self._element_cache[element]
        return cached

    def contact_element(self, x):
        """catenary.contact_element(x) as floats, and the element's data; the last step's element is tried first."""
        current = self._current_element
        if current is not None and current[1] <= x < current[2]:
            element, start, _, length, contact = current
            return element, (x - start) / length, length, contact
        element, xi, length = self.catenary.contact_element(x)
        contact = self.element(element)
        length = float(length)
        self._current_element = (element, self._node_x[element], self._node_x[element + 1], length, contact)
        return element, float(xi), length, contact

    def _build_elements(self, first):
        """Contact data of the elements first, first + 1, ... (the pantograph moves forward), cached.

        One windowed solve serves the batch: unit loads on all its distinct CW DOFs, on a window
        spanning their own windows; each element keeps the part on its own window (beyond which
        the columns are below round-off anyway, see BandedCholesky). It costs about what one
        element's solve did, and the per-element Python work is a few list operations.
        """
        catenary, factor = self.catenary, self.factor
        elements = [e for e in range(first, min(first + ELEMENT_BATCH, catenary.mesh.element_count))
                    if e == first or e not in self._element_cache]
        layouts = []
        for element in elements:
            dofs = catenary.element_cw_dofs(element).tolist()
            # A pinned DOF (w at an anchor) is replaced by a free neighbour and masked out of the shape.
            free = next(d for d in dofs if d >= 0)
            layouts.append(([d if d >= 0 else free for d in dofs], [1.0 if d >= 0 else 0.0 for d in dofs]))
        distinct = sorted({d for safe, _ in layouts for d in safe})
        lo_all, hi_all = factor.window_around(distinct[0], distinct[-1])
        unit = np.zeros((hi_all - lo_all, len(distinct)), order='F')
        unit[np.array(distinct) - lo_all, np.arange(len(distinct))] = 1.0
        solution = factor.window_solve(lo_all, hi_all, unit)
        column_of = {d: k for k, d in enumerate(distinct)}
        static_shape = catenary.static.contact_wire_shape
        cw, mw = catenary.dropper_cw, catenary.dropper_mw
        for element, (safe_list, mask_list) in zip(elements, layouts):
            lo, hi = factor.window_around(min(safe_list), max(safe_list))
            columns = solution[lo - lo_all:hi - lo_all, [column_of[d] for d in safe_list]]
            if 0.0 in mask_list:
                columns = columns * np.array(mask_list)
            columns = np.asfortranarray(columns)
            safe = np.array(safe_list)
            static_local = static_shape[element:element + 2].ravel()          # [w_i, theta_i, w_j, theta_j]
            near = self._droppers_inside(lo, hi)
            # Dropper tension per unit load on each element DOF: dT/dF = tension_per_unit @ N (zero off the window).
            tension_per_unit = np.zeros((len(cw), 4), order='F')
            tension_per_unit[near] = self.kd * (columns[mw[near] - lo] - columns[cw[near] - lo])
            self._element_cache[element] = ContactElement(
                index=element, safe_dofs=safe, local_dofs=safe - lo, mask=np.array(mask_list), lo=lo, hi=hi,
                columns=columns, local_columns=np.ascontiguousarray(columns[safe - lo]),
                static_local=static_local, safe_list=safe_list, mask_list=mask_list,
                static_list=static_local.tolist(), tension_per_unit=tension_per_unit)
        while len(self._element_cache) > self._element_cache_size:
            self._element_cache.popitem(last=False)

    def keep_elements(self, count):
        """Keep the data of at least ``count`` contact elements (plus two batches) instead of two batches.

        For a travelling window's middle section (plant.MeshSection): the pantograph rides through the
        same span of that mesh again after every slide, so its elements are built on the first pass
        only (a batch costs ~0.6 ms, ~12 us a step amortised). Every pass enters that span at its first
        element (a slide happens at the first step past a span boundary, which lies in that element
        while a step moves less than an element), so the batches are the same ones, in the same order,
        as a rebuild would make: the same data bit for bit.
        """
        self._element_cache_size = max(self._element_cache_size, count + 2 * ELEMENT_BATCH)

    def prebuild_elements(self, first, last):
        """Build the contact data of elements first..last now and keep all of them (a real-time run:
        no ~1 ms batch build on the loop's path every ELEMENT_BATCH elements). The batches are the
        ones the forward-moving pantograph would build, in the same order, so the data are the same
        bit for bit."""
        self.keep_elements(last - first + 1)
        for element in range(first, last + 1):
            self.element(element)

    # -- droppers ----------------------------------------------------------------------------
    def _droppers_inside(self, lo, hi):
        """Droppers with both ends in the DOF window [lo, hi): a slice when droppers are numbered along the line."""
        if self._droppers_ordered:
            first = bisect.bisect_left(self._dropper_cw_list, lo)
            return slice(first, max(first, bisect.bisect_left(self._dropper_mw_list, hi)))
        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        return np.flatnonzero((cw >= lo) & (cw < hi) & (mw >= lo) & (mw < hi))

    def dropper(self, index):
        """The slack correction pattern of dropper ``index`` and its effect on every dropper tension (cached)."""
        cached = self._dropper_cache.get(index)
        if cached is not None:
            return cached
        cw, mw = self.catenary.dropper_cw, self.catenary.dropper_mw
        lo, values = self.factor.local_solve(np.array([mw[index], cw[index]]), np.array([[1.0], [-1.0]]))
        values = np.ascontiguousarray(values[:, 0])
        hi = lo + len(values)
        inside = self._droppers_inside(lo, hi)
        effect = np.zeros(len(cw))
        effect[inside] = self.kd * (values[mw[inside] - lo] - values[cw[inside] - lo])
        cached = Dropper(lo=lo, hi=hi, values=values, values_list=values.tolist(), effect=effect,
                         effect_list=effect.tolist())
        self._dropper_cache[index] = cached
        if len(self._dropper_cache) > DROPPER_CACHE_SIZE:
            self._dropper_cache.popitem(last=False)
        return cached

    def _slack_system(self, slack):
        """For a slack set (sorted tuple): Q = (I - k_d D_SS)^-1 (rows and columns, as lists), the tension effects.

        Row r of I - k_d D_SS holds, for slack dropper slack[r], the tension per unit correction of
        each slack dropper; the effects (Fortran (droppers, |S|)) give every dropper's tension per
        unit correction. Q is inverted once per slack set: the active-set system is then solved by
        block elimination on floats (see solve).
        """
        cached = self._slack_cache.get(slack)
        if cached is None:
            records = [self.dropper(j) for j in slack]
            coupling = np.array([[(1.0 if r == c else 0.0) - record.effect_list[i] for c, record in enumerate(records)]
                                 for r, i in enumerate(slack)])
            inverse = np.linalg.inv(coupling)
            cached = (inverse.tolist(), inverse.T.tolist(),
                      np.asfortranarray(np.array([record.effect for record in records]).T))
            self._slack_cache[slack] = cached
            if len(self._slack_cache) > SLACK_CACHE_SIZE:
                self._slack_cache.popitem(last=False)
        return cached

    def _dropper_at_element(self, dropper_index, contact):
        """For a dropper and a contact element: its slack correction pattern at the element's 4 DOFs (0 outside
        its window) and its tension per unit load on them, as float lists (cached)."""
        key = (dropper_index, contact.index)
        cached = self._dropper_element_cache.get(key)
        if cached is None:
            record = self.dropper(dropper_index)
            values, lo, width = record.values_list, record.lo, record.hi - record.lo
            cached = ([values[dof - lo] if 0 <= dof - lo < width else 0.0 for dof in contact.safe_list],
                      contact.tension_per_unit[dropper_index].tolist())
            if len(self._dropper_element_cache) >= DROPPER_ELEMENT_CACHE_SIZE:
                self._dropper_element_cache.clear()
            self._dropper_element_cache[key] = cached
        return cached

    # -- the active-set solver -----------------------------------------------------------------
    def solve(self, penetration_free, contact_compliance, shape, shape_list, contact, tension_free, warm_slack):
        """Contact force and slack dropper corrections for one step: the active sets iterated until they repeat.

        ``penetration_free``, ``tension_free``: penetration and dropper tensions without contact or
        slack forces; ``contact_compliance``: penetration per unit contact force (pantograph head
        plus wire); ``shape``: the element's masked Hermite shape (a float64 4-vector, and as 4 floats);
        ``warm_slack``: last step's slack set. Without slack droppers F is explicit.
        """
        nd = len(tension_free)
        contact_active = penetration_free > 0.0
        # fmin ignores NaN as (tension < 0).any() does; in the common case no dropper goes slack.
        negative = nd and _fmin(tension_free) < 0.0
        slack = (tension_free < 0.0).nonzero()[0].tolist() if negative else []
        if warm_slack:
            slack = sorted(warm_slack.union(slack))
        kc = self.kc
        for iteration in range(1, MAX_ACTIVE_SET_ITERATIONS + 1):
            if slack:
                contact_force, corrections, wire_shift, tension = self._solve_active_set(
                    contact_active, slack, penetration_free, contact_compliance, shape, shape_list, contact,
                    tension_free)
            else:
                contact_force = kc * penetration_free / (1.0 + kc * contact_compliance) if contact_active else 0.0
                corrections = ()
                wire_shift = 0.0
                # T = T_free + dT/dload (F N), one BLAS call (a copy of T_free when F = 0).
                tension = _dgemv(contact_force, contact.tension_per_unit, shape, beta=1.0, y=tension_free) \
                    if nd else tension_free
            penetration = penetration_free - contact_compliance * contact_force - wire_shift
            new_contact = contact_force > 0.0 if contact_active else penetration > 0.0
            add = (tension < 0.0).nonzero()[0].tolist() if nd and _fmin(tension) < 0.0 else []
            if slack:
                slack_set = set(slack)
                new_slack = sorted([j for j, c in zip(slack, corrections) if c < 0.0]
                                   + [j for j in add if j not in slack_set])
            else:
                new_slack = add
            if new_contact == contact_active and new_slack == slack:
                return ActiveSetResult(contact_force, slack, corrections, wire_shift, iteration)
            contact_active, slack = new_contact, new_slack
        raise ActiveSetNotSettled(f'contact/dropper active set did not settle in {MAX_ACTIVE_SET_ITERATIONS} '
                                  'iterations')

    def _solve_active_set(self, contact_active, slack, penetration_free, contact_compliance, shape, shape_list,
                          contact, tension_free):
        """Contact force and slack corrections for given active sets (a small linear system, on floats).

        Unknowns: F (if in contact) and c_j, the tension each slack dropper j would carry in the
        linear model, applied as the correction c_j (e_MW - e_CW) that cancels it:
            (1 + k_c g_cc) F + k_c w^T c = k_c p_free           (w = N G_S: wire at the contact per unit c_j)
            -dT_S/dF F + (I - k_d D_SS) c = T_free_S
        By block elimination with Q = (I - k_d D_SS)^-1 (cached per slack set): c = Q (T_free_S + dT_S/dF F),
            F = k_c (p_free - r^T T_free_S) / (1 + k_c g_cc + k_c r^T dT_S/dF),  r = Q^T w.
        (I - k_d D_SS has eigenvalues in (0, 1]: removing droppers only softens the catenary, so no
        pivoting is needed.) Returns F, c, the shift of the wire at the contact point, and every dropper tension.
        """
        q_rows, q_columns, effects = self._slack_system(tuple(slack))
        n0, n1, n2, n3 = shape_list
        wire_effect, tension_per_force = [], []
        for j in slack:
            (w0, w1, w2, w3), (t0, t1, t2, t3) = self._dropper_at_element(j, contact)
            wire_effect.append(n0 * w0 + n1 * w1 + n2 * w2 + n3 * w3)
            tension_per_force.append(n0 * t0 + n1 * t1 + n2 * t2 + n3 * t3)
        free = [tension_free.item(j) for j in slack]
        if contact_active:
            kc = self.kc
            r = [sum(map(operator.mul, column, wire_effect)) for column in q_columns]
            stiffness = 1.0 + kc * contact_compliance + kc * sum(map(operator.mul, r, tension_per_force))
            if stiffness == 0.0:             # as gesv would say; > 0 for any physical state
                raise np.linalg.LinAlgError('Singular matrix')
            contact_force = kc * (penetration_free - sum(map(operator.mul, r, free))) / stiffness
            rhs = [t + dt * contact_force for t, dt in zip(free, tension_per_force)]
        else:
            contact_force, rhs = 0.0, free
        corrections = [sum(map(operator.mul, row, rhs)) for row in q_rows]
        # Every dropper tension: T_free + dT/dload (F N) + k_d D_S c (two BLAS calls).
        tension = _dgemv(contact_force, contact.tension_per_unit, shape, beta=1.0, y=tension_free)
        tension = _dgemv(1.0, effects, np.array(corrections), beta=1.0, y=tension, overwrite_y=1)
        wire_shift = sum(map(operator.mul, wire_effect, corrections))
        return contact_force, corrections, wire_shift, tension
