"""A node's clock, and every rclpy-private attribute panto reads (each pinned by test_ros_clock.py).

rclpy (Jazzy) has no public handle on two things panto needs:

* ``node._parameter_overrides``: the ``-p`` / ``--params-file`` values rclpy collected for this
  node (:func:`parameter_overrides`). panto reads it to tell "set explicitly" from "default"
  (``use_sim_time``) and to explain a refused override in one line (panto_msgs_py.ros_params).
* ``node._time_source``: the TimeSource whose ``/clock`` subscription :class:`StampClock` detaches.

Both are read with ``getattr(..., default)``, so if rclpy renames them panto degrades (the
override is still refused, only with rclpy's own message; the node keeps its ``/clock``
subscription) instead of failing, and the pinning tests say so first.
"""
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.parameter import Parameter
from rclpy.time import Time


def parameter_overrides(node):
    """``{name: rclpy.parameter.Parameter}`` of the overrides rclpy holds for ``node`` (private attribute)."""
    return getattr(node, '_parameter_overrides', {})


def time_source(node):
    """The node's rclpy TimeSource (private attribute), or None."""
    return getattr(node, '_time_source', None)


def default_use_sim_time(node):
    """All panto nodes follow ``/clock`` unless ``use_sim_time`` was set explicitly."""
    if 'use_sim_time' not in parameter_overrides(node):
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])


def steady_clock():
    """A STEADY_TIME clock: wall-clock timers (flush, diagnostics) that sim time does not stop."""
    return Clock(clock_type=ClockType.STEADY_TIME)


PUSH_PERIOD_NS = 10_000_000     # StampClock: the node's ROS clock follows the stamps to 10 ms of sim time


class StampClock:
    """A node's sim time from the stamps it handles, instead of rclpy's ``/clock`` subscription.

    With ``use_sim_time`` rclpy's TimeSource subscribes every node to ``/clock``; in the 1 kHz loop
    each delivery wakes the process and runs Python (take, deserialise, set the clock) for nothing,
    since every loop message carries its t_k, and on two cores those wake-ups compete with the
    loop's critical path. :meth:`advance` sets the node's ROS clock to the newest stamp seen; the
    TimeSource is detached (its subscription destroyed), so the clock is sim time as before but
    driven by the node's own inputs. With ``use_sim_time`` false nothing changes (wall time).
    Should ``node._time_source`` go, the node keeps its /clock subscription: the same clock, only slower.
    """

    def __init__(self, node):
        self.t_ns = -1
        self._pushed_ns = -PUSH_PERIOD_NS
        self._clock = None
        if node.get_parameter('use_sim_time').value:
            source = time_source(node)
            if source is not None and hasattr(source, 'detach_node'):
                source.detach_node()
                self._clock = node.get_clock()

    @property
    def detached(self):
        """True when the node's /clock subscription was removed and the stamps drive its clock."""
        return self._clock is not None

    def advance(self, t_ns):
        """The node's clock now reads ``t_ns`` (never backwards), to within ``PUSH_PERIOD_NS``.

        Setting rclpy's clock costs ~10 us (a Time object and an rcl call), five nodes per step in a
        composed graph; the clock is read only for diagnostics stamps (every timer of a panto node
        runs on the steady clock, every loop message carries its own t_k), so it is set once per
        10 ms of sim time: ``ros2 bag play --clock`` publishes /clock at 40 Hz for the same reason.
        :attr:`t_ns` is always the newest stamp.
        """
        if t_ns > self.t_ns:
            self.t_ns = t_ns
            if self._clock is not None and t_ns - self._pushed_ns >= PUSH_PERIOD_NS:
                self._pushed_ns = t_ns
                self._clock.set_ros_time_override(Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME))
