"""A span-periodic surrogate plant for the estimator and controller tests (not the real plant).

The lumped-mass pantograph (Eq. 1) pressed by the uplift F_l against a massless spring whose
stiffness varies along the span, F_pc = k(s) x1 with s = v t (Eq. 10), wire rest height 0, x = 0
where every pantograph spring is unloaded. k(s) = k_mean + k_amp cos(2 pi s / L) spans
1500-4000 N/m on 48 m spans. No wire dynamics, no contact loss: it is there to excite the
pantograph at the span-passing frequency v/L like a real catenary does, and nothing else. The
finite-element plant lives in panto_sim.plant.

Tests load this file by path with importlib (pytest runs with --import-mode=importlib, so the
test folders are not packages); the controller tests use it too.
"""
import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class SpanSpringSurrogate:
    pantograph: object
    speed_kmh: float = 360.0
    span_m: float = 48.0
    stiffness_min_N_per_m: float = 1500.0
    stiffness_max_N_per_m: float = 4000.0
    uplift_N: float = 127.0
    substeps: int = 5

    @property
    def mean_stiffness(self):
        return 0.5 * (self.stiffness_min_N_per_m + self.stiffness_max_N_per_m)

    def stiffness(self, t):
        s = self.speed_kmh / 3.6 * t
        amplitude = 0.5 * (self.stiffness_max_N_per_m - self.stiffness_min_N_per_m)
        return self.mean_stiffness + amplitude * np.cos(2.0 * np.pi * s / self.span_m)

    def initial_state(self):
        """Static equilibrium on the mean stiffness."""
        stiffness = self.pantograph.stiffness_matrix().copy()
        stiffness[0, 0] += self.mean_stiffness
        load = np.zeros(self.pantograph.mass_count)
        load[-1] = self.uplift_N
        x = np.zeros(2 * self.pantograph.mass_count)
        x[0::2] = np.linalg.solve(stiffness, load)
        return x

    def contact_force(self, x, t):
        return self.stiffness(t) * x[0]

    def step(self, x, u, t, dt):
        """RK4 over [t, t + dt] with ``substeps`` substeps, u (N, upward on the last mass) held."""
        A0, B_w, B_u = self.pantograph.state_space(0.0)
        b_w, b_u = B_w[:, 0], B_u[:, 0]
        h = dt / self.substeps

        def rhs(state, time):
            return A0 @ state + b_w * (self.stiffness(time) * state[0]) + b_u * (self.uplift_N + u)

        for j in range(self.substeps):
            tj = t + j * h
            k1 = rhs(x, tj)
            k2 = rhs(x + 0.5 * h * k1, tj + 0.5 * h)
            k3 = rhs(x + 0.5 * h * k2, tj + 0.5 * h)
            k4 = rhs(x + h * k3, tj + h)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x


def run(surrogate, duration_s, dt, *, sensors=None, estimator=None, actuation=None, settle_s=0.0):
    """Simulate; returns a dict of arrays (t, x, y, x_hat, u, F). Control u_k from x_hat_k, held over the step."""
    steps = int(round(duration_s / dt))
    n = surrogate.pantograph.mass_count
    x = surrogate.initial_state()
    u_prev = 0.0
    record = {key: [] for key in ('t', 'x', 'y', 'x_hat', 'u', 'F')}
    control_state = None
    for k in range(steps):
        t = k * dt
        y = sensors.measure(x[0::2]) if sensors is not None else x[0::2].copy()
        x_hat = estimator.step(y, [u_prev]) if estimator is not None else x.copy()
        if actuation is not None and t >= settle_s:
            if control_state is None:
                control_state = actuation.initial_state(x_hat)
            u, control_state = actuation.step(control_state, x_hat, dt)
        else:
            u = 0.0
        for key, value in (('t', t), ('x', x), ('y', y), ('x_hat', x_hat), ('u', u),
                           ('F', surrogate.contact_force(x, t))):
            record[key].append(value)
        x = surrogate.step(x, u, t, dt)
        u_prev = u
    result = {key: np.array(value) for key, value in record.items()}
    result['n'] = n
    return result
