"""The offline runner's MCAP writer: one run as the ROS graph would have recorded it.

:class:`McapRunWriter` is the ``mcap_writer`` of :func:`panto_sim.workbench.run`. For every
plant step k it writes the messages the lock-step graph publishes for that step, on the topics
and types of :data:`panto_msgs_py.topics.TOPICS`, with log time = header stamp = k * dt_ns
(integer nanoseconds, never summed floats):

=============================  ==========================  ================================
topic                          written                     content
=============================  ==========================  ================================
``/clock``                     every step                  t_k
``plant/pantograph_state``     every step                  q (displacements from the static
                                                           state) and q' of every mass
``plant/contact_force``        every step                  F_c [N] in wrench.force.z
``plant/collector_acceleration`` every step                x1'' [m/s^2]
``plant/contact_point``        every step                  x along track, z = wire height
``plant/support_uplift``       every step                  uplift at ``support_<i>``
``plant/applied_force``        every step                  force applied on the last mass
``sensors/displacement``       each control step, loop     y_k (noisy displacements)
``estimator/state``            each control step, loop     x_hat_k (positions, velocities)
``controller/actuator_force``  every step                  commanded u_k (0 when passive)
``controller/gain``            once, at t_0                K then gamma (when a gain is set)
=============================  ==========================  ================================

The ``panto_run`` metadata record holds what identifies and reruns the run (seed, line, speed,
pantograph, K, gamma, mode ``offline``, versions, parameter digest, plus the geometry the report
needs: dt, span, line length, support positions, analysis section); ``panto_parameters`` holds the
full parameter set as canonical JSON. All writes use :class:`~panto_msgs_py.recording.RunRecorder`'s
fast path (exact-size CDR, a few microseconds per message).
"""
import dataclasses
import json
import math

import numpy as np

from panto_msgs_py import topics as T
from panto_msgs_py.mcap_writer import RunRecorder
from panto_msgs_py.run_metadata import build_run_metadata
from panto_msgs_py.stamps import ns_from_seconds
from panto_sim.metrics import central_section
from panto_sim.workbench.loop import run

RUN_END_METADATA_NAME = 'panto_run_end'


def _finite_or_none(value):
    """NaN and infinities become None: the parameter record is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite_or_none(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(item) for item in value]
    return value


def run_parameters(plant, scenario):
    """The full parameter set of a run (JSON-able): line, pantograph, plant scenario, start, the Scenario."""
    return _finite_or_none({
        'line': dataclasses.asdict(plant.line),
        'pantograph': plant.pantograph.to_dict(),
        'scenario': dataclasses.asdict(plant.scenario),
        'start_position_m': float(plant.start_position_m),
        'run': dataclasses.asdict(scenario),
    })


def plant_run_metadata(plant, scenario, gain, mode='offline', extra=None):
    """The ``panto_run`` record of a run of ``plant`` under ``scenario`` (``gain`` None: passive)."""
    section = central_section(plant.line_length_m, plant.line.span_m, scenario.analysis_spans)
    metadata = build_run_metadata(
        mode=mode, seed=scenario.seed, line=plant.line.name, speed_kmh=plant.scenario.speed_kmh,
        pantograph=plant.pantograph.name, K=tuple(gain.K) if gain is not None else (),
        gamma=gain.gamma if gain is not None else float('nan'), parameters=run_parameters(plant, scenario),
        control=scenario.control, dt_s=plant.dt, spans=plant.scenario.spans, span_m=plant.line.span_m,
        line_length_m=plant.line_length_m, start_position_m=plant.start_position_m, total_steps=plant.total_steps,
        uplift_force_N=plant.uplift_force_N, support_positions_m=plant.support_positions_m,
        analysis_spans=scenario.analysis_spans, analysis_section_m=section,
        element_length_m=plant.scenario.element_length_m,
        unevenness_m=(plant.scenario.unevenness_amplitude_m, plant.scenario.unevenness_wavelength_m),
        control_period_steps=scenario.control_period_steps)
    if extra:
        metadata.update({key: value if isinstance(value, str) else json.dumps(value) for key, value in extra.items()})
    return metadata


class McapRunWriter:
    """Write a run of the offline runner to MCAP, step by step (``on_step``), then :meth:`close`.

    Parameters
    ----------
    path : str or path-like
        The ``.mcap`` file to create (its directory must exist).
    plant : panto_sim.plant.Plant
        The plant being run (names, dt, geometry and parameters come from it).
    scenario : panto_sim.workbench.Scenario
        The scenario of the run.
    gain : panto_controller.control_law.Gain or None
        The gain the controller runs (written once on ``controller/gain`` and in ``panto_run``).
    metadata : dict, optional
        Extra ``panto_run`` keys, or overrides (e.g. ``{'command': '...'}``).

    """

    def __init__(self, path, plant, scenario, gain=None, metadata=None, *, mode='offline', namespace='/',
                 chunk_size=None, compression='zstd'):
        options = {} if chunk_size is None else {'chunk_size': chunk_size}
        self.plant = plant
        self.gain = gain
        self.metadata = plant_run_metadata(plant, scenario, gain, mode=mode, extra=metadata)
        self.recorder = RunRecorder(path, self.metadata, namespace=namespace, compression=compression, **options)
        self.recorder.add_parameters(run_parameters(plant, scenario))
        self.dt_ns = ns_from_seconds(plant.dt)
        self.joint_names = T.joint_names(plant.n_masses)
        self.support_names = T.support_names(len(plant.support_positions_m))
        self.period = int(scenario.control_period_steps)
        self.steps_written = 0
        self._gain_written = False

    @property
    def path(self):
        return self.recorder.path

    def stamp_ns(self, step):
        """t_k = k * dt_ns."""
        return int(step) * self.dt_ns

    def on_step(self, outputs, commanded, control_loop=None):
        """Write step ``outputs.step``: the ``on_step`` callback of :func:`panto_sim.offline.simulate`."""
        r = self.recorder
        t = self.stamp_ns(outputs.step)
        if not self._gain_written:
            self._gain_written = True
            if self.gain is not None:
                r.write_gain(t, self.gain.K, self.gain.gamma)
        r.write_clock(t)
        r.write_joint_state(T.PANTOGRAPH_STATE, t, self.joint_names, outputs.pantograph_displacement_m,
                            outputs.pantograph_velocity_m_per_s)
        r.write_wrench_z(T.CONTACT_FORCE, t, outputs.contact_force_N)
        r.write_accel_z(T.COLLECTOR_ACCELERATION, t, outputs.collector_acceleration_m_per_s2)
        r.write_point(T.CONTACT_POINT, t, outputs.position_m, 0.0, outputs.wire_height_m)
        r.write_joint_state(T.SUPPORT_UPLIFT, t, self.support_names, outputs.support_uplift_m)
        r.write_wrench_z(T.APPLIED_FORCE, t, outputs.applied_force_N)
        estimate = getattr(control_loop, 'last_estimate', None) if control_loop is not None else None
        if estimate is not None:
            r.write_joint_state(T.DISPLACEMENT, t, self.joint_names, control_loop.last_measurement)
            estimate = np.asarray(estimate, dtype=float)
            effort = np.zeros(len(self.joint_names))     # as the estimator node: the force estimate on the collector
            effort[0] = control_loop.last_contact_force_N
            r.write_joint_state(T.ESTIMATOR_STATE, t, self.joint_names, estimate[0::2], estimate[1::2], effort)
        r.write_wrench_z(T.ACTUATOR_FORCE, t, commanded)
        self.steps_written += 1

    def close(self, status='complete'):
        """Record how many steps were written and how the run ended, then finish the file (idempotent).

        ``status``: ``complete``, ``diverged: <the one line>`` or ``interrupted`` (``panto report``
        computes no EN 50318 statistics from a run that did not complete).
        """
        if not self.recorder.closed:
            self.recorder.add_metadata(RUN_END_METADATA_NAME, {
                'steps_written': str(self.steps_written), 'status': status,
                'last_stamp_ns': str(self.stamp_ns(max(self.steps_written - 1, 0)))})
        self.recorder.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()


def run_to_mcap(scenario, path, *, plant=None, metadata=None, progress=False):
    """:func:`panto_sim.workbench.run` of ``scenario``, every step written to the MCAP file ``path``."""
    def writer(plant, scenario, gain, k_bar, thresholds):
        return McapRunWriter(path, plant, scenario, gain, metadata)
    return run(scenario, plant=plant, progress=progress, mcap_writer=writer)
