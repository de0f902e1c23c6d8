"""Counts of a node's refused and missing inputs, on ``/diagnostics``, in the log and at exit."""
from panto_msgs_py import topics
from panto_msgs_py.cdr import encode_diagnostic_counts
from panto_msgs_py.ros_clock import steady_clock
from panto_msgs_py.ros_topics import msg_class, qos_profile


class Diagnostics:
    """Counts of dropped / late / stale inputs, published on ``/diagnostics`` whenever a count changes
    (and once a wall-clock second), logged once per reason, summed up at exit."""

    def __init__(self, node, keys, report_every_s=1.0):
        self.node = node
        self.counts = {key: 0 for key in keys}
        self.message = ''
        self._spec = topics.TOPICS[topics.DIAGNOSTICS]
        self._pub = node.create_publisher(msg_class(self._spec), topics.DIAGNOSTICS, qos_profile(self._spec))
        self._logged = set()
        self._dirty = False
        self._timer = node.create_timer(report_every_s, self.publish, clock=steady_clock())

    def count(self, key, reason=None, log_every=1000):
        """Add one to ``key``; log the reason the first time and every ``log_every``-th time."""
        self.counts[key] = self.counts.get(key, 0) + 1
        n = self.counts[key]
        if reason and (key not in self._logged or n % log_every == 0):
            self._logged.add(key)
            self.node.get_logger().warning(f'{key} #{n}: {reason}')
        self._dirty = True
        self.publish()

    def publish(self):
        try:
            t_ns = self.node.get_clock().now().nanoseconds
            self._pub.publish(encode_diagnostic_counts(t_ns, self.node.get_name(), self.counts, self.message))
        except Exception:       # context shutting down: diagnostics are best effort
            pass
        self._dirty = False

    def summary(self):
        return ', '.join(f'{key}={value}' for key, value in sorted(self.counts.items()))
