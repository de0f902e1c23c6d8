"""The rclpy side of the record feed (panto_msgs_py.record_feed): a producer's feed and its per-step publishers."""
from std_msgs.msg import UInt8MultiArray

from panto_msgs_py import topics
from panto_msgs_py.record_feed import FEED_PERIOD_S, FEED_QOS, RecordBatcher, feed_topic
from panto_msgs_py.ros_clock import steady_clock
from panto_msgs_py.ros_topics import msg_class, qos_profile


class RecordFeed:
    """``<producer>/record_feed``: the producer's per-step messages in batches (``enabled``), else nothing.

    A batch goes out when full and on a wall-clock timer (FEED_PERIOD_S), so the messages of a loop
    that stopped reach the recorder within that period; :meth:`flush` at a node's finish sends the rest.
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

    def add(self, topic, payload):
        if self._batcher.add(topic, payload):
            self.flush()

    def flush(self):
        batch = self._batcher.take()
        if batch is None:
            return
        try:
            self._pub.publish(batch)
            self.published_batches += 1
        except Exception:       # noqa: BLE001  context shut down by a signal: the node is stopping
            pass


class StepPublisher:
    """A per-step topic of a producer: CDR bytes to its subscribers (when there are any) and to the feed.

    Without subscribers nothing is published (``ros2 topic echo`` or a bag recorder subscribing makes
    it publish again at once); the feed, when enabled, gets every message either way.
    """

    def __init__(self, node, name, feed):
        spec = topics.TOPICS[name]
        self.name = name
        self.publisher = node.create_publisher(msg_class(spec), name, qos_profile(spec))
        self._feed = feed if feed.enabled else None

    @property
    def wanted(self):
        """Whether anybody takes the message (a subscriber, or the feed): build it only then."""
        return self._feed is not None or self.publisher.get_subscription_count() > 0

    def publish(self, payload):
        if self._feed is not None:
            self._feed.add(self.name, payload)
        if self.publisher.get_subscription_count():
            self.publisher.publish(payload)
