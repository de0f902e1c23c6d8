"""Helpers for the node-graph tests: build nodes in an explicit Context, observe topics, spin to a condition."""

import numpy as np
import rclpy
from rclpy.parameter import Parameter

from panto_msgs_py import convert, stamps, topics
from panto_msgs_py.ros_node import close_context, make_executor, open_context, spin_until
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_sim.workbench import Scenario
from panto_sim.workbench.design import catenary_stiffness

# k_bar is an input of the estimator and the controller: the stored fit of the line, as run_sil.sh passes it.
SCENARIO = {'line': 'beijing_tianjin', 'speed': 300.0, 'spans': 4, 'pantograph': 'dsa380', 'seed': 7,
            'catenary_stiffness': catenary_stiffness(Scenario())}


def overrides(values):
    return [Parameter(name, value=value) for name, value in values.items()]


class Observer:
    """Subscribes to the loop topics and keeps {t_ns: value} per topic."""

    def __init__(self, context):
        self.node = rclpy.create_node('observer', context=context)
        self.data = {name: {} for name in (topics.CONTACT_FORCE, topics.PANTOGRAPH_STATE, topics.ESTIMATOR_STATE,
                                           topics.ACTUATOR_FORCE, topics.DISPLACEMENT, topics.APPLIED_FORCE)}
        self.diagnostics = {}
        for name in self.data:
            spec = topics.TOPICS[name]
            self.node.create_subscription(msg_class(spec), name, lambda msg, n=name: self._on(n, msg),
                                          qos_profile(spec))
        spec = topics.TOPICS[topics.DIAGNOSTICS]
        self.node.create_subscription(msg_class(spec), topics.DIAGNOSTICS, self._on_diag, qos_profile(spec))

    def _on(self, name, msg):
        t = stamps.ns_from_stamp(msg.header.stamp)
        if hasattr(msg, 'wrench'):
            value = msg.wrench.force.z
        elif len(msg.velocity):
            value = np.concatenate([np.asarray(msg.position), np.asarray(msg.velocity)])
        else:
            value = np.asarray(msg.position)
        self.data[name][t] = value

    def _on_diag(self, msg):
        self.diagnostics.update(convert.counts_from_diagnostic_array(msg))

    def series(self, name, dt_ns, steps):
        return np.array([self.data[name][k * dt_ns] for k in range(steps)])


class Graph:
    """The four nodes (and an observer) in one process on one executor."""

    def __init__(self, params, node_params=None, executor='single', nodes=('plant', 'sensors', 'estimator',
                                                                             'controller')):
        from panto_controller.controller_node import ControllerNode
        from panto_estimator.estimator_node import EstimatorNode
        from panto_sim.plant_node import PlantNode
        from panto_sim.sensor_node import SensorNode
        classes = {'plant': PlantNode, 'sensors': SensorNode, 'estimator': EstimatorNode,
                   'controller': ControllerNode}
        node_params = node_params or {}
        self.context = open_context()
        self.executor = make_executor(executor, self.context)
        self.observer = Observer(self.context)
        self.executor.add_node(self.observer.node)
        self.nodes = {}
        for name in nodes:
            values = dict(params)
            values.update(node_params.get(name, {}))
            if name == 'plant':
                values.setdefault('startup_settle_s', 0.0)
            self.nodes[name] = classes[name](context=self.context, parameter_overrides=overrides(values))
            self.executor.add_node(self.nodes[name])

    @property
    def plant(self):
        return self.nodes['plant']

    def run(self, timeout_s=120.0):
        return spin_until(self.executor, lambda: self.plant.done, timeout_s)

    def spin(self, condition, timeout_s):
        return spin_until(self.executor, condition, timeout_s)

    def close(self):
        for node in list(self.nodes.values()) + [self.observer.node]:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        close_context(self.context)
