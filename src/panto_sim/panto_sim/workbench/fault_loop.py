"""The faults of a :class:`~panto_sim.workbench.scenario.Scenario` put into the offline loop's stages.

The same stages as the nodes: the sensor faults and the displacement link in
:class:`panto_sim.sensors.SensorStage` (the ``sensors`` node), the supervisor and the force link
around the controller (:mod:`panto_controller.supervisor`, the ``controller`` node), the actuator
faults after the nominal actuator model (:class:`panto_sim.faults.ActuatorFaults`, the ``plant`` node).
"""
from panto_controller.supervisor import SupervisedHost, supervised
from panto_msgs_py.fault_spec import load_faults
from panto_sim.faults import ActuatorFaults
from panto_sim.metrics import passive_time_percent


def scenario_faults(scenario):
    """The FaultSpec of ``scenario``, or None without a faults file."""
    return load_faults(scenario.faults) if scenario.faults else None


def supervised_host(scenario, host, u_max_N):
    """The controller host of ``scenario`` behind its supervisor and force link fault (if any)."""
    return supervised(host, scenario.supervisor_settings, scenario.control_dt_s, u_max_N,
                      faults=scenario_faults(scenario), seed=scenario.seed)


def actuator_with_faults(scenario, dt_s, nominal):
    """``nominal`` (an ActuatorModel or None) followed by the scenario's actuator faults, if any."""
    spec = scenario_faults(scenario)
    if spec is None or not spec.actuator:
        return nominal
    return ActuatorFaults(spec, scenario.seed, dt_s, nominal)


def fault_statistics(scenario, loop, actuator):
    """Statistics keys of the robustness parts: estimator counts, supervisor passive time, fault counts."""
    stats = dict(loop.estimator.robustness_counts())
    host = loop.host if isinstance(loop.host, SupervisedHost) else None
    counts = host.counts() if host is not None else {'supervisor_passive_steps': 0, 'supervisor_transitions': 0,
                                                    'supervisor_steps': 0, 'dropped_commands': 0}
    stats['passive_time_percent'] = passive_time_percent(counts['supervisor_passive_steps'],
                                                         counts['supervisor_steps'])
    stats['supervisor_transitions'] = counts['supervisor_transitions']
    stats['dropped_commands'] = counts['dropped_commands']
    sensors = loop.sensors
    stats['dropped_measurements'] = sensors.link.dropped if sensors.link is not None else 0
    # one number (a campaign's parquet table holds scalars): control instants x channels a sensor fault changed
    stats['sensor_fault_samples'] = sum(sensors.faults.counts().values()) if sensors.faults is not None else 0
    stats['actuator_fault_steps'] = actuator.limited_steps if isinstance(actuator, ActuatorFaults) else 0
    stats['faults'] = scenario.faults
    return stats
