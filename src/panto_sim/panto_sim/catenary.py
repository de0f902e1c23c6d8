"""Finite-element model of a simple chain catenary in the vertical plane.

Contact wire (CW) and messenger wire (MW) are Euler-Bernoulli beams under constant axial tension:
each element has the bending stiffness EI/L^3 [...], the geometric (string) stiffness T/(30 L) [...]
and the consistent mass rho L/420 [...] of a two-node Hermite beam (Przemieniecki; Zhang et al.
2019, Fig. 4). Droppers are bars joining the two wires that carry tension only; registration
(steady) arms are lumped masses on the CW with a vertical spring to ground; messenger supports are
springs to ground; the CW and MW are pinned at the two anchors at the ends of the line.

Static equilibrium follows the design-height method: the CW is held at its design profile (pre-sag
parabola, zero at the supports) at every dropper and steady arm, which gives the dropper tensions;
the MW, held at the encumbrance at the supports, then carries those tensions, which gives its sag and
so the dropper lengths. Dynamics are written in deviations from that static state, so the dynamic
matrices are linear and constant; the only nonlinearity of the catenary, slackening droppers, is
a correction force applied where a dropper's tension T0 + k_d (w_MW - w_CW) would go negative.

DOF numbering: node i carries [w_CW, theta_CW, w_MW, theta_MW] at global indices 4i..4i+3, so the
matrices are banded (half-bandwidth 7) and factorise in O(n).
"""
import dataclasses
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from panto_msgs_py.errors import PantoInputError

GRAVITY_M_PER_S2 = 9.81
DOFS_PER_NODE = 4
CW_W, CW_THETA, MW_W, MW_THETA = range(4)


def beam_element_matrices(length, EI, tension, mass_per_length):
    """Stiffness (bending + geometric) and consistent mass of one tensioned Hermite beam element.

    Local DOFs [w_i, theta_i, w_j, theta_j].
    """
    L = length
    bending = EI / L ** 3 * np.array([[12, 6 * L, -12, 6 * L],
                                      [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                                      [-12, -6 * L, 12, -6 * L],
                                      [6 * L, 2 * L * L, -6 * L, 4 * L * L]])
    geometric = tension / (30 * L) * np.array([[36, 3 * L, -36, 3 * L],
                                               [3 * L, 4 * L * L, -3 * L, -L * L],
                                               [-36, -3 * L, 36, -3 * L],
                                               [3 * L, -L * L, -3 * L, 4 * L * L]])
    mass = mass_per_length * L / 420 * np.array([[156, 22 * L, 54, -13 * L],
                                                 [22 * L, 4 * L * L, 13 * L, -3 * L * L],
                                                 [54, 13 * L, 156, -22 * L],
                                                 [-13 * L, -3 * L * L, -22 * L, 4 * L * L]])
    return bending + geometric, mass


def hermite_shape(xi, length):
    """Cubic Hermite shape functions N(xi) for [w_i, theta_i, w_j, theta_j], 0 <= xi <= 1."""
    xi2 = xi * xi
    xi3 = xi2 * xi
    return np.array([1 - 3 * xi2 + 2 * xi3, length * (xi - 2 * xi2 + xi3), 3 * xi2 - 2 * xi3, length * (xi3 - xi2)])


def hermite_shape_slope(xi, length):
    """dN/dx of :func:`hermite_shape` (slope of the interpolated wire), 0 <= xi <= 1."""
    xi2 = xi * xi
    return np.array([(6 * xi2 - 6 * xi) / length, 1 - 4 * xi + 3 * xi2, (6 * xi - 6 * xi2) / length, 3 * xi2 - 2 * xi])


@dataclasses.dataclass(frozen=True)
class CatenaryMesh:
    """Node positions along the line and the nodes that carry droppers and supports."""

    node_x: np.ndarray
    support_nodes: np.ndarray      # every mast, including the two anchors at the ends
    dropper_nodes: np.ndarray
    span_m: float
    spans: int

    @property
    def node_count(self):
        return len(self.node_x)

    @property
    def element_count(self):
        return len(self.node_x) - 1


def build_mesh(line, spans, element_length):
    """Mesh ``spans`` spans: nodes at supports and droppers, each gap cut into equal elements <= element_length."""
    if element_length > line.span_m:
        raise PantoInputError(f'element_length={element_length:g} m must not exceed span_m={line.span_m:g} m')
    key_points = [0.0, *line.dropper_positions_m, line.span_m]
    span_x = [0.0]
    for a, b in zip(key_points, key_points[1:]):
        pieces = max(1, math.ceil((b - a) / element_length - 1e-9))
        span_x.extend(a + (b - a) * np.arange(1, pieces + 1) / pieces)
    span_x = np.asarray(span_x)
    per_span = len(span_x) - 1
    node_x = np.concatenate([span_x[:-1] + s * line.span_m for s in range(spans)] + [[spans * line.span_m]])
    dropper_local = np.searchsorted(span_x, np.asarray(line.dropper_positions_m) - 1e-9)
    dropper_nodes = (dropper_local[None, :] + per_span * np.arange(spans)[:, None]).ravel()
    support_nodes = per_span * np.arange(spans + 1)
    return CatenaryMesh(node_x=node_x, support_nodes=support_nodes, dropper_nodes=dropper_nodes,
                        span_m=line.span_m, spans=spans)


@dataclasses.dataclass(frozen=True)
class StaticState:
    """Static equilibrium under gravity with the contact wire at its design heights."""

    contact_wire_shape: np.ndarray      # (nodes, 2): height [m] and slope of the CW, relative to support level
    messenger_wire_shape: np.ndarray    # (nodes, 2): height and slope of the MW
    dropper_tension_N: np.ndarray       # static tension of each dropper
    dropper_length_m: np.ndarray
    steady_arm_force_N: np.ndarray      # static upward force of each steady arm / anchor on the CW


class Catenary:
    """Assembled catenary: reduced dynamic matrices M, K and the static state. Immutable."""

    def __init__(self, line, spans, element_length, open_ends=(False, False)):
        """``open_ends`` (left, right): True makes that end the boundary of a window cut out of a longer line
        (plant.py, mesh 'window') instead of an anchor: both wires stay free there, the end support
        keeps its steady arm and messenger support, and ``boundary_damping`` holds the dashpots that
        absorb the waves leaving the window."""
        self.line = line
        self.open_ends = open_ends = (bool(open_ends[0]), bool(open_ends[1]))
        self.mesh = mesh = build_mesh(line, spans, element_length)
        n_nodes = mesh.node_count
        self.full_dof_count = DOFS_PER_NODE * n_nodes

        cw_k, cw_m = _wire_matrices(mesh, line.contact_wire)
        mw_k, mw_m = _wire_matrices(mesh, line.messenger_wire)
        cw_dofs = _wire_dof_map(n_nodes, CW_W)
        mw_dofs = _wire_dof_map(n_nodes, MW_W)
        stiffness = _embed(cw_k, cw_dofs, self.full_dof_count) + _embed(mw_k, mw_dofs, self.full_dof_count)
        mass = _embed(cw_m, cw_dofs, self.full_dof_count) + _embed(mw_m, mw_dofs, self.full_dof_count)

        cw_w = DOFS_PER_NODE * np.arange(n_nodes) + CW_W
        mw_w = DOFS_PER_NODE * np.arange(n_nodes) + MW_W
        self.dropper_cw_full = cw_w[mesh.dropper_nodes]
        self.dropper_mw_full = mw_w[mesh.dropper_nodes]
        kd = line.dropper_stiffness_N_per_m
        rows = np.concatenate([self.dropper_cw_full, self.dropper_mw_full, self.dropper_cw_full, self.dropper_mw_full])
        cols = np.concatenate([self.dropper_cw_full, self.dropper_mw_full, self.dropper_mw_full, self.dropper_cw_full])
        values = np.concatenate([np.full(2 * len(self.dropper_cw_full), kd), np.full(2 * len(self.dropper_cw_full), -kd)])
        stiffness = stiffness + sp.csr_matrix((values, (rows, cols)), shape=stiffness.shape)

        # Supports with a steady arm: every mast but the anchors; an open end is a mast inside the line.
        interior = mesh.support_nodes[slice(0 if open_ends[0] else 1, None if open_ends[1] else -1)]
        point_stiffness = np.zeros(self.full_dof_count)
        point_mass = np.zeros(self.full_dof_count)
        point_stiffness[cw_w[interior]] += line.steady_arm_stiffness_N_per_m
        point_stiffness[mw_w[interior]] += line.messenger_support_stiffness_N_per_m
        point_mass[cw_w[interior]] += line.steady_arm_mass_kg
        np.add.at(point_mass, self.dropper_cw_full, line.dropper_contact_clamp_mass_kg)
        np.add.at(point_mass, self.dropper_mw_full, line.dropper_messenger_clamp_mass_kg)
        stiffness = stiffness + sp.diags(point_stiffness)
        mass = mass + sp.diags(point_mass)

        # The anchors at both ends pin both wires vertically (an open end is not an anchor).
        anchors = mesh.support_nodes[[end for end, is_open in zip((0, -1), open_ends) if not is_open]]
        constrained = np.concatenate([cw_w[anchors], mw_w[anchors]])
        free = np.setdiff1d(np.arange(self.full_dof_count), constrained)
        self.free_dofs = free
        self.reduced_index = np.full(self.full_dof_count, -1)
        self.reduced_index[free] = np.arange(len(free))
        self.K = stiffness.tocsr()[free][:, free].tocsr()
        self.M = mass.tocsr()[free][:, free].tocsr()
        self.K.sort_indices()
        self.M.sort_indices()
        self.dropper_cw = self.reduced_index[self.dropper_cw_full]
        self.dropper_mw = self.reduced_index[self.dropper_mw_full]
        self.support_cw = self.reduced_index[cw_w[mesh.support_nodes]]   # -1 at the pinned anchors
        # Dashpot sqrt(T rho) on each wire's w at an open end: the force a semi-infinite taut string
        # exerts on its end, T w' = -sqrt(T rho) w_t for a wave leaving along it (d'Alembert), so the
        # wave leaves the window without reflection (a viscous absorbing boundary, Lysmer & Kuhlemeyer
        # 1969; bending and the dropper coupling make it approximate). None without open ends.
        self.boundary_damping = None
        if any(open_ends):
            dashpots = np.zeros(self.full_dof_count)
            for end, is_open in zip((0, -1), open_ends):
                if is_open:
                    node = mesh.support_nodes[end]
                    for dofs, wire in ((cw_w, line.contact_wire), (mw_w, line.messenger_wire)):
                        dashpots[dofs[node]] += math.sqrt(wire.tension_N * wire.mass_per_m_kg)
            self.boundary_damping = sp.diags(dashpots[free]).tocsr()
        self.static = _static_equilibrium(line, mesh, cw_k, mw_k)

    @property
    def dof_count(self):
        return len(self.free_dofs)

    def contact_element(self, x):
        """Element index and local coordinate xi of the CW point at along-track position x."""
        node_x = self.mesh.node_x
        if not node_x[0] <= x <= node_x[-1]:
            raise PantoInputError(f'contact position {x:.3f} m is outside the line [0, {node_x[-1]:g}] m')
        element = min(int(np.searchsorted(node_x, x, side='right')) - 1, self.mesh.element_count - 1)
        length = node_x[element + 1] - node_x[element]
        return element, (x - node_x[element]) / length, length

    def element_cw_dofs(self, element):
        """Reduced indices of [w_i, theta_i, w_j, theta_j] of the CW in an element (-1 where pinned)."""
        full = np.array([DOFS_PER_NODE * element + CW_W, DOFS_PER_NODE * element + CW_THETA,
                         DOFS_PER_NODE * (element + 1) + CW_W, DOFS_PER_NODE * (element + 1) + CW_THETA])
        return self.reduced_index[full]

    def static_height(self, x):
        """Static height of the contact wire at x, m (Hermite interpolation of the static shape)."""
        element, xi, length = self.contact_element(x)
        shape = self.static.contact_wire_shape
        local = np.array([shape[element, 0], shape[element, 1], shape[element + 1, 0], shape[element + 1, 1]])
        return float(hermite_shape(xi, length) @ local)

    def static_deflection(self, load, with_slack=True, max_iterations=50):
        """Static deviation u from the static state under ``load`` (reduced DOFs), slack droppers exact.

        For a slack set S the dropper springs of S are taken out of K and their static tension T0
        put back as a load: (K - k_d sum_S d d^T) u = f + sum_S T0 d, with d = e_MW - e_CW. The set
        is updated from the tensions T0 + k_d d^T u until it repeats (an active-set iteration; a
        plain fixed point on the correction force converges like k_d / (k_d + k_wire) ~ 0.95 per
        iteration here, too slowly). Returns (u, slack mask).
        """
        kd = self.line.dropper_stiffness_N_per_m
        tension0 = self.static.dropper_tension_N
        slack = np.zeros(len(self.dropper_cw), dtype=bool)
        for _ in range(max_iterations):
            matrix = self.K
            rhs = np.asarray(load, dtype=float).copy()
            if slack.any():
                cw, mw = self.dropper_cw[slack], self.dropper_mw[slack]
                rows = np.concatenate([cw, mw, cw, mw])
                cols = np.concatenate([cw, mw, mw, cw])
                values = np.concatenate([np.full(2 * len(cw), -kd), np.full(2 * len(cw), kd)])
                matrix = matrix + sp.csr_matrix((values, (rows, cols)), shape=matrix.shape)
                np.add.at(rhs, mw, tension0[slack])
                np.add.at(rhs, cw, -tension0[slack])
            u = spla.spsolve(matrix.tocsc(), rhs)
            tension = tension0 + kd * (u[self.dropper_mw] - u[self.dropper_cw])
            new_slack = (tension < 0.0) if with_slack else slack
            if np.array_equal(new_slack, slack):
                return u, slack
            slack = new_slack
        raise PantoInputError(f'line {self.line.name}: the static slack-dropper set did not settle in {max_iterations} iterations')

    def point_load_stiffness(self, positions_m, force_N=100.0, with_slack=True):
        """Static stiffness F/w of the CW to an upward point load at each position (slack droppers handled)."""
        stiffness = []
        for x in np.atleast_1d(positions_m):
            element, xi, length = self.contact_element(float(x))
            dofs = self.element_cw_dofs(element)
            shape = hermite_shape(xi, length)
            keep = dofs >= 0
            load = np.zeros(self.dof_count)
            load[dofs[keep]] = shape[keep] * force_N
            displacement, _ = self.static_deflection(load, with_slack=with_slack)
            stiffness.append(force_N / float(shape[keep] @ displacement[dofs[keep]]))
        return np.asarray(stiffness)


def _wire_dof_map(n_nodes, w_offset):
    """Global indices of a wire's [w, theta] DOFs, node by node."""
    base = DOFS_PER_NODE * np.arange(n_nodes)
    return np.column_stack([base + w_offset, base + w_offset + 1]).ravel()


def _wire_matrices(mesh, wire):
    """Assemble one wire's stiffness and mass over its own 2-DOF-per-node numbering."""
    n = mesh.node_count
    lengths = np.diff(mesh.node_x)
    rows, cols, k_values, m_values = [], [], [], []
    unique_lengths, inverse = np.unique(np.round(lengths, 12), return_inverse=True)
    local = [beam_element_matrices(L, wire.EI_Nm2, wire.tension_N, wire.mass_per_m_kg) for L in unique_lengths]
    local_index = np.arange(4)
    for element, which in enumerate(inverse):
        dofs = 2 * element + local_index
        k_local, m_local = local[which]
        rows.append(np.repeat(dofs, 4))
        cols.append(np.tile(dofs, 4))
        k_values.append(k_local.ravel())
        m_values.append(m_local.ravel())
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    shape = (2 * n, 2 * n)
    return (sp.csr_matrix((np.concatenate(k_values), (rows, cols)), shape=shape),
            sp.csr_matrix((np.concatenate(m_values), (rows, cols)), shape=shape))


def _embed(matrix, dof_map, size):
    coo = matrix.tocoo()
    return sp.csr_matrix((coo.data, (dof_map[coo.row], dof_map[coo.col])), shape=(size, size))


def _gravity_load(mesh, wire):
    """Consistent nodal load of a wire's own weight on its [w, theta] DOFs (downward)."""
    n = mesh.node_count
    load = np.zeros(2 * n)
    weight = -wire.mass_per_m_kg * GRAVITY_M_PER_S2
    for element, L in enumerate(np.diff(mesh.node_x)):
        load[2 * element:2 * element + 4] += weight * np.array([L / 2, L * L / 12, L / 2, -L * L / 12])
    return load


def _solve_prescribed(stiffness, load, prescribed, values):
    """Solve K u = f + r with u[prescribed] = values; return (u, reactions r at prescribed DOFs)."""
    size = stiffness.shape[0]
    free = np.setdiff1d(np.arange(size), prescribed)
    K = stiffness.tocsr()
    u = np.zeros(size)
    u[prescribed] = values
    rhs = load[free] - K[free][:, prescribed] @ values
    u[free] = spla.spsolve(K[free][:, free].tocsc(), rhs)
    reactions = K[prescribed] @ u - load[prescribed]
    return u, reactions


def _static_equilibrium(line, mesh, cw_k, mw_k):
    """Design-height static state (see the module docstring)."""
    n = mesh.node_count
    x_in_span = np.mod(mesh.node_x, line.span_m)
    x_in_span[-1] = 0.0
    xi = x_in_span / line.span_m
    design_height = -line.presag_m * 4.0 * xi * (1.0 - xi)

    # Contact wire: own weight plus the clamp masses, held at design height at droppers and supports.
    cw_load = _gravity_load(mesh, line.contact_wire)
    cw_load[2 * mesh.dropper_nodes] -= line.dropper_contact_clamp_mass_kg * GRAVITY_M_PER_S2
    cw_load[2 * mesh.support_nodes[1:-1]] -= line.steady_arm_mass_kg * GRAVITY_M_PER_S2
    held = np.concatenate([mesh.dropper_nodes, mesh.support_nodes])
    order = np.argsort(held)
    held = held[order]
    cw_u, cw_reaction = _solve_prescribed(cw_k, cw_load, 2 * held, design_height[held])
    reaction_by_node = dict(zip(held.tolist(), cw_reaction.tolist()))
    dropper_tension = np.array([reaction_by_node[node] for node in mesh.dropper_nodes])
    steady_arm_force = np.array([reaction_by_node[node] for node in mesh.support_nodes])
    if np.any(dropper_tension <= 0):
        bad = int(np.argmin(dropper_tension))
        x_bad = mesh.node_x[mesh.dropper_nodes[bad]] % line.span_m
        raise PantoInputError(
            f'line {line.name}: the dropper at {x_bad:g} m in the span would push rather than hold the contact wire '
            f'(static tension {dropper_tension[bad]:.1f} N); check droppers.positions_m and contact_wire.presag_per_mille')

    # Messenger wire: own weight, its clamp masses and the dropper tensions, held at the encumbrance at supports.
    mw_load = _gravity_load(mesh, line.messenger_wire)
    mw_load[2 * mesh.dropper_nodes] -= line.dropper_messenger_clamp_mass_kg * GRAVITY_M_PER_S2 + dropper_tension
    mw_u, _ = _solve_prescribed(mw_k, mw_load, 2 * mesh.support_nodes, np.full(len(mesh.support_nodes), line.encumbrance_m))
    dropper_length = mw_u[2 * mesh.dropper_nodes] - cw_u[2 * mesh.dropper_nodes]
    if np.any(dropper_length <= 0.0):
        bad = int(np.argmin(dropper_length))
        x_bad = mesh.node_x[mesh.dropper_nodes[bad]] % line.span_m
        raise PantoInputError(
            f'line {line.name}: the messenger wire sags below the contact wire at the dropper at {x_bad:g} m '
            f'(length {dropper_length[bad]:.3f} m); increase encumbrance_m or the messenger tension')
    return StaticState(contact_wire_shape=cw_u.reshape(n, 2), messenger_wire_shape=mw_u.reshape(n, 2),
                       dropper_tension_N=dropper_tension, dropper_length_m=dropper_length,
                       steady_arm_force_N=steady_arm_force)
