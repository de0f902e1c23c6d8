"""The coupled pantograph-catenary plant: one implicit time step at a time.

The catenary (``catenary.py``) and the lumped-mass pantograph (Eq. 1-2) are integrated with the
Newmark method (``newmark.py``; average acceleration by default: unconditionally stable, no
numerical damping) at a fixed step. They interact through a penalty contact spring k_c that acts
only in compression, at the moving point x = x0 + v t of the contact wire, interpolated with the
beam shape functions:

    F_pc = k_c * max(0, z_1 - (h_static(x) + w(x) + y(x)))        y: unevenness, Eq. (26)

Both nonlinearities (unilateral contact, slack droppers) are resolved exactly in every step
(``contact.py``). The linear part of the step is one solve with the banded Cholesky factor of the
effective stiffness K + a0 M + a1 C, factorised once (``banded.py``). The nonlinear forces act on a
handful of DOFs, so they enter by superposition of cached influence columns K_eff^{-1} b.

The mesh (PlantScenario.mesh) is the whole line ('full'), or a window of ``window_spans`` spans
around the pantograph ('window', ``MeshSection``) so that a step costs the same on any line length,
as real-time HIL catenary models do. The window slides by whole spans (the spans repeat, so the
window is the same mesh wherever it lies and is factorised once per kind of ends): the span left
behind is dropped, the span entering ahead starts at rest. Its open ends carry the dashpots
sqrt(T rho) of the wires beyond (catenary.Catenary.boundary_damping), which absorb the waves
leaving it; at the anchors of the line the window ends as the line does. A window at least as long
as the line is the full mesh, bit for bit.

Its limit (measured against the full mesh, Beijing-Tianjin, DSA380, EN 50318 statistics of metrics.py
on the two central spans, bench/window.py). The default window is 30 spans, 14 behind the
pantograph's span and 15 ahead: up to 30 spans it is the full mesh; on 36 and 50 spans every statistic
is within 0.005 % at 280, 320 and 360 km/h; on 100 spans sigma(F) within -0.06 / -0.02 / +0.01 % and
the worst statistic -0.23 % (uplift) / -0.53 % (actual minimum) / -0.02 %; on 200 spans sigma within
-0.07 / +0.42 / +0.07 %, the worst statistic +0.21 / -0.69 / -0.22 % (the minima): within
issue 11's acceptance (0.5 %, 1 %) up to params.WINDOW_MESH_VALID_SPANS = 200. A step costs the same on
any line, 0.28-0.31 ms CPU (bench/plant.py, 11525 DOFs) against 0.12-0.14 ms for the 12-span full
mesh and 0.79-0.82 ms for the 100-span one: the 12-span step time is not reached, because both ends need many spans.
The former 10-span window (4 behind, 5 ahead, the 12-span step time) is off by -0.87 / -2.95 / +0.86 %
in sigma on 100 spans and up to 6.7 % in the minima on 50 spans (mesh_warning says so). What a window
misses is what leaves it and would come back; at each slide:
- ahead, the span entering at rest removes the precursor the full mesh carries there, and the step
  launches a wave back to the pantograph. The precursor runs at c - v ahead and decays slowly at
  320 km/h: support uplift 2.3 / 1.3 / 0.57 / 0.24 mm rms at 5 / 10 / 15 / 19 spans ahead (0.48 /
  0.27 / 0.16 / 0.11 mm at 280, 1.37 / 0.40 / 0.12 / 0.03 mm at 360 km/h). 4 + 5, 5 + 9, 5 + 12 and
  5 + 15 spans behind + ahead, 320 km/h, 100 spans: sigma -2.95 / +3.2 / -0.26 / -0.41 %.
  Guessing the entering span's state from what the window holds (d'Alembert continuation of the
  front boundary's motion, its static extension, a copy of the last span, a one-way driven ghost
  span) did not help: the force still differed by 2.3 N rms or more, against 0.45 N with the full
  mesh's state given.
- behind, each slide cuts off the ringing wake (damping ratio 0.005: a wave lives for seconds); the
  dashpot sends nothing forward where the wake beyond would send waves at c to the pantograph. 9
  behind and 9 ahead: sigma +0.19 / +3.9 / +0.17 % (the front then dominates at 320 km/h). Both
  long: 9 + 13 ahead (23 spans) meets the acceptance on 100 spans (worst 0.71 %) but not on 200
  (320 km/h: sigma -1.26 %, statistical minimum +1.86 %); 12 + 13 meets it on 100 spans with
  little margin (280 km/h: sigma -0.44 %, statistical minimum +0.88 %), 12 + 17 does not (280
  km/h: actual minimum +1.10 %). The errors fall with the window, not smoothly: the largest sigma
  error of a 2-span section on spans 20-57 of 100 spans at 320 km/h is 1.20 / 0.64 / 0.41 % with
  9 + 13 / 12 + 13 / 14 + 15 spans.
- a graded damping layer behind (mass-proportional, 20 1/s at the end over 2 spans) fixes neither:
  with 4 + 5 it brought 100 spans to -0.08 / +0.26 / +0.66 % in sigma but made 24 spans worse
  (280 km/h: +0.7 -> +1.6 %), with 9 + 13 it is no better (280 km/h: sigma -0.64 %, minimum
  +1.31 %); with 4 + 12, 320 km/h: minimum -1.57 %. One at the front (12-span window) made it worse.
- the line's anchors: the full meshes of 100 and 200 spans agree on spans 49-51 to 1e-3 % in every
  statistic (the front anchor's reflection reaches only the last ~25 spans: 0.1-1.1 N rms of force
  14-18 spans before the end), so the 100-span reference holds no physics a window could not carry
  there. The product's own section moves, though: the central spans of a 200-span line against those
  of a 100-span one differ by +0.21 / +0.14 / -0.32 % in sigma and up to 0.80 / 0.22 / 1.03 % in a
  statistic (the start's transient and the rear anchor's echoes still reach 49 spans in), the size
  of the window's remaining errors.
Away from the central spans the match is looser: at 320 km/h on 100 spans the sigma of every 2-span
section is within 0.41 % up to span 61, within 0.85 % on spans 62-87 and off by 1.1-1.6 % on the
last 10 spans, where the full mesh carries the front anchor's reflection and the window does not
reach the anchor yet (200 spans: within 0.85 % on spans 20-100, 1.5 % near the end).

The plant holds parameters and caches only; ``initial_state()`` returns the static state and
``step(state, u)`` a new state and the outputs. What bounds a step (bench/plant.py on this 2-core
machine, CPU per step at 280-360 km/h; its speed varies up to 2x from minute to minute, so the best of
several runs). 12 spans, 4608 DOFs: with PlantScenario.kernel 'blas' (the default) 0.118-0.139 ms:
about 80 us are BLAS passes over the whole mesh. The banded solve is 48 us (two unit-diagonal dtbsv
sweeps without divisions, banded.py): a sweep is latency-bound, each row waits for the one before,
and OpenBLAS calls its 5-term dot/axpy kernel once per row (~5 ns). The right-hand side is 17 us
(the predictor, a dgemm on the state, and the product with K alone, newmark.py), the
velocity/acceleration update 9.5 us (dgemm + dger), plus three vector passes. With kernel 'numba'
(compiled.py) 0.069-0.089 ms: the same passes are two compiled loops, the free response (predictor,
product with K, both sweeps with the last five rows in registers, so a row waits for one
multiply-add) 20-30 us and the rate update 3-6 us. The rest, 40-55 us with either kernel, is small
work: the active set costs 3 us without slack droppers and 11-15 us with 1-3 of them (most steps at
280-360 km/h), the dropper tensions 2 us, the contact element's cached columns ~12 us per step
amortised (a batch of 8 elements, ~0.6 ms, every 45 steps at 320 km/h), and ~25 numpy and BLAS calls
on small arrays 0.3-1 us each. numba costs 0.35-0.5 s per process (its import 0.15-0.22 s, loading
the cached kernels 0.2-0.3 s; the first run ever compiles them, 0.9-1.2 s) and ~105 MB of RSS: it
pays from ~8000 steps on, or where a step's latency counts (paced runs), so 'blas' stays the default.

The 30-span window (11522 DOFs, 320 km/h, the best of 2 x 3 runs, start / middle section of a
100-span line): with 'numba' 0.135 / 0.128 ms (0.197 / 0.169 before the two changes below), with
'blas' 0.29 / 0.28 ms (0.32 / 0.31).
Nothing of the small work grows with the mesh: 150 droppers instead of 60 cost 0.2 us more in the
tensions and the slack test (every dropper must be tested, one compiled pass each: fmin, CSR
product, dgemv), the 101 support uplifts 0.4 us, the window's first span 0.35 us. Yet the small work
took ~75 us instead of ~45, because the compiled loops streamed 2.2 MB a step (K's band 1 MB, the
factor 0.6 MB, the old and the new state 0.55 MB), more than a core's 2 MB of L2, and the Python
work's own memory (the interpreter's, the caches' small arrays) came back from L3 every step: on 12
spans, streaming 1.5 / 3 MB more a step raises the small work by 23 / 33 us. Now the loops read
row j's numbers (K's band, the factor's column and row, D^-2) from a table of the distinct rows and an
index (compiled.CompiledBandedFactor.row_table, from ROW_TABLE_FROM_BYTES = 1 MB of rows on; below,
the index would cost more than it saves: ~6 us on 12 spans): the spans repeat and so, to the last
bit, does the factor away from the ends, 165 kinds of row on 30 spans, 28 kB; the same numbers bit
for bit. The small work is back to 44 us (in-process A/B: the step 37 us faster). And the window's
middle section keeps the contact elements of the span it rides (contact.ContactSolver.keep_elements),
built on its first pass only, the same batches bit for bit (~12 us a step). What is left above the 12-span step is the mesh passes themselves:
the free response ~6.5 ns a row (throughput-bound, ~30 loads a row; 70-77 us), the rate update
9-12 us, and the state's 0.55 MB still streamed.
"""
import math
import operator
import typing

import numpy as np
from scipy.linalg.blas import daxpy as _daxpy, dgemv as _dgemv

from panto_msgs_py.errors import PantoInputError
from panto_sim.catenary import DOFS_PER_NODE, Catenary, hermite_shape, hermite_shape_slope
from panto_sim.compiled import NEWMARK_BY_KERNEL
from panto_sim.contact import ActiveSetNotSettled, ContactSolver
from panto_sim.newmark import NewmarkCoefficients, PantographNewmark


class PlantDivergedError(RuntimeError):
    """The integration produced a non-finite or runaway state."""


class PlantState(typing.NamedTuple):
    step: int
    y: np.ndarray        # catenary [u, v, a] stacked: displacement from the static state, velocity, acceleration
    q: np.ndarray        # pantograph mass displacements from their initial static positions, m
    qd: np.ndarray
    qdd: np.ndarray
    slack: frozenset     # indices of slack droppers (warm start of the active set), counted in the mesh
    first_span: int = 0  # first span of the line in the mesh: 0 for the full mesh, the window's start otherwise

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


class StepOutputs(typing.NamedTuple):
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


class MeshSection:
    """The meshed spans of the line (all of them, or a window) with their step solvers and gathers.

    ``open_ends`` (left, right): which ends are window boundaries (absorbing) rather than anchors.
    A window of the same ends is the same mesh wherever it lies (the spans repeat), so one section
    serves every position of the window.
    """

    def __init__(self, plant, open_ends):
        line, scenario = plant.line, plant.scenario
        self.open_ends = open_ends
        self.catenary = catenary = Catenary(line, plant.mesh_spans, scenario.element_length_m, open_ends)
        alpha, beta_r = line.rayleigh_coefficients()
        self.catenary_newmark = NEWMARK_BY_KERNEL[scenario.kernel](catenary.K, catenary.M, alpha, beta_r,
                                                                   plant.newmark, catenary.boundary_damping)
        self.dropper_tension0 = catenary.static.dropper_tension_N
        self.contact = ContactSolver(catenary, self.catenary_newmark.factor, plant.kc, plant.kd)
        self.support_gather = np.maximum(catenary.support_cw, 0)
        self.support_pinned = np.flatnonzero(catenary.support_cw < 0)
        self.nodes_per_span = catenary.mesh.element_count // plant.mesh_spans
        if all(open_ends):          # a window's middle section: the pantograph rides its same span after every slide
            self.contact.keep_elements(self.nodes_per_span)


class Plant:
    """Pantograph on a finite-element catenary, stepping at ``scenario.dt_s``."""

    def __init__(self, line, pantograph, scenario, start_position_m=None):
        self.line = line
        self.pantograph = pantograph
        self.scenario = scenario
        self.dt = dt = scenario.dt_s
        self.newmark = coefficients = NewmarkCoefficients.of(dt, scenario.newmark_beta, scenario.newmark_gamma)

        self.line_length_m = line.span_m * scenario.spans        # = the last node of the full mesh, exactly
        span = line.span_m
        self.start_position_m = 0.5 * span if start_position_m is None else float(start_position_m)
        self.end_position_m = self.line_length_m - 0.5 * span
        if not 0.0 < self.start_position_m < self.end_position_m:
            raise PantoInputError(f'start position {self.start_position_m:g} m must lie in (0, {self.end_position_m:g}) m')
        self.speed = scenario.speed_m_per_s
        self.total_steps = int(np.floor((self.end_position_m - self.start_position_m) / (self.speed * dt) + 1e-9))

        self.uplift_force_N = pantograph.uplift_force(scenario.speed_kmh)
        self.pantograph_newmark = PantographNewmark(pantograph, self.uplift_force_N, coefficients)
        self.n_masses = pantograph.mass_count
        self.kc = line.contact_stiffness_N_per_m
        self.kd = line.dropper_stiffness_N_per_m

        # The meshed part of the line: all of it, or a window of spans that slides with the pantograph.
        self.mesh_spans = mesh_spans = min(scenario.window_spans, scenario.spans) if scenario.mesh == 'window' \
            else scenario.spans
        self.sections = {}          # MeshSection by open ends (left, right), built on first use
        self._shifts = {}
        first = self.section(self.first_span_at(self.start_position_m))
        self._fixed_section = first if mesh_spans == scenario.spans else None     # the full mesh never slides
        self.catenary, self.catenary_newmark, self.contact = first.catenary, first.catenary_newmark, first.contact
        self.dropper_tension0 = first.dropper_tension0
        self.support_positions_m = line.span_m * np.arange(scenario.spans + 1) if mesh_spans < scenario.spans \
            else self.catenary.mesh.node_x[self.catenary.mesh.support_nodes]
        self._initial_u, self._initial_head_height = self._static_contact()
        self._initial_penetration = self.uplift_force_N / self.kc

    # -- the meshed section -------------------------------------------------------------------
    @property
    def window_spans_behind(self):
        """Whole spans of the window behind the one the pantograph rides in: (window_spans - 1) // 2, so the
        longer part is ahead, where the precursor runs (faster than the train); the default 30-span window
        has 14 behind and 15 ahead (the module docstring: both ends need them)."""
        return (self.mesh_spans - 1) // 2

    def first_span_at(self, x):
        """First span of the mesh while the contact point is at x: 0 for the full mesh; for a window
        ``window_spans_behind`` spans before the pantograph's, within the line."""
        if self.mesh_spans == self.scenario.spans:
            return 0
        span_index = int(x // self.line.span_m)
        return min(max(span_index - self.window_spans_behind, 0), self.scenario.spans - self.mesh_spans)

    def section(self, first_span):
        """The mesh with its solvers for a window starting at ``first_span`` (built once per kind of ends)."""
        open_ends = (first_span > 0, first_span + self.mesh_spans < self.scenario.spans)
        section = self.sections.get(open_ends)
        if section is None:
            section = self.sections[open_ends] = MeshSection(self, open_ends)
        return section

    def _shift(self, y, slack, old_first, new_first):
        """State and slack set of the window at ``old_first`` carried to the window at ``new_first``.

        The spans both windows share keep their state; a span entering the window starts at the static
        state (ahead of the pantograph, where the waves reaching it were absorbed at the window's end);
        a span leaving it behind is dropped with the waves still in it.
        """
        old, new = self.section(old_first), self.section(new_first)
        key = (old.open_ends, new.open_ends, new_first - old_first)
        gather = self._shifts.get(key)
        if gather is None:
            nodes_shift = (new_first - old_first) * old.nodes_per_span
            full = old.catenary.free_dofs
            moved = full - DOFS_PER_NODE * nodes_shift
            keep = (moved >= 0) & (moved < new.catenary.full_dof_count)
            target = np.full(len(full), -1)
            target[keep] = new.catenary.reduced_index[moved[keep]]
            keep = target >= 0
            n_old, n_new = old.catenary.dof_count, new.catenary.dof_count
            source = np.flatnonzero(keep)
            gather = (np.concatenate([source + b * n_old for b in range(3)]),
                      np.concatenate([target[keep] + b * n_new for b in range(3)]))
            self._shifts[key] = gather
        source, target = gather
        y_new = np.zeros(3 * new.catenary.dof_count)
        y_new[target] = y[source]
        dropper_shift = (new_first - old_first) * len(self.line.dropper_positions_m)
        droppers = len(new.dropper_tension0)
        return y_new, frozenset(j - dropper_shift for j in slack if 0 <= j - dropper_shift < droppers)

    # -- geometry ---------------------------------------------------------------------------
    def contact_position(self, step):
        return self.start_position_m + self.speed * self.dt * step

    def unevenness(self, x):
        """Contact-wire unevenness y(x) = A/2 (1 - cos(2 pi x / lambda)), Zhang et al. 2019 Eq. (26)."""
        amplitude = self.scenario.unevenness_amplitude_m
        if amplitude == 0.0:
            return 0.0
        return 0.5 * amplitude * (1.0 - np.cos(2.0 * np.pi * x / self.scenario.unevenness_wavelength_m))

    def unevenness_slope(self, x):
        amplitude = self.scenario.unevenness_amplitude_m
        if amplitude == 0.0:
            return 0.0
        wavelength = self.scenario.unevenness_wavelength_m
        return 0.5 * amplitude * 2.0 * np.pi / wavelength * np.sin(2.0 * np.pi * x / wavelength)

    def _wire_slope(self, x, state):
        section = self.section(state.first_span)
        element, xi, length = section.catenary.contact_element(x - state.first_span * self.line.span_m)
        contact = section.contact.element(element)
        slope = hermite_shape_slope(xi, length) * contact.mask
        return (float(slope @ (contact.static_local + state.u[contact.safe_dofs] * contact.mask))
                + self.unevenness_slope(x))

    def _support_uplift(self, section, u, first_span):
        uplift = u[section.support_gather]          # one gather; the pinned anchors are then set to 0
        uplift[section.support_pinned] = 0.0
        if self.mesh_spans == self.scenario.spans:
            return uplift
        line_uplift = np.zeros(self.scenario.spans + 1)     # supports outside the window: at rest
        line_uplift[first_span:first_span + len(uplift)] = uplift
        return line_uplift

    # -- state --------------------------------------------------------------------------------
    def _static_contact(self):
        """Catenary deflection under the uplift force at the start, and the collector height pressing on it.

        The collector sits uplift / k_c above the deflected wire: then the contact force equals the uplift.
        """
        x = self.contact_position(0)
        x_mesh = x - self.first_span_at(x) * self.line.span_m
        element, xi, length = self.catenary.contact_element(x_mesh)
        contact = self.contact.element(element)
        shape = hermite_shape(xi, length) * contact.mask
        safe_dofs = contact.safe_dofs
        load = np.zeros(self.catenary.dof_count)
        np.add.at(load, safe_dofs, shape * self.uplift_force_N)
        u0, _ = self.catenary.static_deflection(load)
        wire = self.catenary.static_height(x_mesh) + self.unevenness(x) + float(shape @ u0[safe_dofs])
        return u0, wire + self.uplift_force_N / self.kc

    def initial_state(self):
        """Static equilibrium of catenary and pantograph pressed together by the uplift force.

        The contact force then equals the uplift force and all accelerations are zero.
        """
        n = self.catenary.dof_count
        zeros = np.zeros(self.n_masses)
        return PlantState(step=0, y=np.concatenate([self._initial_u, np.zeros(2 * n)]), q=zeros.copy(),
                          qd=zeros.copy(), qdd=zeros.copy(), slack=frozenset(),
                          first_span=self.first_span_at(self.contact_position(0)))

    def initial_outputs(self, state):
        x = self.contact_position(0)
        return StepOutputs(
            step=0, time_s=0.0, position_m=x, wire_height_m=self._initial_head_height - self._initial_penetration,
            wire_slope=self._wire_slope(x, state),
            contact_force_N=self.uplift_force_N, collector_acceleration_m_per_s2=0.0,
            pantograph_displacement_m=state.q.copy(), pantograph_velocity_m_per_s=state.qd.copy(),
            pantograph_acceleration_m_per_s2=state.qdd.copy(),
            support_uplift_m=self._support_uplift(self.section(state.first_span), state.u, state.first_span),
            applied_force_N=0.0, in_contact=True, slack_droppers=0, active_set_iterations=0)

    def prebuild_contact(self, last_step, max_elements=4096):
        """Build the contact data of every element the pantograph crosses up to ``last_step`` (full mesh),
        so that a paced (real-time) run does no first-time work on its loop's path; bit-identical
        results. Returns the elements built (0 for a window mesh or a path of more than
        ``max_elements``, ~12 kB each: those build on the way, as always)."""
        if self._fixed_section is None:
            return 0
        first = self.catenary.contact_element(self.contact_position(0))[0]
        last = self.catenary.contact_element(self.contact_position(min(last_step, self.total_steps)))[0]
        if last - first + 1 > max_elements:
            return 0
        self.contact.prebuild_elements(first, last)
        return last - first + 1

    # -- the time step ------------------------------------------------------------------------
    def step(self, state, actuator_force_N):
        """Advance one step of ``dt`` with the force ``actuator_force_N`` on the last mass.

        The hot path of every run. Besides the passes over the whole mesh (the solve, the
        right-hand side and the rate update: about 2/3 of the time with kernel 'blas', 1/3 with
        'numba', see the module docstring), it works on Python floats for the scalars and calls
        numpy only on whole vectors or on small cached matrices: every small numpy call costs 0.3-1 us.
        """
        force = float(actuator_force_N)
        if not math.isfinite(force):
            raise PantoInputError(f'actuator force {actuator_force_N!r} N is not finite')
        first_span = state.first_span
        section = self._fixed_section or self.section(first_span)
        catenary_newmark, pantograph_newmark, contact_solver = section.catenary_newmark, self.pantograph_newmark, \
            section.contact
        n = catenary_newmark.size
        y = np.ascontiguousarray(state.y, dtype=float)
        if y.shape != (3 * n,):
            raise ValueError(f'state vector of shape {y.shape}, expected ({3 * n},)')
        step = state.step + 1

        # Free catenary response (no contact or slack forces), computed straight into the new state,
        # where the corrections are then added: u_{n+1} = u_free + K_eff^{-1} (N^T F + slack pairs).
        # The new state gets fresh memory: callers keep old states.
        y_new = np.empty(3 * n)
        u_new = catenary_newmark.free_response(y, y_new[:n])

        # Free pantograph response: one small matrix on [q, qd, qdd, u, 1, F] (newmark.pantograph_update_matrix),
        # its head row first, on floats.
        pantograph_in = [*state.q.tolist(), *state.qd.tolist(), *state.qdd.tolist(), force, 1.0]
        head_free = sum(map(operator.mul, pantograph_newmark.free_head, pantograph_in))

        x = self.start_position_m + self.speed * self.dt * step          # contact_position(step)
        element, xi, length, contact = contact_solver.contact_element(x - first_span * self.line.span_m)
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
        wire_free = (n0 * s0 + n1 * s1 + n2 * s2 + n3 * s3) + self.unevenness(x) + (n0 * w0 + n1 * w1 + n2 * w2 + n3 * w3)
        penetration_free = self._initial_head_height + head_free - wire_free
        wire_compliance = float(contact.local_columns.dot(shape).dot(shape))      # N K_eff^{-1} N^T
        contact_compliance = pantograph_newmark.head_compliance + wire_compliance

        tension_free = contact_solver.free_tensions(u_new)
        try:
            contact_force, slack, corrections, wire_shift, iterations = contact_solver.solve(
                penetration_free, contact_compliance, shape, (n0, n1, n2, n3), contact, tension_free, state.slack)
        except ActiveSetNotSettled as error:
            raise PlantDivergedError(f'the plant diverged at step {step} (t = {step * self.dt:.4f} s): '
                                     f'{error}') from None

        if contact_force != 0.0:       # u += F K_eff^{-1} N^T on the element's window, one BLAS call
            _dgemv(contact_force, contact.columns, shape, beta=1.0, y=u_new[contact.lo:contact.hi], overwrite_y=1)
        for j, correction in zip(slack, corrections):
            record = contact_solver.dropper(j)
            _daxpy(record.values, u_new[record.lo:record.hi], a=correction)
        catenary_newmark.update_rates(y, y_new)

        pantograph_in.append(contact_force)
        pantograph_new = pantograph_newmark.update.dot(pantograph_in)      # .dot: @ costs 1 us more on small arrays
        m = self.n_masses
        q_new, qd_new, qdd_new = pantograph_new[:m], pantograph_new[m:2 * m], pantograph_new[2 * m:]
        q_values = q_new.tolist()
        if not (math.isfinite(contact_force) and all(map(math.isfinite, q_values))) or abs(q_values[0]) > 10.0:
            raise PlantDivergedError(f'the plant diverged at step {step} (t = {step * self.dt:.4f} s): '
                                     f'collector displacement {q_values[0]!r} m, contact force {contact_force!r} N')
        new_state = PlantState(step=step, y=y_new, q=q_new, qd=qd_new, qdd=qdd_new, slack=frozenset(slack),
                               first_span=first_span)
        # Slope of the wire (catenary.hermite_shape_slope) at the contact point, in the new state.
        w0, w1, w2, w3 = u_new[contact.safe_dofs].tolist()
        slope = ((6 * xi2 - 6 * xi) / length * m0 * (s0 + w0 * m0) + (1 - 4 * xi + 3 * xi2) * m1 * (s1 + w1 * m1)
                 + (6 * xi - 6 * xi2) / length * m2 * (s2 + w2 * m2) + (3 * xi2 - 2 * xi) * m3 * (s3 + w3 * m3)
                 + self.unevenness_slope(x))
        outputs = StepOutputs(
            step=step, time_s=step * self.dt, position_m=x,
            wire_height_m=wire_free + wire_compliance * contact_force + wire_shift,
            wire_slope=slope,
            contact_force_N=contact_force, collector_acceleration_m_per_s2=float(qdd_new[0]),
            pantograph_displacement_m=q_new, pantograph_velocity_m_per_s=qd_new,
            pantograph_acceleration_m_per_s2=qdd_new, support_uplift_m=self._support_uplift(section, u_new, first_span),
            applied_force_N=force, in_contact=contact_force > 0.0, slack_droppers=len(slack),
            active_set_iterations=iterations)
        if self._fixed_section is None:
            next_first_span = self.first_span_at(x)
            if next_first_span != first_span:        # the window slides on by a span
                y_shifted, slack_shifted = self._shift(y_new, new_state.slack, first_span, next_first_span)
                new_state = new_state._replace(y=y_shifted, slack=slack_shifted, first_span=next_first_span)
        return new_state, outputs
