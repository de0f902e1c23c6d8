"""The rclpy side of the record feed (panto_msgs_py.record_feed): a producer's feed and its per-step publishers."""
import time

from rclpy.duration import Duration
from std_msgs.msg import UInt8MultiArray

from panto_msgs_py import topics
from panto_msgs_py.record_feed import FEED_PERIOD_S, FEED_QOS, RecordBatcher, feed_topic
from panto_msgs_py.ros_clock import steady_clock
from panto_msgs_py.ros_topics import msg_class, qos_profile


class RecordFeed:
    """``<producer>/record_feed``: the producer's per-step messages in batches (``enabled``), else nothing.

    A batch goes out when full and on a wall-clock timer (FEED_PERIOD_S), so the messages of a loop
    that stopped reach the recorder within that period; :meth:`close` at a node's finish sends the rest.
    """

    def __init__(self, node, producer, enabled):
        self.enabled = bool(enabled)
        self.published_batches = 0
        if not self.enabled:
            return
        self._batcher = RecordBatcher(producer)
        self.topic = feed_topic(producer)
        self._pub = node.create_publisher(UInt8MultiArray, self.topic, qos_profile(FEED_QOS))
        self._timer = node.create_timer(FEED_PERIOD_S, self.flush, clock=steady_clock())

    def subscriber_count(self):
        """Matched subscribers of the feed (0 when disabled)."""
        return self._pub.get_subscription_count() if self.enabled else 0

    def add(self, topic, payload):
        if self._batcher.add(topic, payload):
            self.flush()

    def close(self, timeout_s=2.0):
        """At a node's finish: the last batch out, and acknowledged by the recorder (reliable QoS) before the
        process may exit: an unacknowledged sample dies with its writer. Best effort after a signal."""
        if not self.enabled:
            return
        self.flush()
        try:
            self._pub.wait_for_all_acked(Duration(seconds=timeout_s))
        except Exception:       # noqa: BLE001  context shut down by a signal: nothing more can be sent
            pass

    def flush(self):
        if not self.enabled:
            return
        batch = self._batcher.take()
        if batch is None:
            return
        try:
            self._pub.publish(batch)
            self.published_batches += 1
        except Exception:       # noqa: BLE001  context shut down by a signal: the node is stopping
            pass


# How long a publisher's count of matched subscribers is trusted: a subscriber that appears gets
# the messages from at most this much later on (DDS discovery itself takes longer), and the count,
# ~1.5 us per call, is not asked several times per step.
SUBSCRIBER_RECHECK_S = 0.02


class SubscriberCount:
    """``publisher.get_subscription_count()``, asked at most once per ``SUBSCRIBER_RECHECK_S``."""

    def __init__(self, publisher):
        self._ask = publisher.get_subscription_count
        self._count = 0
        self._until = 0.0

    def __call__(self):
        now = time.monotonic()
        if now >= self._until:
            self._count = self._ask()
            self._until = now + SUBSCRIBER_RECHECK_S
        return self._count


class StepPublisher:
    """A per-step topic of a producer: CDR bytes to its subscribers (when there are any) and to the feed.

    Without subscribers nothing is published (``ros2 topic echo`` or a bag recorder subscribing makes
    it publish again within SUBSCRIBER_RECHECK_S); the feed, when enabled, gets every message either way.
    """

    def __init__(self, node, name, feed):
        spec = topics.TOPICS[name]
        self.name = name
        self.publisher = node.create_publisher(msg_class(spec), name, qos_profile(spec))
        self.subscribers = SubscriberCount(self.publisher)
        self._feed = feed if feed.enabled else None

    @property
    def wanted(self):
        """Whether anybody takes the message (a subscriber, or the feed): build it only then."""
        return self._feed is not None or self.subscribers() > 0

    def publish(self, payload):
        if self._feed is not None:
            self._feed.add(self.name, payload)
        if self.subscribers():
            self.publisher.publish(payload)
