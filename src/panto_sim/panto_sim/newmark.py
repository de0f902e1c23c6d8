"""Newmark integration of the catenary and of the lumped-mass pantograph (Bathe, Finite Element Procedures, 9.2.4).

``NewmarkCoefficients`` holds the integration constants a0..a5; ``CatenaryNewmark`` the linear part
of a catenary step (right-hand-side operator, factor of K_eff = K + a0 M + a1 C, update of velocity
and acceleration); ``PantographNewmark`` the pantograph's step (Eq. 2) as one small matrix.
"""
import typing

import numpy as np
import scipy.sparse
from scipy.linalg.blas import dgemm as _dgemm, dger as _dger

from panto_sim.banded import BandedCholesky, CsrProduct


class NewmarkCoefficients(typing.NamedTuple):
    """Newmark integration constants (Bathe 9.2.4) for the step ``dt`` and the parameters beta, gamma."""

    dt: float
    beta: float
    gamma: float
    a0: float
    a1: float
    a2: float
    a3: float
    a4: float
    a5: float

    @classmethod
    def of(cls, dt, beta, gamma):
        return cls(dt=dt, beta=beta, gamma=gamma, a0=1.0 / (beta * dt * dt), a1=gamma / (beta * dt),
                   a2=1.0 / (beta * dt), a3=1.0 / (2.0 * beta) - 1.0, a4=gamma / beta - 1.0,
                   a5=dt / 2.0 * (gamma / beta - 2.0))


class CatenaryNewmark:
    """The linear part of a catenary step with Rayleigh damping C = alpha M + beta K, on the stacked state [u, v, a]."""

    def __init__(self, K, M, rayleigh_alpha, rayleigh_beta, coefficients, boundary_damping=None):
        """``boundary_damping``: dashpots added to the Rayleigh damping (catenary.Catenary.boundary_damping), or None."""
        c = coefficients
        self.size = n = K.shape[0]
        # Effective stiffness K + a0 M + a1 C, factorised once (banded Cholesky, O(n) per solve).
        effective = K * (1.0 + c.a1 * rayleigh_beta) + M * (c.a0 + c.a1 * rayleigh_alpha)
        if boundary_damping is not None:
            effective = effective + boundary_damping * c.a1
        self.factor = BandedCholesky(effective)
        # The Newmark right-hand side r = M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a), with
        # C = alpha M + beta K + C_b, is written with K_eff = kappa K + mu M + a1 C_b
        # (kappa = 1 + a1 beta, mu = a0 + a1 alpha) so that only K, not M, is multiplied:
        #     u_free = K_eff^-1 r = P + K_eff^-1 (K Z + C_b Z_b),
        #     P = u + (a2 + alpha a4)/mu v + (a3 + alpha a5)/mu a     (the predictor: ~ u + dt v + dt^2/4 a),
        #     Z = beta t - kappa P,  Z_b = t - a1 P,  t = a1 u + a4 v + a5 a,
        # since K_eff P + K Z + C_b Z_b = mu M P + beta K t + C_b t = r. P, Z (and Z_b) are one small
        # dgemm on the stacked state; the product is K alone (1/3 of the entries of the operator
        # [M a0 + C a1, M a2 + C a4, M a3 + C a5] on [u, v, a]: 15 us instead of 35 us for 4608 DOFs),
        # and the solve returns the small correction to the predictor, so its round-off is relative
        # to that correction. Exact coefficients: P's u-coefficient (a0 + alpha a1)/mu is 1, Z's
        # beta a1 - kappa is -1 and Z_b's a1 - a1 is 0. Against the single operator: contact force
        # equal to 1e-12 of its peak over a 12-span run (measured when this form replaced that operator).
        kappa, mu = 1.0 + c.a1 * rayleigh_beta, c.a0 + c.a1 * rayleigh_alpha
        predictor_v, predictor_a = (c.a2 + rayleigh_alpha * c.a4) / mu, (c.a3 + rayleigh_alpha * c.a5) / mu
        columns = [[1.0, predictor_v, predictor_a],                                            # P
                   [-1.0, rayleigh_beta * c.a4 - kappa * predictor_v, rayleigh_beta * c.a5 - kappa * predictor_a]]  # Z
        operator = [K]
        if boundary_damping is not None:
            columns.append([0.0, c.a4 - c.a1 * predictor_v, c.a5 - c.a1 * predictor_a])     # Z_b
            dashpots = boundary_damping.tocsr(copy=True)
            dashpots.eliminate_zeros()
            operator.append(dashpots)
        self.predictor_coefficients = np.asfortranarray(np.array(columns).T)     # (3, 2 or 3): [u v a] -> [P Z Z_b]
        self.rhs_operator = CsrProduct(scipy.sparse.hstack(operator))             # [K C_b] on [Z; Z_b]
        self._combined = np.empty((n, len(columns)), order='F')                   # [P Z Z_b], reused every step
        self._predictor = self._combined[:, 0]
        self._corrector_input = self._combined.reshape(-1, order='F')[n:]         # [Z; Z_b], a view
        # Newmark update (Bathe 9.2.4) as [v, a]_{n+1} = [v a]_n @ B + (u_{n+1} - u_n) b^T, two BLAS
        # calls (dgemm, dger) instead of ~10 numpy passes and temporaries on n-vectors:
        #     a_{n+1} = a0 (u_{n+1} - u_n) - a2 v_n - a3 a_n,
        #     v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}) = a1 (u_{n+1} - u_n) - a4 v_n - a5 a_n.
        self._rates_old = np.asfortranarray([[-c.a4, -c.a2], [-c.a5, -c.a3]])
        self._rates_new = np.array([c.a1, c.a0])
        self._displacement_step = np.empty(n)

    def free_response(self, y, out):
        """u_free = K_eff^{-1} r(y) for the contiguous stacked state ``y``, into the n-vector ``out`` (see __init__)."""
        predictor = self.correction_load(y, out)
        self.factor.solve_in_place(out)
        return np.add(out, predictor, out=out)

    def correction_load(self, y, out):
        """K Z + C_b Z_b of the state ``y`` into ``out``; returns the predictor P (a view of a reused buffer)."""
        n = self.size
        combined = _dgemm(1.0, y.reshape(3, n).T, self.predictor_coefficients, beta=0.0, c=self._combined,
                          overwrite_c=1)
        if combined is not self._combined:            # f2py writes a Fortran-ordered float64 c in place
            self._combined[...] = combined
        self.rhs_operator.into(self._corrector_input, out)
        return self._predictor

    def update_rates(self, y, y_new):
        """[v, a]_{n+1} of ``y_new`` from its u_{n+1} and the old state ``y``, in place (Bathe 9.2.4, see __init__).

        The difference is formed first, as a0 (u_{n+1} - u_n) loses less than a0 u_{n+1} - a0 u_n.
        """
        n = self.size
        velocity_acceleration = y_new[n:].reshape(2, n).T           # (n, 2) Fortran view: columns v, a
        result = _dgemm(1.0, y[n:].reshape(2, n).T, self._rates_old, beta=0.0, c=velocity_acceleration,
                        overwrite_c=1)
        step = np.subtract(y_new[:n], y[:n], out=self._displacement_step)     # a reused buffer, no allocation
        result = _dger(1.0, step, self._rates_new, a=result, overwrite_a=1)
        if result is not velocity_acceleration:                     # f2py works in place on the view
            velocity_acceleration[...] = result


class PantographNewmark:
    """The pantograph (Eq. 2) in deviations from its initial static state.

    The static uplift and the static contact force cancel, leaving
    M q'' + C q' + K q = e_n u - e_1 (F_pc - F_pc0).
    """

    def __init__(self, pantograph, uplift_force_N, coefficients):
        c = coefficients
        self.mass_count = pantograph.mass_count
        Mp, Cp, Kp = pantograph.mass_matrix(), pantograph.damping_matrix(), pantograph.stiffness_matrix()
        P = np.linalg.inv(Kp + c.a0 * Mp + c.a1 * Cp)
        self.head_compliance = float(P[0, 0])          # collector displacement per unit contact force
        self.update = pantograph_update_matrix(P, Mp, Cp, Kp, uplift_force_N, c)
        self.free_head = self.update[0, :-1].tolist()    # q_{n+1,0} for F = 0


def pantograph_update_matrix(P, Mp, Cp, Kp, uplift, coefficients):
    """[q, qd, qdd]_{n+1} = H [q_n, qd_n, qdd_n, u, 1, F_{n+1}]: the whole pantograph step as one small matrix.

    With P = (K + a0 M + a1 C)^{-1}, the Newmark step of M q'' + C q' + K q = e_n u - e_1 (F - F0) gives
        dq = P (-K q + (a2 M + a4 C) qd + (a3 M + a5 C) qdd + e_n u + e_1 F0 - e_1 F),
        q_{n+1} = q + dq,  qdd_{n+1} = a0 dq - a2 qd - a3 qdd,  qd_{n+1} = a1 dq - a4 qd - a5 qdd.
    The coefficients of qd and qdd in the last two are formed without cancellation using
    P (a0 M + a1 C) = I - P K, e.g. a0 P (a2 M + a4 C) - a2 I = P ((a0 a4 - a1 a2) C - a2 K).
    """
    a0, a1, a2, a3, a4, a5 = coefficients[3:]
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
