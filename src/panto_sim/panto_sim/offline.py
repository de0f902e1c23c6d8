"""The offline runner: the plant stepped in a plain loop, optionally closed by a control loop.

The same cores run here, in the tests and behind the ROS nodes. A *control loop* is any object
with ``command(outputs) -> force`` (called with the plant outputs of step k, returning the force
the actuator is asked to apply over [t_k, t_k+1]); ``None`` runs the passive pantograph.
"""
import dataclasses
import sys
import time

import numpy as np

from panto_sim.metrics import DEFAULT_ANALYSIS_SPANS, central_section, en50318_statistics


@dataclasses.dataclass
class RunResult:
    """Time histories of one run, sampled at every plant step (index 0 = the initial static state)."""

    dt_s: float
    speed_kmh: float
    time_s: np.ndarray
    position_m: np.ndarray
    contact_force_N: np.ndarray
    collector_acceleration_m_per_s2: np.ndarray
    pantograph_displacement_m: np.ndarray        # (steps+1, masses)
    pantograph_velocity_m_per_s: np.ndarray
    commanded_force_N: np.ndarray
    applied_force_N: np.ndarray
    wire_height_m: np.ndarray
    support_positions_m: np.ndarray
    support_uplift_max_m: np.ndarray              # largest uplift of each support over the run
    support_uplift_m: np.ndarray = None           # (steps+1, supports), only when requested
    section_m: tuple = None
    span_m: float = 0.0
    line_length_m: float = 0.0
    uplift_force_N: float = 0.0
    dofs: int = 0
    wall_s: float = 0.0
    estimated_state: np.ndarray = None            # (steps+1, 2*masses) at control steps (NaN between)
    measured_displacement_m: np.ndarray = None    # (steps+1, masses) at control steps (NaN between)

    @property
    def steps(self):
        return len(self.time_s) - 1

    @property
    def real_time_factor(self):
        """Simulated seconds per wall-clock second."""
        return self.time_s[-1] / self.wall_s if self.wall_s > 0 else float('inf')

    def statistics(self):
        uplift = self.support_uplift_max_m[None, :]
        return en50318_statistics(self.position_m, self.contact_force_N, uplift, self.support_positions_m,
                                  1.0 / self.dt_s, self.section_m)

    def save_npz(self, path):
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not None}
        arrays['section_m'] = np.asarray(self.section_m)
        np.savez_compressed(path, **arrays)


def simulate(plant, control_loop=None, steps=None, analysis_spans=DEFAULT_ANALYSIS_SPANS, record_support_history=False,
             progress=False, on_step=None, actuator=None):
    """Run ``plant`` from its static state for ``steps`` steps (default: the whole line).

    ``actuator``: optional model between the commanded and the applied force (``apply(command)``).
    ``on_step(outputs, commanded, state)``: called after every step (used by the MCAP writer).
    """
    total = plant.total_steps if steps is None else min(int(steps), plant.total_steps)
    masses = plant.n_masses
    supports = len(plant.support_positions_m)
    buffers = {
        'time_s': np.zeros(total + 1), 'position_m': np.zeros(total + 1), 'contact_force_N': np.zeros(total + 1),
        'collector_acceleration_m_per_s2': np.zeros(total + 1),
        'pantograph_displacement_m': np.zeros((total + 1, masses)),
        'pantograph_velocity_m_per_s': np.zeros((total + 1, masses)),
        'commanded_force_N': np.zeros(total + 1), 'applied_force_N': np.zeros(total + 1),
        'wire_height_m': np.zeros(total + 1),
    }
    history = np.zeros((total + 1, supports)) if record_support_history else None
    estimates = None
    measurements = None
    uplift_max = np.full(supports, -np.inf)

    state = plant.initial_state()
    outputs = plant.initial_outputs(state)
    started = time.perf_counter()
    last_report = started
    for k in range(total + 1):
        buffers['time_s'][k] = outputs.time_s
        buffers['position_m'][k] = outputs.position_m
        buffers['contact_force_N'][k] = outputs.contact_force_N
        buffers['collector_acceleration_m_per_s2'][k] = outputs.collector_acceleration_m_per_s2
        buffers['pantograph_displacement_m'][k] = outputs.pantograph_displacement_m
        buffers['pantograph_velocity_m_per_s'][k] = outputs.pantograph_velocity_m_per_s
        buffers['applied_force_N'][k] = outputs.applied_force_N
        buffers['wire_height_m'][k] = outputs.wire_height_m
        np.maximum(uplift_max, outputs.support_uplift_m, out=uplift_max)
        if history is not None:
            history[k] = outputs.support_uplift_m
        commanded = 0.0 if control_loop is None else float(control_loop.command(outputs))
        buffers['commanded_force_N'][k] = commanded
        if control_loop is not None and getattr(control_loop, 'last_estimate', None) is not None:
            if estimates is None:
                estimates = np.full((total + 1, 2 * masses), np.nan)
                measurements = np.full((total + 1, masses), np.nan)
            estimates[k] = control_loop.last_estimate
            measurements[k] = control_loop.last_measurement
        if on_step is not None:
            on_step(outputs, commanded, control_loop)
        if k == total:
            break
        applied = commanded if actuator is None else actuator.apply(commanded)
        state, outputs = plant.step(state, applied)
        if progress:
            now = time.perf_counter()
            if now - last_report > 1.0:
                last_report = now
                print(f'\r  step {k + 1}/{total} ({100.0 * (k + 1) / total:5.1f} %), x = {outputs.position_m:7.1f} m',
                      end='', file=sys.stderr, flush=True)
    wall = time.perf_counter() - started
    if progress and wall > 1.0:
        print(file=sys.stderr)
    section = central_section(plant.line_length_m, plant.line.span_m, analysis_spans)
    return RunResult(dt_s=plant.dt, speed_kmh=plant.scenario.speed_kmh, support_positions_m=plant.support_positions_m,
                     support_uplift_max_m=uplift_max, support_uplift_m=history, section_m=section,
                     span_m=float(plant.line.span_m), line_length_m=float(plant.line_length_m),
                     uplift_force_N=plant.uplift_force_N, dofs=plant.catenary.dof_count + plant.n_masses, wall_s=wall,
                     estimated_state=estimates, measured_displacement_m=measurements, **buffers)
